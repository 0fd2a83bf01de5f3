//! Waypoint commands through Nav2 (`--waypoints nav2`): an agent's next
//! waypoint becomes a `navigate_to_pose` goal in `map`, so the robot's own
//! navigation, which knows obstacles the floor plan does not, drives there.
//!
//! * A new waypoint is sent as a new goal, which Nav2 pre-empts the old one
//!   with (goal requests travel in order on one writer; no stop-and-go).
//! * A halt (a stop, a stale command, a held pose, the operator stop, the
//!   provider's exit) cancels the goal and keeps it until the server says it
//!   is over: a cancel travels on another service and may overtake the goal
//!   it names ("unknown goal"), so a goal accepted after its cancel is
//!   cancelled again, and a cancel DDS refused is sent again next pass.
//! * A goal that ended (reached, refused, failed) is not sent again for the
//!   same point: an agent repeats its waypoint every frame, and Nav2 reports
//!   success within its own tolerance, short of the agent's arrival radius.
//!   A failed point is retried after [`RETRY_FAILED`].

use crate::msgs::{Header, NavigateGoal, Pose, PoseStamped, Quaternion, Time, Vector3};
use crate::node::NavClient;
use ros2_client::action::{GoalId, GoalStatusEnum};
use ros2_client::action_msgs::CancelGoalResponseEnum;
use ros2_client::service::RmwRequestId;
use std::time::{Duration, Instant};

/// A goal this close to the one under way is the same goal (an agent
/// repeats its waypoint every frame).
pub const SAME_GOAL_M: f32 = 0.05;

/// How long a point whose goal failed or was refused waits before it is
/// sent again.
pub const RETRY_FAILED: Duration = Duration::from_secs(1);

/// How long a goal may wait for the server's acceptance before the
/// navigator says nobody answers (Nav2 not running under the namespace).
pub const ACCEPT_TIMEOUT: Duration = Duration::from_secs(2);

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Sent; waiting for the server to accept it.
    Sent(RmwRequestId),
    /// Accepted; its result asked for.
    Running(RmwRequestId),
}

#[derive(Debug)]
struct Active {
    goal: GoalId,
    x: f32,
    y: f32,
    stage: Stage,
    sent_at: Instant,
    /// Halted: cancelled, and cancelled again if accepted after that.
    halted: bool,
    /// The cancel in flight (answer not read yet); `None` while halted
    /// means DDS refused the write and it is sent again.
    cancel: Option<RmwRequestId>,
    /// Said once that nobody accepts it.
    unanswered_warned: bool,
}

/// What came back from the navigator, for the log.
#[derive(Debug, PartialEq)]
pub enum NavEvent {
    /// The goal was reached.
    Reached,
    /// The server refused the goal.
    Refused,
    /// The navigator gave up (its error code and text).
    Failed(u16, String),
    /// No server accepted the goal in [`ACCEPT_TIMEOUT`].
    Unanswered,
}

/// One robot's navigation goal, if any, and what its goals came to.
#[derive(Debug, Default)]
pub struct Navigator {
    active: Option<Active>,
    /// The last point whose goal ended, whether it failed, and when.
    ended: Option<(f32, f32, bool, Instant)>,
    /// Goals sent.
    pub sent: u64,
    /// Goals cancelled (halts).
    pub cancelled: u64,
    /// Goals refused or failed.
    pub failed: u64,
}

impl Navigator {
    /// Sends the robot to `(x, y)` in `map`, facing `yaw`, unless the goal
    /// under way already goes there, or a goal to that point just ended.
    /// `Err` when DDS refused the write (the caller then stops the robot).
    pub fn go(
        &mut self,
        client: &NavClient,
        x: f32,
        y: f32,
        yaw: f32,
        now: Instant,
    ) -> Result<(), String> {
        let same = |(ax, ay): (f32, f32)| (ax - x).hypot(ay - y) <= SAME_GOAL_M;
        if let Some(a) = &self.active
            && !a.halted
            && same((a.x, a.y))
        {
            return Ok(());
        }
        if let Some((ex, ey, failed, at)) = self.ended
            && same((ex, ey))
            && (!failed || now.saturating_duration_since(at) < RETRY_FAILED)
        {
            return Ok(());
        }
        let goal = NavigateGoal {
            pose: PoseStamped {
                header: Header {
                    stamp: Time::now(),
                    frame_id: "map".into(),
                },
                pose: Pose {
                    position: Vector3 {
                        x: f64::from(x),
                        y: f64::from(y),
                        z: 0.0,
                    },
                    orientation: Quaternion::from_yaw(f64::from(yaw)),
                },
            },
            behavior_tree: String::new(),
        };
        // the new goal pre-empts the one under way on the server; a halted
        // one whose cancel is still in flight is superseded the same way
        match client.send_goal(goal) {
            Ok((rid, goal)) => {
                self.sent += 1;
                self.ended = None;
                self.active = Some(Active {
                    goal,
                    x,
                    y,
                    stage: Stage::Sent(rid),
                    sent_at: now,
                    halted: false,
                    cancel: None,
                    unanswered_warned: false,
                });
                Ok(())
            }
            Err(e) => Err(format!("sending the navigate_to_pose goal: {e:?}")),
        }
    }

    /// Cancels the goal under way, if any (kept until the server says it
    /// is over); whether a new halt began.
    pub fn halt(&mut self, client: &NavClient) -> bool {
        let Some(a) = self.active.as_mut() else {
            return false;
        };
        if a.halted {
            return false;
        }
        a.halted = true;
        self.cancelled += 1;
        a.cancel = send_cancel(client, a.goal);
        true
    }

    /// Whether a halted goal still waits for the server to confirm.
    pub fn cancelling(&self) -> bool {
        self.active.as_ref().is_some_and(|a| a.halted)
    }

    /// Reads the server's answers; `Some` when a goal not halted ended
    /// (reached, refused, failed) or nobody accepts it.
    pub fn poll(&mut self, client: &NavClient, now: Instant) -> Option<NavEvent> {
        let a = self.active.as_mut()?;
        if a.halted {
            match a.cancel {
                // refused by DDS: again
                None => a.cancel = send_cancel(client, a.goal),
                Some(rid) => match client.receive_cancel_response(rid) {
                    Ok(Some(r)) => {
                        a.cancel = None;
                        let before_accept = matches!(a.stage, Stage::Sent(_));
                        if r.return_code == CancelGoalResponseEnum::UnknownGoal && before_accept {
                            // overtook its goal: cancelled again on acceptance
                        } else {
                            // cancelled, or it had ended: nothing runs
                            self.active = None;
                            return None;
                        }
                    }
                    Ok(None) => {}
                    Err(e) => tracing::debug!("navigate cancel response: {e:?}"),
                },
            }
        }
        let a = self.active.as_mut()?;
        match a.stage {
            Stage::Sent(rid) => match client.receive_goal_response(rid) {
                Ok(Some(r)) if r.accepted => {
                    if a.halted && a.cancel.is_none() {
                        // accepted after its cancel: cancel it now
                        a.cancel = send_cancel(client, a.goal);
                    }
                    match client.request_result(a.goal) {
                        Ok(rid) => a.stage = Stage::Running(rid),
                        Err(e) => {
                            tracing::debug!("asking for a navigate result: {e:?}");
                        }
                    }
                }
                Ok(Some(_)) if a.halted => {
                    self.active = None;
                    return None;
                }
                Ok(Some(_)) => return self.end(true, now, NavEvent::Refused),
                Ok(None) => {
                    if !a.unanswered_warned
                        && now.saturating_duration_since(a.sent_at) > ACCEPT_TIMEOUT
                    {
                        a.unanswered_warned = true;
                        if !a.halted {
                            return Some(NavEvent::Unanswered);
                        }
                    }
                }
                Err(e) => tracing::debug!("navigate goal response: {e:?}"),
            },
            Stage::Running(rid) => match client.receive_result(rid) {
                Ok(Some((status, r))) => {
                    if a.halted {
                        self.active = None;
                        return None;
                    }
                    if r.error_code == 0 && status == GoalStatusEnum::Succeeded {
                        return self.end(false, now, NavEvent::Reached);
                    }
                    let why = if r.error_msg.is_empty() {
                        format!("goal {status:?}")
                    } else {
                        r.error_msg
                    };
                    return self.end(true, now, NavEvent::Failed(r.error_code, why));
                }
                Ok(None) => {}
                Err(e) => tracing::debug!("navigate result: {e:?}"),
            },
        }
        None
    }

    /// The goal under way ended by itself: remembered, so the same point is
    /// not sent again at once.
    fn end(&mut self, failed: bool, now: Instant, e: NavEvent) -> Option<NavEvent> {
        if let Some(a) = self.active.take() {
            self.ended = Some((a.x, a.y, failed, now));
        }
        if failed {
            self.failed += 1;
        }
        Some(e)
    }
}

/// A cancel for `goal`; `None` when DDS refused the write (sent again on
/// the next poll).
fn send_cancel(client: &NavClient, goal: GoalId) -> Option<RmwRequestId> {
    match client.cancel_goal(goal) {
        Ok(rid) => Some(rid),
        Err(e) => {
            tracing::warn!("cancelling a navigate_to_pose goal: {e:?} (sent again)");
            None
        }
    }
}
