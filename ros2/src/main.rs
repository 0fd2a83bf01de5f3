//! `elhplan-ros2`: serves a run's HAL to robots on a ROS 2 graph. The
//! provider owns the frame clock (10 Hz times `--speedup`): each tick a
//! robot's `SensorFrame` falls due and leaves with the robot's first
//! odometry sample after it (or at the next tick with what is known), so
//! the pose it carries is fresh, and the robot's twist goes on `cmd_vel`
//! (zero while the deadman, the operator stop or a bad pose holds it); an
//! agent's new command goes out at once, a skill as an action goal, a
//! waypoint as a Nav2 goal with `--waypoints nav2`.

use anyhow::{Context as _, Result, bail};
use clap::Parser;
use elhplan_ros2::fleet::{Fleet, Hold, body_velocity, frame_period};
use elhplan_ros2::nav::{NavEvent, Navigator};
use elhplan_ros2::node::RosNode;
use elhplan_ros2::skill::{self, Finished, Pending};
use elhplan_site::SiteIds;
use iceoryx2::prelude::ipc;
use shared_types::bus::{RunId, shutdown_flag};
use shared_types::hal::relay::HalProvider;
use shared_types::physical::MOTOR_COMMAND_TTL_FRAMES;
use shared_types::{
    ClockMode, EpisodeStatus, MAX_ROBOTS, MotionMode, MotorCommand, SkillKind, motor_flags,
};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Serve a run's HAL to ROS 2 robots.
#[derive(Parser, Debug)]
#[command(name = "elhplan-ros2")]
struct Args {
    /// Run id to serve (as the simulator would).
    #[arg(long)]
    run_id: String,
    /// The site (semantic file with its map): the brief, the robots'
    /// namespaces, the objects detections are associated with.
    #[arg(long)]
    site: PathBuf,
    /// The run's clock; only realtime is served.
    #[arg(long, default_value = "realtime")]
    clock: ClockMode,
    /// Episode horizon, frames.
    #[arg(long, default_value_t = 3000)]
    horizon: u32,
    /// Frames per simulated second over real ones (1 for real robots; a
    /// fake fleet run faster must be given the same).
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// ROS 2 domain (default: `ROS_DOMAIN_ID`, else 0).
    #[arg(long)]
    domain_id: Option<u16>,
    /// Seconds a skill may take before it counts as failed.
    #[arg(long, default_value_t = 30.0)]
    skill_timeout_s: f64,
    /// Seconds to listen for another publisher of a robot's cmd_vel before
    /// driving it (one driver per robot; DDS discovery on loopback takes
    /// well under a second).
    #[arg(long, default_value_t = 1.5)]
    exclusive_wait_s: f64,
    /// Stay up this long after the final status so subscribers read it.
    #[arg(long, default_value_t = 1200)]
    grace_ms: u64,
    /// What an agent's waypoint command becomes: `direct`, a twist towards
    /// it on `cmd_vel`; `nav2`, a Nav2 `navigate_to_pose` goal (start the
    /// agents with `--motion waypoint`), so the robot's own navigation
    /// drives and avoids what the floor plan does not know.
    #[arg(long, value_enum, default_value_t = Waypoints::Direct)]
    waypoints: Waypoints,
}

/// How waypoint commands reach a robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Waypoints {
    /// A twist towards the waypoint on `cmd_vel`.
    Direct,
    /// A `navigate_to_pose` goal (Nav2).
    Nav2,
}

/// Warns once per robot, topic and message, then every 100th time (only
/// bad input gets here, so the key's allocation is off the good path).
#[derive(Default)]
struct Warned {
    counts: std::collections::BTreeMap<(usize, &'static str, String), u64>,
}

impl Warned {
    fn warn(&mut self, r: usize, ns: &str, topic: &'static str, what: &str) {
        let n = self.counts.entry((r, topic, what.to_string())).or_default();
        *n += 1;
        if *n == 1 || (*n).is_multiple_of(100) {
            tracing::warn!(robot = r, topic = %format!("{ns}/{topic}"), count = *n, "{what}");
        }
    }
}

fn main() -> Result<()> {
    shared_types::logging::init_logging("info,rustdds=error,ros2_client=error");
    let args = Args::parse();
    if args.clock != ClockMode::Realtime {
        bail!(
            "elhplan-ros2 serves realtime only: real robots do not wait for a planner (run lockstep in the simulator with `elhplan run`)"
        );
    }
    let max = f64::from(shared_types::physical::MAX_REALTIME_SPEEDUP);
    if !(args.speedup.is_finite() && args.speedup > 0.0 && args.speedup <= max) {
        bail!(
            "--speedup {}: want a number above 0, at most {max}",
            args.speedup
        );
    }
    let site = elhplan_site::check(&args.site).map_err(|e| anyhow::anyhow!("{e}"))?;
    let brief = site.brief(ClockMode::Realtime, args.horizon);
    let namespaces = site.namespaces();
    let mut fleet = Fleet::new(
        &brief,
        SiteIds::of(&site),
        &namespaces,
        &site.object_starts(),
        args.speedup,
    );
    let run = RunId::new(&args.run_id)?;
    let domain = match args.domain_id {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) => v
                .parse()
                .with_context(|| format!("ROS_DOMAIN_ID `{v}` is not a domain id"))?,
            Err(_) => 0,
        },
    };
    let node_name = format!(
        "hal_{}",
        run.as_str()
            .replace(|c: char| !c.is_ascii_alphanumeric(), "_")
    );
    if !(args.exclusive_wait_s.is_finite() && (0.0..=60.0).contains(&args.exclusive_wait_s)) {
        bail!("--exclusive-wait-s {}: want 0-60", args.exclusive_wait_s);
    }
    let mut ros = RosNode::open(
        domain,
        &node_name,
        &namespaces,
        Duration::from_secs_f64(args.exclusive_wait_s),
        args.waypoints == Waypoints::Nav2,
    )?;
    // the run is claimed only once the robots are known to be ours to drive
    let mut kit = HalProvider::<ipc::Service>::open(&run, brief.clone())?;
    tracing::info!(run = %run, robots = namespaces.len(), domain, site = %site.file.name, "elhplan-ros2 up");
    println!("READY {}", namespaces.join(" "));

    let n = namespaces.len();
    let period = frame_period(args.speedup);
    let timeout = Duration::from_secs_f64(args.skill_timeout_s);
    let shutdown = shutdown_flag();
    let mut warned = Warned::default();
    let mut latest: [Option<MotorCommand>; MAX_ROBOTS] = [None; MAX_ROBOTS];
    // The kit's deadman runs on frames; between frames a command older than
    // its TTL in wall time is stopped at once, so a stalled agent's robot
    // gets its zero twist 3 frames after the last command, not up to 4.
    let ttl = period * MOTOR_COMMAND_TTL_FRAMES as u32;
    let mut heard_at: [Option<Instant>; MAX_ROBOTS] = [None; MAX_ROBOTS];
    let stale = |heard: Option<Instant>, now: Instant| {
        heard.is_none_or(|t| now.saturating_duration_since(t) > ttl)
    };
    let mut driving = [false; MAX_ROBOTS];
    let mut sent_seq = [0u32; MAX_ROBOTS];
    let mut pending: Vec<Option<Pending>> = (0..n).map(|_| None).collect();
    let mut held_since: [Option<Hold>; MAX_ROBOTS] = [None; MAX_ROBOTS];
    let mut truth = None;
    let mut finished_tick = None::<u64>;
    let (mut tick, mut next) = (0u64, Instant::now());
    let mut done_at = None::<Instant>;
    let mut skills_cancelled = 0u64;
    // per robot: the tick whose frame is due and when it fell due
    let mut due: [Option<(u64, Instant)>; MAX_ROBOTS] = [None; MAX_ROBOTS];
    // `Some` per robot in nav2 mode: its navigate_to_pose goal
    let mut navs: Vec<Option<Navigator>> = (0..n)
        .map(|_| (args.waypoints == Waypoints::Nav2).then(Navigator::default))
        .collect();
    if args.waypoints == Waypoints::Nav2 {
        // a goal a crashed provider left running must not drive on
        for (r, p) in ros.robots.iter().enumerate() {
            if let Err(e) = p.navigate.cancel_all_goals() {
                tracing::warn!(
                    robot = r,
                    "cancelling leftover navigate_to_pose goals: {e:?}"
                );
            }
        }
    }
    // an error of the bus ends the loop, never the halt after it
    let mut failed: Option<anyhow::Error> = None;
    while !shutdown.load(Ordering::Relaxed) {
        let now = Instant::now();
        // per robot: the tick whose frame goes out in this pass
        let mut ready: [Option<u64>; MAX_ROBOTS] = [None; MAX_ROBOTS];
        // ROS 2 -> fleet state
        for sub in [&ros.tf_static, &ros.tf] {
            while let Ok(Some((tf, _))) = sub.take() {
                fleet.on_tf(&tf);
            }
        }
        while let Ok(Some((t, _))) = ros.truth.take() {
            truth = Some(t);
        }
        for r in 0..n {
            while let Ok(Some((odom, _))) = ros.robots[r].odom.take() {
                if let Err(e) = fleet.on_odom(r, &odom, now) {
                    warned.warn(
                        r,
                        &namespaces[r],
                        "odom",
                        &format!("{e}: refused (frame `{}`)", odom.header.frame_id),
                    );
                }
            }
            while let Ok(Some((det, _))) = ros.robots[r].detections.take() {
                if let Err(e) = fleet.on_detections(r, &det) {
                    warned.warn(
                        r,
                        &namespaces[r],
                        "detections",
                        &format!("{e}: detection ignored"),
                    );
                }
            }
            if let Some(nav) = navs[r].as_mut()
                && let Some(e) = nav.poll(&ros.robots[r].navigate, now)
            {
                match e {
                    NavEvent::Reached => tracing::debug!(robot = r, "waypoint reached"),
                    NavEvent::Refused => warned.warn(
                        r,
                        &namespaces[r],
                        "navigate_to_pose",
                        "goal refused (the point is asked again in 1 s)",
                    ),
                    NavEvent::Unanswered => warned.warn(
                        r,
                        &namespaces[r],
                        "navigate_to_pose",
                        "no server accepted the goal in 2 s: is Nav2 running under this namespace?",
                    ),
                    NavEvent::Failed(code, why) => warned.warn(
                        r,
                        &namespaces[r],
                        "navigate_to_pose",
                        &format!("navigation failed (error {code}: {why})"),
                    ),
                }
            }
            if let Some(p) = pending[r].as_mut()
                && let Some(f) = p.poll(&ros.robots[r].skill, now, timeout)
            {
                pending[r] = None;
                finish(&mut fleet, r, &namespaces[r], &f, &mut warned);
            }
        }
        // agents -> ROS 2: new commands go out at once
        let mut fresh = [false; MAX_ROBOTS];
        if let Err(e) = kit.poll_commands(|r, c| {
            latest[r] = Some(*c);
            fresh[r] = true;
            heard_at[r] = Some(now);
        }) {
            failed = Some(e.into());
            break;
        }
        for r in 0..n {
            if driving[r] && stale(heard_at[r], now) {
                halt(&mut ros, &mut navs, r);
                driving[r] = false;
            }
        }
        for r in 0..n {
            let Some(c) = latest[r] else { continue };
            if !fresh[r] {
                continue;
            }
            if c.skill.kind != SkillKind::None.tag() && c.skill.seq > sent_seq[r] {
                sent_seq[r] = c.skill.seq;
                let ids = fleet.ids();
                let names = |id: u16| ids.name(id).map(str::to_string);
                match skill::send(&ros.robots[r].skill, &c.skill, names, now) {
                    Ok(p) => pending[r] = Some(p),
                    Err(f) => finish(&mut fleet, r, &namespaces[r], &f, &mut warned),
                }
            }
            if held_since[r].is_none() {
                driving[r] = drive(
                    &mut ros,
                    &fleet,
                    r,
                    &namespaces[r],
                    &c,
                    &mut navs,
                    &mut warned,
                );
            }
        }
        // the frame clock
        if now >= next {
            next += period;
            if next < now {
                next = now + period; // fell behind (paused): do not burst
            }
            tick += 1;
            let maintained = match kit.maintain() {
                Ok(m) => m,
                Err(e) => {
                    failed = Some(e.into());
                    break;
                }
            };
            if let Some(on) = maintained {
                tracing::warn!(
                    engaged = on,
                    "operator stop {}",
                    if on { "engaged" } else { "released" }
                );
                // the stop halts arms as well as bases: a skill under way
                // is cancelled (its result still says what the hands hold)
                if on {
                    // every base at once, not at each robot's next frame
                    for (r, d) in driving.iter_mut().enumerate().take(n) {
                        halt(&mut ros, &mut navs, r);
                        *d = false;
                    }
                    for (r, p) in pending.iter_mut().enumerate() {
                        if let Some(p) = p.as_mut()
                            && p.cancel(&ros.robots[r].skill)
                        {
                            skills_cancelled += 1;
                            tracing::warn!(
                                robot = r,
                                skill = p.seq,
                                "{}: skill cancelled (operator stop)",
                                namespaces[r]
                            );
                        }
                    }
                }
            }
            // A robot's frame of this tick leaves with its first odometry
            // sample after the tick (below), so the pose it carries is
            // fresh; one whose sample has not come by the next tick leaves
            // then, with what is known (a stale pose holds the robot).
            for r in 0..n {
                if let Some((t, _)) = due[r] {
                    ready[r] = Some(t);
                }
                due[r] = Some((tick, now));
            }
            let mut s: EpisodeStatus = kit.status_without_ground_truth(tick);
            if let Some(t) = &truth {
                s.satisfied = t.satisfied;
                s.total = t.total;
                if t.done && finished_tick.is_none() {
                    finished_tick = Some(tick);
                }
            }
            if let Some(t) = finished_tick {
                s.done = 1;
                s.finished_tick = t as u32;
            }
            for r in 0..n {
                s.distance_m[r] = fleet.distance_m(r);
            }
            if let Err(e) = kit.publish_status(&s) {
                tracing::debug!("status: {e}");
            }
            if s.done == 1 && done_at.is_none() {
                tracing::info!(
                    tick,
                    satisfied = s.satisfied,
                    total = s.total,
                    "episode over"
                );
                done_at = Some(now);
            }
        }
        // odometry that came after a robot's frame fell due: out now
        for r in 0..n {
            if let Some((t, at)) = due[r]
                && fleet.pose_at(r).is_some_and(|p| p > at)
            {
                due[r] = None;
                ready[r] = Some(t);
            }
        }
        for r in 0..n {
            let Some(t) = ready[r] else {
                continue;
            };
            let hold = fleet.hold(r, now);
            if hold != held_since[r] {
                match hold {
                    Some(h) => {
                        warned.warn(r, &namespaces[r], "odom", &format!("{h}: robot held still"))
                    }
                    None => tracing::info!(
                        robot = r,
                        "{}: pose good again, robot released",
                        namespaces[r]
                    ),
                }
                held_since[r] = hold;
            }
            let Some(frame) = fleet.frame(r, t) else {
                halt(&mut ros, &mut navs, r);
                continue;
            };
            let stop = match kit.publish_frame(&frame) {
                Ok(over) => over.is_some(),
                Err(e) => {
                    tracing::debug!(robot = r, "frame refused: {e}");
                    true
                }
            };
            driving[r] = match latest[r] {
                Some(c) if !stop && !stale(heard_at[r], now) && hold.is_none() => drive(
                    &mut ros,
                    &fleet,
                    r,
                    &namespaces[r],
                    &c,
                    &mut navs,
                    &mut warned,
                ),
                _ => {
                    halt(&mut ros, &mut navs, r);
                    false
                }
            };
        }
        if done_at.is_some_and(|t| {
            now.saturating_duration_since(t) > Duration::from_millis(args.grace_ms)
        }) {
            break;
        }
        // DDS samples do not wake the bus listener. While a frame waits
        // for its odometry, look again every 100 µs with a plain sleep:
        // the listener's timed wait is a socket timeout, which the kernel
        // rounds up to its tick (4 ms here: frames left 5-6 ms after their
        // sample); commands that came meanwhile are taken on the next pass.
        // (only for robots heard from lately: one whose odometry never
        // comes keeps a frame due, and gets it at the next tick anyway)
        let recent = period * 2;
        let waiting = (0..n).any(|r| {
            due[r].is_some()
                && fleet
                    .pose_at(r)
                    .is_some_and(|t| now.saturating_duration_since(t) < recent)
        });
        if waiting {
            if let Err(e) = kit.kit().wait_commands(Duration::ZERO) {
                tracing::debug!("wait: {e}");
            }
            std::thread::sleep(Duration::from_micros(100));
        } else {
            let wait = next
                .saturating_duration_since(Instant::now())
                .min(Duration::from_millis(1));
            if let Err(e) = kit.kit().wait_commands(wait) {
                tracing::debug!("wait: {e}");
                std::thread::sleep(wait);
            }
        }
    }
    for r in 0..n {
        halt(&mut ros, &mut navs, r);
    }
    // a cancel is one datagram queued for DDS: wait (up to 1 s) for the
    // robots to confirm it before the node goes, or a goal could run on
    let until = Instant::now() + Duration::from_secs(1);
    while navs.iter().flatten().any(Navigator::cancelling) && Instant::now() < until {
        let now = Instant::now();
        for (r, nav) in navs.iter_mut().enumerate() {
            if let Some(nav) = nav.as_mut() {
                let _ = nav.poll(&ros.robots[r].navigate, now);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for (r, nav) in navs.iter().enumerate() {
        if nav.as_ref().is_some_and(Navigator::cancelling) {
            tracing::warn!(
                robot = r,
                "{}: the robot did not confirm the cancel of its navigation goal",
                namespaces[r]
            );
        }
    }
    let c = fleet.counters;
    let nav_count = |f: fn(&Navigator) -> u64| navs.iter().flatten().map(f).sum::<u64>();
    let st = kit.stats();
    println!(
        "ROS2 ticks={tick} frames={} commands={} rejected_commands={} non_finite={} unknown_frame={} jumps={} off_map={} unknown_class={} extra={} cmd_vel_write_failures={} skills_cancelled={skills_cancelled} nav_goals={} nav_cancelled={} nav_failed={}",
        st.frames,
        st.commands,
        st.rejected_commands,
        c.non_finite,
        c.unknown_frame,
        c.jumps,
        c.off_map,
        c.unknown_class,
        c.extra,
        ros.write_failures,
        nav_count(|v| v.sent),
        nav_count(|v| v.cancelled),
        nav_count(|v| v.failed),
    );
    match failed {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// A skill came back: the fleet learns the hands, the log why it failed.
fn finish(fleet: &mut Fleet, r: usize, ns: &str, f: &Finished, warned: &mut Warned) {
    if let Some(why) = &f.why {
        warned.warn(r, ns, "skill", &format!("skill {} failed: {why}", f.seq));
    }
    let held: Vec<String>;
    let hands: &[String] = match &f.held {
        Some(h) => h,
        None => {
            held = fleet.held_names(r);
            &held
        }
    };
    fleet.skill_done(r, f.seq, f.kind, f.target, f.code, hands);
}

/// Fastest turn (rad/s) towards a waypoint in direct mode, as the agents'
/// own path follower turns.
const WAYPOINT_YAW_RATE: f32 = 2.0;

/// Stops robot `r`: a zero twist on `cmd_vel` and, in nav2 mode, its
/// navigation goal cancelled.
fn halt(ros: &mut RosNode, navs: &mut [Option<Navigator>], r: usize) {
    ros.drive(r, 0.0, 0.0, 0.0);
    if let Some(nav) = navs[r].as_mut() {
        nav.halt(&ros.robots[r].navigate);
    }
}

/// Robot `r`'s twist for command `c` at its current heading; whether it
/// moves the robot.
fn drive(
    ros: &mut RosNode,
    fleet: &Fleet,
    r: usize,
    ns: &str,
    c: &MotorCommand,
    navs: &mut [Option<Navigator>],
    warned: &mut Warned,
) -> bool {
    let Some(pose) = fleet.pose(r) else {
        halt(ros, navs, r);
        return false;
    };
    if c.flags & motor_flags::KEEPALIVE != 0 {
        // realtime: a keepalive holds the robot where it is
        halt(ros, navs, r);
        return false;
    }
    let mode = MotionMode::from_tag(c.mode);
    if let Some(nav) = navs[r].as_mut() {
        if mode == Some(MotionMode::Waypoint) {
            // the robot's navigation drives; cmd_vel is Nav2's own. It
            // faces where it goes (as it stands, for a point under 10 cm)
            let (dx, dy) = (c.vx - pose.x, c.vy - pose.y);
            let yaw = if dx.hypot(dy) < 0.1 {
                pose.yaw
            } else {
                dy.atan2(dx)
            };
            return match nav.go(&ros.robots[r].navigate, c.vx, c.vy, yaw, Instant::now()) {
                Ok(()) => true,
                Err(e) => {
                    warned.warn(r, ns, "navigate_to_pose", &e);
                    ros.drive(r, 0.0, 0.0, 0.0);
                    false
                }
            };
        }
        nav.halt(&ros.robots[r].navigate);
    }
    let (vx, vy) = match MotionMode::from_tag(c.mode) {
        Some(MotionMode::Velocity) => (c.vx, c.vy),
        Some(MotionMode::Waypoint) => {
            let (dx, dy) = (c.vx - pose.x, c.vy - pose.y);
            let d = dx.hypot(dy);
            let v = (d / shared_types::physical::FRAME_DT_S).min(shared_types::MAX_SPEED);
            if d > 1e-3 {
                (dx / d * v, dy / d * v)
            } else {
                (0.0, 0.0)
            }
        }
        _ => (0.0, 0.0),
    };
    let (fwd, left) = body_velocity(vx, vy, pose.yaw);
    let turn = match mode {
        Some(MotionMode::Stop) => 0.0,
        // a waypoint carries no yaw rate: turn towards it, so a
        // differential-drive base gets there too
        Some(MotionMode::Waypoint) if vx.hypot(vy) > 1e-3 => {
            use std::f32::consts::{PI, TAU};
            let err = (vy.atan2(vx) - pose.yaw + PI).rem_euclid(TAU) - PI;
            (err / shared_types::physical::FRAME_DT_S).clamp(-WAYPOINT_YAW_RATE, WAYPOINT_YAW_RATE)
        }
        _ => c.wz,
    };
    ros.drive(r, fwd, left, turn);
    fwd != 0.0 || left != 0.0 || turn != 0.0
}
