//! What crosses hosts, and which way: the split between a robot host (HAL
//! and agents on board) and a planner host (the coordinator and its LLM).
//!
//! HAL services (`SensorFrame`, `MotorCommand`, the sim wake-up) never
//! leave the robot's host: its control loop must not wait on a network.
//! Planning services (`AgentReport`, `ActionCommand`), the brief, the
//! status and the operator stop cross. Every route has one direction per
//! relay, so a relay never sends back to zenoh what it received from it.

use shared_types::bus::{RunId, Span, Topic};
use shared_types::ids::RobotId;

/// Which host a relay serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// The host that runs the HAL (sim or bridge) and the agent runtimes.
    Robots,
    /// The host that runs the coordinator.
    Planner,
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::Robots => "robots",
            Side::Planner => "planner",
        })
    }
}

/// The way one route goes through this relay.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Local bus to zenoh: this relay reads the service here.
    Export,
    /// Zenoh to the local bus: this relay writes the service here, standing
    /// in for its owner on the far host (it takes the owner's one slot).
    Import,
}

/// One service this relay carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Route {
    /// The service.
    pub topic: Topic,
    /// Which way.
    pub direction: Direction,
}

impl Route {
    /// Whether late joiners on the far side must still get the last sample
    /// (the service keeps one as history on the bus): the exporting relay
    /// answers queries for it, the importing relay asks until it has one.
    pub fn latched(&self) -> bool {
        self.topic.qos().history == 1
    }

    /// The wake-up the importing relay raises after publishing a sample, so
    /// the reader waiting on the far owner's wake-up hears it at once.
    pub fn wake(&self) -> Option<Topic> {
        match self.topic {
            Topic::Report(_) | Topic::Status => Some(Topic::WakeCoordinator),
            Topic::Action(r) => Some(Topic::WakeRobot(r)),
            _ => None,
        }
    }
}

/// Whether a service may cross hosts at all. HAL services and the sim's
/// wake-up stay on the robot's host; the wake-ups of the coordinator and
/// of robots are raised again by the importing relay, never carried.
pub fn crosses(topic: Topic) -> bool {
    topic.def().span == Span::Carried
}

/// The routes of a relay on `side` for the robots it carries.
///
/// The operator stop goes from the planner host to the robots (an operator
/// at the server halts the fleet); one engaged on a robot host acts on that
/// host's HAL, which brings its robots to rest, and is not carried back.
pub fn routes(side: Side, robots: &[RobotId]) -> Vec<Route> {
    let (out, inn) = match side {
        Side::Robots => (Direction::Export, Direction::Import),
        Side::Planner => (Direction::Import, Direction::Export),
    };
    let mut v = vec![
        Route {
            topic: Topic::Brief,
            direction: out,
        },
        Route {
            topic: Topic::Status,
            direction: out,
        },
        Route {
            topic: Topic::Estop,
            direction: inn,
        },
    ];
    for &r in robots {
        v.push(Route {
            topic: Topic::Report(r),
            direction: out,
        });
        v.push(Route {
            topic: Topic::Action(r),
            direction: inn,
        });
    }
    v
}

/// The zenoh key of a service: its bus name, `elhplan/<run>/<service>`
/// (the bus domain is not part of it: both hosts name the same run).
pub fn key(run: &RunId, topic: Topic) -> String {
    topic.service_name(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hal_services_never_cross() {
        let robots = [RobotId(0), RobotId(1)];
        for side in [Side::Robots, Side::Planner] {
            for route in routes(side, &robots) {
                assert!(crosses(route.topic), "{route:?}");
                assert!(
                    !matches!(
                        route.topic,
                        Topic::Sensor(_) | Topic::Motor(_) | Topic::WakeSim
                    ),
                    "{route:?}"
                );
            }
        }
        let carried = Topic::every(RobotId(0))
            .into_iter()
            .filter(|t| crosses(*t))
            .count();
        assert_eq!(carried, 5, "report, action, brief, status, estop");
        // every wake-up a relay raises is one the service table says it raises
        for route in routes(Side::Planner, &robots) {
            if let Some(w) = route.wake() {
                assert_eq!(w.def().span, Span::Raised, "{w:?}");
            }
        }
    }

    #[test]
    fn the_two_sides_are_mirror_images() {
        let robots = [RobotId(0), RobotId(3)];
        let a = routes(Side::Robots, &robots);
        let b = routes(Side::Planner, &robots);
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.topic, y.topic);
            assert_ne!(
                x.direction, y.direction,
                "{x:?}: one exports, the other imports"
            );
        }
        let exported = |v: &[Route], t: Topic| {
            v.iter()
                .any(|r| r.topic == t && r.direction == Direction::Export)
        };
        assert!(exported(&a, Topic::Report(RobotId(3))));
        assert!(exported(&b, Topic::Action(RobotId(3))));
        assert!(exported(&b, Topic::Estop));
        assert!(exported(&a, Topic::Brief));
    }

    #[test]
    fn latched_routes_and_wakes() {
        let run = RunId::new("k1").expect("valid");
        for route in routes(Side::Planner, &[RobotId(1)]) {
            let latched = matches!(route.topic, Topic::Brief | Topic::Status | Topic::Estop);
            assert_eq!(route.latched(), latched, "{route:?}");
        }
        let action = Route {
            topic: Topic::Action(RobotId(1)),
            direction: Direction::Import,
        };
        assert_eq!(action.wake(), Some(Topic::WakeRobot(RobotId(1))));
        assert_eq!(
            key(&run, Topic::Report(RobotId(1))),
            "elhplan/k1/robot1/report"
        );
    }
}
