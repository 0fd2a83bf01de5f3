//! Top-down SVG pictures of a house (rooms, doors, furniture, containers,
//! objects, goal location) and, after an episode, the robots' trajectories.
//! Drawn with plotters' SVG backend.

use crate::error::SimError;
use crate::house::ObjKind;
use crate::world::{Place, World};
use plotters::prelude::*;
use std::path::Path;

/// Pixels per metre.
const SCALE: f32 = 36.0;

const ROOM_FILL: [RGBColor; 6] = [
    RGBColor(250, 240, 220),
    RGBColor(225, 235, 250),
    RGBColor(230, 245, 230),
    RGBColor(250, 230, 230),
    RGBColor(235, 250, 250),
    RGBColor(245, 235, 250),
];
const ROBOT_COLOURS: [RGBColor; 8] = [
    RGBColor(220, 30, 30),
    RGBColor(30, 90, 220),
    RGBColor(20, 160, 60),
    RGBColor(200, 120, 0),
    RGBColor(150, 40, 180),
    RGBColor(0, 160, 170),
    RGBColor(120, 80, 40),
    RGBColor(90, 90, 90),
];

/// Writes the picture of the world as it is now (trajectories included).
pub fn write_svg(world: &World, path: &Path) -> Result<(), SimError> {
    let err = |e: String| SimError::Svg {
        path: path.display().to_string(),
        reason: e,
    };
    let house = world.house();
    let b = house.bounds;
    let size = (
        ((b.max.x - b.min.x) * SCALE) as u32 + 20,
        ((b.max.y - b.min.y) * SCALE) as u32 + 40,
    );
    // drawn into memory, then written whole (a full disk leaves no cut file)
    let mut text = String::new();
    let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(format!("{e:?}")))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(10)
        .caption(
            format!("{} (seed {})", house.name, house.seed),
            ("sans-serif", 16),
        )
        .build_cartesian_2d(b.min.x..b.max.x, b.min.y..b.max.y)
        .map_err(|e| err(format!("{e:?}")))?;
    let rect = |r: &crate::grid::Rect| [(r.min.x, r.min.y), (r.max.x, r.max.y)];
    let draw = |e: DrawingAreaErrorKind<_>| err(format!("{e:?}"));
    chart
        .draw_series(
            house
                .rooms
                .iter()
                .map(|r| Rectangle::new(rect(&r.rect), ROOM_FILL[r.kind as usize % 6].filled())),
        )
        .map_err(draw)?;
    chart
        .draw_series(house.rooms.iter().map(|r| {
            Text::new(
                r.kind.name().to_string(),
                (r.rect.min.x + 0.3, r.rect.max.y - 0.3),
                ("sans-serif", 13).into_font().color(&RGBColor(90, 90, 90)),
            )
        }))
        .map_err(draw)?;
    chart
        .draw_series(
            house
                .walls
                .iter()
                .map(|w| Rectangle::new(rect(w), BLACK.filled())),
        )
        .map_err(draw)?;
    let goal_locs: Vec<u16> = house.goals.iter().map(|g| g.location).collect();
    for o in house.objects.iter().take(house.statics()) {
        let fp = o.footprint();
        let colour = if o.kind == ObjKind::Closed {
            if world.objects()[o.id as usize].open {
                RGBColor(150, 190, 240)
            } else {
                RGBColor(70, 110, 180)
            }
        } else {
            RGBColor(170, 130, 90)
        };
        chart
            .draw_series([Rectangle::new(rect(&fp), colour.filled())])
            .map_err(draw)?;
        if goal_locs.contains(&o.id) {
            chart
                .draw_series([Rectangle::new(rect(&fp.inflate(0.05)), RED.stroke_width(3))])
                .map_err(draw)?;
        }
        chart
            .draw_series([Text::new(
                shared_types::catalog::class_name(o.class).to_string(),
                (fp.min.x + 0.05, fp.centre().y),
                ("sans-serif", 10).into_font().color(&WHITE),
            )])
            .map_err(draw)?;
    }
    for (i, o) in world.objects().iter().enumerate() {
        let spec = &house.objects[i];
        let (colour, radius) = match spec.kind {
            ObjKind::Furniture | ObjKind::Closed => continue,
            ObjKind::Carry => (RGBColor(40, 140, 40), 5),
            ObjKind::Target => (RGBColor(230, 120, 0), 3),
        };
        if matches!(o.place, Place::Held { .. }) {
            continue;
        }
        let style = if o.at_goal {
            RGBColor(200, 0, 0).filled()
        } else if matches!(o.place, Place::InClosed(_)) {
            colour.stroke_width(1)
        } else {
            colour.filled()
        };
        chart
            .draw_series([Circle::new((o.pos.x, o.pos.y), radius, style)])
            .map_err(draw)?;
    }
    for (r, rb) in world.robots().iter().enumerate() {
        let colour = ROBOT_COLOURS[r % ROBOT_COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                rb.trail.iter().map(|p| (p.x, p.y)),
                colour.stroke_width(2),
            ))
            .map_err(draw)?;
        chart
            .draw_series([Circle::new(
                (rb.pos.x, rb.pos.y),
                (shared_types::physical::ROBOT_RADIUS_M * SCALE) as i32,
                colour.filled(),
            )])
            .map_err(draw)?;
        if let Some(s) = house.robot_starts.get(r) {
            chart
                .draw_series([Circle::new((s.x, s.y), 4, colour.stroke_width(2))])
                .map_err(draw)?;
        }
    }
    root.present().map_err(|e| err(format!("{e:?}")))?;
    drop(chart);
    drop(root);
    shared_types::outfile::write_atomic(path, text.as_bytes()).map_err(|e| err(e.to_string()))
}
