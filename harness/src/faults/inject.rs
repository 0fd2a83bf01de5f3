//! Fault injection while an episode runs: the probe thread that says when
//! each fault is due, and the launcher-side state that applies them and
//! works out what each cost.

use super::{Fault, FaultKind, FaultRecord, Outage, OutageSwitch};
use coordinator::reasoner::Reasoner;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use shared_types::header::unix_ms;

/// What the probe thread saw, shared with the launcher.
#[derive(Default)]
struct ProbeShared {
    stop: std::sync::atomic::AtomicBool,
    /// When goal units were satisfied: (Unix ms, units satisfied then).
    progress: std::sync::Mutex<Vec<(u64, u16)>>,
}

/// Watches the run's `EpisodeStatus` as the launcher (a reader the service
/// table counts) and says when each fault is due: its own thread, polling
/// every 0.5 ms, so a fault lands within a tick or two of its due tick even
/// in lockstep.
struct Probe {
    shared: Arc<ProbeShared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Probe {
    /// Starts watching; `(index, due tick)` of each fault, and where to say
    /// it is due (with the sim tick then).
    fn start(
        run: &shared_types::bus::RunId,
        mut due: Vec<(usize, u64)>,
        fire: tokio::sync::mpsc::UnboundedSender<(usize, u64)>,
    ) -> Probe {
        use iceoryx2::prelude::ipc;
        use shared_types::bus::{Bus, Topic};
        due.sort_by_key(|(_, t)| std::cmp::Reverse(*t));
        let shared = Arc::new(ProbeShared::default());
        let s = Arc::clone(&shared);
        let run = run.clone();
        let thread = std::thread::Builder::new()
            .name("fault-probe".into())
            .spawn(move || {
                let started = std::time::Instant::now();
                let bus = loop {
                    match Bus::<ipc::Service>::join(&run, "launcher-faults") {
                        Ok(b) => break b,
                        Err(e) if started.elapsed() > Duration::from_secs(10) => {
                            tracing::error!("fault probe: joining the run: {e}; no fault fires");
                            return;
                        }
                        Err(_) => std::thread::sleep(Duration::from_millis(20)),
                    }
                };
                let status = match bus.subscriber::<shared_types::EpisodeStatus>(Topic::Status) {
                    Ok(s) => s,
                    Err(e) => {
                        tracing::error!("fault probe: the status service: {e}; no fault fires");
                        return;
                    }
                };
                let mut satisfied = 0u16;
                while !s.stop.load(Ordering::Relaxed) {
                    match status.latest() {
                        Ok(Some(st)) => {
                            if st.satisfied > satisfied {
                                satisfied = st.satisfied;
                                if let Ok(mut p) = s.progress.lock() {
                                    p.push((unix_ms(), satisfied));
                                }
                            }
                            while due.last().is_some_and(|(_, t)| st.header.tick >= *t) {
                                if let Some((i, _)) = due.pop() {
                                    let _ = fire.send((i, st.header.tick));
                                }
                            }
                            if st.done == 1 {
                                return;
                            }
                        }
                        Ok(None) => {}
                        Err(e) => tracing::debug!("fault probe: {e}"),
                    }
                    std::thread::sleep(Duration::from_micros(500));
                }
            })
            .ok();
        if thread.is_none() {
            tracing::error!("fault probe: could not start its thread; no fault fires");
        }
        Probe { shared, thread }
    }

    /// Stops the thread; when goal units were satisfied.
    fn finish(mut self) -> Vec<(u64, u16)> {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.shared
            .progress
            .lock()
            .map(|p| p.clone())
            .unwrap_or_default()
    }
}

/// The faults of one episode while it runs: when each is due, what fired,
/// agents paused, the outage switch.
pub(crate) struct FaultState {
    faults: Vec<Fault>,
    /// One per fault, in order.
    pub(crate) records: Vec<FaultRecord>,
    probe: Option<Probe>,
    /// Paused agents and when they continue.
    paused: Vec<(std::time::Instant, String)>,
    outage: Option<OutageSwitch>,
    /// The coordinator task was aborted by a fault (not crashed by itself).
    pub(crate) coordinator_killed: bool,
    fire_tx: tokio::sync::mpsc::UnboundedSender<(usize, u64)>,
    fire_rx: tokio::sync::mpsc::UnboundedReceiver<(usize, u64)>,
}

/// What the launcher must do for a fault that fired.
pub(crate) enum Action {
    /// Nothing more (the fault was applied here).
    None,
    /// Abort the coordinator task (the restart policy takes over).
    AbortCoordinator,
}

impl FaultState {
    /// The faults of an episode with this `seed` and `horizon`; wraps
    /// `reasoner` when an outage is among them.
    pub(crate) fn new(
        faults: &[Fault],
        seed: u64,
        horizon: u32,
        robots: u8,
        reasoner: Arc<dyn Reasoner>,
    ) -> (FaultState, Arc<dyn Reasoner>) {
        let given = faults;
        let faults: Vec<Fault> = given
            .iter()
            .enumerate()
            .map(|(i, f)| f.for_episode(i, seed, robots))
            .collect();
        let records = given
            .iter()
            .zip(&faults)
            .enumerate()
            .map(|(i, (f, resolved))| FaultRecord {
                fault: f.to_string(),
                robot: resolved.robot(),
                due_tick: f.tick(i, seed, horizon),
                ..FaultRecord::default()
            })
            .collect();
        let (reasoner, outage) = if faults
            .iter()
            .any(|f| matches!(f.kind, FaultKind::LlmOutage { .. }))
        {
            let (r, switch) = Outage::wrap(reasoner);
            (r as Arc<dyn Reasoner>, Some(switch))
        } else {
            (reasoner, None)
        };
        let (fire_tx, fire_rx) = tokio::sync::mpsc::unbounded_channel();
        (
            FaultState {
                faults,
                records,
                probe: None,
                paused: Vec::new(),
                outage,
                coordinator_killed: false,
                fire_tx,
                fire_rx,
            },
            reasoner,
        )
    }

    /// Starts watching the run's ticks (once the sim is up).
    pub(crate) fn arm(&mut self, run: &shared_types::bus::RunId) {
        if self.faults.is_empty() || self.probe.is_some() {
            return;
        }
        let due = self
            .records
            .iter()
            .enumerate()
            .map(|(i, r)| (i, r.due_tick))
            .collect();
        self.probe = Some(Probe::start(run, due, self.fire_tx.clone()));
    }

    /// The next fault due, with the sim tick when it was seen due (never
    /// ready while there are no faults).
    pub(crate) async fn next_due(&mut self) -> (usize, u64) {
        match self.fire_rx.recv().await {
            Some(x) => x,
            // unreachable while `fire_tx` lives in self; never resolve
            None => std::future::pending().await,
        }
    }

    /// Applies fault `i`, seen due at sim tick `tick`.
    pub(crate) fn fire(
        &mut self,
        i: usize,
        tick: u64,
        children: &mut crate::launch::Children,
    ) -> Action {
        let Some(fault) = self.faults.get(i).copied() else {
            return Action::None;
        };
        let mut action = Action::None;
        let applied = match fault.kind {
            FaultKind::KillAgent { robot } => children
                .signal(&format!("agent{robot}"), libc::SIGKILL)
                .is_some(),
            FaultKind::StopAgent { robot, pause } => {
                let name = format!("agent{robot}");
                let ok = children.signal(&name, libc::SIGSTOP).is_some();
                if ok {
                    self.paused.push((std::time::Instant::now() + pause, name));
                }
                ok
            }
            FaultKind::RestartCoordinator => {
                self.coordinator_killed = true;
                action = Action::AbortCoordinator;
                true
            }
            FaultKind::LlmOutage { outage } => {
                if let Some(s) = &self.outage {
                    s.start(outage);
                }
                true
            }
        };
        if applied {
            tracing::warn!(tick, "injected fault {fault}");
            if let Some(r) = self.records.get_mut(i) {
                r.fired_tick = Some(tick);
                r.fired_unix_ms = unix_ms();
            }
        } else {
            tracing::warn!(
                tick,
                "fault {fault}: its process is not running; not injected"
            );
        }
        action
    }

    /// Continues paused agents whose pause is over (`all`: every one, at
    /// the end of the episode, so none is left stopped).
    pub(crate) fn resume_due(&mut self, children: &mut crate::launch::Children, all: bool) {
        let now = std::time::Instant::now();
        self.paused.retain(|(at, name)| {
            if all || *at <= now {
                children.signal(name, libc::SIGCONT);
                false
            } else {
                true
            }
        });
    }

    /// Fills in what each fault cost, from the coordinator's lost and
    /// re-joined robots and the goal progress the probe saw.
    pub(crate) fn finish(
        &mut self,
        lost: &[coordinator::runtime::RobotEvent],
        rejoined: &[coordinator::runtime::RobotEvent],
    ) {
        let progress = self.probe.take().map(Probe::finish).unwrap_or_default();
        for (f, r) in self.faults.iter().zip(&mut self.records) {
            if r.fired_tick.is_none() {
                continue;
            }
            let at = r.fired_unix_ms;
            let after = |events: &[coordinator::runtime::RobotEvent], robot: u8| {
                events
                    .iter()
                    .filter(|e| e.robot == robot && e.unix_ms >= at)
                    .map(|e| e.unix_ms - at)
                    .min()
            };
            if let Some(robot) = f.robot() {
                r.detect_ms = after(lost, robot);
                r.rejoin_ms = after(rejoined, robot);
            }
            r.progress_ms = progress.iter().find(|(t, _)| *t >= at).map(|(t, _)| t - at);
        }
    }
}
