//! Benchmark figures as SVG (plotters): tokens and calls per stage vs team
//! size, TC / IT / SS vs team size per planner, the ablation bars, and one
//! trajectory map per planner side by side.

use crate::bench::SummaryRow;
use crate::episode::EpisodeResult;
use coordinator::reasoner::Stage;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub(crate) type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// The `i`-th series colour (every figure of a bench uses the same order).
pub(crate) fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A line chart of these figures (SVG, f64 on both axes).
pub(crate) type LineChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One planner's line with dots and a legend entry.
pub(crate) fn planner_line(
    chart: &mut LineChart<'_, '_>,
    pts: Vec<(f64, f64)>,
    label: &str,
    c: RGBColor,
) -> DrawResult<()> {
    chart
        .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
    chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
    Ok(())
}

/// The legend box every line figure draws.
pub(crate) fn legend<'a, 'b: 'a>(chart: &mut LineChart<'a, 'b>) -> DrawResult<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// The x range covering every team size in `rows`, padded by `pad`.
fn robot_axis<'a>(rows: impl Iterator<Item = &'a SummaryRow>, pad: f64) -> (f64, f64) {
    let (lo, hi) = rows.fold((u8::MAX, 0u8), |(lo, hi), r| {
        (lo.min(r.robots), hi.max(r.robots))
    });
    let (lo, hi) = if lo > hi { (2, 2) } else { (lo, hi) };
    (lo as f64 - pad, hi as f64 + pad)
}

/// Team sizes are whole numbers: label only those.
fn integer_ticks(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{v:.0}")
    } else {
        String::new()
    }
}

fn planners(rows: &[SummaryRow]) -> Vec<String> {
    let mut v: Vec<String> = rows.iter().map(|r| r.planner.clone()).collect();
    v.dedup();
    v.sort();
    v.dedup();
    v
}

/// Stacked bars of tokens and calls per stage against team size, one pair of
/// panels per planner.
pub fn stage_bars(rows: &[SummaryRow], path: &Path) -> DrawResult<()> {
    let ps = planners(rows);
    let root = SVGBackend::new(path, (900, 330 * ps.len().max(1) as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((ps.len().max(1), 2));
    for (pi, planner) in ps.iter().enumerate() {
        let mine: Vec<&SummaryRow> = rows.iter().filter(|r| &r.planner == planner).collect();
        for (ci, (what, pick)) in [
            (
                "tokens",
                (|r: &SummaryRow, s: Stage| r.stage_tokens[&s]) as fn(&SummaryRow, Stage) -> f64,
            ),
            ("calls", |r: &SummaryRow, s: Stage| r.stage_calls[&s]),
        ]
        .into_iter()
        .enumerate()
        {
            let area = &panels[pi * 2 + ci];
            let ymax = mine
                .iter()
                .map(|r| Stage::ALL.iter().map(|s| pick(r, *s)).sum::<f64>())
                .fold(1.0, f64::max)
                * 1.15;
            let (x0, x1) = robot_axis(mine.iter().copied(), 0.6);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{planner}: {what} per stage"), ("sans-serif", 16))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, 0.0..ymax)?;
            chart
                .configure_mesh()
                .x_desc("robots")
                .y_desc(what)
                .draw()?;
            for (si, stage) in Stage::ALL.iter().enumerate() {
                let bars = mine.iter().map(|r| {
                    let below: f64 = Stage::ALL[..si].iter().map(|s| pick(r, *s)).sum();
                    let x = r.robots as f64;
                    Rectangle::new(
                        [(x - 0.3, below), (x + 0.3, below + pick(r, *stage))],
                        color(si).filled(),
                    )
                });
                chart
                    .draw_series(bars)?
                    .label(stage.name())
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 10, y + 5)], color(si).filled())
                    });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
        }
    }
    root.present()?;
    Ok(())
}

/// TC, IT and SS against team size, one line per planner.
pub fn scaling(rows: &[SummaryRow], path: &Path) -> DrawResult<()> {
    let ps = planners(rows);
    let root = SVGBackend::new(path, (1200, 380)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, 3));
    for (area, (key, label)) in panels.iter().zip([
        ("tc", "TC (tokens)"),
        ("it", "IT (s)"),
        ("ss", "SS (frames)"),
    ]) {
        let ymax = rows
            .iter()
            .map(|r| r.metrics[key].0)
            .filter(|v| v.is_finite())
            .fold(1e-9, f64::max)
            * 1.15;
        let (x0, x1) = robot_axis(rows.iter(), 0.2);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{label} vs robots"), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc("robots")
            .x_label_formatter(&integer_ticks)
            .y_label_formatter(&|v| {
                if ymax < 10.0 {
                    format!("{v:.2}")
                } else {
                    format!("{v:.0}")
                }
            })
            .draw()?;
        for (pi, planner) in ps.iter().enumerate() {
            let pts: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| &r.planner == planner && r.metrics[key].0.is_finite())
                .map(|r| (r.robots as f64, r.metrics[key].0))
                .collect();
            planner_line(&mut chart, pts, planner, color(pi))?;
        }
        legend(&mut chart)?;
    }
    root.present()?;
    Ok(())
}

/// The ablation: SS, TC and IT per planner mode at one team size.
pub fn ablation(rows: &[SummaryRow], robots: u8, path: &Path) -> DrawResult<()> {
    let mine: Vec<&SummaryRow> = rows.iter().filter(|r| r.robots == robots).collect();
    let root = SVGBackend::new(path, (1200, 380)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, 3));
    for (area, (key, label)) in panels.iter().zip([
        ("ss", "SS (frames)"),
        ("tc", "TC (tokens)"),
        ("it", "IT (s)"),
    ]) {
        let ymax = mine
            .iter()
            .map(|r| r.metrics[key].0)
            .filter(|v| v.is_finite())
            .fold(1e-9, f64::max)
            * 1.2;
        let n = mine.len().max(1);
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("ablation ({robots} robots): {label}"),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d((0..n).into_segmented(), 0.0..ymax)?;
        let names: Vec<String> = mine.iter().map(|r| r.planner.clone()).collect();
        chart
            .configure_mesh()
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .draw()?;
        chart.draw_series(mine.iter().enumerate().map(|(i, r)| {
            let v = if r.metrics[key].0.is_finite() {
                r.metrics[key].0
            } else {
                0.0
            };
            let mut bar = Rectangle::new(
                [
                    (SegmentValue::Exact(i), 0.0),
                    (SegmentValue::Exact(i + 1), v),
                ],
                color(i).filled(),
            );
            bar.set_margin(0, 0, 8, 8);
            bar
        }))?;
    }
    root.present()?;
    Ok(())
}

/// Copies one episode's trajectory map per planner into `dir` and writes an
/// HTML page that shows them side by side.
pub fn trajectories(
    results: &[EpisodeResult],
    episode_dirs: &[(String, PathBuf)],
    dir: &Path,
) -> std::io::Result<Vec<PathBuf>> {
    let _ = results;
    std::fs::create_dir_all(dir)?;
    let mut out = Vec::new();
    let mut html = String::from("<html><body style=\"display:flex;flex-wrap:wrap\">\n");
    for (planner, ep_dir) in episode_dirs {
        let src = ep_dir.join("trajectories.svg");
        if !src.exists() {
            continue;
        }
        let dst = dir.join(format!("trajectories-{planner}.svg"));
        std::fs::copy(&src, &dst)?;
        html.push_str(&format!(
            "<figure><img src=\"trajectories-{planner}.svg\" width=\"480\"><figcaption>{planner}</figcaption></figure>\n"
        ));
        out.push(dst);
    }
    html.push_str("</body></html>\n");
    std::fs::write(dir.join("trajectories.html"), html)?;
    Ok(out)
}
