//! The typed bus: the services of one run, under one prefix.
//!
//! Every run gets its own iceoryx2 config prefix (`elh_<run>_`), so parallel
//! runs and tests never see each other, and its files can be removed as a
//! set. Service names follow `elhplan/<run>/<robot>/<topic>`.
//!
//! Generic over the service type: `ipc::Service` between processes,
//! `local::Service` for threads of one process (bench fast path, unit tests).

mod bundles;
mod files;
mod ports;
pub(crate) mod run;
mod services;
mod signals;
mod watch;

pub use bundles::{AgentPorts, CommandPorts, HalPorts, PlannerPorts};
pub use files::{
    CleanReport, LiveNode, RUN_PREFIX, clean_dead_runs, count_run_files, live_nodes, live_runs,
    remove_dead_nodes, remove_run_files, restrict_run_files, run_files, run_is_live,
};
pub use ports::{Rx, Tx, WaitPoint, Waker};
pub use run::{
    BUS_DOMAIN_ENV, BUS_ROOT_ENV, RunId, base_config, bus_domain, bus_root, ensure_bus_root,
    run_config,
};
pub use services::{Pattern, Qos, Role, SERVICES, ServiceDef, Span, TOPOLOGY, Topic, Topology};
pub use signals::{
    PARENT_PID_ENV, exit_with_parent, request_shutdown, shutdown_flag, shutdown_requested,
};
pub use watch::{
    AGENT_NODE_PREFIX, COORDINATOR_NODE, DOUBT_LIMIT, HAL_NODE, WATCH_PERIOD, exit_when_gone,
    is_agent_node, is_hal_node,
};

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::fmt::Debug;
use thiserror::Error;

/// Errors opening or using the bus. iceoryx2's own errors are kept as text
/// because they are many small enums; the variant says which step failed.
#[derive(Debug, Error)]
pub enum BusError {
    /// The run id has characters that cannot be part of a file name.
    #[error("invalid run id `{0}`: use 1-24 of [a-z0-9-]")]
    InvalidRunId(String),
    /// The bus domain (`ELHPLAN_BUS_DOMAIN`) is not a short lowercase tag.
    #[error("invalid bus domain `{0}` (ELHPLAN_BUS_DOMAIN): use 1-8 of [a-z0-9]")]
    InvalidDomain(String),
    /// This user's bus root (see [`bus_root`]) is not a directory only this
    /// user can write: another user's, a link, or open to others.
    #[error(
        "the bus root {path} cannot be used: {reason}; remove it, or set {BUS_ROOT_ENV} to a directory of yours (mode 0700) for every process of the run"
    )]
    UnsafeRoot {
        /// The directory.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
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
    /// The service exists with settings other than the service table's:
    /// someone else created it first (a squatter, or a process of another
    /// build). Using it would break the one-writer-per-service guarantee.
    #[error("service `{service}` was created with other settings than the table's: {mismatch}")]
    Mismatch {
        /// Service name.
        service: String,
        /// What differs, `field: found X, table says Y`.
        mismatch: String,
    },
    /// An owned service (one declared writer, see `ServiceDef::owned`)
    /// already has a live writer when its owner attaches: a stray process
    /// took the one writer slot (maybe after creating the service with the
    /// table's own settings), or a second copy of the owner runs.
    #[error(
        "service `{service}` already has a writer ({holder}) and admits only its owner: \
         stop that process, then start this one again (`elhplan clean` removes what dead runs left)"
    )]
    Squatted {
        /// Service name.
        service: String,
        /// Who holds the slot: `node <name>, pid <pid>` where known.
        holder: String,
    },
    /// A node of a singleton role (the coordinator) is already alive on the
    /// run; a second one would double every command.
    #[error(
        "another `{name}` (pid {pid}) is alive on run `{run}`; stop it first (a stopped, SIGSTOPped process counts as alive)"
    )]
    Duplicate {
        /// Node name.
        name: String,
        /// The run.
        run: String,
        /// The other node's pid (0 if unknown).
        pid: i32,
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

/// Exit status of an owner process (an agent) that could not take its
/// writer slot because another live process holds it (sysexits' NOPERM):
/// its supervisor ends the episode safely instead of restarting it again.
pub const EXIT_SLOT_HELD: i32 = 77;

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
        ensure_bus_root(&bus_root())?;
        let config = run_config(run);
        remove_dead_nodes::<S>(&config);
        let node_err = |reason: String| BusError::Node {
            name: name.to_string(),
            reason,
        };
        // iceoryx2 waits without end on a node counter another user created
        // empty where the run's must go: refuse first, naming file and owner.
        if let Some((path, uid)) = files::foreign_files(run).first() {
            return Err(node_err(format!(
                "{} belongs to uid {uid}, not to you: another user created a file of this run first (choose another run id, or let `elhplan run` pick one)",
                path.display()
            )));
        }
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

    /// Joins a run as its only node named `name` (the coordinator): refuses
    /// with [`BusError::Duplicate`] when another node of that name is alive
    /// on the run, before or right after this node is created (two starting
    /// at once both refuse, which is safe).
    pub fn join_unique(run: &RunId, name: &str) -> Result<Bus<S>, BusError> {
        let config = run_config(run);
        remove_dead_nodes::<S>(&config);
        let other = |bus: Option<&Bus<S>>| {
            live_nodes::<S>(&config)
                .into_iter()
                .find(|n| n.name == name && bus.is_none_or(|b| n.id != Some(*b.node.id())))
        };
        let duplicate = |n: LiveNode| BusError::Duplicate {
            name: name.to_string(),
            run: run.to_string(),
            pid: n.pid,
        };
        if let Some(n) = other(None) {
            return Err(duplicate(n));
        }
        let bus = Self::join(run, name)?;
        // Another process may have passed the first check at the same time.
        if let Some(n) = other(Some(&bus)) {
            return Err(duplicate(n));
        }
        Ok(bus)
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
        let def = topic.def();
        let err = |reason: String| BusError::Service {
            service: name.clone(),
            reason,
        };
        let sname = ServiceName::new(&name).map_err(|e| err(format!("{e:?}")))?;
        let factory = self
            .node
            .service_builder(&sname)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(def.reader_max_buffer(qos))
            .history_size(qos.history)
            .enable_safe_overflow(qos.safe_overflow)
            .max_publishers(def.max_writers())
            .max_subscribers(def.max_readers())
            .max_nodes(def.max_nodes())
            .open_or_create()
            .map_err(|e| {
                use iceoryx2::service::builder::publish_subscribe::{
                    PublishSubscribeCreateError as Create, PublishSubscribeOpenError as Open,
                    PublishSubscribeOpenOrCreateError as E,
                };
                let half_made = matches!(
                    e,
                    E::PublishSubscribeOpenError(Open::HangsInCreation)
                        | E::PublishSubscribeCreateError(Create::HangsInCreation)
                );
                if matches!(e, E::PublishSubscribeOpenError(Open::IncompatibleTypes)) {
                    return err(format!(
                        "{e:?}: the service carries another version of `{}` than this build's: \
                         a process of another ELHPlan build made it; run every process of a run \
                         from one build (WIRE.md gives each message's type name and version)",
                        core::any::type_name::<T>()
                            .rsplit("::")
                            .next()
                            .unwrap_or("?")
                    ));
                }
                err(open_failure(&e, half_made))
            })?;
        let sc = factory.static_config();
        check_settings(
            &name,
            &[
                ("max publishers", sc.max_publishers(), def.max_writers()),
                ("max subscribers", sc.max_subscribers(), def.max_readers()),
                ("max nodes", sc.max_nodes(), def.max_nodes()),
                ("history", sc.history_size(), qos.history),
                (
                    "subscriber buffer",
                    sc.subscriber_max_buffer_size(),
                    def.reader_max_buffer(qos),
                ),
                (
                    "safe overflow",
                    usize::from(sc.has_safe_overflow()),
                    usize::from(qos.safe_overflow),
                ),
            ],
        )?;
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
        let blocking = !qos.safe_overflow;
        self.publisher_built(topic, qos, blocking)
    }

    /// A publisher that never waits for a slow reader, even on a service
    /// that loses nothing (reports): a full reader buffer drops the sample for
    /// that reader. For control loops, which must not block on the planner.
    pub fn publisher_nonblocking<T>(&self, topic: Topic) -> Result<Tx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + Default + 'static,
    {
        self.publisher_built(topic, topic.qos(), false)
    }

    fn publisher_built<T>(
        &self,
        topic: Topic,
        qos: Qos,
        blocking: bool,
    ) -> Result<Tx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + Default + 'static,
    {
        let (factory, service) = self.pubsub::<T>(topic, qos)?;
        let owned = topic.def().owned();
        if owned {
            self.check_no_writer(&factory, &service)?;
        }
        let mut builder = factory.publisher_builder().max_loaned_samples(2);
        builder = builder.backpressure_strategy(if blocking {
            BackpressureStrategy::RetryUntilDelivered
        } else {
            BackpressureStrategy::DiscardData
        });
        let publisher = builder.create().map_err(|e| {
            if owned
                && matches!(
                    e,
                    iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers
                )
            {
                // a squatter attached between the check and here
                BusError::Squatted {
                    holder: self.writers_of(&factory),
                    service: service.clone(),
                }
            } else {
                BusError::Port {
                    port: "publisher",
                    service: service.clone(),
                    reason: format!("{e:?}"),
                }
            }
        })?;
        Ok(Tx::new(publisher, service))
    }

    /// The owner's check before it takes the one writer slot of an owned
    /// service: whoever created the service (a reader that started first, as
    /// the coordinator does for reports, or a squatter with the table's own
    /// settings), no other process may hold the slot. Dead writers do not
    /// count: [`Bus::join`] removed dead nodes' ports, so a restarted owner
    /// takes its service back even while readers kept it alive.
    fn check_no_writer<T>(
        &self,
        factory: &PubSubFactory<S, T, ()>,
        service: &str,
    ) -> Result<(), BusError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        if factory.dynamic_config().number_of_publishers() == 0 {
            return Ok(());
        }
        // A writer that died since this node joined: clear it and look again.
        if remove_dead_nodes::<S>(&run_config(&self.run)) > 0
            && factory.dynamic_config().number_of_publishers() == 0
        {
            return Ok(());
        }
        Err(BusError::Squatted {
            service: service.to_string(),
            holder: self.writers_of(factory),
        })
    }

    /// Who writes on `topic` (`node <name>, pid <pid>` each, `;` between):
    /// a supervisor names a slot's holder with it when an owner is refused.
    pub fn writers<T>(&self, topic: Topic) -> Result<String, BusError>
    where
        T: Debug + ZeroCopySend + Default + 'static,
    {
        let (factory, _) = self.pubsub::<T>(topic, topic.qos())?;
        Ok(self.writers_of(&factory))
    }

    /// `node <name>, pid <pid>` of every publisher of a service, for messages.
    fn writers_of<T>(&self, factory: &PubSubFactory<S, T, ()>) -> String
    where
        T: Debug + ZeroCopySend + 'static,
    {
        let mut ids = Vec::new();
        factory.dynamic_config().list_publishers(|p| {
            ids.push(p.node_id);
            CallbackProgression::Continue
        });
        let nodes = live_nodes::<S>(&run_config(&self.run));
        let text: Vec<String> = ids
            .iter()
            .map(
                |id| match nodes.iter().find(|n| n.id.as_ref() == Some(id)) {
                    Some(n) if n.known => format!("node `{}`, pid {}", n.name, n.pid),
                    _ => "a node of unknown name".to_string(),
                },
            )
            .collect();
        if text.is_empty() {
            "a process that just attached".to_string()
        } else {
            text.join("; ")
        }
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
        self.subscriber_buffered(topic, qos, qos.buffer)
    }

    /// An observer's subscriber (a recorder): it may keep the service's
    /// [`ServiceDef::observer_buffer`](services::ServiceDef) samples unread,
    /// where participants keep the latest few.
    pub fn observer_subscriber<T>(&self, topic: Topic) -> Result<Rx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        let qos = topic.qos();
        self.subscriber_buffered(topic, qos, topic.def().reader_max_buffer(qos))
    }

    fn subscriber_buffered<T>(
        &self,
        topic: Topic,
        qos: Qos,
        buffer: usize,
    ) -> Result<Rx<S, T>, BusError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        let (factory, service) = self.pubsub::<T>(topic, qos)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| BusError::Port {
                port: "subscriber",
                service: service.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Rx::new(subscriber, service))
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
        let def = topic.def();
        let err = |reason: String| BusError::Service {
            service: name.clone(),
            reason,
        };
        let sname = ServiceName::new(&name).map_err(|e| err(format!("{e:?}")))?;
        let factory = self
            .node
            .service_builder(&sname)
            .event()
            .max_notifiers(def.max_writers())
            .max_listeners(def.max_readers())
            .max_nodes(def.max_nodes())
            .open_or_create()
            .map_err(|e| {
                use iceoryx2::service::builder::event::{
                    EventOpenError as Open, EventOpenOrCreateError as E,
                };
                let half_made = matches!(e, E::EventOpenError(Open::HangsInCreation));
                err(open_failure(&e, half_made))
            })?;
        let sc = factory.static_config();
        check_settings(
            &name,
            &[
                ("max notifiers", sc.max_notifiers(), def.max_writers()),
                ("max listeners", sc.max_listeners(), def.max_readers()),
                ("max nodes", sc.max_nodes(), def.max_nodes()),
            ],
        )?;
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
        Ok(Waker::new(notifier, service))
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
        Ok(WaitPoint::new(listener, service))
    }
}

/// Compares a service's static settings `(field, found, table)` with the
/// table's. iceoryx2 only checks that an existing service admits *at least*
/// what the opener asks for, so a squatter that created the service with room
/// for more writers would otherwise go unnoticed.
fn check_settings(service: &str, fields: &[(&str, usize, usize)]) -> Result<(), BusError> {
    let diffs: Vec<String> = fields
        .iter()
        .filter(|(_, found, want)| found != want)
        .map(|(field, found, want)| format!("{field}: found {found}, table says {want}"))
        .collect();
    if diffs.is_empty() {
        Ok(())
    } else {
        Err(BusError::Mismatch {
            service: service.to_string(),
            mismatch: diffs.join("; "),
        })
    }
}

/// Why a service could not be opened or made, for the user: iceoryx2's own
/// error, and for a service left half made (its creator died while making
/// it, which iceoryx2 never finishes or removes; or is still slow at it)
/// what to do about it.
fn open_failure(e: &impl Debug, half_made: bool) -> String {
    if half_made {
        format!(
            "{e:?}: this service is half made: a process died while creating it (or is still at it); \
             stop every process of this run, then `elhplan clean` removes it (or use another run id)"
        )
    } else {
        format!("{e:?}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorFrame;
    use crate::ids::RobotId;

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
        let d = RunId::in_domain("a-b", Some("hosta")).unwrap();
        assert_eq!(d.prefix(), "elh_a_b.hosta_");
        assert_eq!(d.as_str(), "a-b");
        assert_eq!(
            Topic::Brief.service_name(&d),
            Topic::Brief.service_name(&RunId::new("a-b").unwrap()),
            "service names (and so zenoh keys) do not depend on the domain"
        );
        for bad in ["", "Host", "a.b", "toolongname"] {
            let e = RunId::in_domain("r", Some(bad)).unwrap_err().to_string();
            assert!(e.contains("ELHPLAN_BUS_DOMAIN"), "{e}");
        }
    }

    /// A wait shorter than a microsecond returns at once with nothing
    /// pending: iceoryx2 would take its whole microseconds (zero) as "no
    /// timeout" and block until someone wakes the listener.
    #[test]
    fn a_sub_microsecond_wait_returns_instead_of_blocking() {
        let run = RunId::fresh("subus");
        let (tx, rx) = std::sync::mpsc::channel();
        let r = run.clone();
        std::thread::spawn(move || {
            let bus = Bus::<ipc::Service>::join(&r, "waiter").unwrap();
            let point = bus.wait_point(Topic::WakeSim).unwrap();
            for ns in [0, 1, 500, 999] {
                let woken = point.wait(std::time::Duration::from_nanos(ns)).unwrap();
                let _ = tx.send((ns, woken));
            }
        });
        for ns in [0, 1, 500, 999] {
            let got = rx.recv_timeout(std::time::Duration::from_secs(5));
            assert_eq!(got, Ok((ns, false)), "a {ns} ns wait blocked");
        }
        remove_run_files(&run);
    }

    #[test]
    fn a_node_file_another_user_created_first_is_named_with_its_owner() {
        use std::os::unix::fs::MetadataExt;
        // Only root can make a file owned by another user to test with.
        if run::my_uid() != Some(0) {
            eprintln!("skipped: needs root to chown a file to another user");
            return;
        }
        // The node counter's name after the prefix, from a run that made one.
        let probe = RunId::fresh("probe");
        let bus = Bus::<ipc::Service>::join(&probe, "probe").unwrap();
        let suffix = run_files(&probe)
            .iter()
            .filter_map(|p| p.file_name()?.to_str().map(str::to_string))
            .find(|n| n.ends_with("global_mgmt"))
            .and_then(|n| n.strip_prefix(&probe.prefix()).map(str::to_string))
            .expect("a node counter file");
        drop(bus);
        remove_run_files(&probe);
        let run = RunId::fresh("squatted");
        let path = std::path::Path::new("/dev/shm").join(format!("{}{suffix}", run.prefix()));
        std::fs::write(&path, b"").unwrap();
        std::os::unix::fs::chown(&path, Some(65534), Some(65534)).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().uid(), 65534);
        let t = std::time::Instant::now();
        let e = Bus::<ipc::Service>::join(&run, "victim")
            .unwrap_err()
            .to_string();
        let _ = std::fs::remove_file(&path);
        assert!(
            e.contains("uid 65534") && e.contains(&path.display().to_string()),
            "{e}"
        );
        assert!(
            t.elapsed() < std::time::Duration::from_secs(10),
            "{:?}",
            t.elapsed()
        );
    }

    #[test]
    fn two_domains_of_one_run_are_two_buses() {
        let id = RunId::fresh("dom");
        let a = RunId::in_domain(id.as_str(), Some("ha")).unwrap();
        let b = RunId::in_domain(id.as_str(), Some("hb")).unwrap();
        let bus_a = Bus::<ipc::Service>::join(&a, "unit-a").unwrap();
        let bus_b = Bus::<ipc::Service>::join(&b, "unit-b").unwrap();
        let topic = Topic::Sensor(RobotId(0));
        // each domain has its own owner slot: both may hold the one writer
        let mut tx_a = bus_a.publisher::<SensorFrame>(topic).unwrap();
        let _tx_b = bus_b.publisher::<SensorFrame>(topic).unwrap();
        let rx_b = bus_b.subscriber::<SensorFrame>(topic).unwrap();
        tx_a.publish(|f, seq| f.header.seq = seq).unwrap();
        assert_eq!(
            rx_b.drain(|_| {}).unwrap(),
            0,
            "domain b saw domain a's sample"
        );
        assert!(!run_files(&a).is_empty());
        assert!(run_files(&b).iter().all(|p| !run_files(&a).contains(p)));
        drop((tx_a, _tx_b, rx_b, bus_a, bus_b));
        remove_run_files(&a);
        remove_run_files(&b);
        assert_eq!(count_run_files(&a) + count_run_files(&b), 0);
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

    /// Makes the status service by hand, as a process outside the table
    /// would: with payload `T` and room for `max_publishers` writers, every
    /// other setting the table's.
    fn status_made_by_hand<T: iceoryx2::prelude::ZeroCopySend + Debug + 'static>(
        bus: &Bus<local::Service>,
        run: &RunId,
        max_publishers: usize,
    ) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<local::Service, T, ()>
    {
        let name = Topic::Status.service_name(run);
        let def = Topic::Status.def();
        let qos = def.qos();
        bus.node()
            .service_builder(&ServiceName::new(&name).unwrap())
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(def.reader_max_buffer(qos))
            .history_size(qos.history)
            .enable_safe_overflow(qos.safe_overflow)
            .max_publishers(max_publishers)
            .max_subscribers(def.max_readers())
            .max_nodes(def.max_nodes())
            .create()
            .unwrap()
    }

    /// A message of another version (another type name) on a service: the
    /// refusal says it is another build's, not only iceoryx2's variant.
    #[test]
    fn a_service_of_another_message_version_is_refused_by_name() {
        let run = RunId::fresh("oldver");
        let bus = Bus::<local::Service>::join(&run, "old-build").unwrap();
        // another build's status: same limits, another payload type
        let _old = status_made_by_hand::<u64>(&bus, &run, Topic::Status.def().max_writers());
        let Err(err) = bus.subscriber::<crate::EpisodeStatus>(Topic::Status) else {
            panic!("another message type was accepted");
        };
        let text = err.to_string();
        assert!(
            text.contains("another version of `EpisodeStatus`") && text.contains("one build"),
            "{text}"
        );
    }

    #[test]
    fn a_service_created_with_other_limits_is_refused() {
        let run = RunId::fresh("squat");
        let bus = Bus::<local::Service>::join(&run, "squatter").unwrap();
        let name = Topic::Status.service_name(&run);
        // The squatter creates the status service with room for 8 writers.
        let _squat = status_made_by_hand::<crate::EpisodeStatus>(&bus, &run, 8);
        let Err(err) = bus.subscriber::<crate::EpisodeStatus>(Topic::Status) else {
            panic!("a squatted service was accepted");
        };
        let text = err.to_string();
        assert!(matches!(err, BusError::Mismatch { .. }), "{text}");
        assert!(
            text.contains(&name) && text.contains("max publishers: found 8"),
            "{text}"
        );
    }

    #[test]
    fn a_second_coordinator_is_refused() {
        let run = RunId::fresh("dup");
        let first = Bus::<ipc::Service>::join_unique(&run, "coordinator").unwrap();
        let second = Bus::<ipc::Service>::join_unique(&run, "coordinator");
        assert!(
            matches!(second, Err(BusError::Duplicate { .. })),
            "{second:?}"
        );
        drop(first);
        let third = Bus::<ipc::Service>::join_unique(&run, "coordinator").unwrap();
        drop(third);
        remove_run_files(&run);
        assert_eq!(count_run_files(&run), 0);
    }
}
