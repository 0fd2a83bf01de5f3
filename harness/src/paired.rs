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

/// Episode pairs `(planner's, reference's)` by planner and team size.
type Pairs<'a> = BTreeMap<(String, u8), Vec<(&'a EpisodeResult, &'a EpisodeResult)>>;

/// Pairs every episode of a planner other than `reference` (and those in
/// `leave_out`) with `reference`'s run of the same task, trial and team
/// size; faulted or failed episodes are left out.
fn pairs_with<'a>(results: &'a [EpisodeResult], reference: &str, leave_out: &[&str]) -> Pairs<'a> {
    type Key = (String, u32, u8);
    let ok = |r: &&EpisodeResult| r.error.is_none() && r.faults.is_empty();
    let base: BTreeMap<Key, &EpisodeResult> = results
        .iter()
        .filter(ok)
        .filter(|r| r.planner == reference)
        .map(|r| ((r.task.clone(), r.trial, r.robots), r))
        .collect();
    let mut groups = Pairs::new();
    for r in results
        .iter()
        .filter(ok)
        .filter(|r| r.planner != reference && !leave_out.contains(&r.planner.as_str()))
    {
        if let Some(b) = base.get(&(r.task.clone(), r.trial, r.robots)) {
            groups
                .entry((r.planner.clone(), r.robots))
                .or_default()
                .push((r, b));
        }
    }
    groups
}

/// The median of `v` (sorted in place); NaN when empty.
pub(crate) fn median(v: &mut [f64]) -> f64 {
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
    pairs_with(results, BASELINE, &[])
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

/// A paired difference with its 95 % interval: mean of (planner − reference)
/// over episodes both ran, ± t·sd/√n (Student's t, n − 1 degrees of freedom).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diff {
    /// Mean difference.
    pub mean: f64,
    /// Half-width of the 95 % interval (NaN below two pairs).
    pub half: f64,
}

impl Diff {
    /// The mean difference and its interval over `d`.
    pub fn of(d: &[f64]) -> Diff {
        let n = d.len();
        if n == 0 {
            return Diff {
                mean: f64::NAN,
                half: f64::NAN,
            };
        }
        let mean = d.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Diff {
                mean,
                half: f64::NAN,
            };
        }
        let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        Diff {
            mean,
            half: t95(n - 1) * (var / n as f64).sqrt(),
        }
    }

    /// Whether the interval excludes zero.
    pub fn excludes_zero(&self) -> bool {
        self.half.is_finite() && (self.mean - self.half > 0.0 || self.mean + self.half < 0.0)
    }
}

/// Two-sided 95 % quantile of Student's t with `df` degrees of freedom.
fn t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        31..=60 => 2.00,
        61..=120 => 1.98,
        _ => 1.96,
    }
}

/// One planner against a reference planner at one team size: paired
/// differences in the outcome metrics (planner − reference).
#[derive(Clone, Debug, PartialEq)]
pub struct OutcomeRow {
    /// Planner mode.
    pub planner: String,
    /// The planner it is compared with.
    pub reference: String,
    /// Team size.
    pub robots: u8,
    /// Episodes both ran without error.
    pub pairs: usize,
    /// Transport rate (fraction of goal units), higher is better.
    pub tr: Diff,
    /// Simulation steps (frames), lower is better.
    pub ss: Diff,
    /// Metres moved by the team, lower is better.
    pub md: Diff,
    /// Pairs where the planner finished in fewer / the same / more frames.
    pub ss_wins: (usize, usize, usize),
    /// Mean distance of the planner over the reference's.
    pub md_ratio: f64,
}

/// Pairs every planner but `reference` (and those in `leave_out`) with
/// `reference`'s run of the same task, trial and team (faulted or failed
/// episodes are left out), so a difference is measured on the same houses,
/// not between means.
pub fn outcome_rows(
    results: &[EpisodeResult],
    reference: &str,
    leave_out: &[&str],
) -> Vec<OutcomeRow> {
    pairs_with(results, reference, leave_out)
        .into_iter()
        .map(|((planner, robots), pairs)| {
            let diff = |f: fn(&EpisodeResult) -> f64| {
                Diff::of(&pairs.iter().map(|(p, b)| f(p) - f(b)).collect::<Vec<_>>())
            };
            let ss_wins = pairs
                .iter()
                .fold((0, 0, 0), |(w, t, l), (p, b)| match p.ss.cmp(&b.ss) {
                    std::cmp::Ordering::Less => (w + 1, t, l),
                    std::cmp::Ordering::Equal => (w, t + 1, l),
                    std::cmp::Ordering::Greater => (w, t, l + 1),
                });
            let (md_p, md_b) = pairs
                .iter()
                .fold((0.0, 0.0), |(a, c), (p, b)| (a + p.md, c + b.md));
            OutcomeRow {
                planner,
                reference: reference.to_string(),
                robots,
                pairs: pairs.len(),
                tr: diff(|r| r.tr),
                ss: diff(|r| r.ss as f64),
                md: diff(|r| r.md),
                ss_wins,
                md_ratio: if md_b > 0.0 { md_p / md_b } else { f64::NAN },
            }
        })
        .collect()
}

/// The outcome table as markdown (empty when `reference` did not run or
/// nothing else did). A `*` marks an interval that excludes zero.
pub fn outcome_markdown(rows: &[OutcomeRow]) -> String {
    let Some(first) = rows.first() else {
        return String::new();
    };
    let cell = |d: &Diff, digits: usize| {
        format!(
            "{:+.*} ± {:.*}{}",
            digits,
            d.mean,
            digits,
            d.half,
            if d.excludes_zero() { " *" } else { "" }
        )
    };
    let mut s = format!(
        "\nOutcomes against `{}`, paired per episode (planner − {}; mean ± 95 % interval, \
         * excludes 0):\n\n\
         | planner | robots | pairs | ΔTR | ΔSS (frames) | SS fewer / same / more | ΔMD (m) | MD / MD(ref) |\n\
         |---|---|---|---|---|---|---|---|\n",
        first.reference, first.reference
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} / {} / {} | {} | {:.3} |\n",
            r.planner,
            r.robots,
            r.pairs,
            cell(&r.tr, 3),
            cell(&r.ss, 0),
            r.ss_wins.0,
            r.ss_wins.1,
            r.ss_wins.2,
            cell(&r.md, 1),
            r.md_ratio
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

    #[test]
    fn outcome_differences_are_paired_with_an_interval() {
        let mut rs = Vec::new();
        for (i, (sb, se)) in [(1000, 900), (1100, 1000), (1200, 1150), (900, 800)]
            .into_iter()
            .enumerate()
        {
            let task = format!("t{i}");
            let mut b = ep("stepwise", &task, 100, 4);
            b.ss = sb;
            b.md = 10.0;
            let mut e = ep("elhplan", &task, 30, 4);
            e.ss = se;
            e.md = 12.0;
            rs.extend([b, e]);
        }
        let rows = outcome_rows(&rs, BASELINE, &[]);
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!((r.pairs, r.ss_wins), (4, (4, 0, 0)));
        // differences -100, -100, -50, -100: mean -87.5, sd 25, t(3) 3.182
        assert!((r.ss.mean + 87.5).abs() < 1e-9, "{r:?}");
        assert!((r.ss.half - 3.182 * 25.0 / 2.0).abs() < 1e-6, "{r:?}");
        assert!(r.ss.excludes_zero());
        assert!((r.md_ratio - 1.2).abs() < 1e-9);
        assert!(
            !Diff::of(&[1.0]).excludes_zero(),
            "one pair has no interval"
        );
        let md = outcome_markdown(&rows);
        assert!(
            md.contains("| elhplan | 2 | 4 | +0.000 ± 0.000 | -88 ± 40 * | 4 / 0 / 0 |"),
            "{md}"
        );
    }
}
