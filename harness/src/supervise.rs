//! Restart policies for the processes `elhplan run` starts (the agents, and
//! the coordinator task): what happens when one ends before the episode
//! does. The simulator is never restarted: its world is the episode.

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// When a process that ended is started again (systemd's `Restart=` words).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Never: a dead agent's robot is held still and its teammates take its
    /// work; a dead coordinator ends the episode.
    Never,
    /// When it exited unsuccessfully (a crash, a signal, a non-zero code).
    #[default]
    OnFailure,
    /// Whenever it ends before the episode does, even with exit code 0.
    Always,
}

/// A restart policy with its limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Supervision {
    /// When to restart.
    pub policy: RestartPolicy,
    /// Restarts per process and episode; then it stays down.
    pub max_restarts: u32,
    /// Wait before the first restart; doubled for each further one, at
    /// most [`MAX_BACKOFF`].
    pub backoff: Duration,
}

/// The longest wait between restarts.
pub const MAX_BACKOFF: Duration = Duration::from_secs(5);

impl Default for Supervision {
    /// `on-failure`, 3 restarts, 200 ms backoff: nothing changes while
    /// nothing fails, and a crashing agent is back within a second.
    fn default() -> Self {
        Supervision {
            policy: RestartPolicy::OnFailure,
            max_restarts: 3,
            backoff: Duration::from_millis(200),
        }
    }
}

impl Supervision {
    /// How long to wait before restarting a process that ended (`success`:
    /// its exit status) after `restarts` earlier restarts; `None`: it stays
    /// down.
    pub fn restart_after(&self, success: bool, restarts: u32) -> Option<Duration> {
        let wanted = match self.policy {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !success,
            RestartPolicy::Always => true,
        };
        (wanted && restarts < self.max_restarts).then(|| {
            let factor = 1u32 << restarts.min(16);
            self.backoff.saturating_mul(factor).min(MAX_BACKOFF)
        })
    }
}

/// Whether a coordinator that ended with `e` may be started again: not when
/// it was asked to stop, nor when its setup (brief, planner, reasoner) is
/// what failed, which a restart would only repeat.
pub(crate) fn restartable(e: &coordinator::runtime::RuntimeError) -> bool {
    use coordinator::runtime::RuntimeError as E;
    matches!(e, E::Silence(_) | E::BusThread(_) | E::Bus(_))
}

/// Applies the restart policy to agents that ended: restarts them after
/// their backoff, or leaves them down (their teammates cover); the episode
/// fails only when no agent is left.
pub(crate) struct Supervisor {
    policy: Supervision,
    robots: u8,
    run: shared_types::bus::RunId,
    /// Agents waiting for their restart, and when it is due.
    due: Vec<(std::time::Instant, String)>,
    /// Agents that stay down.
    down: Vec<String>,
}

impl Supervisor {
    pub(crate) fn new(
        policy: Supervision,
        robots: u8,
        run: &shared_types::bus::RunId,
    ) -> Supervisor {
        Supervisor {
            policy,
            robots,
            run: run.clone(),
            due: Vec::new(),
            down: Vec::new(),
        }
    }

    /// Restarts or retires agents that ended; `Err` when none is left.
    pub(crate) async fn tend(
        &mut self,
        children: &mut crate::launch::Children,
        dir: &std::path::Path,
        restarts: &mut std::collections::BTreeMap<String, u32>,
    ) -> anyhow::Result<()> {
        while let Some((name, status)) = children.take_exited("sim") {
            let n = restarts.get(&name).copied().unwrap_or(0);
            let msg = crate::launch::describe_exit(dir, &name, status);
            if status.code() == Some(shared_types::bus::EXIT_SLOT_HELD) {
                let (run, agent, said) = (self.run.clone(), name.clone(), msg.clone());
                // the bus is not Send: its work runs on a blocking thread
                return Err(
                    tokio::task::spawn_blocking(move || slot_taken(&run, &agent, &said))
                        .await
                        .unwrap_or_else(|e| anyhow::anyhow!("{name}: {e}")),
                );
            }
            match self.policy.restart_after(status.success(), n) {
                Some(delay) => {
                    tracing::warn!("{msg}; restarting it in {delay:?}");
                    self.due.push((std::time::Instant::now() + delay, name));
                }
                None => {
                    self.down.push(name);
                    if self.down.len() >= self.robots as usize {
                        anyhow::bail!("{msg} (no agent left)");
                    }
                    tracing::warn!("{msg}; it stays down, its teammates take its work");
                }
            }
        }
        let now = std::time::Instant::now();
        let (ready, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.due)
            .into_iter()
            .partition(|(at, _)| *at <= now);
        self.due = later;
        for (_, name) in ready {
            children.respawn(&name).await?;
            *restarts.entry(name).or_default() += 1;
        }
        Ok(())
    }
}

/// An agent was refused its robot's motor slot because another live
/// process holds it (a stranger that took a dead agent's slot, and may
/// be driving the robot): engage the operator stop for every robot
/// (the HAL providers' own sockets, which no slot can block, and the
/// latched service for the coordinator), and end the episode as failed,
/// naming the holder. Restarting would only be refused again. `said`: the
/// agent's last words, which name the holder as it was when refused (the
/// holder may have left by the time the bus is asked).
fn slot_taken(run: &shared_types::bus::RunId, agent: &str, said: &str) -> anyhow::Error {
    use shared_types::bus::{Bus, Topic};
    use shared_types::{Header, MotorCommand, OperatorStop, RobotId, StopAction};
    let robot = agent
        .strip_prefix("agent")
        .and_then(|r| r.parse::<u8>().ok())
        .unwrap_or(0);
    let reason = format!("robot {robot}'s motor slot is held by another process");
    let header = Header::new(shared_types::estop::operator_id("elhplan-supervisor"), 0, 0);
    let stop = OperatorStop::with_action(header, StopAction::Engage, &reason);
    let providers = shared_types::hal::inbox::send_stop(run, &stop).unwrap_or(0);
    let bus = Bus::<iceoryx2::prelude::ipc::Service>::join(run, "supervisor");
    let now = bus
        .as_ref()
        .ok()
        .and_then(|b| b.writers::<MotorCommand>(Topic::Motor(RobotId(robot))).ok());
    let holder = holder_named_in(said)
        .or(now)
        .unwrap_or_else(|| "a process the bus could not name".to_string());
    let latched = bus.as_ref().ok().and_then(|b| {
        let mut tx = b.publisher::<OperatorStop>(Topic::Estop).ok()?;
        crate::estop_watch::publish_stop(&mut tx, &stop).ok()
    });
    // What the robots' frames show, up to 2 s: the result says it.
    let start = std::time::Instant::now();
    let mut watch = bus
        .as_ref()
        .ok()
        .and_then(|b| crate::estop_watch::Watch::open(b).ok());
    let seen = match &mut watch {
        Some(w) => loop {
            let seen = w.look();
            if seen.settled(true) || start.elapsed() > std::time::Duration::from_secs(2) {
                break seen.describe(start.elapsed());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        },
        None => "the robots' frames could not be read".to_string(),
    };
    tracing::error!(
        robot,
        %holder,
        providers,
        latched = latched.is_some(),
        %seen,
        "motor slot taken by another process: operator stop engaged, episode ends"
    );
    anyhow::anyhow!(
        "{agent} was refused robot {robot}'s motor slot: it is held by {holder}, not by its \
             agent. The operator stop was engaged for every robot (on {providers} HAL provider \
             socket(s){}; {seen}) and the episode ends as failed; stop that process before the \
             next run",
        if latched.is_some() {
            " and the operator-stop service"
        } else {
            ""
        }
    )
}

/// The holder `BusError::Squatted` names in an owner's message: the text
/// between "already has a writer (" and ") and admits".
fn holder_named_in(said: &str) -> Option<String> {
    let (_, rest) = said.split_once("already has a writer (")?;
    let (holder, _) = rest.split_once(") and admits")?;
    Some(holder.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_holder_is_read_from_the_refused_owners_words() {
        let e = shared_types::bus::BusError::Squatted {
            service: "elhplan/r/robot0/motor".into(),
            holder: "node `stranger`, pid 42".into(),
        };
        let said = format!("agent0 exited early (exit status: 77): ERROR {e}");
        assert_eq!(
            holder_named_in(&said).as_deref(),
            Some("node `stranger`, pid 42")
        );
        assert_eq!(holder_named_in("agent0 exited early: no brief"), None);
    }

    #[test]
    fn policies_and_backoff() {
        let s = Supervision::default();
        assert_eq!(s.restart_after(true, 0), None, "a clean exit stays down");
        assert_eq!(s.restart_after(false, 0), Some(Duration::from_millis(200)));
        assert_eq!(s.restart_after(false, 2), Some(Duration::from_millis(800)));
        assert_eq!(s.restart_after(false, 3), None, "limit reached");
        let never = Supervision {
            policy: RestartPolicy::Never,
            ..s
        };
        assert_eq!(never.restart_after(false, 0), None);
        let always = Supervision {
            policy: RestartPolicy::Always,
            max_restarts: 40,
            ..s
        };
        assert_eq!(
            always.restart_after(true, 0),
            Some(Duration::from_millis(200))
        );
        assert_eq!(always.restart_after(false, 30), Some(MAX_BACKOFF));
    }
}
