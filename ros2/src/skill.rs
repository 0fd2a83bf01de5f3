//! A robot's skill request on its way through the ROS 2 action: goal sent,
//! goal accepted and result asked for, result back (or given up). The wire
//! asks by object id; the action speaks the site's names.

use crate::msgs::{SkillGoal, SkillOutcome};
use crate::node::SkillClient;
use ros2_client::action::GoalId;
use ros2_client::service::RmwRequestId;
use shared_types::{SkillKind, SkillRequest, SkillResult};
use std::time::{Duration, Instant};

#[derive(Debug)]
enum Stage {
    Goal(RmwRequestId),
    Result(RmwRequestId),
}

/// One request in flight.
#[derive(Debug)]
pub struct Pending {
    /// The wire request's sequence number.
    pub seq: u32,
    /// Its kind.
    pub kind: SkillKind,
    /// Its target id.
    pub target: u16,
    stage: Stage,
    since: Instant,
    /// The goal: its result is asked for, and a cancel names it, by this id.
    goal: GoalId,
    /// The cancel request sent (the operator stop), while unanswered.
    cancel: Option<RmwRequestId>,
    /// Cancelled: a result that is not `Ok` says so.
    cancelled: bool,
}

/// What came of a request: the code and, when the robot answered, its hands.
#[derive(Debug, PartialEq)]
pub struct Finished {
    /// The wire request's sequence number.
    pub seq: u32,
    /// Its kind.
    pub kind: SkillKind,
    /// Its target id.
    pub target: u16,
    /// `SkillResult` tag.
    pub code: u8,
    /// The hands afterwards, by name; `None`: unchanged (no answer).
    pub held: Option<Vec<String>>,
    /// Why it failed without an answer, for the log.
    pub why: Option<String>,
}

/// Sends request `req` as an action goal, names taken from `name`. A target
/// the site does not name fails at once, as the simulator answers it.
pub fn send(
    client: &SkillClient,
    req: &SkillRequest,
    name: impl Fn(u16) -> Option<String>,
    now: Instant,
) -> Result<Pending, Finished> {
    let kind = SkillKind::from_tag(req.kind).unwrap_or(SkillKind::None);
    let fail = |code: SkillResult, why: String| Finished {
        seq: req.seq,
        kind,
        target: req.target,
        code: code.tag(),
        held: None,
        why: Some(why),
    };
    let Some(target) = name(req.target) else {
        return Err(fail(
            SkillResult::UnknownObject,
            format!("no site object has id {}", req.target),
        ));
    };
    let object = if req.object == u16::MAX {
        String::new()
    } else {
        match name(req.object) {
            Some(n) => n,
            None => {
                return Err(fail(
                    SkillResult::UnknownObject,
                    format!("no site object has id {}", req.object),
                ));
            }
        }
    };
    let goal = SkillGoal {
        kind: req.kind,
        target,
        object,
    };
    match client.send_goal(goal) {
        Ok((rid, gid)) => Ok(Pending {
            seq: req.seq,
            kind,
            target: req.target,
            stage: Stage::Goal(rid),
            since: now,
            goal: gid,
            cancel: None,
            cancelled: false,
        }),
        Err(e) => Err(fail(
            SkillResult::InvalidRequest,
            format!("sending the goal: {e:?}"),
        )),
    }
}

impl Pending {
    /// Asks the robot to cancel the goal (the operator stop: an arm already
    /// moving must stop too, not only the base). The request stays pending:
    /// the robot's result (cancelled, or done before the cancel arrived)
    /// says what its hands hold. `false` when already asked or not sent.
    pub fn cancel(&mut self, client: &SkillClient) -> bool {
        if self.cancelled {
            return false;
        }
        match client.cancel_goal(self.goal) {
            Ok(rid) => {
                self.cancel = Some(rid);
                self.cancelled = true;
                true
            }
            Err(e) => {
                tracing::warn!("cancelling skill {}: {e:?}", self.seq);
                false
            }
        }
    }

    /// Advances the request with what the action server answered; `Some`
    /// once it is over (answered, refused, or older than `timeout`).
    pub fn poll(
        &mut self,
        client: &SkillClient,
        now: Instant,
        timeout: Duration,
    ) -> Option<Finished> {
        if let Some(rid) = self.cancel
            && let Ok(Some(resp)) = client.receive_cancel_response(rid)
        {
            tracing::info!(skill = self.seq, ?resp, "cancel answered");
            self.cancel = None;
        }
        let cancelled = self.cancelled;
        let done = |code: u8, held: Option<Vec<String>>, why: Option<String>| Finished {
            seq: self.seq,
            kind: self.kind,
            target: self.target,
            code,
            held,
            why,
        };
        match &self.stage {
            Stage::Goal(rid) => match client.receive_goal_response(*rid) {
                Ok(Some(resp)) if resp.accepted => match client.request_result(self.goal) {
                    Ok(r) => self.stage = Stage::Result(r),
                    Err(e) => {
                        return Some(done(
                            SkillResult::InvalidRequest.tag(),
                            None,
                            Some(format!("asking for the result: {e:?}")),
                        ));
                    }
                },
                Ok(Some(_)) => {
                    return Some(done(
                        SkillResult::InvalidRequest.tag(),
                        None,
                        Some("the robot refused the goal".into()),
                    ));
                }
                Ok(None) => {}
                Err(e) => tracing::debug!("skill goal response: {e:?}"),
            },
            Stage::Result(rid) => match client.receive_result(*rid) {
                Ok(Some((_status, SkillOutcome { code, held }))) => {
                    let code = if SkillResult::from_tag(code).is_some() {
                        code
                    } else {
                        SkillResult::InvalidRequest.tag()
                    };
                    let why = (cancelled && code != SkillResult::Ok.tag())
                        .then(|| "cancelled by the operator stop".to_string());
                    return Some(done(code, Some(held), why));
                }
                Ok(None) => {}
                Err(e) => tracing::debug!("skill result: {e:?}"),
            },
        }
        if now.saturating_duration_since(self.since) > timeout {
            return Some(done(
                SkillResult::InvalidRequest.tag(),
                None,
                Some(format!("no answer in {:.1} s", timeout.as_secs_f32())),
            ));
        }
        None
    }
}
