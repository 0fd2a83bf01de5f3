//! Processes that exit when the run's nodes they depend on are gone, not
//! only when their launcher dies: an agent or a sim started by hand (under
//! `elhplan-coordinator`, by a script, on a robot) has no launcher to watch.
//!
//! A low-rate thread ([`WATCH_PERIOD`], off the control loop, so the loop
//! itself allocates nothing for it) lists the run's nodes. Once it has seen a
//! node it depends on alive, and later sees none, it asks the process's
//! loops to stop (an agent then sends its robot a hold-still) and exits the
//! process if they have not stopped within a grace time.

use super::{RunId, request_shutdown, run_config};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use std::time::Duration;

/// Node name of a run's HAL provider (the simulator; a hardware bridge joins
/// under the same name, so agents watch it the same way).
pub const HAL_NODE: &str = "sim";

/// Node name of a run's coordinator (one per run, see `Bus::join_unique`).
pub const COORDINATOR_NODE: &str = "coordinator";

/// Node names of agents: `agent<N>` for robot N.
pub const AGENT_NODE_PREFIX: &str = "agent";

/// How often [`exit_when_gone`] looks at the run's nodes.
pub const WATCH_PERIOD: Duration = Duration::from_secs(1);

/// How long [`exit_when_gone`] gives an unreadable node (or node list) the
/// benefit of the doubt once its dependency is no longer seen: far longer
/// than a node takes to start or stop, short enough that a process does not
/// outlive its run by more.
pub const DOUBT_LIMIT: Duration = Duration::from_secs(10);

/// Whether `name` is the HAL provider's node (what an agent depends on).
pub fn is_hal_node(name: &str) -> bool {
    name == HAL_NODE
}

/// Whether `name` is an agent's node (`agent<digits>`).
pub fn is_agent_node(name: &str) -> bool {
    name.strip_prefix(AGENT_NODE_PREFIX)
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// Starts a thread that checks the run's nodes every [`WATCH_PERIOD`] (a
/// tenth of it until the dependency was first seen): once a node for which
/// `depends_on(name)` holds was seen alive, and then none is, it logs why,
/// requests a shutdown and exits the process with 143 if it is still
/// running `grace` later. A node whose state cannot be read
/// keeps it up for [`DOUBT_LIMIT`] (said in the log, with the node). `what`
/// names the dependency in the log (`the HAL provider`). Returns whether
/// the thread started.
pub fn exit_when_gone(
    run: &RunId,
    what: &'static str,
    depends_on: fn(&str) -> bool,
    grace: Duration,
) -> bool {
    let config = run_config(run);
    let run = run.clone();
    std::thread::Builder::new()
        .name("run-watch".into())
        .spawn(move || {
            let mut watch = Watch::default();
            loop {
                let (proven, doubt) = any_alive(&config, depends_on);
                let now = std::time::Instant::now();
                let gone = match watch.look(proven, doubt, now) {
                    Look::Seen => {
                        tracing::debug!(run = %run, "watching {what}");
                        false
                    }
                    Look::Doubt(why) => {
                        tracing::warn!(run = %run, "cannot tell whether {what} is gone ({why}); waiting up to {DOUBT_LIMIT:?}");
                        false
                    }
                    Look::Same => false,
                    Look::Gone => true,
                };
                if gone {
                    tracing::warn!(run = %run, "{what} is gone; stopping");
                    request_shutdown();
                    std::thread::sleep(grace);
                    std::process::exit(143);
                }
                // until the dependency is seen, look ten times as often: a
                // run that ends within one period (a lockstep episode of a
                // release build) would otherwise never be seen, and this
                // process would outlive it
                std::thread::sleep(if watch.seen {
                    WATCH_PERIOD
                } else {
                    WATCH_PERIOD / 10
                });
            }
        })
        .is_ok()
}

/// What one look at the run's nodes means to [`exit_when_gone`].
#[derive(Debug, PartialEq, Eq)]
enum Look {
    /// The dependency was proven alive for the first time.
    Seen,
    /// It is no longer proven, and a doubt (why) keeps the process up; said
    /// once per doubt.
    Doubt(String),
    /// Nothing new.
    Same,
    /// Seen before, now gone (or doubted past [`DOUBT_LIMIT`]).
    Gone,
}

/// The watch's memory between looks: whether the dependency was ever
/// proven alive, and since when a doubt holds the verdict open.
#[derive(Debug, Default)]
struct Watch {
    seen: bool,
    doubting: Option<std::time::Instant>,
}

impl Watch {
    /// Takes one look's answer (`proven` alive, or a `doubt`). A doubt keeps
    /// the process up for [`DOUBT_LIMIT`]: a node starting or stopping is
    /// unreadable far more briefly; one that stays so is not in passing.
    fn look(&mut self, proven: bool, doubt: Option<String>, now: std::time::Instant) -> Look {
        let first = proven && !self.seen;
        self.seen |= proven;
        match doubt.filter(|_| self.seen && !proven) {
            None => {
                self.doubting = None;
                if self.seen && !proven {
                    Look::Gone
                } else if first {
                    Look::Seen
                } else {
                    Look::Same
                }
            }
            Some(why) => match self.doubting {
                None => {
                    self.doubting = Some(now);
                    Look::Doubt(why)
                }
                Some(since) if now.duration_since(since) >= DOUBT_LIMIT => Look::Gone,
                Some(_) => Look::Same,
            },
        }
    }
}

/// Whether a node of the run for which `depends_on(name)` holds is seen
/// alive, and a doubt that keeps the answer open (a node or the list that
/// cannot be read: it may be the one depended on). A node iceoryx2 calls
/// dead counts as alive while its process runs: iceoryx2 caches a node's state per process, and
/// a node that this process once saw half created (and so "dead", at a
/// dead-node cleanup in `Bus::join` racing the other's start) stays dead in
/// its eyes; the process table is the second opinion.
fn any_alive(config: &Config, depends_on: fn(&str) -> bool) -> (bool, Option<String>) {
    let mut proven = false;
    let mut doubt = None;
    let listed = Node::<ipc::Service>::list(config, |state| {
        let this = match &state {
            NodeState::Alive(view) => match view.details().as_ref() {
                Some(d) => depends_on(d.name().as_str()),
                None => {
                    doubt = Some(format!("node {:?} has no details", view.id()));
                    false
                }
            },
            NodeState::Dead(view) => view.details().as_ref().is_some_and(|d| {
                depends_on(d.name().as_str()) && process_runs(d.process_id().value())
            }),
            NodeState::Inaccessible(id) => {
                doubt = Some(format!("node {id:?} is inaccessible"));
                false
            }
            NodeState::Undefined(id) => {
                doubt = Some(format!("node {id:?} is in an undefined state"));
                false
            }
        };
        proven |= this;
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        return (proven, Some(format!("the node list cannot be read: {e:?}")));
    }
    (proven, doubt)
}

/// Whether process `pid` exists and is not a zombie (from `/proc`).
fn process_runs(pid: i32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // the state letter follows the parenthesised command name
    stat.rsplit_once(')')
        .and_then(|(_, rest)| rest.split_whitespace().next())
        .is_some_and(|state| state != "Z" && state != "X")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_names() {
        assert!(is_agent_node("agent0") && is_agent_node("agent15"));
        assert!(!is_agent_node("agent") && !is_agent_node("agentx") && !is_agent_node("sim"));
        assert!(is_hal_node("sim") && !is_hal_node("sim2"));
    }

    #[test]
    fn a_dependency_is_gone_only_after_it_was_proven_alive() {
        let t0 = std::time::Instant::now();
        let mut w = Watch::default();
        assert_eq!(w.look(false, None, t0), Look::Same, "not started yet");
        assert_eq!(
            w.look(false, Some("x".into()), t0),
            Look::Same,
            "a doubt before it was seen"
        );
        assert_eq!(w.look(true, None, t0), Look::Seen);
        assert_eq!(
            w.look(true, Some("x".into()), t0),
            Look::Same,
            "proven beats a doubt"
        );
        assert_eq!(w.look(false, None, t0), Look::Gone);
    }

    #[test]
    fn a_doubt_holds_the_verdict_open_for_the_doubt_limit_only() {
        let t0 = std::time::Instant::now();
        let mut w = Watch::default();
        assert_eq!(w.look(true, None, t0), Look::Seen);
        let why = || Some("node 7 has no details".to_string());
        assert_eq!(
            w.look(false, why(), t0),
            Look::Doubt("node 7 has no details".into())
        );
        let half = t0 + DOUBT_LIMIT / 2;
        assert_eq!(w.look(false, why(), half), Look::Same, "said once");
        // proven again: the doubt is over, a new one starts its own clock
        assert_eq!(w.look(true, None, half), Look::Same);
        let t1 = t0 + DOUBT_LIMIT;
        assert!(matches!(w.look(false, why(), t1), Look::Doubt(_)));
        assert_eq!(w.look(false, why(), t1 + DOUBT_LIMIT / 2), Look::Same);
        assert_eq!(w.look(false, why(), t1 + DOUBT_LIMIT), Look::Gone);
    }

    #[test]
    fn this_process_runs() {
        assert!(process_runs(std::process::id() as i32));
        assert!(!process_runs(i32::MAX));
    }
}
