//! Building ŝ_t from the `TaskBrief` and merging `AgentReport`s into it,
//! plus the small geometric queries every other module needs.

use super::state::*;
use shared_types::catalog::{self, RoomKind, role};
use shared_types::physical::REACH_M;
use shared_types::{
    ActionStatus, AgentReport, FailReason, NameTable, ObjectId, Relation, RobotId, RoomId,
    SuiteKind, TaskBrief, report_flags, seen_flags,
};
use std::sync::Arc;
use thiserror::Error;

/// Observations kept per robot.
pub const HISTORY_CAP: usize = 16;

/// Why a brief or report could not be merged.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum StateError {
    /// The report names a robot outside the team.
    #[error("unknown robot {0}")]
    UnknownRobot(u8),
    /// A tag in the brief or report is out of range.
    #[error("bad field `{0}`")]
    BadField(&'static str),
}

/// What a merged report changed, so the planner knows whether to re-validate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReportDelta {
    /// New or changed sightings were merged.
    pub sightings: bool,
    /// The robot's holdings changed.
    pub holdings: bool,
    /// A room became explored.
    pub explored: Option<RoomId>,
}

impl ReportDelta {
    /// Anything that can make a planned action infeasible changed.
    pub fn changed(&self) -> bool {
        self.sightings || self.holdings || self.explored.is_some()
    }
}

fn obj(raw: u16) -> Option<ObjectId> {
    ObjectId(raw).get()
}

fn dist_to_rect(x: f32, y: f32, b: [f32; 4]) -> f32 {
    let dx = (b[0] - x).max(0.0).max(x - b[2]);
    let dy = (b[1] - y).max(0.0).max(y - b[3]);
    (dx * dx + dy * dy).sqrt()
}

impl StateEstimate {
    /// Marks explored the rooms of a full state's `explored` mask (bit per
    /// room) that this coordinator asked for: reports lost before it cannot
    /// send the robot there again. Not for a periodic full state: it would
    /// undo a room the planner marked for searching again.
    pub fn apply_explored(&mut self, mask: u16) {
        for (i, room) in self.rooms.iter_mut().enumerate().take(16) {
            if mask & (1 << i) != 0 {
                room.explored = true;
            }
        }
    }

    /// ŝ_0: the floor plan, furniture and goal from the brief; nothing seen yet.
    pub fn from_brief(brief: &TaskBrief) -> Result<StateEstimate, StateError> {
        let mut s = StateEstimate {
            horizon: brief.horizon,
            transport: brief.suite().map_err(|_| StateError::BadField("suite"))?
                == SuiteKind::Transport,
            ..StateEstimate::default()
        };
        for r in brief.rooms.iter() {
            s.rooms.push(RoomBelief {
                id: RoomId(r.id),
                kind: RoomKind::from_tag(r.kind).ok_or(StateError::BadField("rooms.kind"))?,
                bounds: [r.min_x, r.min_y, r.max_x, r.max_y],
                explored: false,
            });
        }
        for f in brief.furniture.iter() {
            let class = shared_types::ClassId(f.class);
            let info = catalog::class(class).ok_or(StateError::BadField("furniture.class"))?;
            s.fixtures.insert(
                ObjectId(f.id),
                FixtureBelief {
                    id: ObjectId(f.id),
                    class,
                    room: RoomId(f.room),
                    bounds: [f.min_x, f.min_y, f.max_x, f.max_y],
                    is_container: info.has(role::CLOSED),
                    open: false,
                    checked: false,
                },
            );
        }
        for g in brief.goals.iter() {
            s.goals.push(GoalBelief {
                inside: g
                    .relation()
                    .map_err(|_| StateError::BadField("goals.relation"))?
                    == Relation::Inside,
                class: shared_types::ClassId(g.class),
                count: g.count,
                location: ObjectId(g.location),
                done: Vec::new(),
            });
        }
        s.robots = (0..brief.robots)
            .map(|i| RobotBelief {
                id: RobotId(i),
                ..RobotBelief::default()
            })
            .collect();
        s.history = vec![Vec::new(); brief.robots as usize];
        // A brief whose rooms make no grid still plans, on straight lines.
        s.travel = floorplan::DoorGraph::from_brief(brief).ok().map(Arc::new);
        Ok(s)
    }

    /// Merges one robot's report: pose, room, holdings, sightings, explored
    /// room; then re-estimates goal progress.
    pub fn apply_report(&mut self, report: &AgentReport) -> Result<ReportDelta, StateError> {
        let r = RobotId(report.robot);
        if r.index() >= self.robots.len() {
            return Err(StateError::UnknownRobot(report.robot));
        }
        let status = report
            .status()
            .map_err(|_| StateError::BadField("status"))?;
        let reason = report
            .reason()
            .map_err(|_| StateError::BadField("reason"))?;
        let mut delta = ReportDelta::default();
        self.tick = self.tick.max(report.header.tick);
        let room = RoomId(report.room)
            .get()
            .filter(|x| x.index() < self.rooms.len());
        let held: [Option<ObjectId>; 2] = [obj(report.held[0]), obj(report.held[1])];
        let carried: Vec<ObjectId> = report.carried.iter().filter_map(|&c| obj(c)).collect();
        {
            let rb = &mut self.robots[r.index()];
            rb.pose = report.pose;
            rb.room = room;
            rb.distance_m = report.distance_m;
            rb.reported = true;
            if rb.held != held || rb.carried != carried {
                delta.holdings = true;
            }
            rb.held = held;
            rb.carried = carried.clone();
        }
        let now_held: Vec<ObjectId> = held.iter().flatten().copied().chain(carried).collect();
        // Released objects: they lie where the robot stands, on a goal
        // location if one is within reach.
        let released: Vec<ObjectId> = self
            .objects
            .values()
            .filter(|o| o.held_by == Some(r) && !now_held.contains(&o.id))
            .map(|o| o.id)
            .collect();
        let (px, py) = (report.pose.x, report.pose.y);
        let near_goal = self
            .goals
            .iter()
            .filter_map(|g| self.fixtures.get(&g.location))
            .filter(|f| dist_to_rect(px, py, f.bounds) <= REACH_M + 0.5)
            .map(|f| (f.id, f.is_container))
            .next();
        for id in released {
            if let Some(o) = self.objects.get_mut(&id) {
                o.held_by = None;
                o.room = room;
                o.pos = [px, py, o.pos[2]];
                o.inside = near_goal.filter(|g| g.1).map(|g| g.0);
                o.on = near_goal.filter(|g| !g.1).map(|g| g.0);
                o.lost = false;
            }
        }
        for id in &now_held {
            if let Some(o) = self.objects.get_mut(id) {
                o.held_by = Some(r);
                o.room = None;
                o.inside = None;
                o.on = None;
                o.at_goal = false;
                o.lost = false;
                o.pos = [px, py, o.pos[2]];
            }
        }
        let mut seen = Vec::new();
        for s in report.sightings.iter() {
            let Some(id) = obj(s.id) else { continue };
            seen.push(id);
            delta.sightings = true;
            if let Some(f) = self.fixtures.get_mut(&id) {
                if f.is_container {
                    f.open = s.flags & seen_flags::OPEN != 0;
                    f.checked |= f.open;
                }
                continue;
            }
            let class = shared_types::ClassId(s.class);
            if catalog::class(class).is_none() {
                continue;
            }
            let inside = obj(s.inside);
            if let Some(c) = inside.and_then(|c| self.fixtures.get_mut(&c)) {
                // Contents are only visible in an open container.
                c.open = true;
                c.checked = true;
            }
            let held_by = if now_held.contains(&id) {
                Some(r)
            } else if s.flags & seen_flags::HELD_BY_OTHER != 0 {
                let prev = self.objects.get(&id).and_then(|o| o.held_by);
                Some(prev.filter(|p| *p != r).unwrap_or(RobotId::NONE))
            } else {
                None
            };
            let o = self.objects.entry(id).or_insert(ObjectBelief {
                id,
                class,
                room: None,
                pos: [0.0; 3],
                inside: None,
                on: None,
                held_by: None,
                at_goal: false,
                last_seen: 0,
                lost: false,
            });
            o.class = class;
            o.held_by = held_by;
            o.room = if held_by.is_some() {
                None
            } else {
                RoomId(s.room)
                    .get()
                    .filter(|x| x.index() < self.rooms.len())
            };
            o.pos = [s.x, s.y, s.z];
            o.inside = inside;
            o.on = obj(s.on);
            o.at_goal = s.flags & seen_flags::AT_GOAL != 0;
            o.last_seen = report.header.tick;
            o.lost = false;
        }
        if let Some(e) = RoomId(report.explored_room)
            .get()
            .filter(|x| x.index() < self.rooms.len())
        {
            if !self.rooms[e.index()].explored {
                delta.explored = Some(e);
            }
            self.rooms[e.index()].explored = true;
        }
        self.update_goals();
        let status_changed = report.flags & report_flags::STATUS != 0;
        let status_text = match status {
            _ if !status_changed => None,
            ActionStatus::Succeeded => Some("succeeded".to_string()),
            ActionStatus::Failed => Some(format!("failed: {}", fail_text(reason))),
            _ => None,
        };
        if delta.changed() || status_text.is_some() {
            let h = &mut self.history[r.index()];
            let obs = Observation {
                tick: report.header.tick,
                room,
                seen,
                explored: delta.explored,
                status: status_text,
            };
            h.push(obs);
            if h.len() > HISTORY_CAP {
                h.remove(0);
            }
        }
        Ok(delta)
    }

    /// Re-estimates each goal's `done` list and the `at_goal` flags.
    pub fn update_goals(&mut self) {
        let mut taken: Vec<ObjectId> = Vec::new();
        for g in &mut self.goals {
            g.done = self
                .objects
                .values()
                .filter(|o| {
                    o.class == g.class
                        && o.held_by.is_none()
                        && !o.lost
                        && !taken.contains(&o.id)
                        && if g.inside {
                            o.inside == Some(g.location)
                        } else {
                            o.on == Some(g.location) || o.inside == Some(g.location)
                        }
                })
                .map(|o| o.id)
                .take(g.count as usize)
                .collect();
            taken.extend(g.done.iter().copied());
        }
        for o in self.objects.values_mut() {
            if taken.contains(&o.id) {
                o.at_goal = true;
            }
        }
    }

    /// Names the parser may resolve now: rooms, furniture, and every seen object.
    pub fn name_table(&self) -> NameTable {
        NameTable {
            rooms: self.rooms.iter().map(|r| (r.id, r.kind)).collect(),
            objects: self
                .fixtures
                .values()
                .map(|f| (f.id, f.class))
                .chain(self.objects.values().map(|o| (o.id, o.class)))
                .collect(),
        }
    }

    /// Centre of a room.
    pub fn room_center(&self, room: RoomId) -> Option<(f32, f32)> {
        self.rooms.get(room.index()).map(|r| {
            (
                (r.bounds[0] + r.bounds[2]) / 2.0,
                (r.bounds[1] + r.bounds[3]) / 2.0,
            )
        })
    }

    /// Room containing a point.
    pub fn room_at(&self, x: f32, y: f32) -> Option<RoomId> {
        self.rooms
            .iter()
            .find(|r| x >= r.bounds[0] && x <= r.bounds[2] && y >= r.bounds[1] && y <= r.bounds[3])
            .map(|r| r.id)
    }

    /// Where a thing is believed to be: `(room, x, y)` for a fixture, a
    /// placed object, or a held object (its holder's position).
    pub fn locate(&self, id: ObjectId) -> Option<(Option<RoomId>, f32, f32)> {
        if let Some(f) = self.fixtures.get(&id) {
            return Some((
                Some(f.room),
                (f.bounds[0] + f.bounds[2]) / 2.0,
                (f.bounds[1] + f.bounds[3]) / 2.0,
            ));
        }
        let o = self.objects.get(&id)?;
        if o.lost {
            return None;
        }
        if let Some(h) = o.held_by.and_then(|h| self.robots.get(h.index())) {
            return Some((h.room, h.pose.x, h.pose.y));
        }
        Some((
            o.room.or_else(|| self.room_at(o.pos[0], o.pos[1])),
            o.pos[0],
            o.pos[1],
        ))
    }

    /// The object lies inside a closed container (so it cannot be grabbed yet).
    pub fn hidden_in(&self, id: ObjectId) -> Option<ObjectId> {
        let o = self.objects.get(&id)?;
        let c = o.inside?;
        self.fixtures
            .get(&c)
            .filter(|f| f.is_container && !f.open)
            .map(|f| f.id)
    }

    /// Goal indices whose class is `class` and that still need objects.
    pub fn open_goals_for(&self, class: shared_types::ClassId) -> Vec<usize> {
        self.goals
            .iter()
            .enumerate()
            .filter(|(_, g)| g.class == class && g.done.len() < g.count as usize)
            .map(|(i, _)| i)
            .collect()
    }

    /// Goal units satisfied / total.
    pub fn progress(&self) -> (usize, usize) {
        (
            self.goals.iter().map(|g| g.done.len()).sum(),
            self.goals.iter().map(|g| g.count as usize).sum(),
        )
    }

    /// Object ids a robot holds (hands and carried container contents).
    pub fn held_by_robot(&self, r: RobotId) -> Vec<ObjectId> {
        self.robots
            .get(r.index())
            .map(|rb| {
                rb.held
                    .iter()
                    .flatten()
                    .chain(rb.carried.iter())
                    .copied()
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Marks an object's position unknown (a robot went there and did not find it).
    pub fn mark_lost(&mut self, id: ObjectId) {
        if let Some(o) = self.objects.get_mut(&id)
            && o.held_by.is_none()
        {
            o.lost = true;
        }
        self.update_goals();
    }
}

/// Kebab-case text of a failure reason, for prompts and metrics.
pub fn fail_text(reason: FailReason) -> &'static str {
    match reason {
        FailReason::None => "none",
        FailReason::NotFound => "not-found",
        FailReason::HandsFull => "hands-full",
        FailReason::ContainerClosed => "container-closed",
        FailReason::Unreachable => "unreachable",
        FailReason::Stuck => "stuck",
        FailReason::Timeout => "timeout",
        FailReason::SkillRejected => "skill-rejected",
        FailReason::HeldByOther => "held-by-other",
        FailReason::NothingHeld => "nothing-held",
        FailReason::UnknownTarget => "unknown-target",
        FailReason::Preempted => "preempted",
        FailReason::ContainerFull => "container-full",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testkit::{self, Rep, seen};
    use shared_types::{FailReason, SuiteKind};

    #[test]
    fn an_explored_mask_marks_the_rooms_it_names() {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Household, 2, 2, 1)).unwrap();
        let mut r = Rep::new(0, 5, 0, 1.0, 1.0).0;
        r.flags |= report_flags::FULL;
        r.explored = 0b110;
        s.apply_report(&r).unwrap();
        assert!(
            s.rooms.iter().all(|x| !x.explored),
            "a report alone marks nothing: the shell decides (an asked full state)"
        );
        s.apply_explored(r.explored);
        let explored: Vec<bool> = s.rooms.iter().map(|x| x.explored).collect();
        assert_eq!(explored, [false, true, true]);
        s.apply_explored(1 << 15);
        assert_eq!(s.rooms.len(), 3, "a bit past the rooms names nothing");
    }

    #[test]
    fn brief_and_reports_build_the_estimate() {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Household, 2, 2, 1)).unwrap();
        assert!(!s.transport);
        assert_eq!(s.rooms.len(), 3);
        assert!(s.fixtures[&ObjectId(1)].is_container);
        assert!(!s.fixtures[&ObjectId(0)].is_container);
        assert_eq!(s.progress(), (0, 3));
        let mut inside = seen(11, "apple", 1, 7.5, 4.0);
        inside.inside = 1;
        let d = s
            .apply_report(
                &Rep::new(0, 5, 1, 7.0, 2.0)
                    .sees(&[seen(10, "apple", 1, 6.0, 1.0), inside])
                    .explored(1)
                    .status(0, ActionStatus::Succeeded, FailReason::None)
                    .0,
            )
            .unwrap();
        assert!(d.sightings && d.explored == Some(RoomId(1)));
        assert!(s.rooms[1].explored);
        assert!(
            s.fixtures[&ObjectId(1)].checked,
            "contents seen: container open"
        );
        assert_eq!(s.objects[&ObjectId(11)].inside, Some(ObjectId(1)));
        assert_eq!(s.robots[0].room, Some(RoomId(1)));
        assert_eq!(s.history[0].len(), 1);
        // Grab: the apple moves with the robot.
        s.apply_report(&Rep::new(0, 6, 1, 8.0, 2.0).held(Some(10), None).0)
            .unwrap();
        assert_eq!(s.objects[&ObjectId(10)].held_by, Some(RobotId(0)));
        assert_eq!(s.locate(ObjectId(10)).map(|l| l.1), Some(8.0));
        // Released next to the bed: counts for the goal.
        s.apply_report(&Rep::new(0, 9, 2, 12.5, 1.5).0).unwrap();
        assert_eq!(s.objects[&ObjectId(10)].on, Some(ObjectId(0)));
        assert_eq!(s.goals[0].done, vec![ObjectId(10)]);
        assert!(s.objects[&ObjectId(10)].at_goal);
        // A sighting on the bed from another robot counts too.
        let mut on_bed = seen(20, "pen", 2, 12.0, 2.0);
        on_bed.on = 0;
        s.apply_report(&Rep::new(1, 9, 2, 11.0, 2.0).sees(&[on_bed]).0)
            .unwrap();
        assert_eq!(s.progress(), (2, 3));
        let names = s.name_table();
        assert_eq!(names.rooms.len(), 3);
        assert_eq!(names.objects.len(), 3 + 3);
        assert_eq!(
            s.apply_report(&Rep::new(9, 0, 0, 0.0, 0.0).0),
            Err(StateError::UnknownRobot(9))
        );
        for t in 0..40 {
            let r = Rep::new(1, 10 + t, 2, 11.0, 2.0).sees(&[seen(21, "pen", 2, 11.0, 2.0)]);
            s.apply_report(&r.0).unwrap();
        }
        assert_eq!(s.history[1].len(), HISTORY_CAP);
    }
}
