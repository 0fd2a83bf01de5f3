//! The recorder's tap: one observer subscriber per sample service, each
//! sample copied into the bounded queue to the writer (dropped and counted
//! when the writer is behind; a gap in a publisher's sequence numbers is
//! counted as missed on the bus). Never blocks a publisher.

use crate::channels::Sample;
use crate::handoff::Item;
use iceoryx2::prelude::*;
use shared_types::bus::{Bus, BusError, Rx, Topic};
use shared_types::monotonic_ns;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::Duration;

/// The tap's pause between reads while samples were seen in the last 20.
const BUSY_POLL: Duration = Duration::from_micros(100);

/// The tap's longest pause: well inside the observer buffer (64 samples)
/// at lockstep's fastest tick rate, 2 000 wake-ups a second when idle.
const IDLE_POLL: Duration = Duration::from_micros(500);

/// What the tap hands back at the end: (channel, missed on the bus,
/// dropped at the queue) per channel, and its CPU seconds.
pub(crate) type TapEnd = (Vec<(u16, u64, u64)>, f64);

enum Rxs<S: Service> {
    Brief(Rx<S, shared_types::TaskBrief>),
    Status(Rx<S, shared_types::EpisodeStatus>),
    Stop(Rx<S, shared_types::OperatorStop>),
    Frame(Rx<S, shared_types::SensorFrame>),
    Motor(Rx<S, shared_types::MotorCommand>),
    Report(Rx<S, shared_types::AgentReport>),
    Action(Rx<S, shared_types::ActionCommand>),
}

/// One service's observer subscriber and its counts.
pub(crate) struct Port<S: Service> {
    rx: Rxs<S>,
    chan: u16,
    /// Last sequence number per publisher (`header.source`).
    last: HashMap<u32, u64>,
    missed: u64,
    dropped: u64,
}

impl<S: Service> Port<S> {
    pub(crate) fn open(bus: &Bus<S>, topic: Topic, chan: u16) -> Result<Port<S>, BusError> {
        let rx = match topic {
            Topic::Brief => Rxs::Brief(bus.observer_subscriber(topic)?),
            Topic::Status => Rxs::Status(bus.observer_subscriber(topic)?),
            Topic::Estop => Rxs::Stop(bus.observer_subscriber(topic)?),
            Topic::Sensor(_) => Rxs::Frame(bus.observer_subscriber(topic)?),
            Topic::Motor(_) => Rxs::Motor(bus.observer_subscriber(topic)?),
            Topic::Report(_) => Rxs::Report(bus.observer_subscriber(topic)?),
            Topic::Action(_) => Rxs::Action(bus.observer_subscriber(topic)?),
            Topic::WakeSim | Topic::WakeRobot(_) | Topic::WakeCoordinator => {
                return Err(BusError::Port {
                    port: "subscriber",
                    service: format!("{topic:?}"),
                    reason: "an event service carries no samples to record".into(),
                });
            }
        };
        Ok(Port {
            rx,
            chan,
            last: HashMap::new(),
            missed: 0,
            dropped: 0,
        })
    }

    /// Copies every waiting sample into the queue; how many there were.
    fn drain(&mut self, tx: &SyncSender<Item>) -> usize {
        let mut got = Vec::new();
        let read = match &self.rx {
            Rxs::Brief(rx) => rx.drain(|m| got.push(Sample::Brief(Box::new(m.clone())))),
            Rxs::Status(rx) => rx.drain(|m| got.push(Sample::Status(*m))),
            Rxs::Stop(rx) => rx.drain(|m| got.push(Sample::Stop(*m))),
            Rxs::Frame(rx) => rx.drain(|m| got.push(Sample::Frame(Box::new(m.clone())))),
            Rxs::Motor(rx) => rx.drain(|m| got.push(Sample::Motor(*m))),
            Rxs::Report(rx) => rx.drain(|m| got.push(Sample::Report(Box::new(m.clone())))),
            Rxs::Action(rx) => rx.drain(|m| got.push(Sample::Action(*m))),
        };
        if let Err(e) = read {
            tracing::debug!("recorder: {e}");
        }
        let log_time = monotonic_ns();
        let n = got.len();
        for sample in got {
            let h = sample.header();
            match self.last.insert(h.source, h.seq) {
                Some(prev) if h.seq > prev + 1 => self.missed += h.seq - prev - 1,
                _ => {}
            }
            let item = Item::Bus {
                chan: self.chan,
                log_time,
                sample,
            };
            match tx.try_send(item) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.dropped += 1
                }
            }
        }
        n
    }
}

/// Drains every port until `stop`, then hands back the counts.
pub(crate) fn run_tap<S: Service>(
    bus: Bus<S>,
    mut ports: Vec<Port<S>>,
    tx: &SyncSender<Item>,
    stop: &AtomicBool,
) -> TapEnd {
    // Lockstep steps a tick in tens of µs and the observer buffer holds 64:
    // the tap reads again soon while samples flow and never sleeps longer
    // than IDLE_POLL, so a burst after a pause finds room.
    let mut idle_rounds = 0u32;
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        let got: usize = ports.iter_mut().map(|p| p.drain(tx)).sum();
        if stopping {
            break;
        }
        if got > 0 {
            idle_rounds = 0;
            std::thread::yield_now();
        } else {
            idle_rounds = idle_rounds.saturating_add(1);
            let pause = if idle_rounds < 20 {
                BUSY_POLL
            } else {
                IDLE_POLL
            };
            std::thread::sleep(pause);
        }
    }
    drop(bus);
    let counts = ports
        .iter()
        .map(|p| (p.chan, p.missed, p.dropped))
        .collect();
    (counts, crate::handoff::thread_cpu_s())
}
