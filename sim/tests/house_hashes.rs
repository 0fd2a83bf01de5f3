//! Frozen houses: every task of every built-in suite, built with every team
//! size from 1 to `MAX_ROBOTS`, hashes to the value committed in
//! `house_hashes.txt` (or fails on `robots` exactly where it failed when the
//! list was recorded; such a team may build later, any other change is a
//! regression). Refactors of the generator must keep this test green.
//!
//! Re-record (only for an intended change of the generated houses):
//! `UPDATE_HOUSE_HASHES=1 cargo test -p sim --test house_hashes`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use shared_types::MAX_ROBOTS;
use shared_types::task::{Suite, TaskSpec};
use sim::house::{self, House, ObjKind, Start};
use sim::suite::suite_tasks;
use sim::{TaskError, grid::Rect};
use std::path::PathBuf;

/// 64-bit FNV-1a: stable across Rust versions and platforms, unlike `DefaultHasher`.
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_bits().to_le_bytes());
    }
    fn rect(&mut self, r: &Rect) {
        for v in [r.min.x, r.min.y, r.max.x, r.max.y] {
            self.f32(v);
        }
    }
}

fn hash_house(h: &House) -> u64 {
    let mut f = Fnv::new();
    f.bytes(h.name.as_bytes());
    f.u64(match h.suite {
        Suite::Transport => 1,
        Suite::Household => 2,
    });
    f.u64(h.seed);
    f.u64(h.family as u64);
    f.u64(h.horizon as u64);
    f.rect(&h.bounds);
    f.u64(h.rooms.len() as u64);
    for r in &h.rooms {
        f.u64(r.kind as u64);
        f.rect(&r.rect);
    }
    f.u64(h.doors.len() as u64);
    for d in &h.doors {
        f.bytes(&d.rooms);
        f.u64(d.axis as u64);
        f.f32(d.centre.x);
        f.f32(d.centre.y);
    }
    f.u64(h.walls.len() as u64);
    for w in &h.walls {
        f.rect(w);
    }
    f.u64(h.objects.len() as u64);
    for o in &h.objects {
        f.u64(o.id as u64);
        f.u64(o.class.0 as u64);
        f.u64(match o.kind {
            ObjKind::Furniture => 1,
            ObjKind::Closed => 2,
            ObjKind::Carry => 3,
            ObjKind::Target => 4,
        });
        f.u64(o.room as u64);
        for v in [o.half.x, o.half.y, o.half.z, o.pos.x, o.pos.y, o.pos.z] {
            f.f32(v);
        }
        let (tag, of) = match o.start {
            Start::Fixed => (1, 0),
            Start::Floor => (2, 0),
            Start::On(s) => (3, s),
            Start::InClosed(c) => (4, c),
        };
        f.u64(tag);
        f.u64(of as u64);
    }
    f.u64(h.goals.len() as u64);
    for g in &h.goals {
        f.u64(g.relation.tag() as u64);
        f.u64(g.class.0 as u64);
        f.u64(g.count as u64);
        f.u64(g.location as u64);
    }
    f.u64(h.robot_starts.len() as u64);
    for s in &h.robot_starts {
        f.f32(s.x);
        f.f32(s.y);
    }
    // The generator's grid: what reachability and the scripted driver see.
    f.u64(h.grid.len() as u64);
    if !h.grid.is_empty() {
        let p = h.grid.point(0);
        f.f32(p.x);
        f.f32(p.y);
    }
    let mut word = 0u64;
    for c in 0..h.grid.len() {
        word = word << 1 | h.grid.is_free(c) as u64;
        if c % 64 == 63 {
            f.u64(word);
            word = 0;
        }
    }
    f.u64(word);
    f.0
}

fn all_tasks() -> Vec<TaskSpec> {
    let mut v = suite_tasks(Suite::Transport);
    v.extend(suite_tasks(Suite::Household));
    v
}

/// One line per (task, team size): `name robots hash` or `name robots robots-error`.
fn current_lines() -> Vec<String> {
    let mut lines = Vec::new();
    for spec in all_tasks() {
        for robots in 1..=MAX_ROBOTS as u8 {
            let mut s = spec.clone();
            s.robots = robots;
            let v = match house::build(&s) {
                Ok(h) => format!("{:016x}", hash_house(&h)),
                Err(TaskError::TooMany { field, .. }) if field == "robots" => {
                    "robots-error".to_string()
                }
                Err(e) => panic!("{} with {robots} robots: {e}", spec.name),
            };
            lines.push(format!("{} {robots} {v}", spec.name));
        }
    }
    lines
}

fn list_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/house_hashes.txt")
}

#[test]
fn every_suite_house_hashes_as_recorded() {
    let now = current_lines();
    if std::env::var_os("UPDATE_HOUSE_HASHES").is_some() {
        std::fs::write(list_path(), now.join("\n") + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(list_path()).unwrap();
    let recorded: Vec<&str> = text.lines().collect();
    assert_eq!(recorded.len(), now.len(), "task list changed; re-record");
    let mut changed = Vec::new();
    for (old, new) in recorded.iter().zip(&now) {
        // A team that did not fit may fit now; everything else must be identical.
        if old != new && !old.ends_with(" robots-error") {
            changed.push(format!("recorded `{old}`, now `{new}`"));
        }
    }
    assert!(
        changed.is_empty(),
        "houses changed:\n{}",
        changed.join("\n")
    );
}
