//! The ROS 2 hop's cost, both ways, timed by one process that is a robot's
//! agent on the run's bus and its ROS 2 driver on DDS at once (a Rust DDS
//! peer, ros2-client), around a real `elhplan-ros2`:
//!
//! * command: `MotorCommand` published on the bus -> `Twist` read off
//!   `cmd_vel` (event-driven: the provider forwards a command the moment
//!   the agent's wake-up reaches it);
//! * odometry: `Odometry` written on DDS -> the `SensorFrame` carrying that
//!   pose read off the bus. A frame falls due on the provider's clock and
//!   leaves with the first sample after that, so this is the hop itself for
//!   the samples frames carry (odometry here comes at twice the frame rate;
//!   the others are superseded and not counted).
//!
//! * beside them, the iceoryx2-only path: a `SensorFrame`'s publish stamp
//!   to its read, on the same polling loop (200 µs), for the baseline.
//!
//! Each sample is tagged (a velocity or an x unique to it), so nothing is
//! matched by order. Run it in a loopback-only network namespace
//! (`scripts/ros2-bench.sh` does): DDS discovers by multicast.
//!
//!     ros2-hop-bench --provider target/release/elhplan-ros2 --site sites/example/site.json

use anyhow::{Context as _, Result, bail};
use elhplan_ros2::msgs::{Odometry, Quaternion, Twist};
use elhplan_ros2::node::{command_qos, sensor_qos, topic};
use iceoryx2::prelude::ipc;
use ros2_client::{Context, ContextOptions, NodeName, NodeOptions};
use shared_types::bus::{Bus, RunId, Topic};
use shared_types::percentiles::Percentiles;
use shared_types::{Header, MotionMode, MotorCommand, SensorFrame};
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

struct Args {
    provider: PathBuf,
    site: PathBuf,
    samples: usize,
    domain: u16,
}

fn args() -> Result<Args> {
    let mut a = Args {
        provider: PathBuf::from("target/release/elhplan-ros2"),
        site: PathBuf::from("sites/example/site.json"),
        samples: 2000,
        domain: 42,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--provider" => a.provider = v()?.into(),
            "--site" => a.site = v()?.into(),
            "--samples" => a.samples = v()?.parse().context("--samples")?,
            "--domain" => a.domain = v()?.parse().context("--domain")?,
            other => bail!(
                "unknown argument {other}; usage: ros2-hop-bench [--provider BIN] [--site FILE] [--samples N] [--domain D]"
            ),
        }
    }
    Ok(a)
}

fn odom(x: f64, y: f64) -> Odometry {
    let mut o = Odometry::default();
    o.header.frame_id = "map".into();
    o.pose.pose.position.x = x;
    o.pose.pose.position.y = y;
    o.pose.pose.orientation = Quaternion::from_yaw(0.0);
    o
}

fn main() -> Result<()> {
    let a = args()?;
    let run = RunId::fresh("ros2hop");
    let mut child = Command::new(&a.provider)
        .args([
            "--run-id",
            run.as_str(),
            "--domain-id",
            &a.domain.to_string(),
        ])
        .arg("--site")
        .arg(&a.site)
        .stdout(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {}", a.provider.display()))?;
    let out = child.stdout.take().context("provider stdout")?;
    let mut lines = BufReader::new(out).lines();
    match lines.next() {
        Some(Ok(l)) if l.starts_with("READY") => {}
        other => {
            let _ = child.kill();
            bail!("the provider did not say READY: {other:?}");
        }
    }
    let t0 = Instant::now();
    let result = bench(&a, &run);
    if let Some(cpu) = cpu_seconds(child.id()) {
        let wall = t0.elapsed().as_secs_f64();
        println!(
            "HOP provider CPU: {:.1} % of a core for 2 robots ({:.1} % per robot) over {wall:.0} s",
            100.0 * cpu / wall,
            50.0 * cpu / wall
        );
    }
    let _ = child.kill();
    let _ = child.wait();
    result
}

/// User plus system CPU seconds of process `pid` so far (Linux /proc).
fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // fields after the command's closing parenthesis; utime and stime are
    // the 14th and 15th fields of the whole line
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0) // USER_HZ, 100 on Linux
}

fn bench(a: &Args, run: &RunId) -> Result<()> {
    // the ROS 2 side: robot 0's driver (robot 1 only reports a pose)
    let ctx = Context::with_options(ContextOptions::new().domain_id(a.domain))
        .map_err(|e| anyhow::anyhow!("DDS: {e:?}"))?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", "hop_bench").map_err(|e| anyhow::anyhow!("{e:?}"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut odom_tx = Vec::new();
    for ns in ["/robot0", "/robot1"] {
        let t = topic(&node, ns, "odom", ("nav_msgs", "Odometry"), &sensor_qos())?;
        odom_tx.push(
            node.create_publisher::<Odometry>(&t, None)
                .map_err(|e| anyhow::anyhow!("{e:?}"))?,
        );
    }
    let t = topic(
        &node,
        "/robot0",
        "cmd_vel",
        ("geometry_msgs", "Twist"),
        &command_qos(),
    )?;
    let cmd_rx = node
        .create_subscription::<Twist>(&t, None)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    // the bus side: robot 0's agent
    let bus = Bus::<ipc::Service>::join(run, "hop-bench-agent0")?;
    let mut motor = bus.publisher::<MotorCommand>(Topic::Motor(shared_types::ids::RobotId(0)))?;
    let wake = bus.waker(Topic::WakeSim)?;
    let sensor = bus.subscriber::<SensorFrame>(Topic::Sensor(shared_types::ids::RobotId(0)))?;

    let tag_v = |k: usize| 0.1 + (k % 4000) as f32 * 1e-5;
    let tag_x = |k: usize| 1.0 + (k % 4000) as f64 * 1e-4;
    let mut sent_cmd: Vec<Option<Instant>> = vec![None; a.samples];
    let mut cmd_ns: Vec<u64> = Vec::with_capacity(a.samples);
    let mut got_cmd = vec![false; a.samples];
    let mut sent_odom: Vec<(f64, Instant)> = Vec::new();
    let mut odom_ns: Vec<u64> = Vec::new();
    let mut seen_x = std::collections::BTreeSet::new();
    let mut bus_ns: Vec<u64> = Vec::new();
    let (t0, mut k, mut j) = (Instant::now(), 0usize, 0usize);
    let (mut next_cmd, mut next_odom) = (t0 + Duration::from_secs(2), t0);
    let mut tick = 0u64;
    while k < a.samples || Instant::now() < next_cmd + Duration::from_millis(500) {
        let now = Instant::now();
        if now > t0 + Duration::from_secs(120) {
            bail!(
                "no end after 120 s: {} of {} commands answered",
                cmd_ns.len(),
                a.samples
            );
        }
        if now >= next_odom {
            let x = tag_x(j);
            if odom_tx[0].publish(odom(x, 1.0)).is_ok() {
                sent_odom.push((x, Instant::now()));
            }
            let _ = odom_tx[1].publish(odom(1.0, 2.5));
            j += 1;
            next_odom += Duration::from_millis(50);
        }
        sensor.drain(|f| {
            tick = tick.max(f.header.tick);
            // the iceoryx2-only hop, provider -> agent, on the same polling
            // loop: the frame is stamped at publish on this host's clock
            bus_ns.push(shared_types::monotonic_ns().saturating_sub(f.header.stamp_ns));
            let x = f64::from(f.pose.x);
            if let Some((_, at)) = sent_odom
                .iter()
                .rev()
                .find(|(sx, _)| ((*sx as f32) - f.pose.x).abs() < 1e-6)
                && seen_x.insert((x * 1e6) as i64)
            {
                odom_ns.push(at.elapsed().as_nanos() as u64);
            }
        })?;
        if k < a.samples && now >= next_cmd && tick > 0 {
            let v = tag_v(k);
            motor.publish(|c, seq| {
                *c = MotorCommand {
                    header: Header::new(0, seq, tick),
                    robot: 0,
                    mode: MotionMode::Velocity.tag(),
                    vx: v,
                    ..MotorCommand::default()
                };
            })?;
            sent_cmd[k] = Some(Instant::now());
            wake.wake()?;
            k += 1;
            next_cmd += Duration::from_millis(10);
        }
        while let Ok(Some((tw, _))) = cmd_rx.take() {
            let lx = tw.linear.x as f32;
            for i in k.saturating_sub(50)..k {
                if !got_cmd[i] && (lx - tag_v(i)).abs() < 5e-7 {
                    got_cmd[i] = true;
                    if let Some(at) = sent_cmd[i] {
                        cmd_ns.push(at.elapsed().as_nanos() as u64);
                    }
                    break;
                }
            }
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let b = Percentiles::of(&mut bus_ns);
    println!(
        "HOP iceoryx2 only, frame provider->agent (same loop): n={} p50={:.0}us p99={:.0}us max={:.0}us",
        b.samples, b.p50_us, b.p99_us, b.max_us
    );
    let c = Percentiles::of(&mut cmd_ns);
    let o = Percentiles::of(&mut odom_ns);
    println!(
        "HOP command->cmd_vel: n={} of {} p50={:.0}us p99={:.0}us max={:.0}us",
        c.samples, a.samples, c.p50_us, c.p99_us, c.max_us
    );
    println!(
        "HOP odom->frame (samples frames carried): n={} p50={:.0}us p99={:.0}us max={:.0}us",
        o.samples, o.p50_us, o.p99_us, o.max_us
    );
    Ok(())
}
