//! The planner's outputs turned into effects: a dispatch into an
//! `ActionCommand` for the outbound thread (and a planner event for a
//! recording), an ask into a reasoner call on its own task, a cancel into
//! an aborted call, a verdict into a planner event.

use super::ports::BusOut;
use super::shell::Shell;
use super::*;
use shared_types::Action;

impl Shell {
    pub(super) fn handle_outputs(&mut self, outputs: Vec<PlannerOutput>) {
        // A recording's dispatch events are written once every command of
        // this batch has left: building one must not delay the next robot's
        // command (the chains they show are the same either way: the
        // planner made the whole batch before it is handled).
        let mut sent: Vec<(ActionCommand, Action)> = Vec::new();
        for out in outputs {
            match out {
                PlannerOutput::Dispatch {
                    robot,
                    action,
                    chain_iteration,
                    hint,
                    command_seq,
                } => {
                    let r = robot.index();
                    if let Some(rec) = self.team.get_mut(r)
                        && let Some(since) = rec.idle_since.take()
                    {
                        rec.idle_frames += self.tick.saturating_sub(since);
                    }
                    let mut cmd = ActionCommand::new(
                        Header::new(u32::MAX, 0, self.tick),
                        robot.0,
                        command_seq,
                        chain_iteration,
                        &action,
                    );
                    if let Some((room, x, y)) = hint {
                        cmd = cmd.with_hint(room.0, x, y);
                    }
                    tracing::debug!(robot = r, tick = self.tick, "dispatch {action}");
                    self.commands += 1;
                    let _ = self.out.send(BusOut::Command(cmd, self.event_at));
                    if let Some(rec) = self.team.get_mut(r) {
                        rec.last_command = Some((cmd, Instant::now()));
                    }
                    if self.events.is_some() {
                        sent.push((cmd, action));
                    }
                }
                PlannerOutput::Ask(req) => {
                    let id = req.id;
                    if let Some(tap) = &self.events {
                        (tap.0)(super::events::ask_event(self.tick, &req));
                    }
                    let fut = self.reasoner.call(req);
                    let tx = self.answers_tx.clone();
                    // The call runs in its own task; a supervisor turns a panic
                    // into an error answer, so a broken reasoner can never
                    // leave a request in flight forever (lockstep would stall).
                    let call = tokio::spawn(fut);
                    let abort = call.abort_handle();
                    tokio::spawn(async move {
                        let result = match call.await {
                            Ok(r) => r,
                            Err(e) if e.is_cancelled() => return,
                            Err(e) => Err(ReasonerError::Unusable(format!(
                                "reasoner task failed: {e}"
                            ))),
                        };
                        let _ = tx.send((id, result)).await;
                    });

                    if self.in_flight.is_empty() {
                        self.inflight_since = Some(Instant::now());
                    }
                    self.in_flight.insert(id, (abort, Instant::now()));
                }
                PlannerOutput::Verdict { robot, verdict } => {
                    if let Some(tap) = &self.events {
                        (tap.0)(super::events::verdict_event(self.tick, robot, &verdict));
                    }
                }
                PlannerOutput::Cancel(id) => {
                    if let Some(tap) = &self.events {
                        (tap.0)(super::events::cancel_event(self.tick, id));
                    }
                    if let Some((h, _)) = self.in_flight.remove(&id) {
                        h.abort();
                        self.close_inflight_window();
                    }
                }
            }
        }
        if let Some(tap) = &self.events {
            for (cmd, action) in &sent {
                let chain = self.planner.chains().get(usize::from(cmd.robot));
                (tap.0)(super::events::dispatch_event(
                    self.tick,
                    cmd,
                    action,
                    chain.and_then(Option::as_ref),
                ));
            }
        }
    }

    pub(super) fn close_inflight_window(&mut self) {
        if self.in_flight.is_empty()
            && let Some(since) = self.inflight_since.take()
        {
            self.it_wall += since.elapsed();
            self.calls_back_at = Some(Instant::now());
        }
    }
}
