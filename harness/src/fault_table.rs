//! The fault bench's table: each faulted episode against the same episode
//! run without faults (same task, seed, planner, team), with the share that
//! completed as a Wilson interval, so a claim like ">= 95 %" carries its
//! uncertainty.

use crate::episode::EpisodeResult;
use std::collections::BTreeMap;

/// A proportion's 95 % Wilson score interval: (low, high).
pub fn wilson(successes: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.96_f64;
    let n_f = n as f64;
    let p = successes as f64 / n_f;
    let denom = 1.0 + z * z / n_f;
    let center = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    ((center - half).max(0.0), (center + half).min(1.0))
}

/// One row: a planner, team size and fault set.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultRow {
    /// Planner mode.
    pub planner: String,
    /// Team size.
    pub robots: u8,
    /// The faults, as given.
    pub faults: String,
    /// Faulted episodes.
    pub episodes: usize,
    /// Of them, episodes where every fault fired before the episode ended.
    pub fired: usize,
    /// Episodes that ran to their end with an outcome (no error).
    pub completed: usize,
    /// Episodes that met every goal before the horizon.
    pub finished: usize,
    /// The same episodes without faults that met every goal.
    pub baseline_finished: usize,
    /// Baselines found (paired by planner, task, team and trial).
    pub paired: usize,
    /// Mean TR faulted / baseline (paired episodes).
    pub tr: (f64, f64),
    /// Mean SS faulted / baseline (paired episodes).
    pub ss: (f64, f64),
    /// Detection times of agent faults, ms, sorted.
    pub detect_ms: Vec<u64>,
    /// Re-join times, ms, sorted.
    pub rejoin_ms: Vec<u64>,
    /// Time to the next goal progress, ms, sorted.
    pub progress_ms: Vec<u64>,
}

/// Median and max of a sorted list, as text.
fn med_max(v: &[u64]) -> String {
    match (v.get(v.len() / 2), v.last()) {
        (Some(m), Some(x)) => format!("{m} / {x}"),
        _ => "–".into(),
    }
}

/// Pairs faulted episodes with their fault-free twins and groups them.
pub fn fault_rows(results: &[EpisodeResult]) -> Vec<FaultRow> {
    let key = |r: &EpisodeResult| (r.planner.clone(), r.task.clone(), r.robots, r.trial);
    let baselines: BTreeMap<_, &EpisodeResult> = results
        .iter()
        .filter(|r| r.faults.is_empty())
        .map(|r| (key(r), r))
        .collect();
    let mut groups: BTreeMap<(String, u8, String), Vec<&EpisodeResult>> = BTreeMap::new();
    for r in results.iter().filter(|r| !r.faults.is_empty()) {
        let set = r
            .faults
            .iter()
            .map(|f| f.fault.as_str())
            .collect::<Vec<_>>()
            .join(",");
        groups
            .entry((r.planner.clone(), r.robots, set))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((planner, robots, faults), rs)| {
            let pairs: Vec<(&EpisodeResult, &EpisodeResult)> = rs
                .iter()
                .filter_map(|r| baselines.get(&key(r)).map(|b| (*r, *b)))
                .collect();
            let mean = |f: &dyn Fn(&EpisodeResult) -> f64, pick_base: bool| {
                if pairs.is_empty() {
                    return f64::NAN;
                }
                pairs
                    .iter()
                    .map(|(r, b)| f(if pick_base { b } else { r }))
                    .sum::<f64>()
                    / pairs.len() as f64
            };
            let collect = |f: &dyn Fn(&crate::faults::FaultRecord) -> Option<u64>| {
                let mut v: Vec<u64> = rs
                    .iter()
                    .flat_map(|r| r.faults.iter().filter_map(f))
                    .collect();
                v.sort_unstable();
                v
            };
            FaultRow {
                episodes: rs.len(),
                fired: rs
                    .iter()
                    .filter(|r| r.faults.iter().all(|f| f.fired_tick.is_some()))
                    .count(),
                completed: rs.iter().filter(|r| r.error.is_none()).count(),
                finished: rs.iter().filter(|r| r.finished).count(),
                baseline_finished: pairs.iter().filter(|(_, b)| b.finished).count(),
                paired: pairs.len(),
                tr: (mean(&|r| r.tr, false), mean(&|r| r.tr, true)),
                ss: (mean(&|r| r.ss as f64, false), mean(&|r| r.ss as f64, true)),
                detect_ms: collect(&|f| f.detect_ms),
                rejoin_ms: collect(&|f| f.rejoin_ms),
                progress_ms: collect(&|f| f.progress_ms),
                planner,
                robots,
                faults,
            }
        })
        .collect()
}

/// The fault table as markdown (empty when no episode had faults).
pub fn fault_markdown(rows: &[FaultRow]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## Faults\n\nEach faulted episode beside the same episode without faults. \
         *completed*: ran to its end with an outcome (no error); *finished*: every goal met \
         before the horizon. Intervals are 95 % Wilson. Times are median / max, ms.\n\n\
         | planner | robots | faults | episodes (fired) | completed [95 % CI] | finished: faulted / baseline | TR faulted / baseline | SS faulted / baseline | detect ms | re-join ms | next progress ms |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let (lo, hi) = wilson(r.completed, r.episodes);
        s.push_str(&format!(
            "| {} | {} | `{}` | {} ({}) | {}/{} = {:.1} % [{:.1}, {:.1}] | {}/{} / {}/{} | {:.3} / {:.3} | {:.0} / {:.0} | {} | {} | {} |\n",
            r.planner,
            r.robots,
            r.faults,
            r.episodes,
            r.fired,
            r.completed,
            r.episodes,
            100.0 * r.completed as f64 / r.episodes.max(1) as f64,
            100.0 * lo,
            100.0 * hi,
            r.finished,
            r.episodes,
            r.baseline_finished,
            r.paired,
            r.tr.0,
            r.tr.1,
            r.ss.0,
            r.ss.1,
            med_max(&r.detect_ms),
            med_max(&r.rejoin_ms),
            med_max(&r.progress_ms),
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::FaultRecord;

    #[test]
    fn wilson_matches_known_values() {
        // 48/50: the textbook interval is [0.865, 0.989]
        let (lo, hi) = wilson(48, 50);
        assert!(
            (lo - 0.8654).abs() < 1e-3 && (hi - 0.9890).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(50, 50);
        assert!((lo - 0.9287).abs() < 1e-3 && hi > 0.9999, "{lo} {hi}");
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    fn result(
        task: &str,
        trial: u32,
        faulted: bool,
        tr: f64,
        error: Option<&str>,
    ) -> EpisodeResult {
        EpisodeResult {
            planner: "elhplan".into(),
            task: task.into(),
            robots: 3,
            trial,
            tr,
            ss: 900,
            finished: tr == 1.0,
            error: error.map(str::to_string),
            faults: if faulted {
                vec![FaultRecord {
                    fault: "kill-agent:0@random".into(),
                    fired_tick: Some(100),
                    detect_ms: Some(700),
                    ..FaultRecord::default()
                }]
            } else {
                Vec::new()
            },
            ..EpisodeResult::default()
        }
    }

    #[test]
    fn faulted_episodes_pair_with_their_baselines() {
        let rs = vec![
            result("household-00", 0, false, 1.0, None),
            result("household-00", 0, true, 0.5, None),
            result("household-01", 0, false, 1.0, None),
            result("household-01", 0, true, 0.0, Some("no agent left")),
        ];
        let rows = fault_rows(&rs);
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!((r.episodes, r.fired, r.completed, r.paired), (2, 2, 1, 2));
        assert_eq!((r.finished, r.baseline_finished), (0, 2));
        assert!((r.tr.0 - 0.25).abs() < 1e-9 && (r.tr.1 - 1.0).abs() < 1e-9);
        assert_eq!(r.detect_ms, vec![700, 700]);
        let md = fault_markdown(&rows);
        assert!(md.contains("1/2 = 50.0 %"), "{md}");
        assert!(fault_markdown(&fault_rows(&rs[..1])).is_empty());
    }
}
