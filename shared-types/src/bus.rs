//! The typed bus: the services of one run, under one prefix.
//!
//! Every run gets its own iceoryx2 config prefix (`elh_<run>_`), so parallel
//! runs and tests never see each other, and its files can be removed as a
//! set. Service names follow `elhplan/<run>/<robot>/<topic>`.
//!
//! Generic over the service type: `ipc::Service` between processes,
//! `local::Service` for threads of one process (bench fast path, unit tests).

use crate::ids::RobotId;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::fmt::Debug;
use std::path::{Path as StdPath, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use thiserror::Error;

/// Errors opening or using the bus. iceoryx2's own errors are kept as text
/// because they are many small enums; the variant says which step failed.
#[derive(Debug, Error)]
pub enum BusError {
    /// The run id has characters that cannot be part of a file name.
    #[error("invalid run id `{0}`: use 1-24 of [a-z0-9-]")]
    InvalidRunId(String),
    /// Creating the node failed.
    #[error("cannot create node `{name}`: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Opening or creating a service failed.
    #[error("cannot open service `{service}`: {reason}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Creating a port failed.
    #[error("cannot create {port} on `{service}`: {reason}")]
    Port {
        /// Which kind of port.
        port: &'static str,
        /// Service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Sending failed (no memory left to loan, or the connection broke).
    #[error("send on `{service}` failed: {reason}")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Receiving failed.
    #[error("receive on `{service}` failed: {reason}")]
    Receive {
        /// Service name.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
}

/// A validated run identifier; part of every service name and of the prefix.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RunId(String);

impl RunId {
    /// Accepts `[a-z0-9-]{1,24}`.
    pub fn new(id: &str) -> Result<RunId, BusError> {
        let ok = !id.is_empty()
            && id.len() <= 24
            && id
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if ok {
            Ok(RunId(id.to_string()))
        } else {
            Err(BusError::InvalidRunId(id.to_string()))
        }
    }

    /// A fresh id from the pid, a process-wide counter and the clock,
    /// unique on this host even for runs started in the same nanosecond.
    pub fn fresh(tag: &str) -> RunId {
        static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let t = crate::header::monotonic_ns();
        let tag: String = tag
            .bytes()
            .filter(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
            .take(8)
            .map(char::from)
            .collect();
        RunId(format!(
            "{tag}-{:x}-{n:x}{:03x}",
            std::process::id(),
            t & 0xfff
        ))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 file prefix of this run.
    pub fn prefix(&self) -> String {
        format!("elh_{}_", self.0.replace('-', "_"))
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The services of a run.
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
}

impl Topic {
    /// The service name under a run.
    pub fn service_name(&self, run: &RunId) -> String {
        let r = run.as_str();
        match self {
            Topic::Sensor(id) => format!("elhplan/{r}/robot{}/sensor", id.0),
            Topic::Motor(id) => format!("elhplan/{r}/robot{}/motor", id.0),
            Topic::Report(id) => format!("elhplan/{r}/robot{}/report", id.0),
            Topic::Action(id) => format!("elhplan/{r}/robot{}/action", id.0),
            Topic::Status => format!("elhplan/{r}/status"),
            Topic::Brief => format!("elhplan/{r}/brief"),
            Topic::WakeSim => format!("elhplan/{r}/sim/wake"),
            Topic::WakeRobot(id) => format!("elhplan/{r}/robot{}/wake", id.0),
            Topic::WakeCoordinator => format!("elhplan/{r}/coordinator/wake"),
        }
    }

    /// Delivery settings both ends agree on.
    pub fn qos(&self) -> Qos {
        match self {
            // Frames and motor commands: the latest matters; lockstep never has
            // more than one in flight, realtime overwrites the oldest.
            Topic::Sensor(_) | Topic::Motor(_) => Qos {
                buffer: 4,
                history: 0,
                safe_overflow: true,
            },
            // Reports and actions carry events nobody may miss; the history
            // hands a late-joining coordinator (or agent) what it missed.
            Topic::Report(_) | Topic::Action(_) => Qos {
                buffer: 64,
                history: 16,
                safe_overflow: false,
            },
            Topic::Status => Qos {
                buffer: 8,
                history: 1,
                safe_overflow: true,
            },
            Topic::Brief => Qos {
                buffer: 2,
                history: 1,
                safe_overflow: true,
            },
            Topic::WakeSim | Topic::WakeRobot(_) | Topic::WakeCoordinator => Qos::default(),
        }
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

/// Registers SIGINT and SIGTERM to set the returned flag. iceoryx2's own
/// signal handling is disabled on every node, so this is the only handler and
/// SIGTERM always stops the process.
pub fn shutdown_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&flag)) {
                tracing::warn!("cannot register signal {sig}: {e}");
            }
        }
        flag
    })
    .clone()
}

/// Whether a shutdown was requested (by a signal or [`request_shutdown`]).
pub fn shutdown_requested() -> bool {
    shutdown_flag().load(Ordering::Relaxed)
}

/// Asks every loop of this process to stop, as a signal would.
pub fn request_shutdown() {
    shutdown_flag().store(true, Ordering::Relaxed);
}

/// The iceoryx2 config of a run: its own prefix, default root.
pub fn run_config(run: &RunId) -> Config {
    let mut config = Config::default();
    match FileName::new(run.prefix().as_bytes()) {
        Ok(prefix) => config.global.prefix = prefix,
        Err(e) => tracing::error!("run prefix rejected by iceoryx2: {e:?}"),
    }
    config
}

/// One process's (or thread's) membership in a run.
pub struct Bus<S: Service> {
    node: Node<S>,
    run: RunId,
}

impl<S: Service> Debug for Bus<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus").field("run", &self.run).finish()
    }
}

impl<S: Service> Bus<S> {
    /// Joins a run: cleans up after dead nodes of the same run, then creates
    /// this node with iceoryx2 signal handling disabled.
    pub fn join(run: &RunId, name: &str) -> Result<Bus<S>, BusError> {
        let config = run_config(run);
        remove_dead_nodes::<S>(&config);
        let node_err = |reason: String| BusError::Node {
            name: name.to_string(),
            reason,
        };
        let node_name = NodeName::new(name).map_err(|e| node_err(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<S>()
            .map_err(|e| node_err(format!("{e:?}")))?;
        Ok(Bus {
            node,
            run: run.clone(),
        })
    }

    /// The run this bus belongs to.
    pub fn run(&self) -> &RunId {
        &self.run
    }

    /// The underlying node, for anything this module does not wrap.
    pub fn node(&self) -> &Node<S> {
        &self.node
    }

    fn pubsub<T>(
        &self,
        topic: Topic,
        qos: Qos,
    ) -> Result<(PubSubFactory<S, T, ()>, String), BusError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        let name = topic.service_name(&self.run);
        let err = |reason: String| BusError::Service {
            service: name.clone(),
            reason,
        };
        let sname = ServiceName::new(&name).map_err(|e| err(format!("{e:?}")))?;
        let factory = self
            .node
            .service_builder(&sname)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(qos.buffer)
            .history_size(qos.history)
            .enable_safe_overflow(qos.safe_overflow)
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| err(format!("{e:?}")))?;
        Ok((factory, name))
    }

    /// A publisher of `T` on `topic`, with the topic's QoS.
    pub fn publisher<T>(&self, topic: Topic) -> Result<Tx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + Default + 'static,
    {
        self.publisher_with(topic, topic.qos())
    }

    /// A publisher with explicit QoS (both ends must use the same).
    pub fn publisher_with<T>(&self, topic: Topic, qos: Qos) -> Result<Tx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + Default + 'static,
    {
        let (factory, service) = self.pubsub::<T>(topic, qos)?;
        let mut builder = factory.publisher_builder().max_loaned_samples(2);
        if !qos.safe_overflow {
            builder = builder.backpressure_strategy(BackpressureStrategy::RetryUntilDelivered);
        }
        let publisher = builder.create().map_err(|e| BusError::Port {
            port: "publisher",
            service: service.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok(Tx {
            publisher,
            service,
            seq: 0,
        })
    }

    /// A subscriber of `T` on `topic`, with the topic's QoS.
    pub fn subscriber<T>(&self, topic: Topic) -> Result<Rx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        self.subscriber_with(topic, topic.qos())
    }

    /// A subscriber with explicit QoS (both ends must use the same).
    pub fn subscriber_with<T>(&self, topic: Topic, qos: Qos) -> Result<Rx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        let (factory, service) = self.pubsub::<T>(topic, qos)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(qos.buffer)
            .create()
            .map_err(|e| BusError::Port {
                port: "subscriber",
                service: service.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Rx {
            subscriber,
            service,
        })
    }

    fn event(
        &self,
        topic: Topic,
    ) -> Result<
        (
            iceoryx2::service::port_factory::event::PortFactory<S>,
            String,
        ),
        BusError,
    > {
        let name = topic.service_name(&self.run);
        let err = |reason: String| BusError::Service {
            service: name.clone(),
            reason,
        };
        let sname = ServiceName::new(&name).map_err(|e| err(format!("{e:?}")))?;
        let factory = self
            .node
            .service_builder(&sname)
            .event()
            .max_notifiers(16)
            .max_listeners(4)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| err(format!("{e:?}")))?;
        Ok((factory, name))
    }

    /// A notifier that wakes whoever listens on `topic`.
    pub fn waker(&self, topic: Topic) -> Result<Waker<S>, BusError> {
        let (factory, service) = self.event(topic)?;
        let notifier = factory
            .notifier_builder()
            .create()
            .map_err(|e| BusError::Port {
                port: "notifier",
                service: service.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Waker { notifier, service })
    }

    /// A listener to block on until someone wakes `topic`.
    pub fn wait_point(&self, topic: Topic) -> Result<WaitPoint<S>, BusError> {
        let (factory, service) = self.event(topic)?;
        let listener = factory
            .listener_builder()
            .create()
            .map_err(|e| BusError::Port {
                port: "listener",
                service: service.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(WaitPoint { listener, service })
    }
}

/// A typed publisher that stamps headers and counts sequence numbers.
pub struct Tx<S: Service, T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<S, T, ()>,
    service: String,
    seq: u64,
}

impl<S: Service, T: Debug + ZeroCopySend + Default + 'static> Tx<S, T> {
    /// Builds the message in shared memory (no copy of `T` through the stack
    /// beyond the default fill) and sends it. Returns the sequence number used.
    pub fn publish(&mut self, fill: impl FnOnce(&mut T, u64)) -> Result<u64, BusError> {
        let err = |reason: String, service: &str| BusError::Send {
            service: service.to_string(),
            reason,
        };
        let mut sample = self
            .publisher
            .loan()
            .map_err(|e| err(format!("{e:?}"), &self.service))?;
        self.seq += 1;
        fill(sample.payload_mut(), self.seq);
        sample
            .send()
            .map_err(|e| err(format!("{e:?}"), &self.service))?;
        Ok(self.seq)
    }

    /// Sends a copy of a ready value.
    pub fn send(&mut self, value: &T) -> Result<u64, BusError>
    where
        T: Clone,
    {
        self.publish(|slot, _| *slot = value.clone())
    }

    /// The next sequence number `publish` will pass.
    pub fn next_seq(&self) -> u64 {
        self.seq + 1
    }

    /// Service name, for logs.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// A typed subscriber.
pub struct Rx<S: Service, T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<S, T, ()>,
    service: String,
}

impl<S: Service, T: Debug + ZeroCopySend + 'static> Rx<S, T> {
    /// Calls `f` on every waiting sample, oldest first, without copying.
    /// Returns how many were seen.
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize, BusError> {
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(BusError::Receive {
                        service: self.service.clone(),
                        reason: format!("{e:?}"),
                    });
                }
            }
        }
    }

    /// Calls `f` on the oldest waiting sample only.
    pub fn take_one<R>(&self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, BusError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(f(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(BusError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Copies out the newest waiting sample, dropping older ones.
    pub fn latest(&self) -> Result<Option<T>, BusError>
    where
        T: Clone,
    {
        let mut last = None;
        self.drain(|m| last = Some(m.clone()))?;
        Ok(last)
    }

    /// Service name, for logs.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Wakes listeners of one event service.
pub struct Waker<S: Service> {
    notifier: Notifier<S>,
    service: String,
}

impl<S: Service> Waker<S> {
    /// Wakes every listener; failures are reported, never fatal for the caller.
    pub fn wake(&self) -> Result<(), BusError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| BusError::Send {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })
    }
}

/// Blocks until woken.
pub struct WaitPoint<S: Service> {
    listener: Listener<S>,
    service: String,
}

impl<S: Service> WaitPoint<S> {
    /// Waits up to `timeout` for a wake-up; `true` if woken. Drains all
    /// pending wake-ups so one wait consumes a burst.
    /// A signal arriving during the wait (EINTR) is a spurious wake-up, not
    /// an error: the caller checks its shutdown flag and waits again.
    pub fn wait(&self, timeout: Duration) -> Result<bool, BusError> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n > 0),
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(BusError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Consumes pending wake-ups without blocking; `true` if there were any.
    pub fn try_consume(&self) -> Result<bool, BusError> {
        let n = self
            .listener
            .try_wait(|_| {})
            .map_err(|e| BusError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(n > 0)
    }
}

/// Removes the resources of dead nodes under this config (a SIGKILLed
/// process leaves its node and ports behind). Returns how many were removed.
pub fn remove_dead_nodes<S: Service>(config: &Config) -> usize {
    let mut dead = Vec::new();
    let listed = Node::<S>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list nodes: {e:?}");
    }
    let mut removed = 0;
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => removed += 1,
            Err(e) => tracing::warn!("cannot remove a dead node's resources: {e:?}"),
        }
    }
    removed
}

/// Directories where iceoryx2 keeps a run's files.
fn resource_dirs(config: &Config) -> Vec<PathBuf> {
    let root = PathBuf::from(config.global.root_path().to_string());
    vec![root, PathBuf::from("/dev/shm")]
}

fn remove_matching(dir: &StdPath, prefix: &str, removed: &mut usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            remove_matching(&path, prefix, removed);
        } else if name.starts_with(prefix) && std::fs::remove_file(&path).is_ok() {
            *removed += 1;
        }
    }
}

/// Removes every file of a run (call after all its processes ended, or to
/// clean up after a crashed run). Returns how many files were removed.
pub fn remove_run_files(run: &RunId) -> usize {
    let config = run_config(run);
    remove_dead_nodes::<ipc::Service>(&config);
    let mut removed = 0;
    for dir in resource_dirs(&config) {
        remove_matching(&dir, &run.prefix(), &mut removed);
    }
    removed
}

/// Counts the files a run still has on disk (tests use it to prove cleanup).
pub fn count_run_files(run: &RunId) -> usize {
    fn count(dir: &StdPath, prefix: &str, n: &mut usize) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if kind.is_dir() {
                count(&entry.path(), prefix, n);
            } else if entry.file_name().to_string_lossy().starts_with(prefix) {
                *n += 1;
            }
        }
    }
    let config = run_config(run);
    let mut n = 0;
    for dir in resource_dirs(&config) {
        count(&dir, &run.prefix(), &mut n);
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorFrame;

    #[test]
    fn run_ids() {
        assert!(RunId::new("abc-1").is_ok());
        assert!(RunId::new("").is_err());
        assert!(RunId::new("UPPER").is_err());
        assert!(RunId::new("a/b").is_err());
        assert!(RunId::new(&"x".repeat(25)).is_err());
        let f = RunId::fresh("Test!");
        assert!(RunId::new(f.as_str()).is_ok(), "{f}");
        assert_eq!(RunId::new("a-b").unwrap().prefix(), "elh_a_b_");
    }

    #[test]
    fn local_round_trip_and_cleanup() {
        let run = RunId::fresh("unit");
        {
            let bus = Bus::<local::Service>::join(&run, "unit").unwrap();
            let mut tx = bus
                .publisher::<SensorFrame>(Topic::Sensor(RobotId(0)))
                .unwrap();
            let rx = bus
                .subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))
                .unwrap();
            for tick in 0..3 {
                tx.publish(|f, seq| {
                    f.header = crate::Header::new(0, seq, tick);
                })
                .unwrap();
            }
            let mut ticks = vec![];
            rx.drain(|f| ticks.push(f.header.tick)).unwrap();
            assert_eq!(ticks, vec![0, 1, 2]);
            assert!(rx.latest().unwrap().is_none());
        }
        remove_run_files(&run);
        assert_eq!(count_run_files(&run), 0);
    }
}
