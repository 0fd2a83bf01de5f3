//! Robustness curves: the same bench run once per mistake level of the
//! synthetic reasoner (`elhplan bench --mistake-levels none,low,medium,high`),
//! summarised as one table (TR, SS, TC and calls per stage against the
//! level, TR lost against the first level) and one figure per run.

use crate::bench::SummaryRow;
use crate::figures::{DrawResult, color, legend, planner_line};
use coordinator::reasoner::Stage;
use plotters::prelude::*;
use std::path::Path;

/// One mistake level's summary rows (planner × team size).
#[derive(Clone, Debug)]
pub struct LevelRows {
    /// The level's name as given (`none`, `medium`, or a kind=rate list).
    pub level: String,
    /// Its summary, as `bench::summarize` made it.
    pub rows: Vec<SummaryRow>,
}

/// The folder a level's episodes and results go in, under the bench's
/// `--out` (a kind=rate list is kept readable but path-safe).
pub fn level_dir(out: &Path, level: &str) -> std::path::PathBuf {
    let safe: String = level
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    out.join(format!("mistakes-{safe}"))
}

fn find<'a>(rows: &'a [SummaryRow], planner: &str, robots: u8) -> Option<&'a SummaryRow> {
    rows.iter()
        .find(|r| r.planner == planner && r.robots == robots)
}

/// Every (planner, robots) pair of any level, in the first level's order.
fn keys(levels: &[LevelRows]) -> Vec<(String, u8)> {
    let mut v: Vec<(String, u8)> = Vec::new();
    for l in levels {
        for r in &l.rows {
            if !v.iter().any(|(p, n)| *p == r.planner && *n == r.robots) {
                v.push((r.planner.clone(), r.robots));
            }
        }
    }
    v
}

/// The robustness table: per planner and team size, one line per level;
/// `ΔTR` is the TR lost against the first level (the issue's "within 0.05
/// of its no-mistake TR" reads off it).
pub fn robustness_markdown(levels: &[LevelRows]) -> String {
    let mut s = String::from(
        "\n## Robustness: metrics against the mistake level\n\n\
         | planner | robots | mistakes | TR | ΔTR | SS | TC | calls C/R/I/K/S | rejected | failed on robot | infeasible dispatched |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let Some(first) = levels.first() else {
        return s;
    };
    for (planner, robots) in keys(levels) {
        let base = find(&first.rows, &planner, robots).map(|r| r.metrics["tr"].0);
        for l in levels {
            let Some(r) = find(&l.rows, &planner, robots) else {
                continue;
            };
            let tr = r.metrics["tr"].0;
            let delta = base.map_or("–".to_string(), |b| format!("{:+.3}", tr - b));
            let calls: Vec<String> = Stage::ALL
                .iter()
                .map(|st| format!("{:.1}", r.stage_calls.get(st).copied().unwrap_or(0.0)))
                .collect();
            let mech = |k: &str| r.mechanisms.get(k).copied().unwrap_or(f64::NAN);
            s.push_str(&format!(
                "| {planner} | {robots} | {} | {tr:.3} | {delta} | {:.0} | {:.0} | {} | {:.1} | {:.1} | {:.1} |\n",
                l.level,
                r.metrics["ss"].0,
                r.metrics["tc"].0,
                calls.join("/"),
                mech("rejected"),
                mech("failed"),
                mech("infeasible"),
            ));
        }
    }
    s.push_str(
        "\nC/R/I/K/S: construction, refinement, insertion, conflict, stepwise calls per episode.\n",
    );
    s
}

/// TR, SS and TC against the mistake level, one line per planner; one row
/// of panels per team size.
pub fn robustness_figure(levels: &[LevelRows], path: &Path) -> DrawResult<()> {
    let ks = keys(levels);
    let mut sizes: Vec<u8> = ks.iter().map(|(_, n)| *n).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut planners: Vec<String> = Vec::new();
    for (p, _) in &ks {
        if !planners.contains(p) {
            planners.push(p.clone());
        }
    }
    let root = SVGBackend::new(path, (1200, 340 * sizes.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let grid = root.split_evenly((sizes.len().max(1), 3));
    let names: Vec<String> = levels.iter().map(|l| l.level.clone()).collect();
    let n = levels.len().max(1);
    for (row, robots) in sizes.iter().enumerate() {
        for (col, (key, label)) in [("tr", "TR"), ("ss", "SS (frames)"), ("tc", "TC (tokens)")]
            .into_iter()
            .enumerate()
        {
            let value = |l: &LevelRows, p: &str| {
                find(&l.rows, p, *robots)
                    .map(|r| r.metrics[key].0)
                    .filter(|v| v.is_finite())
            };
            let ymax = if key == "tr" {
                1.05
            } else {
                levels
                    .iter()
                    .flat_map(|l| planners.iter().filter_map(move |p| value(l, p)))
                    .fold(1e-9, f64::max)
                    * 1.15
            };
            let area = &grid[row * 3 + col];
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{label} vs mistakes ({robots} robots)"),
                    ("sans-serif", 16),
                )
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(60)
                .build_cartesian_2d(-0.2..(n as f64 - 0.8), 0.0..ymax)?;
            chart
                .configure_mesh()
                .x_labels(n)
                .x_label_formatter(&|v| {
                    let i = v.round();
                    if (v - i).abs() < 1e-6 && i >= 0.0 {
                        names.get(i as usize).cloned().unwrap_or_default()
                    } else {
                        String::new()
                    }
                })
                .draw()?;
            for (pi, p) in planners.iter().enumerate() {
                let pts: Vec<(f64, f64)> = levels
                    .iter()
                    .enumerate()
                    .filter_map(|(i, l)| value(l, p).map(|v| (i as f64, v)))
                    .collect();
                planner_line(&mut chart, pts, p, color(pi))?;
            }
            if col == 0 {
                legend(&mut chart)?;
            }
        }
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn row(planner: &str, robots: u8, tr: f64) -> SummaryRow {
        let mut metrics = BTreeMap::new();
        for (k, _) in crate::bench::COLUMNS {
            metrics.insert(k, (100.0, 0.0));
        }
        metrics.insert("tr", (tr, 0.0));
        SummaryRow {
            planner: planner.into(),
            robots,
            episodes: 1,
            failed: 0,
            metrics,
            stage_calls: Stage::ALL.iter().map(|s| (*s, 1.0)).collect(),
            stage_tokens: Stage::ALL.iter().map(|s| (*s, 10.0)).collect(),
            json_validity: 1.0,
            repaired: 0.0,
            fell_back: 0.0,
            mechanisms: BTreeMap::new(),
        }
    }

    #[test]
    fn the_table_gives_each_level_and_the_tr_lost_against_the_first() {
        let levels = vec![
            LevelRows {
                level: "none".into(),
                rows: vec![row("elhplan", 2, 0.9), row("stepwise", 2, 0.8)],
            },
            LevelRows {
                level: "medium".into(),
                rows: vec![row("elhplan", 2, 0.85), row("stepwise", 2, 0.6)],
            },
        ];
        let md = robustness_markdown(&levels);
        assert!(
            md.contains("| elhplan | 2 | none | 0.900 | +0.000 |"),
            "{md}"
        );
        assert!(
            md.contains("| elhplan | 2 | medium | 0.850 | -0.050 |"),
            "{md}"
        );
        assert!(
            md.contains("| stepwise | 2 | medium | 0.600 | -0.200 |"),
            "{md}"
        );
        let dir = std::env::temp_dir().join(format!("robust-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let svg = dir.join("r.svg");
        robustness_figure(&levels, &svg).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.contains("medium") && text.contains("stepwise"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn level_folders_are_path_safe() {
        let d = level_dir(Path::new("out"), "invalid-id=0.1,infeasible=0.2");
        assert_eq!(d, Path::new("out/mistakes-invalid-id_0.1_infeasible_0.2"));
    }
}
