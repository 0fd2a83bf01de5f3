//! Printing: the progress bar and the episode summary.

use coordinator::runtime::Progress;
use harness::episode::EpisodeResult;
use indicatif::{ProgressBar, ProgressStyle};

/// Shows frames and goals while an episode runs; ends when the sender drops.
pub fn progress_bar(mut rx: tokio::sync::watch::Receiver<Progress>) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let bar = ProgressBar::new(1);
        bar.set_style(
            ProgressStyle::with_template("{spinner} frame {pos}/{len} {bar:30} {msg} [{elapsed}]")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        while rx.changed().await.is_ok() {
            let p = *rx.borrow();
            bar.set_length(p.horizon.max(1) as u64);
            bar.set_position(p.tick);
            bar.set_message(format!(
                "goals {}/{} calls {}",
                p.satisfied, p.total, p.calls
            ));
        }
        bar.finish_and_clear();
    })
}

/// The episode's metrics as a short table.
pub fn print_episode(r: &EpisodeResult) {
    println!(
        "task {} ({}), {} robots, planner {}, reasoner {}, {}",
        r.task, r.suite, r.robots, r.planner, r.reasoner, r.clock
    );
    if let Some(p) = &r.provenance {
        let served = p
            .served_model
            .as_deref()
            .map(|m| format!(", served model {m}"))
            .unwrap_or_default();
        println!("  commit {}, prompts {}{served}", p.commit, p.prompts_hash);
        if let Some(e) = &p.recording_error {
            println!("  exchanges not recorded: {e}");
        }
    }
    if let Some(rec) = &r.recording {
        match &rec.error {
            Some(e) if rec.messages == 0 => println!("  NOT RECORDED: {e}"),
            Some(e) => println!(
                "  recording {}: {} messages, then stopped: {e}",
                rec.path, rec.messages
            ),
            None => println!(
                "  recording {}: {} messages, {} dropped, {} KiB, recorder CPU {:.2} s",
                rec.path,
                rec.messages,
                rec.dropped,
                rec.bytes / 1024,
                rec.cpu_s
            ),
        }
    }
    if let Some(e) = &r.error {
        println!("  FAILED: {e}");
        return;
    }
    let est = if r.tc.estimated {
        " (estimated by tokenizer)"
    } else {
        ""
    };
    println!(
        "  TR  {:.3}   SS {} frames{}   MD {:.1} m",
        r.tr,
        r.ss,
        if r.finished { "" } else { " (not finished)" },
        r.md
    );
    println!(
        "  TC  {} tokens: {} prompt + {} completion, {} cached{est}",
        r.tc.total, r.tc.prompt, r.tc.completion, r.tc.cached
    );
    println!(
        "  IT  {:.3} s summed over calls, {:.3} s wall with calls in flight",
        r.it_sum_s, r.it_wall_s
    );
    println!("  calls per stage:");
    for (stage, m) in &r.metrics.stages {
        println!(
            "    {:<13} {:>5} calls {:>8} prompt {:>7} completion tokens",
            stage.name(),
            m.calls,
            m.prompt_tokens,
            m.completion_tokens
        );
    }
    let (repaired, fell_back, retries, errors) =
        r.answers.values().fold((0, 0, 0, 0), |(a, b, c, d), t| {
            (a + t.repaired, b + t.fell_back, c + t.retries, d + t.errors)
        });
    println!(
        "  answers: JSON valid {:.0} %, {repaired} repaired, {fell_back} fell back to the heuristic, {errors} errors, {retries} retries",
        r.json_validity * 100.0
    );
    if let Some(why) = &r.speed_not_sustained {
        eprintln!("warning: {why}");
    }
    if r.llm_never_answered {
        eprintln!(
            "warning: the LLM never answered in this episode; every decision came from the heuristic"
        );
    }
    println!(
        "  rejected actions {}, rejected messages {}, commands {}, idle {:.1} s, wall {:.2} s",
        r.metrics.rejected_total(),
        r.rejected_messages,
        r.commands,
        r.idle_s,
        r.wall_s
    );
    if r.stalled_frames > 0 {
        println!(
            "  STALLED {} frames (every robot waiting while work was known; longest {})",
            r.stalled_frames, r.longest_stall_frames
        );
    }
    if r.metrics.default_dispatches > 0 {
        println!(
            "  defaults while waiting: {} ({} pre-empted by their answer), {:.1} s of robot time",
            r.metrics.default_dispatches,
            r.metrics.default_preemptions,
            r.metrics.default_ticks as f64 * shared_types::physical::FRAME_DT_S as f64
        );
    }
    for e in &r.lost {
        if e.held.is_empty() {
            println!("  robot {} lost at tick {}", e.robot, e.tick);
        } else {
            println!(
                "  robot {} lost at tick {}, holding {}: the goal units those serve cannot be met unless it rejoins",
                e.robot,
                e.tick,
                e.held.join(", ")
            );
        }
    }
    for e in &r.rejoined {
        println!("  robot {} re-joined at tick {}", e.robot, e.tick);
    }
    for (name, n) in &r.restarts {
        println!("  {name} restarted {n} times");
    }
    let ms = |v: Option<u64>| v.map_or("-".to_string(), |v| format!("{v} ms"));
    for f in &r.faults {
        match f.fired_tick {
            Some(t) => println!(
                "  fault {} fired at tick {t}: detected {}, re-joined {}, next goal progress {}",
                f.fault,
                ms(f.detect_ms),
                ms(f.rejoin_ms),
                ms(f.progress_ms)
            ),
            None => println!(
                "  fault {} (due at tick {}) never fired: the episode ended first",
                f.fault, f.due_tick
            ),
        }
    }
}
