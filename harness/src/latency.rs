//! The dispatch-latency table of a bench: from the event that decided a
//! command (a reasoner answer, a report) to the `ActionCommand` on the bus
//! with its robot woken. Per episode the coordinator keeps p50 / p99 / max;
//! across episodes the table gives the median of each episode's p50 and
//! p99 and the worst max, so one slow episode on a shared machine shows as
//! the max, not as the typical figure (issue 26 item 7's method).

use crate::episode::EpisodeResult;
use crate::paired::median;
use std::collections::BTreeMap;

/// One planner and team size.
#[derive(Clone, Debug, PartialEq)]
pub struct LatencyRow {
    /// Planner mode.
    pub planner: String,
    /// Team size.
    pub robots: u8,
    /// Episodes with at least one dispatch.
    pub episodes: usize,
    /// Median over episodes of the episode's dispatch p50, µs.
    pub p50_us: f64,
    /// Median over episodes of the episode's dispatch p99, µs.
    pub p99_us: f64,
    /// Largest single dispatch of any episode, µs.
    pub max_us: f64,
    /// Median over episodes of the coordinator's per-tick cost p99, µs.
    pub tick_p99_us: f64,
}

/// The rows of `results` (failed episodes and those with no dispatch left out).
pub fn latency_rows(results: &[EpisodeResult]) -> Vec<LatencyRow> {
    let mut groups: BTreeMap<(String, u8), Vec<&EpisodeResult>> = BTreeMap::new();
    for r in results
        .iter()
        .filter(|r| r.error.is_none() && r.dispatch.samples > 0)
    {
        groups
            .entry((r.planner.clone(), r.robots))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((planner, robots), eps)| {
            let col = |f: fn(&EpisodeResult) -> f64| eps.iter().map(|r| f(r)).collect::<Vec<_>>();
            LatencyRow {
                planner,
                robots,
                episodes: eps.len(),
                p50_us: median(&mut col(|r| r.dispatch.p50_us)),
                p99_us: median(&mut col(|r| r.dispatch.p99_us)),
                max_us: col(|r| r.dispatch.max_us).into_iter().fold(0.0, f64::max),
                tick_p99_us: median(&mut col(|r| r.coordinator_tick.p99_us)),
            }
        })
        .collect()
}

/// The table as markdown (empty without rows).
pub fn latency_markdown(rows: &[LatencyRow]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\nDispatch latency (decided -> ActionCommand on the bus, robot woken), median over \
         episodes of each episode's p50 / p99, and the worst single dispatch:\n\n\
         | planner | robots | episodes | p50 (µs) | p99 (µs) | max (µs) | coordinator tick p99 (µs) |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.0} | {:.1} |\n",
            r.planner, r.robots, r.episodes, r.p50_us, r.p99_us, r.max_us, r.tick_p99_us
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(p50: f64, p99: f64, max: f64) -> EpisodeResult {
        let mut r = EpisodeResult {
            planner: "elhplan".into(),
            robots: 2,
            ..EpisodeResult::default()
        };
        r.dispatch.samples = 10;
        r.dispatch.p50_us = p50;
        r.dispatch.p99_us = p99;
        r.dispatch.max_us = max;
        r
    }

    #[test]
    fn one_slow_episode_moves_the_max_not_the_median() {
        let mut rs = vec![
            ep(40.0, 200.0, 300.0),
            ep(50.0, 250.0, 400.0),
            ep(900.0, 9000.0, 20000.0),
        ];
        rs.push(EpisodeResult::default()); // no dispatch: left out
        let rows = latency_rows(&rs);
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(
            (r.episodes, r.p50_us, r.p99_us, r.max_us),
            (3, 50.0, 250.0, 20000.0)
        );
        assert!(latency_markdown(&rows).contains("| elhplan | 2 | 3 | 50.0 | 250.0 | 20000 |"));
    }
}
