//! Waypoint commands through Nav2 (`--waypoints nav2`): an agent's next
//! waypoint becomes a `navigate_to_pose` goal in `map`, so the robot's own
//! navigation, which knows obstacles the floor plan does not, drives there.
//! A new waypoint pre-empts the goal under way (cancelled, then replaced);
//! a stop, a stale command, a held pose or the operator stop cancel it.

use crate::msgs::{Header, NavigateGoal, Pose, PoseStamped, Quaternion, Time, Vector3};
use crate::node::NavClient;
use ros2_client::action::{GoalId, GoalStatusEnum};
use ros2_client::service::RmwRequestId;

/// A goal this close to the one under way is the same goal (an agent
/// repeats its waypoint every frame).
pub const SAME_GOAL_M: f32 = 0.05;

#[derive(Debug)]
enum Stage {
    /// Sent; waiting for the server to accept it.
    Sent(RmwRequestId),
    /// Accepted; its result asked for.
    Running(RmwRequestId),
    /// The server's answer came (reached or failed): nothing to cancel.
    Over,
}

#[derive(Debug)]
struct Active {
    goal: GoalId,
    x: f32,
    y: f32,
    stage: Stage,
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
}

/// One robot's navigation goal, if any, and what its goals came to.
#[derive(Debug, Default)]
pub struct Navigator {
    active: Option<Active>,
    /// The last cancel sent, while its answer is drained.
    cancel: Option<RmwRequestId>,
    /// Goals sent.
    pub sent: u64,
    /// Goals cancelled (pre-empted or stopped).
    pub cancelled: u64,
    /// Goals refused or failed.
    pub failed: u64,
}

impl Navigator {
    /// Sends the robot to `(x, y)` in `map`, facing `yaw`, unless the goal
    /// under way already goes there; a goal to elsewhere is cancelled
    /// first. `Err` when DDS refused the write (the robot is then stopped
    /// by the caller).
    pub fn go(&mut self, client: &NavClient, x: f32, y: f32, yaw: f32) -> Result<(), String> {
        if let Some(a) = &self.active
            && !matches!(a.stage, Stage::Over)
            && (a.x - x).hypot(a.y - y) <= SAME_GOAL_M
        {
            return Ok(());
        }
        self.cancel(client);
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
        match client.send_goal(goal) {
            Ok((rid, goal)) => {
                self.sent += 1;
                self.active = Some(Active {
                    goal,
                    x,
                    y,
                    stage: Stage::Sent(rid),
                });
                Ok(())
            }
            Err(e) => Err(format!("sending the navigate_to_pose goal: {e:?}")),
        }
    }

    /// Cancels the goal under way, if any; whether a cancel went out.
    pub fn cancel(&mut self, client: &NavClient) -> bool {
        let Some(a) = self.active.take() else {
            return false;
        };
        if matches!(a.stage, Stage::Over) {
            return false;
        }
        match client.cancel_goal(a.goal) {
            Ok(rid) => {
                self.cancel = Some(rid);
                self.cancelled += 1;
                true
            }
            Err(e) => {
                tracing::warn!("cancelling a navigate_to_pose goal: {e:?}");
                false
            }
        }
    }

    /// Whether a goal is under way (sent and not answered).
    pub fn busy(&self) -> bool {
        self.active
            .as_ref()
            .is_some_and(|a| !matches!(a.stage, Stage::Over))
    }

    /// Reads the server's answers to the goal under way; `Some` when it
    /// ended (reached, refused, failed).
    pub fn poll(&mut self, client: &NavClient) -> Option<NavEvent> {
        if let Some(rid) = self.cancel
            && let Ok(Some(_)) = client.receive_cancel_response(rid)
        {
            self.cancel = None;
        }
        let a = self.active.as_mut()?;
        match a.stage {
            Stage::Sent(rid) => match client.receive_goal_response(rid) {
                Ok(Some(r)) if r.accepted => match client.request_result(a.goal) {
                    Ok(rid) => a.stage = Stage::Running(rid),
                    Err(e) => {
                        a.stage = Stage::Over;
                        self.failed += 1;
                        return Some(NavEvent::Failed(0, format!("asking for the result: {e:?}")));
                    }
                },
                Ok(Some(_)) => {
                    a.stage = Stage::Over;
                    self.failed += 1;
                    return Some(NavEvent::Refused);
                }
                Ok(None) => {}
                Err(e) => tracing::debug!("navigate goal response: {e:?}"),
            },
            Stage::Running(rid) => match client.receive_result(rid) {
                Ok(Some((status, r))) => {
                    a.stage = Stage::Over;
                    if r.error_code == 0 && status == GoalStatusEnum::Succeeded {
                        return Some(NavEvent::Reached);
                    }
                    self.failed += 1;
                    let why = if r.error_msg.is_empty() {
                        format!("goal {status:?}")
                    } else {
                        r.error_msg
                    };
                    return Some(NavEvent::Failed(r.error_code, why));
                }
                Ok(None) => {}
                Err(e) => tracing::debug!("navigate result: {e:?}"),
            },
            Stage::Over => {}
        }
        None
    }
}
