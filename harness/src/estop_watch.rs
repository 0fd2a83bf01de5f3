//! What `elhplan estop` saw after sending: each robot's frames, read as an
//! observer, say whether the provider applied the stop (`safety_flags::ESTOP`)
//! and whether the robot came to rest (its odometer stopped counting), so
//! the operator learns "2 of 2 robots at rest" and not just "sent".

use iceoryx2::prelude::ipc;
use shared_types::bus::{Bus, BusError, Rx, Topic, Tx};
use shared_types::{OperatorStop, RobotId, SensorFrame, TaskBrief, safety_flags};
use std::time::{Duration, Instant};

/// Publishes `stop` on the latched `estop` service, numbered and stamped
/// now: what `elhplan estop` sends (again while it holds) and what the
/// supervisor sends when a stranger holds a robot's motor slot.
pub fn publish_stop(
    tx: &mut Tx<ipc::Service, OperatorStop>,
    stop: &OperatorStop,
) -> Result<(), BusError> {
    tx.publish(|slot, seq| {
        *slot = *stop;
        slot.header.seq = seq;
        slot.header.stamp_ns = shared_types::monotonic_ns();
    })
    .map(|_| ())
}

/// Odometer change below which a robot counts as at rest between two looks.
const REST_M: f32 = 0.002;

/// Per robot: its frames and what the last look showed.
struct Robot {
    rx: Rx<ipc::Service, SensorFrame>,
    /// Odometer and time of the frame that began the current still spell.
    still_since: Option<(f32, Instant)>,
    last: Option<SensorFrame>,
}

/// The run's robots, observed.
pub struct Watch {
    robots: Vec<Robot>,
}

/// One look at every robot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Seen {
    /// Robots in the brief.
    pub robots: usize,
    /// Robots whose newest frame carries the operator-stop flag.
    pub flagged: usize,
    /// Robots that moved less than 2 mm for at least 100 ms.
    pub at_rest: usize,
    /// Robots with no frame yet.
    pub silent: usize,
}

impl Watch {
    /// Subscribes to the brief (for the team) and each robot's frames.
    pub fn open(bus: &Bus<ipc::Service>) -> Result<Watch, BusError> {
        let brief = bus.subscriber::<TaskBrief>(Topic::Brief)?;
        let deadline = Instant::now() + Duration::from_millis(500);
        let team = loop {
            if let Some(b) = brief.latest()? {
                break b.robots as usize;
            }
            if Instant::now() > deadline {
                return Err(BusError::Port {
                    port: "subscriber",
                    service: "brief".into(),
                    reason: "no task brief within 0.5 s".into(),
                });
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut robots = Vec::with_capacity(team);
        for r in 0..team {
            robots.push(Robot {
                rx: bus.subscriber(Topic::Sensor(RobotId(r as u8)))?,
                still_since: None,
                last: None,
            });
        }
        Ok(Watch { robots })
    }

    /// Reads every robot's newest frame and counts.
    pub fn look(&mut self) -> Seen {
        let now = Instant::now();
        let mut seen = Seen {
            robots: self.robots.len(),
            ..Seen::default()
        };
        for r in &mut self.robots {
            if let Ok(Some(f)) = r.rx.latest() {
                r.last = Some(f);
            }
            let Some((odometer, safety)) = r.last.as_ref().map(|f| (f.distance_m, f.safety)) else {
                seen.silent += 1;
                continue;
            };
            if safety & safety_flags::ESTOP != 0 {
                seen.flagged += 1;
            }
            match r.still_since {
                Some((odo, _)) if (odometer - odo).abs() < REST_M => {}
                _ => r.still_since = Some((odometer, now)),
            }
            if r.still_since
                .is_some_and(|(_, t)| now.duration_since(t) >= Duration::from_millis(100))
            {
                seen.at_rest += 1;
            }
        }
        seen
    }
}

impl Seen {
    /// Whether the report can be given: every robot flagged and at rest
    /// after an engage, none flagged after a release.
    pub fn settled(&self, engaged: bool) -> bool {
        self.silent == 0
            && if engaged {
                self.flagged == self.robots && self.at_rest == self.robots
            } else {
                self.flagged == 0
            }
    }

    /// One line for the operator.
    pub fn describe(&self, after: Duration) -> String {
        format!(
            "after {:.2} s: {} of {} robots show the operator stop in their frames, {} at rest{}",
            after.as_secs_f64(),
            self.flagged,
            self.robots,
            self.at_rest,
            if self.silent > 0 {
                format!(", {} sent no frame", self.silent)
            } else {
                String::new()
            }
        )
    }
}
