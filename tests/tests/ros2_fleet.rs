//! Robots on ROS 2 (issue 29): a fake fleet that is neither Rust nor ours,
//! Eclipse Cyclone DDS from PyPI (`clients/ros2-fleet/fake_fleet.py`), is
//! served by `elhplan-ros2` to the unchanged agents and coordinator through
//! `scripts/ros2-demo.sh`. Topics, ROS 2 type names and the skill action
//! over rmw_cyclonedds' request/reply mapping are all checked against that
//! foreign implementation, and the fleet's bad input (NaN, a 10 m jump, 1 Hz
//! odometry, a 5 s pause, a death) must warn naming robot and topic, hold
//! the robot, and exit nothing.
//!
//! Network: the script runs everything in a network namespace of its own
//! (`unshare -rn`) whose only interface is loopback, so no discovery or data
//! packet can leave the machine. Needs a python with `cyclonedds`
//! (`ELHPLAN_PYTHON_DDS`, set by `.ci/run`); without it the tests say so and
//! return.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::bin_path;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// The demos run one at a time: the deadman test reads wall-clock gaps, and
/// three fleets at once on a 2-core machine would be the noise it measures.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Demo {
    out: String,
    ok: bool,
    took: Duration,
}

fn demo(faults: &[&str]) -> Option<Demo> {
    demo_with(faults, &[])
}

fn demo_with(faults: &[&str], extra: &[&str]) -> Option<Demo> {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(python) = std::env::var_os("ELHPLAN_PYTHON_DDS") else {
        eprintln!(
            "ELHPLAN_PYTHON_DDS is not set (a python with cyclonedds): ROS 2 fleet test not run"
        );
        return None;
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let bins = bin_path("elhplan-ros2").parent().unwrap().to_path_buf();
    bin_path("elhplan-agent");
    bin_path("elhplan");
    let mut cmd = Command::new("timeout");
    // TERM first: the demo then prints how far it got (KILL 10 s later)
    cmd.args(["-s", "TERM", "-k", "10", "120"])
        .arg(root.join("scripts/ros2-demo.sh"));
    for f in faults {
        cmd.args(["--fault", f]);
    }
    cmd.args(extra);
    cmd.current_dir(&root)
        .env("ELHPLAN_NO_BUILD", "1")
        .env("ELHPLAN_BIN_DIR", &bins)
        .env("ELHPLAN_PYTHON_DDS", python);
    let t0 = Instant::now();
    let out = cmd.output().expect("running scripts/ros2-demo.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    Some(Demo {
        out: text,
        ok: out.status.success(),
        took: t0.elapsed(),
    })
}

fn count(line: &str, key: &str) -> u64 {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

#[test]
fn a_cyclone_dds_fleet_meets_the_site_goal_through_elhplan_ros2() {
    let Some(d) = demo_with(&[], &["--second-provider"]) else {
        return;
    };
    assert!(d.ok, "the demo failed:\n{}", d.out);
    // one driver per robot: a second provider on the same robots refuses
    let second = d
        .out
        .lines()
        .find_map(|l| l.strip_prefix("SECOND_PROVIDER rc="))
        .expect("the second provider's exit");
    assert_ne!(
        second, "0",
        "a second provider drove the same robots:\n{}",
        d.out
    );
    assert!(
        d.out.contains("/robot0/cmd_vel already has 1 publisher(s)")
            || d.out.contains("/robot1/cmd_vel already has 1 publisher(s)"),
        "{}",
        d.out
    );
    assert!(d.out.contains("FLEET goal met: 1/1"), "{}", d.out);
    assert!(d.out.contains("ROS2_EXIT 0"), "{}", d.out);
    let fleet = d.out.lines().find(|l| l.starts_with("FLEET done")).unwrap();
    // the skill action crossed both ways: grasp and put, each answered
    assert!(
        count(fleet, "goals=") >= 2 && count(fleet, "results=") >= 2,
        "{fleet}"
    );
    assert!(count(fleet, "cmd_vel=") > 50, "{fleet}");
    let ros2 = d.out.lines().find(|l| l.starts_with("ROS2 ")).unwrap();
    for k in [
        "non_finite=",
        "unknown_frame=",
        "jumps=",
        "unknown_class=",
        "rejected_commands=",
    ] {
        assert_eq!(count(ros2, k), 0, "{k} in {ros2}");
    }
    assert!(d.took < Duration::from_secs(60), "took {:?}", d.took);
}

#[test]
fn bad_fleet_input_warns_naming_robot_and_topic_and_nothing_exits() {
    // simulated seconds after the robots first move (speed-up 4)
    let Some(d) = demo(&["nan:0@1", "jump:1@1", "slow:0@4", "pause:1@4"]) else {
        return;
    };
    assert!(d.ok, "the demo failed:\n{}", d.out);
    assert!(d.out.contains("FLEET goal met: 1/1"), "{}", d.out);
    assert!(d.out.contains("ROS2_EXIT 0"), "{}", d.out);
    let warned = |what: &str, topic: &str| {
        d.out
            .lines()
            .any(|l| l.contains("WARN") && l.contains(what) && l.contains(topic))
    };
    assert!(warned("non-finite pose", "/robot0/odom"), "{}", d.out);
    assert!(warned("pose jump", "/robot1/odom"), "{}", d.out);
    assert!(
        warned("pose jumped: robot held still", "/robot1/odom"),
        "{}",
        d.out
    );
    assert!(
        warned("odometry stale: robot held still", "/robot0/odom"),
        "{}",
        d.out
    );
    assert!(
        warned("odometry stale: robot held still", "/robot1/odom"),
        "{}",
        d.out
    );
    let ros2 = d.out.lines().find(|l| l.starts_with("ROS2 ")).unwrap();
    assert!(
        count(ros2, "non_finite=") > 0 && count(ros2, "jumps=") >= 1,
        "{ros2}"
    );
}

#[test]
fn a_dead_fleet_leaves_the_provider_up_holding_every_robot() {
    let Some(d) = demo(&["die:0@3"]) else { return };
    assert!(
        !d.ok,
        "a fleet that died cannot have met the goal:\n{}",
        d.out
    );
    assert!(d.out.contains("FLEET dying"), "{}", d.out);
    // still up when the fleet died (stopped by the script afterwards, cleanly)
    assert!(d.out.contains("ROS2_EXIT 0"), "{}", d.out);
    for ns in ["/robot0/odom", "/robot1/odom"] {
        assert!(
            d.out
                .lines()
                .any(|l| l.contains("odometry stale: robot held still") && l.contains(ns)),
            "{ns}: {}",
            d.out
        );
    }
}

/// The fleet's log of cmd_vel changes for `ns`: (epoch seconds, moving).
fn cmd_changes(out: &str, ns: &str) -> Vec<(f64, bool)> {
    out.lines()
        .filter_map(|l| {
            let mut w = l.strip_prefix("FLEET cmd ")?.split_whitespace();
            (w.next()? == ns).then_some(())?;
            let moving = w.next()? == "move";
            Some((w.next()?.parse().ok()?, moving))
        })
        .collect()
}

/// The fleet's log of navigation goals for `ns`: (epoch seconds, under
/// way), a goal accepted (`FLEET nav`) or cancelled (`FLEET navcancel`).
fn nav_changes(out: &str, ns: &str) -> Vec<(f64, bool)> {
    out.lines()
        .filter_map(|l| {
            let mut w = l.strip_prefix("FLEET ")?.split_whitespace();
            let on = match w.next()? {
                "nav" => true,
                "navcancel" => false,
                _ => return None,
            };
            (w.next()? == ns).then_some(())?;
            Some((w.next()?.parse().ok()?, on))
        })
        .collect()
}

/// Whether a logged state was on at `t`, and the seconds from `t` until it
/// went off (0 if it already was).
fn off_after(changes: &[(f64, bool)], t: f64) -> (bool, Option<f64>) {
    let on_at_t = changes.iter().rev().find(|c| c.0 <= t).is_some_and(|c| c.1);
    if !on_at_t {
        return (false, Some(0.0));
    }
    (
        true,
        changes.iter().find(|c| c.0 > t && !c.1).map(|c| c.0 - t),
    )
}

/// Whether `ns` was being driven at `t`, and the seconds from `t` until its
/// cmd_vel was zero (0 if it already was).
fn zero_after(out: &str, ns: &str, t: f64) -> (bool, Option<f64>) {
    off_after(&cmd_changes(out, ns), t)
}

fn stamp(out: &str, key: &str) -> f64 {
    out.lines()
        .find_map(|l| l.strip_prefix(key)?.trim().parse().ok())
        .unwrap_or_else(|| panic!("no {key} in:\n{out}"))
}

#[test]
fn a_stalled_agent_and_the_operator_stop_put_a_zero_twist_on_the_wire() {
    // speed-up 2: a frame is 50 ms of wall time
    let frame = 0.05;
    let Some(d) = demo_with(
        &[],
        &[
            "--speedup",
            "2",
            "--stall-agent-at",
            "0.1",
            "--estop-at",
            "2.0",
        ],
    ) else {
        return;
    };
    assert!(d.ok, "the demo failed:\n{}", d.out);
    let stall = stamp(&d.out, "STALL_AT ");
    let (moving, stale) = zero_after(&d.out, "robot0", stall);
    assert!(
        moving,
        "robot 0 was not driven when its agent stalled:\n{}",
        d.out
    );
    let stale = stale.expect("robot0 never got a zero twist");
    // the provider stops a command 3 frames of wall time after it came
    // (before the stall); the target is 10 ms on top, plus 20 ms of slack
    // for a shared machine (the stamp is taken a fork before the SIGSTOP)
    eprintln!("stalled agent -> zero twist: {:.0} ms", stale * 1e3);
    assert!(
        stale <= 3.0 * frame + 0.030,
        "{:.0} ms:\n{}",
        stale * 1e3,
        d.out
    );
    // the stop is engaged somewhere between `elhplan estop` starting and
    // returning (its start-up is not the provider's); the provider latches
    // it at its next frame
    let (estop, sent) = (stamp(&d.out, "ESTOP_AT "), stamp(&d.out, "ESTOP_SENT "));
    let mut driven = 0;
    for ns in ["robot0", "robot1"] {
        let (moving, z) = zero_after(&d.out, ns, estop);
        driven += usize::from(moving);
        let z = z.expect("no zero twist after the stop");
        let after_sent = estop + z - sent;
        eprintln!(
            "operator stop -> zero twist, {ns}: {:.0} ms from the command's start, {:.0} ms from its return",
            z * 1e3,
            after_sent * 1e3
        );
        // latched at the provider's next frame
        assert!(
            after_sent <= frame + 0.020, // latched at the provider's next frame
            "{ns}: {:.0} ms after the command returned:\n{}",
            after_sent * 1e3,
            d.out
        );
    }
    assert!(
        driven > 0,
        "no robot was driven when the stop came:\n{}",
        d.out
    );
    assert!(d.out.contains("FLEET goal met: 1/1"), "{}", d.out);
}

#[test]
fn the_operator_stop_cancels_a_skill_under_way_and_the_goal_is_still_met() {
    // skills of 6 simulated seconds; the stop comes as robot 0's first
    // goal is accepted, so it meets an arm at work
    let Some(d) = demo_with(&[], &["--estop-on-skill"]) else {
        return;
    };
    assert!(d.ok, "the demo failed:\n{}", d.out);
    let fleet = d.out.lines().find(|l| l.starts_with("FLEET done")).unwrap();
    let ros2 = d.out.lines().find(|l| l.starts_with("ROS2 ")).unwrap();
    // the cancel crossed to Cyclone over the action's cancel service
    assert!(
        d.out.contains("FLEET cancel robot0") && count(fleet, "cancelled=") >= 1,
        "no skill was cancelled:\n{}",
        d.out
    );
    assert!(count(ros2, "skills_cancelled=") >= 1, "{ros2}");
    // the cancelled skill failed, not done: after the resume the planner
    // asked again and the site's goal was met
    assert!(d.out.contains("FLEET goal met: 1/1"), "{}", d.out);
    assert!(d.out.contains("ROS2_EXIT 0"), "{}", d.out);
}

/// Nav2 robots: the agents send waypoints (`--motion waypoint`),
/// `elhplan-ros2 --waypoints nav2` turns each into a `navigate_to_pose` goal
/// the Cyclone fleet's own navigation drives to (no moving `cmd_vel` at all);
/// an agent that stalls has its robot's goal cancelled within 3 frames; a
/// second provider is refused by the first one's driver claim, since Nav2's
/// own controller may publish `cmd_vel`.
#[test]
fn nav2_robots_are_driven_by_goals_and_a_stalled_agent_cancels_its_goal() {
    let frame = 0.05; // speed-up 2
    let Some(d) = demo_with(
        &[],
        &[
            "--nav2",
            "--speedup",
            "2",
            "--stall-agent-at",
            "0.1",
            "--second-provider",
        ],
    ) else {
        return;
    };
    assert!(d.ok, "the demo failed:\n{}", d.out);
    assert!(d.out.contains("FLEET goal met: 1/1"), "{}", d.out);
    let fleet = d.out.lines().find(|l| l.starts_with("FLEET done")).unwrap();
    let ros2 = d.out.lines().find(|l| l.starts_with("ROS2 ")).unwrap();
    assert!(count(fleet, "nav_goals=") >= 2, "{fleet}");
    assert_eq!(count(fleet, "cmd_vel_moving="), 0, "{fleet}");
    assert_eq!(count(ros2, "nav_failed="), 0, "{ros2}");
    assert!(
        d.out.contains("/robot0/elhplan_driver has 1 publisher(s)")
            || d.out.contains("/robot1/elhplan_driver has 1 publisher(s)"),
        "the second provider was not refused by the claim:\n{}",
        d.out
    );
    // robot 0 had a goal under way when its agent stalled; its cancel came
    // within 3 frames of wall time after the last command, plus slack
    let stall = stamp(&d.out, "STALL_AT ");
    let (under_way, cancel) = off_after(&nav_changes(&d.out, "robot0"), stall);
    assert!(
        under_way,
        "robot 0 had no goal under way at the stall:\n{}",
        d.out
    );
    let cancel = cancel.expect("robot 0's goal was never cancelled");
    eprintln!(
        "stalled agent -> navigate_to_pose cancel: {:.0} ms",
        cancel * 1e3
    );
    assert!(
        cancel <= 3.0 * frame + 0.030,
        "{:.0} ms:\n{}",
        cancel * 1e3,
        d.out
    );
    assert!(d.took < Duration::from_secs(60), "took {:?}", d.took);
}
