//! Wire fuzzing: every message type, decoded from mutated and random bytes,
//! then validated. Nothing may panic, and whatever `validate()` accepts must
//! keep its promise: typed accessors succeed, every float is finite, and the
//! message re-encodes to itself.
//!
//! CI runs a short pass (`ELHPLAN_FUZZ_CASES`, default 20 000 per message);
//! `cargo test -p shared-types --release --test fuzz_wire -- --ignored` runs
//! the million-case pass. A failure prints the seed and case to replay with
//! `ELHPLAN_FUZZ_SEED`.

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use shared_types::{
    ActionCommand, AgentReport, EpisodeStatus, Header, Limits, MotionMode, MotorCommand,
    OperatorStop, SensorFrame, TaskBrief, Validate, catalog, physical,
};

/// Largest encoded message (a full `TaskBrief`) plus room to grow.
const BUF: usize = 16 * 1024;

/// Per-message checks that `validate() == Ok` promises a receiver.
trait Promise: Serialize + DeserializeOwned + Validate + std::fmt::Debug {
    const NAME: &'static str;
    /// The typed accessors a receiver calls after validating.
    fn accessors_hold(&self) -> Result<(), String>;
}

impl Promise for SensorFrame {
    const NAME: &'static str = "SensorFrame";
    fn accessors_hold(&self) -> Result<(), String> {
        self.skill_result().map(|_| ()).map_err(|e| e.to_string())
    }
}
impl Promise for MotorCommand {
    const NAME: &'static str = "MotorCommand";
    fn accessors_hold(&self) -> Result<(), String> {
        let mode = self.mode().map_err(|e| e.to_string())?;
        self.skill_kind().map_err(|e| e.to_string())?;
        let speed = self.vx.hypot(self.vy);
        if mode == MotionMode::Velocity && speed > physical::ROBOT_SPEED_MPS * 1.02 {
            return Err(format!("accepted {speed} m/s"));
        }
        Ok(())
    }
}
impl Promise for ActionCommand {
    const NAME: &'static str = "ActionCommand";
    fn accessors_hold(&self) -> Result<(), String> {
        self.action().map(|_| ()).map_err(|e| e.to_string())
    }
}
impl Promise for AgentReport {
    const NAME: &'static str = "AgentReport";
    fn accessors_hold(&self) -> Result<(), String> {
        self.status().map_err(|e| e.to_string())?;
        self.reason().map(|_| ()).map_err(|e| e.to_string())
    }
}
impl Promise for EpisodeStatus {
    const NAME: &'static str = "EpisodeStatus";
    fn accessors_hold(&self) -> Result<(), String> {
        if self.satisfied > self.total {
            return Err("satisfied > total".into());
        }
        Ok(())
    }
}
impl Promise for OperatorStop {
    const NAME: &'static str = "OperatorStop";
    fn accessors_hold(&self) -> Result<(), String> {
        let _ = self.is_engaged();
        let _ = self.reason();
        Ok(())
    }
}
impl Promise for TaskBrief {
    const NAME: &'static str = "TaskBrief";
    fn accessors_hold(&self) -> Result<(), String> {
        self.clock().map_err(|e| e.to_string())?;
        self.suite().map_err(|e| e.to_string())?;
        for g in self.goals.iter() {
            g.relation().map_err(|e| e.to_string())?;
        }
        let l = self.limits();
        if l.robots as usize > shared_types::MAX_ROBOTS
            || l.rooms as usize > shared_types::MAX_ROOMS
        {
            return Err(format!("limits beyond capacity: {l:?}"));
        }
        Ok(())
    }
}

/// `serde_json` writes a non-finite float as `null`; messages hold no
/// optional fields, so a `null` anywhere is a NaN or infinity let through.
fn no_nulls(v: &Value, path: &mut String) -> Result<(), String> {
    match v {
        Value::Null => Err(format!("non-finite float at {path}")),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                let n = path.len();
                path.push_str(&format!("[{i}]"));
                no_nulls(x, path)?;
                path.truncate(n);
            }
            Ok(())
        }
        Value::Object(o) => {
            for (k, x) in o {
                let n = path.len();
                path.push('.');
                path.push_str(k);
                no_nulls(x, path)?;
                path.truncate(n);
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

fn from_json<T: DeserializeOwned>(v: Value) -> T {
    serde_json::from_value(v).expect("seed message is well-formed")
}

fn header() -> Value {
    serde_json::to_value(Header::new(3, 1, 42)).expect("header")
}

fn seen(id: u16, class: u16, room: u8) -> Value {
    json!({"id": id, "class": class, "room": room, "state": 0, "on": u16::MAX, "inside": u16::MAX,
           "x": 1.5, "y": 2.0, "z": 0.4, "_pad": 0})
}

/// Valid seeds of each message (their JSON is patched from the defaults so
/// new fields keep their default values).
fn seeds<T: Promise + Default>() -> Vec<T> {
    let mut v = serde_json::to_value(T::default()).expect("default encodes");
    v["header"] = header();
    let name = T::NAME;
    let mut out: Vec<T> = Vec::new();
    match name {
        "SensorFrame" | "AgentReport" => {
            let list = if name == "SensorFrame" {
                "visible"
            } else {
                "sightings"
            };
            v["robot"] = json!(1);
            v["room"] = json!(2);
            v["held"] = json!([3, u16::MAX]);
            v["carried"] = json!([u16::MAX, u16::MAX, u16::MAX]);
            if name == "AgentReport" {
                v["explored_room"] = json!(u8::MAX);
            }
            let items: Vec<Value> = (0..5).map(|i| seen(4 + i, 3, 2)).collect();
            if let Some(o) = v.as_object_mut() {
                fill_seen_fields(o, list, items);
            }
        }
        "MotorCommand" => {
            v["robot"] = json!(1);
            v["mode"] = json!(1);
            v["vx"] = json!(physical::ROBOT_SPEED_MPS * 0.5);
        }
        "ActionCommand" => {
            let cmd = ActionCommand::new(
                Header::new(3, 1, 42),
                1,
                7,
                2,
                &shared_types::Action::Grab {
                    object: shared_types::ObjectId(4),
                    class: shared_types::ClassId(3),
                },
            );
            out.push(from_json(serde_json::to_value(cmd).expect("encodes")));
        }
        "EpisodeStatus" => {
            v["total"] = json!(5);
            v["satisfied"] = json!(2);
            v["robots"] = json!(2);
            v["horizon"] = json!(3000);
            v["finished_tick"] = json!(u32::MAX);
        }
        "OperatorStop" => {
            let s = OperatorStop::new(Header::new(3, 1, 42), true, "fuzz");
            out.push(from_json(serde_json::to_value(s).expect("encodes")));
        }
        "TaskBrief" => {
            v["robots"] = json!(2);
            v["objects"] = json!(60);
            v["horizon"] = json!(3000);
            v["rooms"] = json!([
                {"id": 0, "kind": 0, "_pad": 0, "min_x": 0.0, "min_y": 0.0, "max_x": 5.0, "max_y": 5.0},
                {"id": 1, "kind": 1, "_pad": 0, "min_x": 5.0, "min_y": 0.0, "max_x": 10.0, "max_y": 5.0}
            ]);
            let bed = catalog::class_id("bed").map_or(0, |c| c.0);
            let apple = catalog::class_id("apple").map_or(0, |c| c.0);
            v["furniture"] = json!([
                {"id": 0, "class": bed, "room": 1, "_pad": [0, 0, 0],
                 "min_x": 6.0, "min_y": 1.0, "max_x": 7.0, "max_y": 2.0, "top_z": 0.5}
            ]);
            v["goals"] =
                json!([{"relation": 0, "_pad": 0, "class": apple, "count": 2, "location": 0}]);
        }
        _ => {}
    }
    if out.is_empty() {
        // A seed that does not decode means the fixture drifted from the
        // message: say so instead of fuzzing defaults only.
        match serde_json::from_value::<T>(v.clone()) {
            Ok(m) => out.push(m),
            Err(e) => panic!("{name} seed does not decode ({e}): {v}"),
        }
    }
    out.push(T::default());
    out
}

/// Sets a list of sightings, taking each element's field set from the
/// message's own `SeenObject` so the fixture follows the struct.
fn fill_seen_fields(o: &mut serde_json::Map<String, Value>, list: &str, items: Vec<Value>) {
    let template = serde_json::to_value(shared_types::SeenObject::default()).expect("encodes");
    let fixed: Vec<Value> = items
        .into_iter()
        .map(|it| {
            let mut t = template.clone();
            if let (Some(t), Some(it)) = (t.as_object_mut(), it.as_object()) {
                for (k, val) in it {
                    if t.contains_key(k) {
                        t.insert(k.clone(), val.clone());
                    }
                }
            }
            t
        })
        .collect();
    o.insert(list.into(), Value::Array(fixed));
}

/// Values that break naive code: sentinels, extremes, NaN and infinities.
const F32S: [f32; 9] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    -0.0,
    1e30,
    -1e30,
    f32::MIN_POSITIVE,
    0.51,
    1.0,
];
const BYTES: [u8; 6] = [0, 1, 0x7f, 0x80, 0xfe, 0xff];

/// One mutated byte string from a seed's encoding.
fn mutate(rng: &mut fastrand::Rng, seed: &[u8], out: &mut Vec<u8>) {
    out.clear();
    match rng.u8(0..8) {
        // pure noise
        0 => {
            let n = rng.usize(0..seed.len() + 16);
            out.extend((0..n).map(|_| rng.u8(..)));
            return;
        }
        // truncated
        1 => {
            out.extend_from_slice(&seed[..rng.usize(0..=seed.len())]);
            return;
        }
        _ => out.extend_from_slice(seed),
    }
    if out.is_empty() {
        out.push(rng.u8(..));
    }
    for _ in 0..rng.usize(1..5) {
        let at = rng.usize(0..out.len());
        match rng.u8(0..6) {
            0 => out[at] ^= 1 << rng.u8(0..8),
            1 => out[at] = BYTES[rng.usize(0..BYTES.len())],
            2 => out[at] = rng.u8(..),
            3 if at + 4 <= out.len() => {
                let f = F32S[rng.usize(0..F32S.len())];
                out[at..at + 4].copy_from_slice(&f.to_le_bytes());
            }
            4 => out.insert(at, rng.u8(..)),
            _ => {
                out.remove(at);
                if out.is_empty() {
                    out.push(0);
                }
            }
        }
    }
}

#[derive(Default, Debug)]
struct Tally {
    decoded: u64,
    accepted: u64,
}

fn fuzz<T: Promise + Default>(cases: u64, seed: u64) -> Tally {
    let limits = [
        Limits::MAX,
        Limits {
            robots: 2,
            objects: 60,
            rooms: 2,
        },
    ];
    let encoded: Vec<Vec<u8>> = seeds::<T>()
        .iter()
        .map(|m| {
            let mut buf = vec![0u8; BUF];
            let n = postcard::to_slice(m, &mut buf).expect("seed encodes").len();
            buf.truncate(n);
            buf
        })
        .collect();
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut bytes = Vec::with_capacity(BUF);
    let mut again = vec![0u8; BUF];
    let mut tally = Tally::default();
    for case in 0..cases {
        let base = &encoded[rng.usize(0..encoded.len())];
        mutate(&mut rng, base, &mut bytes);
        let Ok(msg) = postcard::from_bytes::<T>(&bytes) else {
            continue;
        };
        tally.decoded += 1;
        for l in &limits {
            if msg.validate(l).is_err() {
                continue;
            }
            tally.accepted += 1;
            let fail = |why: String| -> ! {
                panic!(
                    "{}: case {case} (seed {seed}) validated but {why}\nbytes {bytes:02x?}\n{msg:?}",
                    T::NAME
                )
            };
            if let Err(why) = msg.accessors_hold() {
                fail(why);
            }
            let json = match serde_json::to_value(&msg) {
                Ok(v) => v,
                Err(e) => fail(format!("does not serialise: {e}")),
            };
            if let Err(why) = no_nulls(&json, &mut String::new()) {
                fail(why);
            }
            match postcard::to_slice(&msg, &mut again) {
                Ok(re) => match postcard::from_bytes::<T>(re) {
                    Ok(back) if serde_json::to_value(&back).ok().as_ref() == Some(&json) => {}
                    Ok(_) => fail("re-encodes to a different message".into()),
                    Err(e) => fail(format!("its own encoding does not decode: {e}")),
                },
                Err(e) => fail(format!("does not re-encode: {e}")),
            }
        }
    }
    tally
}

fn cases(default: u64) -> u64 {
    std::env::var("ELHPLAN_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn seed() -> u64 {
    std::env::var("ELHPLAN_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_e1f9)
}

fn run_all(n: u64) {
    let s = seed();
    let results = [
        ("SensorFrame", fuzz::<SensorFrame>(n, s)),
        ("MotorCommand", fuzz::<MotorCommand>(n, s + 1)),
        ("ActionCommand", fuzz::<ActionCommand>(n, s + 2)),
        ("AgentReport", fuzz::<AgentReport>(n, s + 3)),
        ("EpisodeStatus", fuzz::<EpisodeStatus>(n, s + 4)),
        ("OperatorStop", fuzz::<OperatorStop>(n, s + 5)),
        ("TaskBrief", fuzz::<TaskBrief>(n, s + 6)),
    ];
    for (name, t) in &results {
        println!(
            "{name}: {n} cases, {} decoded, {} accepted (over two limit sets)",
            t.decoded, t.accepted
        );
        // A fuzzer that never reaches validation, or never gets a message
        // past it, tests nothing: both sides must be exercised.
        assert!(
            t.decoded > n / 50,
            "{name}: only {} cases decoded",
            t.decoded
        );
        assert!(t.accepted > 0, "{name}: no mutated case was ever accepted");
    }
}

#[test]
fn wire_fuzz_short() {
    run_all(cases(20_000));
}

#[test]
#[ignore = "long: a million cases per message; run in release"]
fn wire_fuzz_million() {
    run_all(cases(1_000_000));
}
