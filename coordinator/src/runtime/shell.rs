//! The event loop's state and one handler per event kind: reports, reasoner
//! answers, the operator stop, the watchdog; reasoner calls go out as
//! spawned tasks.

use super::ports::{Beat, BusOut};
use super::*;
use shared_types::report_flags;
use std::sync::atomic::Ordering;

/// The event loop's state.
pub(super) struct Shell {
    /// See [`super::CoordinatorConfig::handled_tick`].
    pub(super) handled_tick: Option<Arc<std::sync::atomic::AtomicU64>>,
    /// See [`super::CoordinatorConfig::events`].
    pub(super) events: Option<super::PlannerTap>,
    pub(super) clock: ClockMode,
    pub(super) planner: Planner,
    pub(super) reasoner: Arc<dyn Reasoner>,
    pub(super) robots: usize,
    pub(super) out: std::sync::mpsc::Sender<BusOut>,
    pub(super) answers_tx: mpsc::Sender<(u64, Result<ReasonerAnswer, ReasonerError>)>,
    pub(super) in_flight: BTreeMap<u64, (AbortHandle, Instant)>,
    /// Lockstep: answers held until every call of the tick is back, then
    /// applied in request order, so arrival order cannot change the episode.
    pub(super) answered: BTreeMap<u64, Result<ReasonerAnswer, ReasonerError>>,
    pub(super) answer_totals: BTreeMap<crate::reasoner::Stage, AnswerTotals>,
    pub(super) inflight_since: Option<Instant>,
    /// When the last reasoner call in flight came back: in lockstep a
    /// robot's silence counts from here at the earliest, since while calls
    /// are out the coordinator itself holds the tick and nobody reports.
    pub(super) calls_back_at: Option<Instant>,
    pub(super) it_wall: Duration,
    pub(super) it_sum: Duration,
    /// One record per robot of the team: what the shell knows of it.
    pub(super) team: Vec<RobotRecord>,
    pub(super) tick: u64,
    pub(super) commands: u64,
    /// Commands re-sent because a robot kept reporting an older one.
    pub(super) resent: u64,
    pub(super) rejected: BTreeMap<String, u64>,
    pub(super) status: EpisodeStatus,
    /// Nanoseconds spent per handled tick (see [`EpisodeOutcome::tick_cost`]).
    pub(super) tick_ns: Vec<u64>,
    /// Nanoseconds per reasoner request.
    pub(super) call_ns: Vec<u64>,
    /// An operator stop is engaged: nothing is asked or dispatched.
    pub(super) estop: bool,
    /// Nanoseconds from a deciding event to its command on the bus.
    pub(super) dispatch_ns: Vec<u64>,
    /// When the latest event (the one being handled) arrived in the event
    /// loop: dispatch latency starts here, and silence is counted from it.
    pub(super) event_at: Instant,
    /// A reasoner error that makes going on pointless (the LLM server
    /// refused the key, model or URL): the episode ends with it.
    pub(super) fatal: Option<String>,
    /// What the outbound thread's heartbeats carry (the resync requests).
    pub(super) beat: Arc<Beat>,
    pub(super) lost_events: Vec<RobotEvent>,
    pub(super) rejoined: Vec<RobotEvent>,
    /// Reports flagged `FULL` received.
    pub(super) full_states: u64,
    /// When this coordinator started.
    pub(super) started: Instant,
    /// This coordinator joined a team at work (a first report numbered above
    /// 1): lockstep ticks do not wait for a robot not heard yet, which may be
    /// mid-action and silent until the HAL steps, which waits for the others.
    pub(super) late: bool,
    /// Lockstep: the tick last handled and since when (the stuck-tick
    /// diagnostic), and whether it was reported.
    pub(super) tick_seen: (u64, Instant, bool),
    /// Lockstep: the newest tick mark sent (every tick below it handled,
    /// its commands queued ahead of the mark): agents step a frame only
    /// once marked, so answers land at ticks no timing can move.
    pub(super) marked: u64,
    /// Lockstep: a tick has been handled (tick 0 included).
    pub(super) handled_any: bool,
}

impl Shell {
    pub(super) fn poll(&mut self) {
        if self.estop {
            return;
        }
        let outputs = self.planner.poll(self.tick);
        self.handle_outputs(outputs);
    }

    /// A robot that reports an older command than the newest one sent to it,
    /// and is not busy with it, never received it: send it again (same
    /// `command_seq`, so a robot that did get it ignores the copy).
    pub(super) fn resend_lost_command(&mut self, report: &AgentReport) {
        if self.estop {
            return;
        }
        let r = report.robot as usize;
        let Some(Some((cmd, sent_at))) = self.team.get(r).map(|t| t.last_command) else {
            return;
        };
        let idle = matches!(
            report.status(),
            Ok(ActionStatus::Idle | ActionStatus::Succeeded | ActionStatus::Failed)
        );
        if idle
            && report.command_seq < cmd.command_seq
            && sent_at.elapsed() > Duration::from_millis(500)
        {
            tracing::warn!(
                robot = r,
                sent = cmd.command_seq,
                reported = report.command_seq,
                "robot never took up its command: sending it again"
            );
            self.resent += 1;
            let _ = self.out.send(BusOut::Command(cmd, Instant::now()));
            self.team[r].last_command = Some((cmd, Instant::now()));
        }
    }

    /// Liveness and resync bookkeeping of one report: asks a robot whose
    /// first report here is not its first ever, or whose reports skipped
    /// numbers, for its full state; notices a restarted agent (its report
    /// numbering starts again) and a lost robot that speaks again; both get
    /// a fresh chain.
    fn note_alive(&mut self, report: &AgentReport) {
        let r = report.robot as usize;
        self.team[r].heard_at = Some(Instant::now());
        let seq = report.header.seq;
        let prev = self.team[r].report_seq;
        let restarted = prev.is_some_and(|p| seq < p);
        // Numbers this coordinator never got (all before its first report,
        // or lost on the way: a link that dropped, a queue that overflowed)
        // took sightings with them: the robot's full state brings them back.
        let missed = seq.saturating_sub(prev.unwrap_or(0) + 1);
        if missed > 0 {
            if prev.is_none() {
                self.late = true;
                tracing::info!(
                    robot = r,
                    "robot was at work before this coordinator: asking for its full state"
                );
            } else {
                tracing::warn!(
                    robot = r,
                    missed,
                    "reports missed: asking for its full state"
                );
            }
            self.beat.resync.fetch_or(1 << r, Ordering::Relaxed);
        }
        self.team[r].report_seq = Some(seq);
        if report.flags & report_flags::FULL != 0 {
            tracing::info!(robot = r, seq, "full state received");
            self.full_states += 1;
            // the rooms it explored count from a full state this coordinator
            // asked for; a periodic one would undo a room set to be searched
            // again (an object not found where it was seen)
            let asked = self.beat.resync.load(Ordering::Relaxed) & (1 << r) != 0;
            self.planner
                .full_state_received(RobotId(r as u8), asked.then_some(report.explored));
            self.beat.resync.fetch_and(!(1 << r), Ordering::Relaxed);
        }
        if self.planner.is_lost(RobotId(r as u8)) || restarted {
            tracing::warn!(
                robot = r,
                tick = self.tick,
                restarted,
                "robot is back: planning a fresh chain for it"
            );
            self.team[r].last_command = None;
            let event = RobotEvent::now(r, self.tick);
            if let Some(tap) = &self.events {
                (tap.0)(super::events::robot_event("rejoined", &event));
            }
            self.rejoined.push(event);
            self.planner
                .robot_rejoined(RobotId(r as u8), report.command_seq);
        }
    }

    /// Declares robots lost that have been silent too long (see
    /// [`LOST_AFTER_REALTIME`], [`LOST_AFTER_LOCKSTEP`]): their claims go
    /// back to the team and, in lockstep, ticks no longer wait for them.
    pub(super) fn check_lost(&mut self) {
        let mut any = false;
        for r in 0..self.robots {
            if self.planner.is_lost(RobotId(r as u8)) || !self.silent_too_long(r) {
                continue;
            }
            let silent = self.team[r].heard_at.unwrap_or(self.started).elapsed();
            tracing::warn!(
                robot = r,
                tick = self.tick,
                silent_ms = silent.as_millis() as u64,
                "robot lost: its work goes to its teammates"
            );
            let rec = &mut self.team[r];
            rec.pending.clear();
            rec.idle_since = None;
            rec.waiting_since = None;
            let mut event = RobotEvent::now(r, self.tick);
            event.held = self.held_by(r);
            if !event.held.is_empty() {
                tracing::warn!(
                    robot = r,
                    held = ?event.held,
                    "the lost robot holds these: the goal units they serve cannot be met unless it rejoins"
                );
            }
            if let Some(tap) = &self.events {
                (tap.0)(super::events::robot_event("lost", &event));
            }
            self.lost_events.push(event);
            self.planner.robot_lost(RobotId(r as u8));
            any = true;
        }
        if any {
            if self.clock == ClockMode::Lockstep {
                self.pump_lockstep();
            } else {
                self.poll();
            }
        }
    }

    fn silent_too_long(&self, r: usize) -> bool {
        // Ticks the newest live teammate has reported past this robot.
        let lead = || {
            let newest = (0..self.robots)
                .filter(|o| *o != r && !self.planner.is_lost(RobotId(*o as u8)))
                .filter_map(|o| self.team[o].last_tick)
                .max()?;
            Some(newest.saturating_sub(self.team[r].last_tick.unwrap_or(0)))
        };
        let behind = |silent: Duration| lockstep_lost(lead(), silent);
        match self.clock {
            ClockMode::Realtime => match self.team[r].heard_at {
                None => self.started.elapsed() > LOST_IF_NEVER_HEARD,
                Some(t) => t.elapsed() > LOST_AFTER_REALTIME,
            },
            ClockMode::Lockstep => {
                let heard = self.team[r].heard_at;
                let quiet = lockstep_silence(
                    heard,
                    !self.in_flight.is_empty(),
                    self.calls_back_at,
                    Instant::now(),
                );
                // a robot never heard gets the start-up allowance first
                let allowed = heard.is_some() || self.started.elapsed() > LOST_IF_NEVER_HEARD;
                quiet.is_some_and(|q| allowed && behind(q))
            }
        }
    }

    pub(super) fn on_report(&mut self, report: AgentReport) {
        let r = report.robot as usize;
        if r < self.robots {
            self.note_alive(&report);
            self.resend_lost_command(&report);
        }
        tracing::trace!(
            robot = r,
            tick = report.header.tick,
            status = report.status,
            "report"
        );
        if report.status == ActionStatus::Failed as u8 {
            tracing::debug!(robot = r, tick = report.header.tick, reason = ?report.reason(), seq = report.command_seq, "action failed");
        }
        if r >= self.robots {
            return;
        }
        match self.clock {
            ClockMode::Realtime => {
                self.mark_idle(&report);
                let t0 = Instant::now();
                self.tick = self.tick.max(report.header.tick);
                self.beat.tick.store(self.tick, Ordering::Relaxed);
                self.planner.on_report(&report);
                self.poll();
                self.tick_ns.push(t0.elapsed().as_nanos() as u64);
            }
            ClockMode::Lockstep => {
                self.team[r].last_tick = Some(report.header.tick);
                self.team[r].pending.push_back(report);
                self.pump_lockstep();
            }
        }
    }

    /// A robot is idle from the first report that says it needs a command
    /// until a command goes out (counted at dispatch). In lockstep this runs
    /// when the report is applied in tick order, not when it arrives, so the
    /// figure does not depend on arrival order.
    pub(super) fn mark_idle(&mut self, report: &AgentReport) {
        let r = report.robot as usize;
        // A report about an older command than the newest one sent is not
        // idleness: that command is on its way (whether it arrived before
        // this report was written is a race between processes).
        let newest = self
            .team
            .get(r)
            .and_then(|t| t.last_command)
            .is_none_or(|(cmd, _)| report.command_seq >= cmd.command_seq);
        if r < self.robots
            && newest
            && matches!(
                report.status(),
                Ok(ActionStatus::Idle | ActionStatus::Succeeded | ActionStatus::Failed)
            )
            && self.team[r].idle_since.is_none()
        {
            self.team[r].idle_since = Some(report.header.tick);
        }
    }

    /// What ŝ_t says robot `r` holds (hands, then a held container's
    /// contents), as `class#id`.
    fn held_by(&self, r: usize) -> Vec<String> {
        let state = self.planner.state();
        let Some(rb) = state.robots.get(r) else {
            return Vec::new();
        };
        rb.held
            .iter()
            .flatten()
            .chain(rb.carried.iter())
            .map(|o| {
                let class = state
                    .objects
                    .get(o)
                    .map_or("object", |b| shared_types::catalog::class_name(b.class));
                format!("{class}#{}", o.0)
            })
            .collect()
    }

    /// Handles complete ticks in order, robot by robot, never while a
    /// reasoner call is in flight: that is what makes lockstep deterministic.
    pub(super) fn pump_lockstep(&mut self) {
        while self.in_flight.is_empty() {
            if !self.answered.is_empty() {
                for (id, result) in std::mem::take(&mut self.answered) {
                    self.planner.on_answer(id, result);
                }
                self.poll();
                continue;
            }
            // Every call of `self.tick` is back and applied and what it
            // decided is queued: mark it, so the robots step the next frame.
            if self.handled_any && self.tick + 1 > self.marked {
                self.marked = self.tick + 1;
                let _ = self.out.send(BusOut::Handled(self.marked));
            }
            // Lost robots are not waited for (and their reports were dropped),
            // nor, by a late coordinator, robots not heard yet.
            let (planner, late) = (&self.planner, self.late);
            let Some(complete) = self
                .team
                .iter()
                .enumerate()
                .filter(|(r, t)| {
                    !(planner.is_lost(RobotId(*r as u8)) || (late && t.heard_at.is_none()))
                })
                .map(|(_, t)| t.last_tick)
                .min()
                .flatten()
            else {
                return;
            };
            let Some(next) = self
                .team
                .iter()
                .filter_map(|t| t.pending.front().map(|m| m.header.tick))
                .min()
            else {
                return;
            };
            if next > complete {
                return;
            }
            let t0 = Instant::now();
            self.tick = next;
            self.beat.tick.store(next, Ordering::Relaxed);
            for r in 0..self.robots {
                while self.team[r]
                    .pending
                    .front()
                    .is_some_and(|m| m.header.tick == next)
                {
                    if let Some(m) = self.team[r].pending.pop_front() {
                        self.mark_idle(&m);
                        self.planner.on_report(&m);
                    }
                }
            }
            self.poll();
            self.handled_any = true;
            if let Some(h) = &self.handled_tick {
                h.store(next, Ordering::Release);
            }
            self.tick_ns.push(t0.elapsed().as_nanos() as u64);
        }
    }

    /// Runs on the idle timer: finishes any lockstep work that is ready
    /// (nothing should be, but a stalled sim costs more than a re-check) and
    /// reports a robot that has waited for a command for a long time.
    pub(super) fn watchdog(&mut self) {
        if self.clock == ClockMode::Lockstep {
            self.pump_lockstep();
        } else {
            self.poll();
        }
        let now = Instant::now();
        // A call that never answers stalls lockstep without a word (reports
        // queue unprocessed, so no robot looks idle): say so once, when it
        // crosses 10 s (the watchdog runs every 250 ms).
        for (id, (_, asked)) in &self.in_flight {
            let age = now.duration_since(*asked);
            if age >= Duration::from_secs(10) && age < Duration::from_millis(10_250) {
                tracing::warn!(
                    call = id,
                    stage = ?self.planner.pending_stage(*id),
                    tick = self.tick,
                    "a reasoner call has been in flight for 10 s"
                );
            }
        }
        for r in 0..self.robots {
            // Waiting = the robot says it needs a command, whatever the
            // planner believes; the log line tells which side is stuck.
            let waiting = self.team[r].idle_since.is_some();
            match (waiting, self.team[r].waiting_since) {
                (true, None) => self.team[r].waiting_since = Some(now),
                (true, Some(t)) if now.duration_since(t) > Duration::from_secs(10) => {
                    tracing::warn!(
                        robot = r,
                        tick = self.tick,
                        in_flight = self.in_flight.len(),
                        pending = self.team.get(r).map_or(0, |t| t.pending.len()),
                        planner_needs_action = self.planner.needs_action(RobotId(r as u8)),
                        last_sent = self.team[r].last_command.map_or(0, |(c, _)| c.command_seq),
                        "robot has waited 10 s for a command"
                    );
                    self.team[r].waiting_since = Some(now);
                }
                (false, _) => self.team[r].waiting_since = None,
                _ => {}
            }
        }
        self.report_stuck_tick(now);
    }

    /// Lockstep: a tick that has not moved for 10 s while robots still
    /// report is a hang somewhere between the planner, the reasoner and the
    /// HAL; say once, with what each side waits for, so it can be found.
    fn report_stuck_tick(&mut self, now: Instant) {
        if self.clock != ClockMode::Lockstep {
            return;
        }
        let (tick, since, warned) = self.tick_seen;
        if tick != self.tick {
            self.tick_seen = (self.tick, now, false);
            return;
        }
        let reporting = self
            .team
            .iter()
            .filter_map(|t| t.heard_at)
            .any(|t| now.duration_since(t) < Duration::from_secs(1));
        if warned || !reporting || now.duration_since(since) < Duration::from_secs(10) {
            return;
        }
        self.tick_seen.2 = true;
        let fronts: Vec<Option<u64>> = self
            .team
            .iter()
            .map(|t| t.pending.front().map(|m| m.header.tick))
            .collect();
        let last_reported: Vec<Option<u64>> = self.team.iter().map(|t| t.last_tick).collect();
        let lost: Vec<bool> = (0..self.robots)
            .map(|r| self.planner.is_lost(RobotId(r as u8)))
            .collect();
        tracing::warn!(
            tick = self.tick,
            ?last_reported,
            queued_front = ?fronts,
            ?lost,
            calls_in_flight = self.in_flight.len(),
            planner = %self.planner.describe_slots(),
            "lockstep tick has not moved for 10 s while robots report"
        );
    }

    /// The operator stop changed: hold every dispatch, or resume planning.
    pub(super) fn on_estop(&mut self, engaged: bool, reason: &str) {
        self.estop = engaged;
        if engaged {
            tracing::warn!(
                tick = self.tick,
                reason,
                "operator stop engaged: dispatching nothing"
            );
        } else {
            tracing::info!(
                tick = self.tick,
                reason,
                "operator stop released: planning resumes"
            );
            if self.clock == ClockMode::Lockstep {
                self.pump_lockstep();
            }
            self.poll();
        }
    }

    pub(super) fn on_answer(&mut self, id: u64, result: Result<ReasonerAnswer, ReasonerError>) {
        let Some((_, asked)) = self.in_flight.remove(&id) else {
            return; // cancelled meanwhile
        };
        // IT counts what the call cost as seen from here, for every reasoner.
        self.it_sum += asked.elapsed();
        self.call_ns.push(asked.elapsed().as_nanos() as u64);
        if let Some(stage) = self.planner.pending_stage(id) {
            let t = self.answer_totals.entry(stage).or_default();
            match &result {
                Ok(a) => {
                    t.answers += 1;
                    t.http_calls += a.notes.calls as u64;
                    t.json_valid += a.notes.json_valid as u64;
                    t.repaired += a.notes.repaired as u64;
                    t.fell_back += a.notes.fell_back as u64;
                    t.retries += a.notes.retries as u64;
                }
                Err(_) => t.errors += 1,
            }
        }
        if let Err(ReasonerError::Config(msg)) = &result {
            self.fatal.get_or_insert_with(|| msg.clone());
        }
        self.close_inflight_window();
        match self.clock {
            ClockMode::Realtime => {
                self.planner.on_answer(id, result);
                self.poll();
            }
            ClockMode::Lockstep => {
                self.answered.insert(id, result);
                self.pump_lockstep();
            }
        }
    }
}

/// Lockstep: how long a robot last heard at `heard` has been silent through
/// no fault of this coordinator, or `None` while a reasoner call is out
/// (`calls_out`): the coordinator then holds the tick itself (agents step
/// only once it is marked), so nobody reports, and silence counts again
/// only from `calls_back` (when the last call came back). How long a
/// reasoner takes must not decide who is lost (issue 27 item 3).
fn lockstep_silence(
    heard: Option<Instant>,
    calls_out: bool,
    calls_back: Option<Instant>,
    now: Instant,
) -> Option<Duration> {
    if calls_out {
        return None;
    }
    let from = match (heard, calls_back) {
        (Some(h), Some(b)) => h.max(b),
        (Some(h), None) => h,
        // never heard: silent for as long as there is
        (None, _) => return Some(Duration::MAX),
    };
    Some(now.saturating_duration_since(from))
}

/// Lockstep: whether a robot `lead` ticks behind its newest live teammate
/// and silent for `silent` is lost. Two ticks behind, the HAL has already
/// stepped without it; one tick behind, a robot that died before reporting
/// this tick would otherwise hold the tick open forever (teammates wait for
/// commands, which wait for this tick, so the HAL never steps).
fn lockstep_lost(lead: Option<u64>, silent: Duration) -> bool {
    match lead {
        Some(l) if l >= 2 => silent > LOST_AFTER_LOCKSTEP,
        Some(1) => silent > LOST_BEHIND_LOCKSTEP,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_call_that_holds_the_tick_is_nobodys_silence() {
        let t0 = Instant::now();
        let s = Duration::from_millis;
        let heard = Some(t0);
        // a 2.5 s call: while it is out nobody is silent
        assert_eq!(lockstep_silence(heard, true, None, t0 + s(2500)), None);
        // back at 2.5 s: the robot's silence starts there, not at its report
        let back = Some(t0 + s(2500));
        assert_eq!(
            lockstep_silence(heard, false, back, t0 + s(2600)),
            Some(s(100))
        );
        assert!(
            !lockstep_lost(Some(1), s(100)),
            "not lost for the call's time"
        );
        // heard after the calls came back: from the report
        let later = Some(t0 + s(3000));
        assert_eq!(
            lockstep_silence(later, false, back, t0 + s(3500)),
            Some(s(500))
        );
        // never heard, no call out: silent without end (lost once the
        // start-up allowance is over, as before)
        assert_eq!(lockstep_silence(None, false, back, t0), Some(Duration::MAX));
        // no call ever: as before, from the report
        assert_eq!(
            lockstep_silence(heard, false, None, t0 + s(2100)),
            Some(s(2100))
        );
        assert!(lockstep_lost(Some(1), s(2100)));
    }

    #[test]
    fn a_robot_one_tick_behind_and_silent_is_lost_so_the_tick_cannot_hang() {
        let s = Duration::from_millis;
        // the deadlock seen in the fault bench: killed before its report
        assert!(lockstep_lost(Some(1), s(2100)));
        assert!(
            !lockstep_lost(Some(1), s(1500)),
            "a slow live agent is waited for"
        );
        assert!(lockstep_lost(Some(2), s(1100)));
        assert!(!lockstep_lost(Some(2), s(900)));
        assert!(
            !lockstep_lost(Some(0), s(60_000)),
            "level with the team: waited for"
        );
        assert!(
            !lockstep_lost(None, s(60_000)),
            "no live teammate to compare with"
        );
    }
}
