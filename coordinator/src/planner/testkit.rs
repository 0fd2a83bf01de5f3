//! Test fixtures shared by the coordinator's unit tests: a small brief,
//! report and sighting builders.

use shared_types::catalog::{self, RoomKind};
use shared_types::{
    ActionStatus, AgentReport, ClassId, FailReason, FurnitureInfo, GoalInfo, Header, Pose,
    RoomInfo, SeenObject, SuiteKind, TaskBrief,
};

/// Class id by name (test data only).
pub(crate) fn cls(name: &str) -> ClassId {
    catalog::class_id(name).expect("class in catalogue")
}

/// An action from its canonical text, with no state to resolve names
/// against: the name and the id written are taken as they are (test data
/// only; an answer from outside is resolved by the codec).
pub(crate) fn act(text: &str) -> shared_types::Action {
    let name = text
        .split_once('<')
        .and_then(|(_, r)| r.split_once('>'))
        .map_or("", |(n, _)| n);
    let id: u16 = text
        .rsplit_once('(')
        .and_then(|(_, r)| r.trim_end_matches(')').parse().ok())
        .unwrap_or(0);
    let names = shared_types::NameTable {
        rooms: RoomKind::from_name(name)
            .map(|k| (shared_types::RoomId(id as u8), k))
            .into_iter()
            .collect(),
        objects: catalog::class_id(name)
            .map(|c| (shared_types::ObjectId(id), c))
            .into_iter()
            .collect(),
    };
    shared_types::parse_action(text, &names).expect("canonical action text")
}

/// Three rooms in a row (livingroom 0, kitchen 1, bedroom 2, each 5x5 m);
/// a bed (0) in the bedroom, a fridge (1) in the kitchen, a dinnertable (2)
/// in the livingroom; goal: `apples` apples and `pens` pens on the bed.
pub(crate) fn brief(suite: SuiteKind, robots: u8, apples: u16, pens: u16) -> TaskBrief {
    let rooms: Vec<RoomInfo> = [RoomKind::Livingroom, RoomKind::Kitchen, RoomKind::Bedroom]
        .iter()
        .enumerate()
        .map(|(i, k)| RoomInfo {
            id: i as u8,
            kind: *k as u8,
            _pad: 0,
            min_x: 5.0 * i as f32,
            min_y: 0.0,
            max_x: 5.0 * (i + 1) as f32,
            max_y: 5.0,
        })
        .collect();
    let furn = |id: u16, class: &str, room: u8, x: f32, y: f32| FurnitureInfo {
        id,
        class: cls(class).0,
        room,
        _pad: [0; 3],
        min_x: x - 0.5,
        min_y: y - 0.5,
        max_x: x + 0.5,
        max_y: y + 0.5,
        top_z: 0.5,
    };
    let furniture = vec![
        furn(0, "bed", 2, 12.5, 2.5),
        furn(1, "fridge", 1, 7.5, 4.0),
        furn(2, "dinnertable", 0, 2.5, 2.5),
    ];
    let mut goals = Vec::new();
    for (c, n) in [("apple", apples), ("pen", pens)] {
        if n > 0 {
            goals.push(GoalInfo {
                relation: 0,
                _pad: 0,
                class: cls(c).0,
                count: n,
                location: 0,
            });
        }
    }
    TaskBrief {
        header: Header::default(),
        suite: suite as u8,
        robots,
        clock: shared_types::ClockMode::Lockstep.tag(),
        _pad: 0,
        objects: 64,
        _pad2: 0,
        horizon: 3000,
        map_digest: 0,
        seed: 1,
        rooms: rooms.as_slice().try_into().expect("rooms fit"),
        doors: Default::default(),
        furniture: furniture.as_slice().try_into().expect("furniture fits"),
        goals: goals.as_slice().try_into().expect("goals fit"),
    }
}

/// `brief` with doors between neighbouring rooms at their top ends
/// (x = 5 and 10, y = 4.5, 1 m wide): without them no room reaches another.
pub(crate) fn with_doors(mut brief: TaskBrief) -> TaskBrief {
    use shared_types::vec::Vector as _;
    for (rooms, x) in [([0, 1], 5.0), ([1, 2], 10.0)] {
        let door = shared_types::DoorInfo {
            rooms,
            axis: 1,
            _pad: 0,
            x,
            y: 4.5,
            width: 1.0,
        };
        brief.doors.push(door).expect("two doors fit");
    }
    brief
}

/// A sighting of `id` (class `class`) lying in `room` at `(x, y)`.
pub(crate) fn seen(id: u16, class: &str, room: u8, x: f32, y: f32) -> SeenObject {
    SeenObject {
        id,
        class: cls(class).0,
        room,
        x,
        y,
        ..SeenObject::default()
    }
}

/// A report builder.
#[derive(Clone, Debug)]
pub(crate) struct Rep(pub(crate) AgentReport);

impl Rep {
    /// Robot `robot` at tick `tick`, idle at `(x, y)` in `room`.
    pub(crate) fn new(robot: u8, tick: u64, room: u8, x: f32, y: f32) -> Rep {
        Rep(AgentReport {
            header: Header {
                tick,
                ..Header::default()
            },
            robot,
            status: ActionStatus::Idle as u8,
            reason: 0,
            room,
            command_seq: 0,
            explored_room: u8::MAX,
            flags: 0,
            pose: Pose {
                x,
                y,
                ..Pose::default()
            },
            held: [u16::MAX; 2],
            carried: [u16::MAX; 3],
            ..AgentReport::default()
        })
    }

    /// Status of command `seq`.
    pub(crate) fn status(mut self, seq: u32, st: ActionStatus, reason: FailReason) -> Rep {
        self.0.command_seq = seq;
        self.0.status = st as u8;
        self.0.reason = reason as u8;
        self.0.flags |= shared_types::report_flags::STATUS;
        self
    }

    /// Held objects.
    pub(crate) fn held(mut self, a: Option<u16>, b: Option<u16>) -> Rep {
        self.0.held = [a.unwrap_or(u16::MAX), b.unwrap_or(u16::MAX)];
        self
    }

    /// Adds sightings.
    pub(crate) fn sees(mut self, s: &[SeenObject]) -> Rep {
        self.0.sightings = s.try_into().expect("sightings fit");
        self.0.flags |= shared_types::report_flags::SIGHTINGS;
        self
    }

    /// Room finished exploring.
    pub(crate) fn explored(mut self, room: u8) -> Rep {
        self.0.explored_room = room;
        self
    }
}
