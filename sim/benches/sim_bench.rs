//! Simulator throughput: physics steps/s, full ticks/s (commands, skills,
//! physics, goals, perception) for 2 and 5 robots with ~60 objects, and a
//! whole 3000-frame transport episode with the scripted team.

use shared_types::task::Suite;
use shared_types::{Header, MotionMode, MotorCommand};
use sim::{World, WorldConfig, house, scripted, suite_tasks};
use std::time::Instant;

fn big_world(robots: u8) -> World {
    let mut spec = suite_tasks(Suite::Transport).remove(0);
    spec.robots = robots;
    // ~60 objects: furniture + 10 targets + 5 containers + distractors
    spec.distractors = ["apple", "banana", "orange", "pen", "mouse", "iphone"]
        .iter()
        .cycle()
        .take(26)
        .map(|s| s.to_string())
        .collect();
    World::new(
        house::build(&spec).expect("bench task"),
        WorldConfig::default(),
    )
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (mean, v[v.len() / 2], v[(v.len() * 99) / 100])
}

fn wander(world: &World, t: u64, out: &mut Vec<MotorCommand>) {
    out.clear();
    for r in 0..world.robot_count() {
        let a = (t as f32 * 0.013 + r as f32 * 1.7).sin() * std::f32::consts::PI;
        out.push(MotorCommand {
            header: Header::new(r as u32, t + 1, t),
            robot: r as u8,
            mode: MotionMode::Velocity.tag(),
            vx: a.cos(),
            vy: a.sin(),
            ..Default::default()
        });
    }
}

fn main() {
    let n = 3000;
    for robots in [2u8, 5, 16] {
        let mut w = big_world(robots);
        let objects = w.objects().len();
        let mut times = Vec::with_capacity(n);
        for _ in 0..n {
            let s = Instant::now();
            w.physics_step();
            times.push(s.elapsed().as_secs_f64() * 1e6);
        }
        let (mean, p50, p99) = stats(times);
        println!(
            "physics step   robots {robots} objects {objects}: {:>8.0} steps/s  (mean {mean:.1} us, median {p50:.1} us, p99 {p99:.1} us)",
            1e6 / mean
        );
        let mut w = big_world(robots);
        let mut cmds = Vec::new();
        let mut times = Vec::with_capacity(n);
        for t in 0..n as u64 {
            wander(&w, t, &mut cmds);
            let s = Instant::now();
            w.step(&cmds);
            times.push(s.elapsed().as_secs_f64() * 1e6);
        }
        let (mean, p50, p99) = stats(times);
        println!(
            "full tick      robots {robots} objects {objects}: {:>8.0} ticks/s  (mean {mean:.1} us, median {p50:.1} us, p99 {p99:.1} us)  [moving robots]",
            1e6 / mean
        );
        let mut w = big_world(robots);
        let mut team = scripted::ScriptedTeam::new(&w);
        let mut times = Vec::with_capacity(n);
        for _ in 0..n {
            team.commands(&w, &mut cmds);
            let s = Instant::now();
            w.step(&cmds);
            times.push(s.elapsed().as_secs_f64() * 1e6);
            if w.done() {
                break;
            }
        }
        let (mean, p50, p99) = stats(times);
        println!(
            "full tick      robots {robots} objects {objects}: {:>8.0} ticks/s  (mean {mean:.1} us, median {p50:.1} us, p99 {p99:.1} us)  [scripted team, grasps and puts]",
            1e6 / mean
        );
    }
    for robots in [2u8, 5] {
        let mut spec = suite_tasks(Suite::Transport).remove(0);
        spec.robots = robots;
        let mut w = World::new(house::build(&spec).expect("task"), WorldConfig::default());
        w = {
            // the full horizon: keep stepping after the goal is met
            let mut team = scripted::ScriptedTeam::new(&w);
            let mut cmds = Vec::new();
            let s = Instant::now();
            while w.tick() < 3000 {
                team.commands(&w, &mut cmds);
                w.step(&cmds);
            }
            println!(
                "episode        robots {robots}: 3000 frames of {} in {:.3} s wall (scripted team incl. its path planning), goals {}/{} at frame {}",
                spec.name,
                s.elapsed().as_secs_f64(),
                w.status().satisfied,
                w.status().total,
                w.status().finished_tick.saturating_add(1)
            );
            w
        };
        let _ = w;
    }
}
