//! The iceoryx2 side of the coordinator. Ports are `!Send`, so two threads
//! own them, each on a node of its own: the inbound thread forwards
//! validated reports and statuses to the event loop; the outbound thread
//! blocks on the event loop's queue and publishes each command the moment
//! it is queued (no poll between a validated answer and the robot).

use super::*;

pub(super) enum BusIn {
    Brief(Box<TaskBrief>),
    /// Every per-robot port exists: agents may start now without losing a report.
    Ready,
    Report(Box<AgentReport>),
    Status(EpisodeStatus),
    /// The operator stop changed: engaged (`true`) or released, and why.
    Estop(bool, String),
    Rejected(&'static str),
    Failed(String),
    /// A command is on the bus: its robot, its number, and nanoseconds
    /// since its deciding event.
    Published {
        robot: u8,
        seq: u32,
        ns: u64,
    },
}

pub(super) enum BusOut {
    /// A command, and when the event that decided it arrived.
    Command(ActionCommand, Instant),
    /// Lockstep: every tick below this one is handled and its commands are
    /// queued ahead of this: mark it to every robot (`TICK_DONE`).
    Handled(u64),
}

/// What the outbound thread's heartbeats carry, set by the event loop.
#[derive(Debug, Default)]
pub(super) struct Beat {
    /// Bit `r`: robot `r` is asked for its full state (`RESYNC`).
    pub(super) resync: std::sync::atomic::AtomicU32,
    /// The coordinator's newest tick, for the heartbeat's header.
    pub(super) tick: std::sync::atomic::AtomicU64,
}

/// The iceoryx2 side: joins the run, waits for the brief, then forwards
/// validated reports and statuses and publishes commands. Runs until the
/// outgoing channel closes or a shutdown is requested.
pub(super) fn bus_thread<S: Service>(
    run: RunId,
    clock: ClockMode,
    brief_timeout: Duration,
    to_loop: mpsc::Sender<BusIn>,
    from_loop: std::sync::mpsc::Receiver<BusOut>,
    beat: Arc<Beat>,
) {
    let fail = |e: String| {
        let _ = to_loop.blocking_send(BusIn::Failed(e));
    };
    let fail = &fail;
    // One coordinator per run: a second one (even a SIGSTOPped first one is
    // alive) would double every command.
    let t0 = Instant::now();
    let bus = match Bus::<S>::join_unique(&run, "coordinator") {
        Ok(b) => b,
        Err(e) => return fail(e.to_string()),
    };
    let mut ports = match PlannerPorts::open(&bus) {
        Ok(p) => p,
        Err(e) => return fail(e.to_string()),
    };
    tracing::debug!(
        ms = t0.elapsed().as_secs_f64() * 1e3,
        "bus joined, planner ports open"
    );
    // 1. The brief (latched: a late subscriber still gets it).
    let start = Instant::now();
    let brief = loop {
        match ports.brief.latest() {
            Ok(Some(b)) => break b,
            Ok(None) => {}
            Err(e) => return fail(e.to_string()),
        }
        if start.elapsed() > brief_timeout || bus::shutdown_requested() {
            return fail(format!("no task brief within {brief_timeout:?}"));
        }
        // the sim repeats the brief every 2 ms while robots join
        std::thread::sleep(Duration::from_millis(1));
    };
    if let Err(e) = brief.validate(&Limits::MAX) {
        return fail(format!("invalid task brief: {e}"));
    }
    match brief.clock() {
        Ok(c) if c == clock => {}
        Ok(c) => {
            return fail(format!(
                "the run's clock is {c} (announced in the task brief), this coordinator was started for {clock}"
            ));
        }
        Err(e) => return fail(format!("invalid task brief: {e}")),
    }
    let limits = brief.limits();
    let robots = brief.robots;
    tracing::debug!(robots, rooms = brief.rooms.len(), "task brief received");
    if to_loop
        .blocking_send(BusIn::Brief(Box::new(brief)))
        .is_err()
    {
        return;
    }
    // 2. Per-robot ports.
    if let Err(e) = ports.open_team(&bus, robots as usize) {
        return fail(e.to_string());
    }
    // 3. The outbound thread on its own node: commands go out the moment
    // the event loop queues them.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let out_run = run.clone();
    let out_fail = to_loop.clone();
    let out = std::thread::Builder::new()
        .name("coordinator-out".into())
        .spawn(move || {
            let opened = Bus::<S>::join(&out_run, "coordinator-out")
                .and_then(|b| CommandPorts::open(&b, robots as usize).map(|p| (b, p)));
            match opened {
                Ok((_bus, ports)) => {
                    let _ = ready_tx.send(Ok(()));
                    let lockstep = clock == ClockMode::Lockstep;
                    command_thread(ports, from_loop, &beat, lockstep, &out_fail, |e| {
                        let _ = out_fail.blocking_send(BusIn::Failed(e));
                    });
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                }
            }
        });
    let out = match out {
        Ok(h) => h,
        Err(e) => return fail(format!("cannot start the outbound thread: {e}")),
    };
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return fail(e),
        Err(_) => return fail("the outbound thread ended before it was ready".into()),
    }
    tracing::debug!(ms = t0.elapsed().as_secs_f64() * 1e3, "team ports open");
    if to_loop.blocking_send(BusIn::Ready).is_err() {
        return;
    }
    inbound_loop(&ports, &limits, &to_loop, fail);
    // The event loop has dropped its command sender by now (or will, as it
    // ends): the outbound thread then returns.
    let _ = out.join();
}

/// Reports, statuses and the operator stop, as they arrive. Every inbound
/// message comes with a wake-up; the timeout only bounds how late a
/// shutdown or an operator stop (whose tool wakes nobody) is noticed.
fn inbound_loop<S: Service>(
    ports: &PlannerPorts<S>,
    limits: &Limits,
    to_loop: &mpsc::Sender<BusIn>,
    fail: impl Fn(String),
) {
    let limits = *limits;
    let poll = Duration::from_millis(2);
    // One latch rule for every receiver: the stop holds while any
    // operator's engagement does (`shared_types::estop`).
    let mut latch = shared_types::estop::StopLatch::default();
    let mut estop = false;
    loop {
        if bus::shutdown_requested() || to_loop.is_closed() {
            return;
        }
        if let Err(e) = ports.wake_me.wait(poll) {
            return fail(e.to_string());
        }
        // The operator stop first: it is latched here and passed on on change.
        let mut newest = None;
        let mut bad = 0u32;
        let drained = ports.estop.drain(|m| match m.validate(&Limits::MAX) {
            Ok(()) => {
                latch.apply(m);
                newest = Some((latch.engaged(), m.reason()));
            }
            Err(_) => bad += 1,
        });
        if let Err(e) = drained {
            return fail(e.to_string());
        }
        for _ in 0..bad {
            if to_loop
                .blocking_send(BusIn::Rejected("operator stop"))
                .is_err()
            {
                return;
            }
        }
        if let Some((engaged, reason)) = newest
            && engaged != estop
        {
            estop = engaged;
            if to_loop
                .blocking_send(BusIn::Estop(engaged, reason))
                .is_err()
            {
                return;
            }
        }
        for rx in &ports.reports {
            let mut out = Vec::new();
            let drained = rx.drain(|m| match m.validate(&limits) {
                Ok(()) => out.push(BusIn::Report(Box::new(m.clone()))),
                Err(e) => out.push(BusIn::Rejected(e.label())),
            });
            if let Err(e) = drained {
                return fail(e.to_string());
            }
            for ev in out {
                if to_loop.blocking_send(ev).is_err() {
                    return;
                }
            }
        }
        let mut statuses = Vec::new();
        let drained = ports.status.drain(|s| match s.validate(&limits) {
            Ok(()) => statuses.push(BusIn::Status(*s)),
            Err(e) => statuses.push(BusIn::Rejected(e.label())),
        });
        if let Err(e) = drained {
            return fail(e.to_string());
        }
        for ev in statuses {
            if to_loop.blocking_send(ev).is_err() {
                return;
            }
        }
    }
}

/// The outbound side: publishes each queued command at once and wakes its
/// robot, and every `HEARTBEAT_PERIOD_MS` a heartbeat to every robot (no
/// wake-up: agents poll their action service anyway), so agents know the
/// coordinator is alive and a late one can ask for full states. In lockstep
/// every heartbeat is also a tick mark (`TICK_DONE`, the newest mark this
/// thread published, so it never runs ahead of the commands queued before
/// it), each `Handled` is marked to every robot at once with a wake-up, and
/// a robot's first command is preceded by a mark, so an agent is armed
/// before it ever runs an action. Ends when the event loop drops its sender.
fn command_thread<S: Service>(
    mut ports: CommandPorts<S>,
    from_loop: std::sync::mpsc::Receiver<BusOut>,
    beat: &Beat,
    lockstep: bool,
    to_loop: &mpsc::Sender<BusIn>,
    fail: impl Fn(String),
) {
    use std::sync::atomic::Ordering;
    let period = Duration::from_millis(shared_types::command_flags::HEARTBEAT_PERIOD_MS);
    let mut last_seq = vec![0u32; ports.actions.len()];
    let mut beat_at: Option<Instant> = None;
    let mut beat_failed = false;
    let mut done_below = 0u64;
    // One heartbeat (a tick mark in lockstep) to robot `r`; `wake` wakes it.
    let heartbeat = |ports: &mut CommandPorts<S>,
                     r: usize,
                     seq: u32,
                     done_below: u64,
                     wake: bool|
     -> Result<(), String> {
        let resync = beat.resync.load(Ordering::Relaxed) & (1 << r) != 0;
        let tick = beat.tick.load(Ordering::Relaxed);
        let mut hb = ActionCommand::heartbeat(Header::new(u32::MAX, 0, tick), r as u8, seq, resync);
        if lockstep {
            hb = hb.with_done_below(done_below);
        }
        let Some(tx) = ports.actions.get_mut(r) else {
            return Ok(());
        };
        tx.publish(|slot, s| {
            *slot = hb;
            slot.header.seq = s;
        })
        .map_err(|e| e.to_string())?;
        if wake && let Some(w) = ports.wake_robots.get(r) {
            w.wake().map_err(|e| e.to_string())?;
        }
        Ok(())
    };
    loop {
        if beat_at.is_none_or(|t| t.elapsed() >= period) {
            beat_at = Some(Instant::now());
            for (r, &seq) in last_seq.iter().enumerate() {
                if let Err(e) = heartbeat(&mut ports, r, seq, done_below, false)
                    && !beat_failed
                {
                    // Not fatal: commands still go out; logged once.
                    beat_failed = true;
                    tracing::warn!("cannot send a heartbeat to robot {r}: {e}");
                }
            }
        }
        let wait = beat_at.map_or(Duration::ZERO, |t| period.saturating_sub(t.elapsed()));
        let (cmd, decided_at) = match from_loop.recv_timeout(wait) {
            Ok(BusOut::Command(cmd, decided_at)) => (cmd, decided_at),
            Ok(BusOut::Handled(m)) => {
                done_below = done_below.max(m);
                for (r, &seq) in last_seq.iter().enumerate() {
                    if let Err(e) = heartbeat(&mut ports, r, seq, done_below, true) {
                        // the robot would wait for it: the run cannot go on
                        return fail(format!("cannot mark tick {m} to robot {r}: {e}"));
                    }
                }
                continue;
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
        };
        let r = cmd.robot as usize;
        if lockstep && last_seq.get(r) == Some(&0) {
            // arms the agent before its first action (see TICK_DONE)
            if let Err(e) = heartbeat(&mut ports, r, 0, done_below, false) {
                return fail(format!("cannot mark robot {r}: {e}"));
            }
        }
        if let Some(s) = last_seq.get_mut(r) {
            *s = (*s).max(cmd.command_seq);
        }
        let (Some(tx), Some(waker)) = (ports.actions.get_mut(r), ports.wake_robots.get(r)) else {
            continue;
        };
        if let Err(e) = tx.publish(|slot, seq| {
            *slot = cmd;
            slot.header.seq = seq;
        }) {
            return fail(e.to_string());
        }
        if let Err(e) = waker.wake() {
            tracing::warn!("cannot wake robot {r}: {e}");
        }
        let ns = decided_at.elapsed().as_nanos() as u64;
        // off the critical path: the robot is already woken
        let _ = to_loop.try_send(BusIn::Published {
            robot: cmd.robot,
            seq: cmd.command_seq,
            ns,
        });
    }
}
