//! ŝ_t: what the team believes about the house, merged from every robot's
//! reports. Built from the `TaskBrief` (map, goal) and updated by reports;
//! never from ground truth.

use floorplan::DoorGraph;
use serde::{Deserialize, Serialize};
use shared_types::catalog::RoomKind;
use shared_types::physical::{FRAME_DT_S, ROBOT_SPEED_MPS};
use shared_types::{Action, ClassId, ObjectId, Pose, RobotId, RoomId};
use std::collections::BTreeMap;
use std::sync::Arc;

/// One room of the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomBelief {
    /// Room id.
    pub id: RoomId,
    /// Kind (its name in actions).
    pub kind: RoomKind,
    /// Bounds `[min_x, min_y, max_x, max_y]`.
    pub bounds: [f32; 4],
    /// Some robot covered it with its sensors.
    pub explored: bool,
}

/// A static piece of furniture or closed container from the building map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FixtureBelief {
    /// Object id.
    pub id: ObjectId,
    /// Class.
    pub class: ClassId,
    /// Room.
    pub room: RoomId,
    /// Footprint `[min_x, min_y, max_x, max_y]`.
    pub bounds: [f32; 4],
    /// Closed container (fridge, cabinet...) rather than furniture.
    pub is_container: bool,
    /// Last seen open.
    pub open: bool,
    /// A robot opened it and looked inside.
    pub checked: bool,
}

/// A movable object (target or carry-container) some robot has seen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectBelief {
    /// Object id.
    pub id: ObjectId,
    /// Class.
    pub class: ClassId,
    /// Room last seen in (`None` while held).
    pub room: Option<RoomId>,
    /// Last seen position `[x, y, z]`.
    pub pos: [f32; 3],
    /// Container it was seen inside.
    pub inside: Option<ObjectId>,
    /// Furniture it was seen on.
    pub on: Option<ObjectId>,
    /// Robot holding it (in hand or in a held container).
    pub held_by: Option<RobotId>,
    /// It satisfies a goal where it lies.
    pub at_goal: bool,
    /// Tick of the last sighting.
    pub last_seen: u64,
    /// A robot went there and it was not found (or could not be reached):
    /// its position is unknown until it is seen again.
    #[serde(default)]
    pub lost: bool,
}

/// One robot as the coordinator knows it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotBelief {
    /// Robot id.
    pub id: RobotId,
    /// Latest pose.
    pub pose: Pose,
    /// Room, if inside one.
    pub room: Option<RoomId>,
    /// Objects in the hands.
    pub held: [Option<ObjectId>; 2],
    /// Contents of a held carry-container.
    pub carried: Vec<ObjectId>,
    /// Metres moved.
    pub distance_m: f32,
    /// The action the coordinator dispatched and the robot is executing.
    #[serde(default)]
    pub doing: Option<Action>,
    /// A report from this robot has been merged.
    #[serde(default)]
    pub reported: bool,
}

/// One goal predicate and the team's estimate of its progress.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalBelief {
    /// `inside` rather than `on`.
    pub inside: bool,
    /// Class to place.
    pub class: ClassId,
    /// How many.
    pub count: u16,
    /// Location object id.
    pub location: ObjectId,
    /// Objects believed to satisfy it already.
    pub done: Vec<ObjectId>,
}

/// ŝ_t.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StateEstimate {
    /// Latest tick merged.
    pub tick: u64,
    /// Horizon in frames.
    pub horizon: u32,
    /// Transport (true) or household suite.
    pub transport: bool,
    /// Rooms of the plan.
    pub rooms: Vec<RoomBelief>,
    /// Furniture and closed containers.
    pub fixtures: BTreeMap<ObjectId, FixtureBelief>,
    /// Movable objects seen so far.
    pub objects: BTreeMap<ObjectId, ObjectBelief>,
    /// Robots, index = id.
    pub robots: Vec<RobotBelief>,
    /// Goal predicates.
    pub goals: Vec<GoalBelief>,
    /// Per-robot bounded observation history (index = robot id), oldest first.
    #[serde(default)]
    pub history: Vec<Vec<Observation>>,
    /// Actions a robot failed at, barred for that robot for a while (the
    /// other robots may still try them).
    #[serde(default)]
    pub barred: Vec<Barred>,
    /// Door-aware path costs of the floor plan, built once from the brief
    /// and shared by every copy (`None` for a state not built from a
    /// brief: straight lines then).
    #[serde(skip)]
    pub travel: Option<Arc<DoorGraph>>,
}

/// An action one robot failed at: how often, and until when it is barred.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Barred {
    /// The robot that failed.
    pub robot: RobotId,
    /// The action (same target) it failed at.
    pub action: Action,
    /// Failures so far.
    pub failures: u32,
    /// Barred while `tick < until`.
    pub until: u64,
}

/// Ticks a robot is barred from an action after its n-th failure at it: a
/// short pause after the first (never the same action again at once), long
/// after repeated failures.
pub fn bar_ticks(failures: u32) -> u64 {
    match failures {
        0 | 1 => 40,
        2 => 300,
        _ => 1200,
    }
}

impl StateEstimate {
    /// Metres a robot walks from `a` to `b`: through the doors on the floor
    /// plan, or the straight line without one.
    pub fn travel_m(&self, a: (f32, f32), b: (f32, f32)) -> f32 {
        match &self.travel {
            Some(g) => g.distance(a, b),
            None => (a.0 - b.0).hypot(a.1 - b.1),
        }
    }

    /// Metres a robot can still walk before the horizon (at full speed, one
    /// frame at a time): past it, nothing held counts. Unbounded when the
    /// horizon is unknown (0).
    pub fn walk_left_m(&self) -> f32 {
        if self.horizon == 0 {
            return f32::INFINITY;
        }
        let frames = u64::from(self.horizon).saturating_sub(self.tick);
        frames as f32 * FRAME_DT_S * ROBOT_SPEED_MPS
    }

    /// Whether `o` is where some goal delivers to: opening it binds no robot,
    /// since every delivery there needs it open.
    pub fn is_goal_location(&self, o: ObjectId) -> bool {
        self.goals.iter().any(|g| g.location == o)
    }

    /// Whether `robot` is barred from `action` now.
    pub fn is_barred(&self, robot: RobotId, action: &Action) -> bool {
        self.barred
            .iter()
            .any(|b| b.robot == robot && b.action == *action && self.tick < b.until)
    }

    /// Records a failure of `robot` at `action` and bars it accordingly;
    /// returns the failures so far.
    pub fn bar(&mut self, robot: RobotId, action: Action) -> u32 {
        let tick = self.tick;
        let entry = match self
            .barred
            .iter_mut()
            .position(|b| b.robot == robot && b.action == action)
        {
            Some(i) => &mut self.barred[i],
            None => {
                self.barred.push(Barred {
                    robot,
                    action,
                    failures: 0,
                    until: 0,
                });
                let last = self.barred.len() - 1;
                &mut self.barred[last]
            }
        };
        entry.failures += 1;
        entry.until = tick + bar_ticks(entry.failures);
        entry.failures
    }
}

/// One noteworthy report of one robot, kept for prompts ("recent observations").
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Tick of the report.
    pub tick: u64,
    /// Room the robot was in.
    pub room: Option<RoomId>,
    /// Objects newly seen or changed.
    pub seen: Vec<ObjectId>,
    /// Room the robot finished exploring.
    pub explored: Option<RoomId>,
    /// Status change, as text (`succeeded`, `failed: not-found`).
    pub status: Option<String>,
}
