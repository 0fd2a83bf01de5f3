//! An inspection of a recording as the text a person reads (`elhplan
//! inspect`): provenance, channels, latency per robot, the timeline.

use crate::inspect::Inspection;
use std::fmt::Write as _;

/// The inspection as the report a person reads.
pub fn text(insp: &Inspection) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {:.2} s recorded{}",
        insp.path,
        insp.span_s,
        if insp.complete { "" } else { " (not finished)" }
    );
    for k in [
        "run_id",
        "task",
        "planner",
        "seed",
        "robots",
        "commit",
        "served_model",
        "prompts_hash",
    ] {
        if let Some(v) = insp.provenance.get(k) {
            let _ = writeln!(s, "  {k}: {v}");
        }
    }
    if let (Some(m), Some(d)) = (insp.recorder.get("messages"), insp.recorder.get("dropped")) {
        let _ = writeln!(s, "  recorder: {m} messages written, {d} dropped");
    }
    let _ = writeln!(
        s,
        "\n{:<34} {:>7} {:>9} {:>9} {:>17} {:>7}",
        "channel", "count", "rate Hz", "max gap s", "bytes min/med/max", "invalid"
    );
    for c in &insp.channels {
        let _ = writeln!(
            s,
            "{:<34} {:>7} {:>9.1} {:>9.3} {:>17} {:>7}",
            c.topic,
            c.count,
            c.rate_hz,
            c.max_gap_s,
            format!("{}/{}/{}", c.bytes[0], c.bytes[1], c.bytes[2]),
            c.invalid
        );
        if let Some(w) = &c.first_invalid {
            let _ = writeln!(s, "    first misfit: {w}");
        }
    }
    if !insp.latency.is_empty() {
        let _ = writeln!(s, "\nreport -> action, per robot (reasoner calls included)");
        let _ = writeln!(
            s,
            "{:>5} {:>8} {:>11} {:>11} {:>11} {:>13}",
            "robot", "actions", "p50 µs", "p99 µs", "max µs", "waited ticks"
        );
        for l in &insp.latency {
            let _ = writeln!(
                s,
                "{:>5} {:>8} {:>11.0} {:>11.0} {:>11.0} {:>13}",
                l.robot, l.samples, l.p50_us, l.p99_us, l.max_us, l.waited_ticks
            );
        }
    }
    if insp.dispatch.samples > 0 {
        let d = &insp.dispatch;
        let _ = writeln!(
            s,
            "\ndispatch (decided -> command on the bus, robot woken; metrics.json `dispatch`): \
             {} commands, p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            d.samples, d.p50_us, d.p99_us, d.max_us
        );
    }
    if !insp.progress.is_empty() {
        let steps: Vec<String> = insp
            .progress
            .iter()
            .map(|(t, a, b)| format!("{a}/{b}@{t}"))
            .collect();
        let _ = writeln!(
            s,
            "\ngoal progress (satisfied/total@tick): {}",
            steps.join(" ")
        );
    }
    if let Some((done, fin, horizon)) = insp.last_status {
        let fin = if fin == u64::from(u32::MAX) {
            "not finished".to_string()
        } else {
            format!("finished at tick {fin}")
        };
        let _ = writeln!(s, "last status: done {done}, {fin}, horizon {horizon}");
    }
    if !insp.calls.is_empty() {
        let calls: Vec<String> = insp.calls.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(s, "reasoner calls: {}", calls.join(", "));
    }
    if !insp.planner.is_empty() {
        let ev: Vec<String> = insp
            .planner
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        let _ = writeln!(s, "planner events: {}", ev.join(", "));
    }
    if !insp.events.is_empty() {
        let _ = writeln!(s, "\nfailures and stops ({}):", insp.events.len());
        for e in insp.events.iter().take(40) {
            let _ = writeln!(s, "  tick {:>6}: {}", e.tick, e.what);
        }
        if insp.events.len() > 40 {
            let _ = writeln!(s, "  … {} more", insp.events.len() - 40);
        }
    }
    if let Some(why) = &insp.cut {
        let _ = writeln!(s, "\nincomplete: {why}");
    }
    s
}
