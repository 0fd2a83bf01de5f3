//! Token cost against the stepwise baseline, paired per episode: the same
//! task, trial (house seed) and team size run by both, so the ratio is not
//! a ratio of means that one long episode can swing. Also tokens per
//! satisfied goal unit, which does not reward a planner for finishing less.

use crate::episode::EpisodeResult;
use std::collections::BTreeMap;

/// The baseline every other planner is paired with.
pub const BASELINE: &str = "stepwise";

/// One planner's cost against the baseline at one team size.
#[derive(Clone, Debug, PartialEq)]
pub struct PairedRow {
    /// Planner mode.
    pub planner: String,
    /// Team size.
    pub robots: u8,
    /// Episodes both ran without error.
    pub pairs: usize,
    /// Mean TC of the planner / mean TC of the baseline over the pairs.
    pub ratio_of_means: f64,
    /// Median over pairs of TC(planner) / TC(baseline).
    pub median_ratio: f64,
    /// Tokens per satisfied goal unit, planner and baseline (summed over
    /// the pairs: total tokens / total units).
    pub per_unit: (f64, f64),
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Pairs every non-baseline episode with the baseline's run of the same
/// task, trial and team size (faulted episodes are left out).
pub fn paired_rows(results: &[EpisodeResult]) -> Vec<PairedRow> {
    type Key = (String, u32, u8);
    let ok = |r: &&EpisodeResult| r.error.is_none() && r.faults.is_empty();
    let base: BTreeMap<Key, &EpisodeResult> = results
        .iter()
        .filter(ok)
        .filter(|r| r.planner == BASELINE)
        .map(|r| ((r.task.clone(), r.trial, r.robots), r))
        .collect();
    let mut groups: BTreeMap<(String, u8), Vec<(&EpisodeResult, &EpisodeResult)>> = BTreeMap::new();
    for r in results.iter().filter(ok).filter(|r| r.planner != BASELINE) {
        if let Some(b) = base.get(&(r.task.clone(), r.trial, r.robots)) {
            groups
                .entry((r.planner.clone(), r.robots))
                .or_default()
                .push((r, b));
        }
    }
    groups
        .into_iter()
        .map(|((planner, robots), pairs)| {
            let sum = |f: &dyn Fn(&(&EpisodeResult, &EpisodeResult)) -> f64| {
                pairs.iter().map(f).sum::<f64>()
            };
            let (tc_p, tc_b) = (
                sum(&|(p, _)| p.tc.total as f64),
                sum(&|(_, b)| b.tc.total as f64),
            );
            let (u_p, u_b) = (
                sum(&|(p, _)| p.satisfied_units as f64),
                sum(&|(_, b)| b.satisfied_units as f64),
            );
            let mut ratios: Vec<f64> = pairs
                .iter()
                .filter(|(_, b)| b.tc.total > 0)
                .map(|(p, b)| p.tc.total as f64 / b.tc.total as f64)
                .collect();
            let per = |t: f64, u: f64| if u > 0.0 { t / u } else { f64::NAN };
            PairedRow {
                planner,
                robots,
                pairs: pairs.len(),
                ratio_of_means: if tc_b > 0.0 { tc_p / tc_b } else { f64::NAN },
                median_ratio: median(&mut ratios),
                per_unit: (per(tc_p, u_p), per(tc_b, u_b)),
            }
        })
        .collect()
}

/// The paired table as markdown (empty when no baseline ran).
pub fn paired_markdown(rows: &[PairedRow]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "\nTokens against `{BASELINE}`, paired per episode (same task, trial, team):\n\n\
         | planner | robots | pairs | TC / TC({BASELINE}), of means | median of pairs | tokens per goal unit | {BASELINE}'s |\n\
         |---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.3} | {:.3} | {:.0} | {:.0} |\n",
            r.planner,
            r.robots,
            r.pairs,
            r.ratio_of_means,
            r.median_ratio,
            r.per_unit.0,
            r.per_unit.1
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(planner: &str, task: &str, tc: u64, units: u16) -> EpisodeResult {
        let mut r = EpisodeResult {
            task: task.into(),
            planner: planner.into(),
            robots: 2,
            satisfied_units: units,
            ..EpisodeResult::default()
        };
        r.tc.total = tc;
        r
    }

    #[test]
    fn pairs_match_task_and_the_median_ignores_one_long_episode() {
        let rs = vec![
            ep("stepwise", "a", 1000, 4),
            ep("stepwise", "b", 1000, 4),
            ep("stepwise", "c", 100_000, 4),
            ep("elhplan", "a", 300, 4),
            ep("elhplan", "b", 200, 4),
            ep("elhplan", "c", 10_000, 2),
            ep("elhplan", "unpaired", 5, 4),
        ];
        let rows = paired_rows(&rs);
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(r.pairs, 3);
        assert!((r.median_ratio - 0.2).abs() < 1e-9, "{r:?}");
        assert!((r.ratio_of_means - 10_500.0 / 102_000.0).abs() < 1e-9);
        assert!((r.per_unit.0 - 10_500.0 / 10.0).abs() < 1e-9);
        assert!((r.per_unit.1 - 102_000.0 / 12.0).abs() < 1e-9);
        assert!(paired_markdown(&rows).contains("| elhplan | 2 | 3 | 0.103 | 0.200 |"));
    }
}
