//! A scene, not only data: the house, the robots and their actions on
//! Foxglove's well-known schemas, so Foxglove shows the robots moving
//! through the house: `/scene/house` (rooms, doors, furniture as
//! `foxglove.SceneUpdate`), `/scene/robots` (each robot, what it holds and
//! its current action as text) and `/log` (`foxglove.Log`: failed actions,
//! operator stops), in JSON; `/tf` (`map` → `robotN`, every frame) and
//! `/elhplan/robotN/pose` in Protobuf ([`crate::proto`]), which the Rerun
//! viewer reads too. Frames follow REP 105: `map` is the house's fixed
//! frame, x east, y north, z up, metres and radians (REP 103).
//!
//! The JSON schemas carried in the file are our own short descriptions
//! under Foxglove's names; CI checks the messages against the published
//! definitions (`@foxglove/schemas` from npm).

use serde_json::{Value, json};
use shared_types::catalog::{RoomKind, class_name};
use shared_types::{ActionCommand, ActionKind, ClassId, SensorFrame, TaskBrief};

/// The fixed frame of the house.
pub const MAP_FRAME: &str = "map";

/// Topics and Foxglove schema names of the scene channels.
pub const HOUSE_TOPIC: &str = "/scene/house";
/// Each robot's transform from the map.
pub const TF_TOPIC: &str = "/tf";
/// Robots as scene entities.
pub const ROBOTS_TOPIC: &str = "/scene/robots";
/// Failures and stops as log lines.
pub const LOG_TOPIC: &str = "/log";

/// The pose topic of robot `r`.
pub fn pose_topic(r: usize) -> String {
    format!("/elhplan/robot{r}/pose")
}

/// Our schema text for a Foxglove message (a reader that knows the name
/// uses its own definition; a validator gets the required fields).
pub fn schema_of(name: &str) -> Value {
    let required: &[&str] = match name {
        "foxglove.SceneUpdate" => &["deletions", "entities"],
        "foxglove.Log" => &["timestamp", "level", "message", "name", "file", "line"],
        _ => &[],
    };
    json!({
        "$schema": crate::schema::DIALECT,
        "title": name,
        "$comment": "elhplan's short form; see Foxglove's published schema of the same name",
        "type": "object",
        "required": required,
    })
}

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose(x: f32, y: f32, z: f32, yaw: f32) -> Value {
    let (s, c) = (yaw * 0.5).sin_cos();
    json!({
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": s, "w": c},
    })
}

fn color(r: f32, g: f32, b: f32, a: f32) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn cube(x: f32, y: f32, z: f32, sx: f32, sy: f32, sz: f32, c: Value) -> Value {
    json!({"pose": pose(x, y, z, 0.0), "size": {"x": sx, "y": sy, "z": sz}, "color": c})
}

fn text(x: f32, y: f32, z: f32, s: String) -> Value {
    json!({
        "pose": pose(x, y, z, 0.0), "billboard": true, "font_size": 14.0,
        "scale_invariant": true, "color": color(1.0, 1.0, 1.0, 1.0), "text": s,
    })
}

fn entity(ns: u64, id: String, cubes: Vec<Value>, texts: Vec<Value>) -> Value {
    json!({
        "timestamp": time(ns), "frame_id": MAP_FRAME, "id": id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false, "metadata": [],
        "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": texts, "models": [],
    })
}

/// The house of `brief`: one entity per room (its floor and its kind),
/// one for the doors, one per piece of furniture (footprint and height).
pub fn house(brief: &TaskBrief, ns: u64) -> Value {
    let mut entities = Vec::new();
    for room in brief.rooms.iter() {
        let (w, h) = (room.max_x - room.min_x, room.max_y - room.min_y);
        let (cx, cy) = (
            (room.min_x + room.max_x) / 2.0,
            (room.min_y + room.max_y) / 2.0,
        );
        let kind = RoomKind::from_tag(room.kind).map_or("room", RoomKind::name);
        let shade = 0.25 + 0.08 * f32::from(room.id % 5);
        entities.push(entity(
            ns,
            format!("room{}", room.id),
            vec![cube(
                cx,
                cy,
                -0.01,
                w - 0.05,
                h - 0.05,
                0.02,
                color(shade, shade, 0.35, 1.0),
            )],
            vec![text(cx, cy, 0.05, format!("{kind} {}", room.id))],
        ));
    }
    let doors = brief
        .doors
        .iter()
        .map(|d| {
            let (sx, sy) = if d.axis == 0 {
                (d.width, 0.1)
            } else {
                (0.1, d.width)
            };
            cube(d.x, d.y, 0.01, sx, sy, 0.02, color(0.9, 0.6, 0.2, 1.0))
        })
        .collect();
    entities.push(entity(ns, "doors".into(), doors, Vec::new()));
    for f in brief.furniture.iter() {
        let (w, h) = (f.max_x - f.min_x, f.max_y - f.min_y);
        let (cx, cy) = ((f.min_x + f.max_x) / 2.0, (f.min_y + f.max_y) / 2.0);
        let z = f.top_z.max(0.05);
        entities.push(entity(
            ns,
            format!("furniture{}", f.id),
            vec![cube(cx, cy, z / 2.0, w, h, z, color(0.55, 0.4, 0.3, 0.9))],
            vec![text(
                cx,
                cy,
                z + 0.1,
                format!("{}#{}", class_name(ClassId(f.class)), f.id),
            )],
        ));
    }
    json!({"deletions": [], "entities": entities})
}

/// The current action of a robot, as text (`[gograb] <apple> (12)`).
pub fn action_text(a: &ActionCommand) -> String {
    match ActionKind::from_tag(a.kind) {
        Some(ActionKind::Explore) => format!("[goexplore] room {}", a.target),
        Some(k @ (ActionKind::Wait | ActionKind::Replan)) => k.verb().to_string(),
        Some(k) => format!(
            "[{}] <{}> ({})",
            k.verb(),
            class_name(ClassId(a.class)),
            a.target
        ),
        None => format!("action kind {}", a.kind),
    }
}

/// The robot as an entity: a body, what it holds and what it does.
pub fn robot(frame: &SensorFrame, doing: &str, ns: u64) -> Value {
    let held: Vec<String> = frame
        .held
        .iter()
        .filter(|&&o| o != u16::MAX)
        .map(|o| format!("#{o}"))
        .collect();
    let label = if held.is_empty() {
        format!("robot{}: {doing}", frame.robot)
    } else {
        format!("robot{} holds {}: {doing}", frame.robot, held.join(", "))
    };
    let (x, y) = (frame.pose.x, frame.pose.y);
    let body = json!({
        "pose": pose(x, y, 0.3, frame.pose.yaw), "size": {"x": 0.5, "y": 0.4, "z": 0.6},
        "color": color(0.2, 0.6, 1.0, 1.0),
    });
    let update = entity(
        ns,
        format!("robot{}", frame.robot),
        vec![body],
        vec![text(x, y, 0.9, label)],
    );
    json!({"deletions": [], "entities": [update]})
}

/// A log line (`level`: 2 info, 3 warning, 4 error).
pub fn log(ns: u64, level: u8, name: &str, message: String) -> Value {
    json!({
        "timestamp": time(ns), "level": level, "message": message,
        "name": name, "file": "", "line": 0,
    })
}
