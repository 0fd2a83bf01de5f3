//! The wire contract, rendered from the code: `WIRE.md` (for people writing a
//! bridge or a client) and `wire.json` (its machine-readable twin, from which
//! the Python client's mirrors are generated). Offsets and sizes come from
//! `offset_of!`/`size_of`, field meanings and enum tags from the message
//! sources' own doc comments, services from the service table, the protocol
//! from `shared-types/wire/protocol.md`. The test fails when the committed
//! files differ from what the code says; `ELHPLAN_BLESS=1 cargo test -p
//! shared-types --test wire_contract` rewrites them.

use iceoryx2::prelude::ZeroCopySend;
use serde_json::{Value, json};
use shared_types::bus::{Pattern, Role, SERVICES, TOPOLOGY};
use shared_types::catalog::{CLASSES, RoomKind};
use shared_types::header::{Header, SCHEMA_VERSION};
use shared_types::physical;
use shared_types::*;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::mem::{align_of, offset_of, size_of};
use std::path::PathBuf;

/// The sources whose doc comments give field meanings and enum tags.
const SOURCES: &[&str] = &[
    include_str!("../src/header.rs"),
    include_str!("../src/messages/mod.rs"),
    include_str!("../src/messages/sim_to_agent.rs"),
    include_str!("../src/messages/agent_to_sim.rs"),
    include_str!("../src/messages/agent_to_coordinator.rs"),
    include_str!("../src/messages/coordinator_to_agent.rs"),
    include_str!("../src/messages/sim_to_all.rs"),
    include_str!("../src/messages/operator_to_all.rs"),
    include_str!("../src/action.rs"),
];

const PROTOCOL: &str = include_str!("../wire/protocol.md");

/// One field as the compiler lays it out.
struct FieldLayout {
    name: &'static str,
    offset: usize,
    size: usize,
}

/// One `#[repr(C)]` struct as the compiler lays it out.
struct Layout {
    name: &'static str,
    type_name: Option<&'static str>,
    size: usize,
    align: usize,
    fields: Vec<FieldLayout>,
}

/// The iceoryx2 type name (`unsafe` only because implementors promise
/// layout stability; reading it has no precondition).
#[allow(unsafe_code)]
fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` reads a constant string; nothing is shared.
    unsafe { <T as ZeroCopySend>::type_name() }
}

fn field_size<T, F>(_: fn(&T) -> &F) -> usize {
    size_of::<F>()
}

/// `layout!(Type [wire]; field, field, ...)`: offsets and sizes from the
/// compiler; `wire` marks a message that travels as a service payload.
macro_rules! layout {
    ($t:ident wire; $($f:ident),+ $(,)?) => {
        layout!(@make $t, Some(type_name::<$t>()); $($f),+)
    };
    ($t:ident; $($f:ident),+ $(,)?) => {
        layout!(@make $t, None; $($f),+)
    };
    (@make $t:ident, $tn:expr; $($f:ident),+) => {
        Layout {
            name: stringify!($t),
            type_name: $tn,
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(FieldLayout {
                name: stringify!($f),
                offset: offset_of!($t, $f),
                size: field_size(|m: &$t| &m.$f),
            }),+],
        }
    };
}

fn layouts() -> Vec<Layout> {
    vec![
        layout!(SensorFrame wire; header, robot, room, skill_result, safety, skill_seq, pose, held, carried, _pad2, distance_m, deadman_stops, _pad3, visible),
        layout!(MotorCommand wire; header, robot, mode, flags, _pad, vx, vy, wz, skill),
        layout!(AgentReport wire; header, robot, status, reason, room, command_seq, explored_room, flags, explored, pose, held, carried, _pad2, distance_m, sightings),
        layout!(ActionCommand wire; header, robot, kind, target, class, chain_iteration, command_seq, hint_room, flags, _pad, hint_x, hint_y),
        layout!(EpisodeStatus wire; header, horizon, satisfied, total, done, robots, _pad, finished_tick, distance_m),
        layout!(TaskBrief wire; header, suite, robots, clock, _pad, objects, _pad2, horizon, map_digest, seed, rooms, doors, furniture, goals),
        layout!(OperatorStop wire; header, engaged, reason_len, _pad, reason),
        layout!(Header; schema_version, source, seq, tick, stamp_ns),
        layout!(Pose; x, y, z, yaw),
        layout!(SeenObject; id, class, room, flags, inside, on, _pad, x, y, z),
        layout!(SkillRequest; seq, kind, _pad, target, object, _pad2),
        layout!(RoomInfo; id, kind, _pad, min_x, min_y, max_x, max_y),
        layout!(DoorInfo; rooms, axis, _pad, x, y, width),
        layout!(FurnitureInfo; id, class, room, _pad, min_x, min_y, max_x, max_y, top_z),
        layout!(GoalInfo; relation, _pad, class, count, location),
    ]
}

/// A field as the source declares it.
#[derive(Debug)]
struct FieldSource {
    name: String,
    ty: String,
    doc: String,
}

/// Doc comment lines above an item, joined into one paragraph.
fn take_doc(doc: &mut Vec<String>) -> String {
    let s = doc.join(" ");
    doc.clear();
    s.replace("[`", "`").replace("`]", "`")
}

/// The `pub` fields of `pub struct <name> {` with their doc comments.
fn struct_source(name: &str) -> Vec<FieldSource> {
    let head = format!("pub struct {name} {{");
    let src = SOURCES
        .iter()
        .find(|s| s.contains(&head))
        .unwrap_or_else(|| panic!("no source declares `{head}`"));
    let body = &src[src.find(&head).expect("found above") + head.len()..];
    let body = &body[..body.find("\n}").expect("struct body ends")];
    let mut fields = Vec::new();
    let mut doc = Vec::new();
    for line in body.lines().map(str::trim) {
        if let Some(d) = line.strip_prefix("///") {
            doc.push(d.trim().to_string());
        } else if let Some(rest) = line.strip_prefix("pub ") {
            let (name, ty) = rest.split_once(':').expect("field `name: type`");
            fields.push(FieldSource {
                name: name.trim().to_string(),
                ty: ty.trim().trim_end_matches(',').to_string(),
                doc: take_doc(&mut doc),
            });
        } else if !line.is_empty() && !line.starts_with("//") {
            doc.clear();
        }
    }
    fields
}

/// One tag of a `wire_enum!`.
struct TagSource {
    name: String,
    tag: u8,
    doc: String,
}

/// The variants of `wire_enum!( ... <name> {` with their tags and docs.
fn enum_source(name: &str) -> (String, Vec<TagSource>) {
    let head = format!("    {name} {{");
    let src = SOURCES
        .iter()
        .find(|s| s.contains(&head))
        .unwrap_or_else(|| panic!("no source declares wire enum `{name}`"));
    let at = src.find(&head).expect("found above");
    // the enum's own doc: the `///` lines right above its name
    let above: Vec<&str> = src[..at]
        .lines()
        .rev()
        .take_while(|l| l.trim().starts_with("///"))
        .collect();
    let mut enum_doc: Vec<String> = above
        .iter()
        .rev()
        .map(|l| l.trim()[3..].trim().to_string())
        .collect();
    let enum_doc = take_doc(&mut enum_doc);
    let body = &src[at + head.len()..];
    let body = &body[..body.find('}').expect("enum body ends")];
    let mut tags = Vec::new();
    let mut doc = Vec::new();
    for line in body.lines().map(str::trim) {
        if let Some(d) = line.strip_prefix("///") {
            doc.push(d.trim().to_string());
        } else if let Some((variant, tag)) = line.trim_end_matches(',').split_once('=') {
            tags.push(TagSource {
                name: variant.trim().to_string(),
                tag: tag.trim().parse().expect("a literal tag"),
                doc: take_doc(&mut doc),
            });
        }
    }
    (enum_doc, tags)
}

/// Which wire enum a `u8` tag field carries.
const ENUM_FIELDS: &[(&str, &str, &str)] = &[
    ("SensorFrame", "skill_result", "SkillResult"),
    ("MotorCommand", "mode", "MotionMode"),
    ("SkillRequest", "kind", "SkillKind"),
    ("AgentReport", "status", "ActionStatus"),
    ("AgentReport", "reason", "FailReason"),
    ("ActionCommand", "kind", "ActionKind"),
    ("TaskBrief", "suite", "SuiteKind"),
    ("GoalInfo", "relation", "Relation"),
    ("OperatorStop", "engaged", "StopAction"),
];

const ENUMS: &[&str] = &[
    "SkillResult",
    "MotionMode",
    "SkillKind",
    "ActionStatus",
    "FailReason",
    "ActionKind",
    "SuiteKind",
    "Relation",
    "StopAction",
];

/// Bit sets carried in `u8` flag fields.
/// A flag field, what its bits are for, and the bits.
type FlagSet = (&'static str, &'static str, Vec<(&'static str, u8)>);

fn flag_sets() -> Vec<FlagSet> {
    vec![
        (
            "SensorFrame.safety",
            "why the HAL overrides the robot's own commands",
            vec![
                ("DEADMAN", safety_flags::DEADMAN),
                ("ESTOP", safety_flags::ESTOP),
            ],
        ),
        (
            "MotorCommand.flags",
            "set by the agent",
            vec![("KEEPALIVE", motor_flags::KEEPALIVE)],
        ),
        (
            "AgentReport.flags",
            "what changed since the robot's previous report",
            vec![
                ("STATUS", report_flags::STATUS),
                ("SIGHTINGS", report_flags::SIGHTINGS),
                ("ROOM", report_flags::ROOM),
                ("HOLDINGS", report_flags::HOLDINGS),
                ("HEARTBEAT", report_flags::HEARTBEAT),
                ("FULL", report_flags::FULL),
            ],
        ),
        (
            "ActionCommand.flags",
            "set by the coordinator: a heartbeat carries no action",
            vec![
                ("HEARTBEAT", command_flags::HEARTBEAT),
                ("RESYNC", command_flags::RESYNC),
                ("TICK_DONE", command_flags::TICK_DONE),
            ],
        ),
        (
            "SeenObject.flags",
            "what the sensor tells about the object",
            vec![
                ("OPEN", seen_flags::OPEN),
                ("HELD_BY_OTHER", seen_flags::HELD_BY_OTHER),
                ("AT_GOAL", seen_flags::AT_GOAL),
            ],
        ),
    ]
}

/// Capacities and limits a bridge must size its buffers by.
fn constants() -> Vec<(&'static str, String, &'static str)> {
    vec![
        (
            "SCHEMA_VERSION",
            SCHEMA_VERSION.to_string(),
            "`Header.schema_version` of every message; anything else is rejected",
        ),
        ("MAX_ROBOTS", MAX_ROBOTS.to_string(), "robots per run"),
        (
            "MAX_ROOMS",
            MAX_ROOMS.to_string(),
            "rooms per house (`TaskBrief.rooms`)",
        ),
        (
            "MAX_DOORS",
            MAX_DOORS.to_string(),
            "door gaps per house (`TaskBrief.doors`)",
        ),
        (
            "MAX_FURNITURE",
            MAX_FURNITURE.to_string(),
            "furniture per house (`TaskBrief.furniture`)",
        ),
        (
            "MAX_GOALS",
            MAX_GOALS.to_string(),
            "goal predicates (`TaskBrief.goals`)",
        ),
        (
            "MAX_OBJECTS",
            MAX_OBJECTS.to_string(),
            "object ids per house (`TaskBrief.objects`)",
        ),
        (
            "MAX_SEEN",
            MAX_SEEN.to_string(),
            "sightings per frame or report",
        ),
        (
            "MAX_CARRIED",
            MAX_CARRIED.to_string(),
            "objects in a held carry-container",
        ),
        (
            "STOP_REASON_BYTES",
            STOP_REASON_BYTES.to_string(),
            "UTF-8 bytes of an operator stop's reason",
        ),
        (
            "MAX_SPEED",
            format!("{MAX_SPEED}"),
            "m/s; a `MotorCommand` above it (+1 %) is rejected",
        ),
        (
            "FRAME_DT_S",
            format!("{}", physical::FRAME_DT_S),
            "seconds of HAL time per tick",
        ),
        (
            "ROBOT_SPEED_MPS",
            format!("{}", physical::ROBOT_SPEED_MPS),
            "cruise speed of a base, m/s",
        ),
        (
            "REACH_M",
            format!("{}", physical::REACH_M),
            "skills work within this planar distance, m",
        ),
        (
            "MOTOR_COMMAND_TTL_FRAMES",
            physical::MOTOR_COMMAND_TTL_FRAMES.to_string(),
            "frames a motor command stays valid (the deadman)",
        ),
        (
            "DEADMAN_DECEL_MPS2",
            format!("{}", physical::DEADMAN_DECEL_MPS2),
            "deceleration to rest after a command expired, m/s²",
        ),
        (
            "DEADMAN_STOP_BOUND_M",
            format!("{}", physical::DEADMAN_STOP_BOUND_M),
            "longest travel after an agent froze at cruise speed, m",
        ),
    ]
}

fn constant_value(name: &str) -> Option<usize> {
    Some(match name {
        "MAX_ROBOTS" => MAX_ROBOTS,
        "MAX_ROOMS" => MAX_ROOMS,
        "MAX_DOORS" => MAX_DOORS,
        "MAX_FURNITURE" => MAX_FURNITURE,
        "MAX_GOALS" => MAX_GOALS,
        "MAX_OBJECTS" => MAX_OBJECTS,
        "MAX_SEEN" => MAX_SEEN,
        "MAX_CARRIED" => MAX_CARRIED,
        "STOP_REASON_BYTES" => STOP_REASON_BYTES,
        n => n.parse().ok()?,
    })
}

fn scalar_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "u8" | "i8" => 1,
        "u16" | "i16" => 2,
        "u32" | "i32" | "f32" => 4,
        "u64" | "i64" | "f64" => 8,
        _ => return None,
    })
}

/// The type of a field for `wire.json`, with element sizes checked against
/// the compiler's field size.
fn type_json(ty: &str, size: usize, structs: &BTreeMap<&str, usize>) -> Value {
    if scalar_size(ty).is_some() {
        return json!({ "kind": "scalar", "type": ty });
    }
    if let Some(inner) = ty.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
        let (elem, n) = inner.split_once(';').expect("[T; N]");
        let n = constant_value(n.trim()).expect("known array length");
        let elem = elem.trim();
        let elem_size = scalar_size(elem)
            .or_else(|| structs.get(elem).copied())
            .expect("known element");
        assert_eq!(elem_size * n, size, "array {ty}");
        return json!({ "kind": "array", "element": elem, "length": n });
    }
    if let Some(inner) = ty
        .strip_prefix("StaticVec<")
        .and_then(|t| t.strip_suffix('>'))
    {
        let (elem, cap) = inner.split_once(',').expect("StaticVec<T, N>");
        let elem = elem.trim();
        let cap = constant_value(cap.trim()).expect("known capacity");
        let elem_size = structs.get(elem).copied().expect("known element struct");
        let len_offset = (elem_size * cap).div_ceil(8) * 8;
        assert_eq!(len_offset + 8, size, "StaticVec layout of {ty}");
        return json!({
            "kind": "static_vec", "element": elem, "capacity": cap,
            "data_offset": 0, "len_offset": len_offset, "len_type": "u64",
        });
    }
    assert!(structs.contains_key(ty), "unknown field type {ty}");
    json!({ "kind": "struct", "type": ty })
}

fn roles(list: &[Role]) -> Vec<String> {
    list.iter().map(|r| format!("{r:?}")).collect()
}

struct Rendered {
    markdown: String,
    json: String,
}

fn render() -> Rendered {
    let layouts = layouts();
    let structs: BTreeMap<&str, usize> = layouts.iter().map(|l| (l.name, l.size)).collect();
    let enum_of: BTreeMap<(&str, &str), &str> =
        ENUM_FIELDS.iter().map(|(s, f, e)| ((*s, *f), *e)).collect();
    let mut md = String::new();
    let mut messages = Vec::new();
    md.push_str("# ELHPlan wire contract\n\n");
    md.push_str("<!-- Generated by `shared-types/tests/wire_contract.rs` from the code; do not edit by hand. -->\n");
    md.push_str("<!-- Regenerate: `ELHPLAN_BLESS=1 cargo test -p shared-types --test wire_contract`. -->\n\n");
    md.push_str("Everything a HAL provider (simulator or hardware bridge), an agent, a planner or an observer needs to talk on a run's bus, rendered from the code and checked against it by a test, so it cannot drift. `wire.json` beside this file says the same for programs.\n\n");
    md.push_str("Contents: [Encoding](#encoding) · [Messages](#messages) · [Nested structs](#nested-structs) · [Enum tags](#enum-tags) · [Flags](#flags) · [Ids, sentinels and the catalog](#ids-sentinels-and-the-catalog) · [Constants](#constants) · [Services](#services) · [Protocol](#protocol)\n\n");
    md.push_str("## Encoding\n\n");
    md.push_str("* Every payload is a `#[repr(C)]` struct copied byte for byte into iceoryx2 shared memory: little-endian (x86-64 and AArch64 hosts), natural alignment, offsets and sizes as below. Off the bus (links to robots, other hosts) the same structs travel as postcard (`shared_types::codec`).\n");
    md.push_str("* Every padding is listed and must be written as zero; a row `(padding)` is padding the compiler inserts, not a field of the source.\n");
    md.push_str(
        "* Enums travel as `u8` tags (tables below); an unknown tag is rejected, never guessed.\n",
    );
    md.push_str("* A bounded list is a `StaticVec<T, N>`: `N` slots of `T` from offset 0, then the number of slots in use as a `u64` at `len_offset` (8-byte aligned); slots past `len` are ignored and should be zero.\n");
    let _ = writeln!(
        md,
        "* Every message starts with a `Header`; `schema_version` must be {SCHEMA_VERSION}. The iceoryx2 type name (e.g. `elhplan::SensorFrame/v2`) carries the layout version: a changed layout bumps it, so old and new processes refuse to connect instead of misreading each other.\n"
    );
    let render_struct = |md: &mut String, l: &Layout, level: &str| -> Value {
        let src = struct_source(l.name);
        let names: Vec<&str> = src.iter().map(|f| f.name.as_str()).collect();
        let laid: Vec<&str> = l.fields.iter().map(|f| f.name).collect();
        assert_eq!(
            names, laid,
            "{}: the layout table must list every field of the source, in order",
            l.name
        );
        let _ = writeln!(md, "{level} `{}`\n", l.name);
        if let Some(tn) = l.type_name {
            let _ = writeln!(
                md,
                "Type name `{tn}`, {} bytes, alignment {}.\n",
                l.size, l.align
            );
        } else {
            let _ = writeln!(md, "{} bytes, alignment {}.\n", l.size, l.align);
        }
        md.push_str("| offset | size | field | type | meaning |\n|---:|---:|---|---|---|\n");
        let mut fields_json = Vec::new();
        let mut at = 0;
        for (f, s) in l.fields.iter().zip(&src) {
            assert!(f.offset >= at, "{}.{} overlaps", l.name, f.name);
            if f.offset > at {
                let _ = writeln!(md, "| {at} | {} | (padding) | | zero |", f.offset - at);
                fields_json.push(json!({"name": format!("(padding@{at})"), "offset": at, "size": f.offset - at, "type": {"kind": "padding"}, "doc": "zero"}));
            }
            let mut doc = s.doc.clone();
            if let Some(e) = enum_of.get(&(l.name, f.name)) {
                doc = format!("{doc} Tags: [`{e}`](#{}).", e.to_lowercase());
            }
            let _ = writeln!(
                md,
                "| {} | {} | `{}` | `{}` | {} |",
                f.offset, f.size, f.name, s.ty, doc
            );
            let mut ty = type_json(&s.ty, f.size, &structs);
            if let Some(e) = enum_of.get(&(l.name, f.name)) {
                ty["enum"] = json!(e);
            }
            fields_json.push(json!({"name": f.name, "offset": f.offset, "size": f.size, "type": ty, "doc": s.doc}));
            at = f.offset + f.size;
        }
        if at < l.size {
            let _ = writeln!(md, "| {at} | {} | (padding) | | zero |", l.size - at);
            fields_json.push(json!({"name": format!("(padding@{at})"), "offset": at, "size": l.size - at, "type": {"kind": "padding"}, "doc": "zero"}));
        }
        md.push('\n');
        json!({"name": l.name, "type_name": l.type_name, "size": l.size, "align": l.align, "fields": fields_json})
    };
    md.push_str("## Messages\n\n");
    for l in layouts.iter().filter(|l| l.type_name.is_some()) {
        messages.push(render_struct(&mut md, l, "###"));
    }
    md.push_str("## Nested structs\n\n");
    let mut nested = Vec::new();
    for l in layouts.iter().filter(|l| l.type_name.is_none()) {
        nested.push(render_struct(&mut md, l, "###"));
    }
    md.push_str("## Enum tags\n\n");
    let mut enums = Vec::new();
    for e in ENUMS {
        let (doc, tags) = enum_source(e);
        let _ = writeln!(
            md,
            "### {e}\n\n{doc}\n\n| tag | name | meaning |\n|---:|---|---|"
        );
        for t in &tags {
            let _ = writeln!(md, "| {} | `{}` | {} |", t.tag, t.name, t.doc);
        }
        md.push('\n');
        enums.push(json!({"name": e, "doc": doc, "tags": tags.iter().map(|t| json!({"tag": t.tag, "name": t.name, "doc": t.doc})).collect::<Vec<_>>()}));
    }
    md.push_str("### ClockMode\n\n`TaskBrief.clock`: how HAL time relates to the wall clock; every process of a run follows the brief's.\n\n| tag | name |\n|---:|---|\n");
    for c in ClockMode::ALL {
        let _ = writeln!(md, "| {} | `{}` |", c.tag(), c.name());
    }
    md.push('\n');
    enums.push(json!({"name": "ClockMode", "doc": "TaskBrief.clock", "tags": ClockMode::ALL.iter().map(|c| json!({"tag": c.tag(), "name": c.name(), "doc": ""})).collect::<Vec<_>>()}));
    md.push_str("## Flags\n\n");
    let mut flags_json = Vec::new();
    for (field, doc, bits) in flag_sets() {
        let _ = writeln!(md, "`{field}`: {doc}.\n\n| bit | name |\n|---:|---|");
        for (name, v) in &bits {
            let _ = writeln!(md, "| 0x{v:02x} | `{name}` |");
        }
        md.push('\n');
        flags_json.push(json!({"field": field, "doc": doc, "bits": bits.iter().map(|(n, v)| json!({"name": n, "value": v})).collect::<Vec<_>>()}));
    }
    md.push_str("## Ids, sentinels and the catalog\n\n");
    let _ = writeln!(
        md,
        "| id | type | range | none |\n|---|---|---|---|\n| robot | `u8` | `0..TaskBrief.robots` | {} |\n| object | `u16` | `0..TaskBrief.objects` | {} |\n| room | `u8` | `0..TaskBrief.rooms.len` | {} |\n| class | `u16` | index into the class table below | {} |\n",
        RobotId::NONE.0,
        ObjectId::NONE.0,
        RoomId::NONE.0,
        ClassId::NONE.0
    );
    md.push_str("The `none` value (the type's maximum) means \"no such thing\": an empty hand, a robot in a doorway (`room`), an action without a target.\n\n");
    md.push_str("Class ids (append-only: an id means the same in every process and every release):\n\n| id | class | roles |\n|---:|---|---|\n");
    let mut classes_json = Vec::new();
    for (i, c) in CLASSES.iter().enumerate() {
        let mut r = Vec::new();
        for (bit, name) in [
            (catalog::role::FOOD, "food"),
            (catalog::role::STUFF, "stuff"),
            (catalog::role::HOUSEHOLD, "household"),
            (catalog::role::CARRY, "carry-container"),
            (catalog::role::CLOSED, "closed container"),
            (catalog::role::FURNITURE, "furniture"),
        ] {
            if c.has(bit) {
                r.push(name);
            }
        }
        let _ = writeln!(md, "| {i} | `{}` | {} |", c.name, r.join(", "));
        classes_json.push(json!({"id": i, "name": c.name, "roles": r}));
    }
    md.push_str("\nRoom kinds (`RoomInfo.kind`):\n\n| tag | kind |\n|---:|---|\n");
    for k in RoomKind::ALL {
        let _ = writeln!(md, "| {} | `{}` |", k as u8, k.name());
    }
    md.push_str("\n## Constants\n\n| name | value | meaning |\n|---|---|---|\n");
    let consts = constants();
    for (n, v, d) in &consts {
        let _ = writeln!(md, "| `{n}` | {v} | {d} |");
    }
    md.push_str("\n## Services\n\n");
    let _ = writeln!(
        md,
        "A run has an id (`[a-z0-9-]`, e.g. `transport00-1a2b-3c4d`). Every service of the run is named `elhplan/<run-id>/<name>` (`{{robot}}` is `robot<N>`, `N` = 0-based robot id) and lives under the iceoryx2 configuration prefix `elh_<run-id with - as _>_`, so parallel runs never meet (`elh_<run-id>.<domain>_` in a named bus domain, `ELHPLAN_BUS_DOMAIN`: one host of a run that spans hosts). The column *hosts* says what the relays (`elhplan-zenoh`) do with each service when a run spans hosts; see [Across hosts](#across-hosts). The limits are what iceoryx2 is configured with; a port that opens a service with other settings is refused. Topology of this build: {} observers, {} relays, {} operator tools per service; at most {} nodes per run.\n",
        TOPOLOGY.observers,
        TOPOLOGY.relays,
        TOPOLOGY.operators,
        TOPOLOGY.nodes()
    );
    md.push_str("| name | kind | payload | history | buffer | observer buffer | overflow | writers (max) | readers (max) | hosts | purpose |\n|---|---|---|---:|---:|---:|---|---|---|---|---|\n");
    let mut services_json = Vec::new();
    for s in SERVICES {
        let (kind, payload, qos) = match s.pattern {
            Pattern::PubSub { message, qos } => ("publish-subscribe", message, Some(qos)),
            Pattern::Event => ("event", "-", None),
        };
        let w = roles(s.writers);
        let r = roles(s.readers);
        let (hist, buf, over) = match qos {
            Some(q) => (
                q.history.to_string(),
                q.buffer.to_string(),
                if q.safe_overflow {
                    "overwrite oldest"
                } else {
                    "publisher retries"
                }
                .to_string(),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| `{}` | {kind} | {} | {hist} | {buf} | {} | {over} | {} ({}) | {} ({}) | {} | {} |",
            s.name,
            if payload == "-" {
                "-".to_string()
            } else {
                format!("`{payload}`")
            },
            qos.map_or("-".to_string(), |q| s.reader_max_buffer(q).to_string()),
            w.join(", "),
            s.max_writers(),
            r.join(", "),
            s.max_readers(),
            s.span.as_str(),
            s.doc
        );
        services_json.push(json!({
            "name": s.name, "per_robot": s.per_robot, "kind": kind,
            "payload": if payload == "-" { Value::Null } else { json!(payload) },
            "history": qos.map(|q| q.history), "buffer": qos.map(|q| q.buffer),
            "observer_buffer": qos.map(|q| s.reader_max_buffer(q)),
            "safe_overflow": qos.map(|q| q.safe_overflow),
            "writers": w, "readers": r, "max_writers": s.max_writers(), "max_readers": s.max_readers(),
            "max_nodes": s.max_nodes(), "hosts": s.span.as_str(), "doc": s.doc,
        }));
    }
    md.push_str("\n## Protocol\n\n");
    md.push_str(PROTOCOL.trim_start_matches("# Protocol\n").trim_start());
    if !md.ends_with('\n') {
        md.push('\n');
    }
    let doc = json!({
        "generated_by": "shared-types/tests/wire_contract.rs",
        "schema_version": SCHEMA_VERSION,
        "byte_order": "little",
        "service_name": "elhplan/{run}/{name}",
        "config_prefix": "elh_{run_underscored}_",
        "topology": {"observers": TOPOLOGY.observers, "relays": TOPOLOGY.relays, "operators": TOPOLOGY.operators, "nodes": TOPOLOGY.nodes()},
        "messages": messages,
        "structs": nested,
        "enums": enums,
        "flags": flags_json,
        "ids": {"robot": {"type": "u8", "none": RobotId::NONE.0}, "object": {"type": "u16", "none": ObjectId::NONE.0}, "room": {"type": "u8", "none": RoomId::NONE.0}, "class": {"type": "u16", "none": ClassId::NONE.0}},
        "classes": classes_json,
        "room_kinds": RoomKind::ALL.iter().map(|k| json!({"tag": *k as u8, "name": k.name()})).collect::<Vec<_>>(),
        "constants": consts.iter().map(|(n, v, d)| json!({"name": n, "value": v.parse::<f64>().ok(), "doc": d})).collect::<Vec<_>>(),
        "services": services_json,
    });
    Rendered {
        markdown: md,
        json: serde_json::to_string_pretty(&doc).expect("json renders") + "\n",
    }
}

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn wire_md_and_json_match_the_code() {
    let r = render();
    let root = repo_root();
    let files = [("WIRE.md", &r.markdown), ("wire.json", &r.json)];
    if std::env::var_os("ELHPLAN_BLESS").is_some() {
        for (name, text) in files {
            std::fs::write(root.join(name), text).expect("write the wire contract");
        }
        return;
    }
    for (name, text) in files {
        let committed = std::fs::read_to_string(root.join(name)).unwrap_or_default();
        assert!(
            committed == *text,
            "{name} differs from what the code says; if the change is intended, run \
             `ELHPLAN_BLESS=1 cargo test -p shared-types --test wire_contract` and commit it"
        );
    }
}

/// Padding the compiler inserts that has no `_pad` field in the source.
/// Such gaps are legal (WIRE.md lists them as `(padding)` rows) but must be
/// deliberate: a new one fails this list, so a field change that shifts a
/// layout is noticed here as well as in the drift test.
const IMPLICIT_PADDING: &[&str] = &[
    // MotorCommand ends with a SkillRequest; the 8-aligned struct rounds up
    "MotorCommand@60",
    // AgentReport's sightings list is 8-aligned (its u64 length)
    "AgentReport@76",
];

#[test]
fn implicit_padding_is_only_where_listed() {
    let mut implicit = Vec::new();
    for l in layouts() {
        let mut at = 0;
        for f in &l.fields {
            if f.offset > at {
                implicit.push(format!("{}@{at}", l.name));
            }
            at = f.offset + f.size;
        }
        if at < l.size {
            implicit.push(format!("{}@{at}", l.name));
        }
    }
    assert_eq!(
        implicit, IMPLICIT_PADDING,
        "implicit padding changed: add an explicit `_pad` field or list it"
    );
}

#[test]
fn every_tag_field_names_a_known_enum() {
    for (s, f, e) in ENUM_FIELDS {
        assert!(ENUMS.contains(e), "{e}");
        assert!(struct_source(s).iter().any(|x| x.name == *f), "{s}.{f}");
        let (_, tags) = enum_source(e);
        for (i, t) in tags.iter().enumerate() {
            assert_eq!(t.tag as usize, i, "{e}: tags are dense from 0");
        }
    }
}
