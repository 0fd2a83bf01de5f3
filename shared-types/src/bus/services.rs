//! The service table of a run: for every topic its name, delivery settings
//! and who may write and read it. Limits handed to iceoryx2 are derived from
//! the declared [`TOPOLOGY`] and [`MAX_ROBOTS`], never written as literals, so
//! a new participant kind or a larger team changes one constant.

use super::RunId;
use crate::MAX_ROBOTS;
use crate::ids::RobotId;

/// A participant of a run. Every service names the roles that write and
/// read it; limits are counted from them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    /// The simulator or a hardware bridge: one per run.
    Hal,
    /// One robot's agent runtime: one per robot.
    Agent,
    /// The planner: one per run.
    Coordinator,
    /// The process that started the run (reads the brief and the status).
    Launcher,
    /// A read-only watcher (a dashboard, the Python client, a test probe).
    Observer,
    /// A relay that carries the service to another host or link.
    Relay,
    /// A human operator's tool (`elhplan estop`) or a safety bridge: writes
    /// the operator stop.
    Operator,
}

/// How many of the open-ended roles a run admits. Fixed per build so that
/// every participant computes the same service limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topology {
    /// Read-only watchers per service.
    pub observers: usize,
    /// Relays per service (each both writes and reads).
    pub relays: usize,
    /// Operator tools at once (an engage still re-publishing while a
    /// resume starts).
    pub operators: usize,
}

/// The topology every run of this build declares.
///
/// **No spare relay slots** (`relays: 0`): a spare slot would be a second
/// writer on every service that any stray local process could take (and,
/// say, publish a `MotorCommand` within the speed limit that the HAL would
/// apply). A relay (`elhplan-zenoh`) instead *stands in* for a remote owner:
/// on the planner host it takes the one writer slot of each robot's
/// `report` (the agents are elsewhere), of `brief` and `status`; on a robot
/// host the one slot of `action`. Where the owner runs locally the relay
/// is refused like any squatter, and only [`Span::Carried`] services are
/// relayed at all, so every service still admits exactly one writer.
pub const TOPOLOGY: Topology = Topology {
    observers: 2,
    relays: 0,
    operators: 2,
};

impl Topology {
    /// How many ports of a role may exist on one service (`per_robot`
    /// services have one agent, run-wide ones up to [`MAX_ROBOTS`]).
    pub const fn count(&self, role: Role, per_robot: bool) -> usize {
        match role {
            Role::Hal | Role::Coordinator | Role::Launcher => 1,
            Role::Agent if per_robot => 1,
            Role::Agent => MAX_ROBOTS,
            Role::Observer => self.observers,
            Role::Relay => self.relays,
            Role::Operator => self.operators,
        }
    }

    /// Sum of [`Topology::count`] over `roles`.
    pub fn sum(&self, roles: &[Role], per_robot: bool) -> usize {
        roles.iter().map(|r| self.count(*r, per_robot)).sum()
    }

    /// Nodes that may join a run: one HAL, every agent, the coordinator's
    /// two (inbound and outbound threads), the launcher, the observers, the
    /// relays and the operator tools.
    pub const fn nodes(&self) -> usize {
        4 + MAX_ROBOTS + self.observers + self.relays + self.operators
    }
}

/// Buffering of one publish-subscribe service.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Samples a subscriber can hold before overflow (or back-pressure).
    pub buffer: usize,
    /// Samples a late subscriber receives on connect.
    pub history: usize,
    /// `true`: overwrite the oldest sample; `false`: the publisher retries
    /// until there is room, so nothing is lost.
    pub safe_overflow: bool,
}

impl Default for Qos {
    fn default() -> Self {
        Qos {
            buffer: 16,
            history: 0,
            safe_overflow: true,
        }
    }
}

/// Whether a service carries samples or only wake-ups.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pattern {
    /// Publish-subscribe of one message type.
    PubSub {
        /// The message type's name (its `type_name` without the version).
        message: &'static str,
        /// Delivery settings.
        qos: Qos,
    },
    /// An event service (notifier -> listener).
    Event,
}

/// What happens to a service when a run spans hosts (robots on board, the
/// planner on a server, joined by a relay per host: `elhplan-zenoh`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Span {
    /// Stays on its host: the HAL services, whose control loop must never
    /// wait on a network.
    Local,
    /// Carried by the relays, one way per relay, as postcard.
    Carried,
    /// A wake-up the importing relay raises on its own host after each
    /// carried sample (never carried itself).
    Raised,
}

impl Span {
    /// The span as the wire docs name it.
    pub fn as_str(&self) -> &'static str {
        match self {
            Span::Local => "stays on its host",
            Span::Carried => "carried",
            Span::Raised => "raised by the relay",
        }
    }
}

/// One row of the service table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServiceDef {
    /// Name under the run, `{robot}` replaced by `robot<N>`.
    pub name: &'static str,
    /// One service per robot (`true`) or one per run.
    pub per_robot: bool,
    /// Samples or events.
    pub pattern: Pattern,
    /// Who writes (publishers / notifiers).
    pub writers: &'static [Role],
    /// Who reads (subscribers / listeners).
    pub readers: &'static [Role],
    /// Whether it crosses hosts (see [`Span`]).
    pub span: Span,
    /// What the service is for, in one line (rendered into the wire docs).
    pub doc: &'static str,
    /// Samples an observer (a recorder) may keep unread: the service's
    /// reader maximum, above the participants' `buffer` where they read
    /// only the latest, so a recorder misses nothing a tick burst brings.
    /// 0 for events.
    pub observer_buffer: usize,
}

impl ServiceDef {
    /// Publishers (or notifiers) the service admits.
    ///
    /// A service with exactly one is *owned*: its one declared writer (the
    /// HAL for frames, status and brief, an agent for its motor and report
    /// services, the coordinator for actions) must find the slot empty when
    /// it attaches, or it refuses with [`super::BusError::Squatted`].
    pub fn max_writers(&self) -> usize {
        TOPOLOGY.sum(self.writers, self.per_robot).max(1)
    }

    /// Subscribers (or listeners) the service admits.
    pub fn max_readers(&self) -> usize {
        TOPOLOGY.sum(self.readers, self.per_robot).max(1)
    }

    /// Whether the service has one declared writer, which then owns it (see
    /// [`ServiceDef::max_writers`]).
    pub fn owned(&self) -> bool {
        self.max_writers() == 1
    }

    /// Nodes that may attach to the service.
    pub fn max_nodes(&self) -> usize {
        TOPOLOGY.nodes()
    }

    /// The most samples any reader of the service may keep with `qos`
    /// (the service's setting; participants read with `qos.buffer`).
    pub fn reader_max_buffer(&self, qos: Qos) -> usize {
        qos.buffer.max(self.observer_buffer)
    }

    /// The delivery settings (events have none).
    pub fn qos(&self) -> Qos {
        match self.pattern {
            Pattern::PubSub { qos, .. } => qos,
            Pattern::Event => Qos::default(),
        }
    }
}

use Role::{Agent, Coordinator, Hal, Launcher, Observer, Operator, Relay};

/// Frames and motor commands: the latest matters; lockstep never has more
/// than one in flight, realtime overwrites the oldest.
const LATEST: Qos = Qos {
    buffer: 4,
    history: 0,
    safe_overflow: true,
};

/// Reports and actions carry events nobody may miss; the history hands a
/// late-joining coordinator (or agent) what it missed.
const RELIABLE: Qos = Qos {
    buffer: 64,
    history: 16,
    safe_overflow: false,
};

/// Every service of a run, in the order the wire docs list them.
pub const SERVICES: &[ServiceDef] = &[
    ServiceDef {
        name: "brief",
        per_robot: false,
        pattern: Pattern::PubSub {
            message: "TaskBrief",
            qos: Qos {
                buffer: 2,
                history: 1,
                safe_overflow: true,
            },
        },
        writers: &[Hal, Relay],
        readers: &[Agent, Coordinator, Launcher, Observer, Relay],
        span: Span::Carried,
        doc: "the task as everyone may know it (map, goal, horizon, clock); latched",
        observer_buffer: 2,
    },
    ServiceDef {
        name: "status",
        per_robot: false,
        pattern: Pattern::PubSub {
            message: "EpisodeStatus",
            qos: Qos {
                buffer: 8,
                history: 1,
                safe_overflow: true,
            },
        },
        writers: &[Hal, Relay],
        readers: &[Agent, Coordinator, Launcher, Observer, Relay],
        span: Span::Carried,
        doc: "ground-truth progress after each tick; metrics only, never planning",
        observer_buffer: 64,
    },
    ServiceDef {
        name: "{robot}/sensor",
        per_robot: true,
        pattern: Pattern::PubSub {
            message: "SensorFrame",
            qos: LATEST,
        },
        writers: &[Hal, Relay],
        readers: &[Agent, Observer, Relay],
        span: Span::Local,
        doc: "what one robot senses this tick, and the result of its last skill request",
        observer_buffer: 64,
    },
    ServiceDef {
        name: "{robot}/motor",
        per_robot: true,
        pattern: Pattern::PubSub {
            message: "MotorCommand",
            qos: LATEST,
        },
        writers: &[Agent, Relay],
        readers: &[Hal, Observer, Relay],
        span: Span::Local,
        doc: "base motion and skill request of one robot for one tick",
        observer_buffer: 64,
    },
    ServiceDef {
        name: "{robot}/report",
        per_robot: true,
        pattern: Pattern::PubSub {
            message: "AgentReport",
            qos: RELIABLE,
        },
        writers: &[Agent, Relay],
        readers: &[Coordinator, Observer, Relay],
        span: Span::Carried,
        doc: "action status, pose, holdings and new sightings of one robot",
        observer_buffer: 64,
    },
    ServiceDef {
        name: "{robot}/action",
        per_robot: true,
        pattern: Pattern::PubSub {
            message: "ActionCommand",
            qos: RELIABLE,
        },
        writers: &[Coordinator, Relay],
        readers: &[Agent, Observer, Relay],
        span: Span::Carried,
        doc: "the validated high-level action one robot executes next",
        observer_buffer: 64,
    },
    ServiceDef {
        name: "sim/wake",
        per_robot: false,
        pattern: Pattern::Event,
        writers: &[Agent, Relay],
        readers: &[Hal],
        span: Span::Local,
        doc: "wakes the HAL provider: a motor command arrived (lockstep; a bridge relays it at once)",
        observer_buffer: 0,
    },
    ServiceDef {
        name: "{robot}/wake",
        per_robot: true,
        pattern: Pattern::Event,
        writers: &[Hal, Coordinator, Relay],
        readers: &[Agent],
        span: Span::Raised,
        doc: "wakes one robot's agent: a frame or an action arrived",
        observer_buffer: 0,
    },
    ServiceDef {
        name: "coordinator/wake",
        per_robot: false,
        pattern: Pattern::Event,
        writers: &[Hal, Agent, Relay],
        readers: &[Coordinator],
        span: Span::Raised,
        doc: "wakes the coordinator: a report or a status arrived",
        observer_buffer: 0,
    },
    ServiceDef {
        name: "estop",
        per_robot: false,
        pattern: Pattern::PubSub {
            message: "OperatorStop",
            qos: Qos {
                buffer: 8,
                history: 1,
                safe_overflow: true,
            },
        },
        writers: &[Operator, Relay],
        readers: &[Hal, Coordinator, Launcher, Observer, Relay],
        span: Span::Carried,
        doc: "operator stop: all robots come to rest and nothing is dispatched while engaged; latched",
        observer_buffer: 8,
    },
];

/// The services of a run, as addresses (a robot for per-robot services).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topic {
    /// Sim -> robot: [`crate::SensorFrame`].
    Sensor(RobotId),
    /// Robot -> sim: [`crate::MotorCommand`].
    Motor(RobotId),
    /// Robot -> coordinator: [`crate::AgentReport`].
    Report(RobotId),
    /// Coordinator -> robot: [`crate::ActionCommand`].
    Action(RobotId),
    /// Sim -> all: [`crate::EpisodeStatus`].
    Status,
    /// Sim -> all, latched: [`crate::TaskBrief`].
    Brief,
    /// Event: wakes the sim (a motor command arrived).
    WakeSim,
    /// Event: wakes a robot's runtime (a frame or an action arrived).
    WakeRobot(RobotId),
    /// Event: wakes the coordinator (a report or a status arrived).
    WakeCoordinator,
    /// Operator -> all, latched: [`crate::OperatorStop`].
    Estop,
}

impl Topic {
    /// This topic's row of [`SERVICES`]: the one place that maps an address
    /// to its settings.
    pub fn def(&self) -> &'static ServiceDef {
        let index = match self {
            Topic::Brief => 0,
            Topic::Status => 1,
            Topic::Sensor(_) => 2,
            Topic::Motor(_) => 3,
            Topic::Report(_) => 4,
            Topic::Action(_) => 5,
            Topic::WakeSim => 6,
            Topic::WakeRobot(_) => 7,
            Topic::WakeCoordinator => 8,
            Topic::Estop => 9,
        };
        &SERVICES[index]
    }

    /// Every topic of the table, in its order, for one robot (tests and
    /// tools that must cover each service).
    pub fn every(robot: RobotId) -> [Topic; 10] {
        [
            Topic::Brief,
            Topic::Status,
            Topic::Sensor(robot),
            Topic::Motor(robot),
            Topic::Report(robot),
            Topic::Action(robot),
            Topic::WakeSim,
            Topic::WakeRobot(robot),
            Topic::WakeCoordinator,
            Topic::Estop,
        ]
    }

    /// The robot of a per-robot topic.
    pub fn robot(&self) -> Option<RobotId> {
        match self {
            Topic::Sensor(r)
            | Topic::Motor(r)
            | Topic::Report(r)
            | Topic::Action(r)
            | Topic::WakeRobot(r) => Some(*r),
            Topic::Status
            | Topic::Brief
            | Topic::WakeSim
            | Topic::WakeCoordinator
            | Topic::Estop => None,
        }
    }

    /// The service name under a run: `elhplan/<run>/<name>`.
    pub fn service_name(&self, run: &RunId) -> String {
        let def = self.def();
        let name = match self.robot() {
            Some(r) => def.name.replace("{robot}", &format!("robot{}", r.0)),
            None => def.name.to_string(),
        };
        format!("elhplan/{}/{name}", run.as_str())
    }

    /// Delivery settings both ends agree on.
    pub fn qos(&self) -> Qos {
        self.def().qos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_maps_to_its_own_row() {
        let topics = Topic::every(RobotId(3));
        assert_eq!(topics.len(), SERVICES.len());
        for (i, t) in topics.iter().enumerate() {
            assert_eq!(t.def(), &SERVICES[i], "{t:?}");
            assert_eq!(t.robot().is_some(), t.def().per_robot, "{t:?}");
        }
    }

    #[test]
    fn names_are_unchanged_and_unique() {
        let run = RunId::new("r1").expect("valid");
        assert_eq!(
            Topic::Sensor(RobotId(2)).service_name(&run),
            "elhplan/r1/robot2/sensor"
        );
        assert_eq!(
            Topic::WakeCoordinator.service_name(&run),
            "elhplan/r1/coordinator/wake"
        );
        let mut names: Vec<_> = SERVICES.iter().map(|d| d.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), SERVICES.len());
    }

    #[test]
    fn limits_count_every_declared_participant() {
        // the brief is read by every agent, the coordinator, the launcher,
        // the observers and a relay: today's literal 8 would not do for 16 robots
        let brief = Topic::Brief.def();
        assert_eq!(
            brief.max_readers(),
            MAX_ROBOTS + 2 + TOPOLOGY.observers + TOPOLOGY.relays
        );
        assert_eq!(brief.max_writers(), 1 + TOPOLOGY.relays);
        let motor = Topic::Motor(RobotId(0)).def();
        assert_eq!(motor.max_writers(), 1 + TOPOLOGY.relays);
        assert!(TOPOLOGY.nodes() >= MAX_ROBOTS + 3);
    }

    #[test]
    fn every_sample_service_but_the_estop_has_exactly_its_owner_as_writer() {
        // no spare relay writer slot: a relay stands in for a remote owner
        assert_eq!(TOPOLOGY.relays, 0);
        for def in SERVICES {
            if matches!(def.pattern, Pattern::PubSub { .. }) && def.name != "estop" {
                assert_eq!(def.max_writers(), 1, "{}", def.name);
                assert!(def.owned(), "{}", def.name);
            }
        }
        assert_eq!(Topic::Estop.def().max_writers(), TOPOLOGY.operators);
        assert_eq!(Topic::WakeSim.def().max_writers(), MAX_ROBOTS);
    }
}
