//! Fault injection for episodes run as processes: kill or pause an agent,
//! restart the coordinator, or cut the reasoner off, at a sim tick; and what
//! each fault cost (time to detect, to re-join, to the next goal progress).
//! `elhplan run --fault ...` runs one episode with faults; `elhplan bench
//! --faults ...` runs every episode with and without them.

use coordinator::reasoner::{BoxFuture, Reasoner, ReasonerAnswer, ReasonerError, ReasonerRequest};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// What goes wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// SIGKILL agent `robot` (the restart policy decides whether it comes back).
    KillAgent {
        /// Its robot.
        robot: u8,
    },
    /// SIGSTOP agent `robot`, SIGCONT after `pause` (a frozen process).
    StopAgent {
        /// Its robot.
        robot: u8,
        /// How long it stays stopped.
        pause: Duration,
    },
    /// Abort the coordinator task (as a crash would); the restart policy
    /// starts a new one, which resyncs from the robots.
    RestartCoordinator,
    /// Every reasoner call fails (after 100 ms, as a refused connection
    /// behind a retry would) for `outage`.
    LlmOutage {
        /// How long the reasoner is unreachable.
        outage: Duration,
    },
}

/// When a fault fires, in sim ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultAt {
    /// At this tick.
    Tick(u64),
    /// At a tick drawn uniformly from `lo..=hi`; `hi = None`: half the horizon.
    Random {
        /// Earliest tick.
        lo: u64,
        /// Latest tick (`None`: half the episode's horizon).
        hi: Option<u64>,
    },
}

/// One fault of `--fault`: `kill-agent:0@200`, `stop-agent:1@random+2s`,
/// `restart-coordinator@random:100-400`, `llm-outage@300+10s`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// When.
    pub at: FaultAt,
    /// The robot was written `random`: each episode draws one from its
    /// team (the `robot` in `kind` is a placeholder until then).
    pub random_robot: bool,
}

/// A `--fault` value that does not parse; says which part and what is allowed.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error(
    "--fault `{given}`: {why} (write KIND[:ROBOT]@TICK[+DURATION]: kill-agent:0@200, \
     stop-agent:1@random+2s, restart-coordinator@random:100-400, llm-outage@300+10s)"
)]
pub struct FaultSpecError {
    /// The value as given.
    pub given: String,
    /// What is wrong with it.
    pub why: String,
}

/// `2s`, `500ms`, `1.5s` (finite, above 0).
fn parse_duration(v: &str) -> Option<Duration> {
    let secs = coordinator::reasoner::latency::parse_seconds(v)?;
    (secs > 0.0 && secs < 3600.0).then(|| Duration::from_secs_f64(secs))
}

fn fmt_duration(d: Duration) -> String {
    if d.subsec_millis() == 0 {
        format!("{}s", d.as_secs())
    } else {
        format!("{}ms", d.as_millis())
    }
}

impl FromStr for Fault {
    type Err = FaultSpecError;
    fn from_str(s: &str) -> Result<Fault, FaultSpecError> {
        let bad = |why: &str| FaultSpecError {
            given: s.to_string(),
            why: why.to_string(),
        };
        let t = s.trim();
        let (what, when) = t.split_once('@').ok_or_else(|| bad("no `@TICK`"))?;
        let (when, dur) = match when.split_once('+') {
            Some((w, d)) => (
                w,
                Some(parse_duration(d.trim()).ok_or_else(|| {
                    bad(&format!(
                        "`{d}` is not a duration (2s, 500ms; above 0, under an hour)"
                    ))
                })?),
            ),
            None => (when, None),
        };
        let at = match when.trim() {
            "random" => FaultAt::Random { lo: 1, hi: None },
            w if w.starts_with("random:") => {
                let range = &w["random:".len()..];
                let (lo, hi) = range
                    .split_once('-')
                    .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)))
                    .ok_or_else(|| bad(&format!("`{range}` is not a tick range LOW-HIGH")))?;
                if lo > hi || lo == 0 {
                    return Err(bad(&format!(
                        "tick range `{range}` is empty or starts at 0 (write it 1 <= LOW <= HIGH)"
                    )));
                }
                FaultAt::Random { lo, hi: Some(hi) }
            }
            w => FaultAt::Tick(
                w.parse::<u64>()
                    .ok()
                    .filter(|t| *t > 0)
                    .ok_or_else(|| bad(&format!("`{w}` is not a tick above 0 nor `random`")))?,
            ),
        };
        let mut random_robot = false;
        let (name, robot) =
            match what.split_once(':') {
                Some((n, r)) if r.trim() == "random" => {
                    random_robot = true;
                    (n.trim(), Some(0))
                }
                Some((n, r)) => (
                    n.trim(),
                    Some(r.trim().parse::<u8>().map_err(|_| {
                        bad(&format!("`{r}` is not a robot number (nor `random`)"))
                    })?),
                ),
                None => (what.trim(), None),
            };
        let needs_robot = |r: Option<u8>| r.ok_or_else(|| bad(&format!("`{name}` needs :ROBOT")));
        let no_robot = |r: Option<u8>| match r {
            Some(_) => Err(bad(&format!("`{name}` takes no robot"))),
            None => Ok(()),
        };
        let kind = match name {
            "kill-agent" => {
                if dur.is_some() {
                    return Err(bad(
                        "kill-agent takes no +DURATION (the policy restarts it)",
                    ));
                }
                FaultKind::KillAgent {
                    robot: needs_robot(robot)?,
                }
            }
            "stop-agent" => FaultKind::StopAgent {
                robot: needs_robot(robot)?,
                pause: dur.unwrap_or(Duration::from_secs(2)),
            },
            "restart-coordinator" => {
                no_robot(robot)?;
                if dur.is_some() {
                    return Err(bad("restart-coordinator takes no +DURATION"));
                }
                FaultKind::RestartCoordinator
            }
            "llm-outage" => {
                no_robot(robot)?;
                FaultKind::LlmOutage {
                    outage: dur.unwrap_or(Duration::from_secs(10)),
                }
            }
            other => {
                return Err(bad(&format!(
                    "unknown fault `{other}` (kill-agent, stop-agent, restart-coordinator, llm-outage)"
                )));
            }
        };
        Ok(Fault {
            kind,
            at,
            random_robot,
        })
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let robot = |r: u8| {
            if self.random_robot {
                "random".to_string()
            } else {
                r.to_string()
            }
        };
        match self.kind {
            FaultKind::KillAgent { robot: r } => write!(f, "kill-agent:{}", robot(r))?,
            FaultKind::StopAgent { robot: r, .. } => write!(f, "stop-agent:{}", robot(r))?,
            FaultKind::RestartCoordinator => write!(f, "restart-coordinator")?,
            FaultKind::LlmOutage { .. } => write!(f, "llm-outage")?,
        }
        match self.at {
            FaultAt::Tick(t) => write!(f, "@{t}")?,
            FaultAt::Random { lo: 1, hi: None } => write!(f, "@random")?,
            FaultAt::Random { lo, hi } => {
                write!(f, "@random:{lo}-")?;
                match hi {
                    Some(h) => write!(f, "{h}")?,
                    None => write!(f, "half")?,
                }
            }
        }
        match self.kind {
            FaultKind::StopAgent { pause: d, .. } | FaultKind::LlmOutage { outage: d } => {
                write!(f, "+{}", fmt_duration(d))
            }
            _ => Ok(()),
        }
    }
}

impl Fault {
    /// This fault in an episode of `robots` with this `seed`: a `random`
    /// robot drawn (the same episode draws the same one). `index`: its
    /// place in the list.
    pub fn for_episode(&self, index: usize, seed: u64, robots: u8) -> Fault {
        let mut f = *self;
        if f.random_robot && robots > 0 {
            let pick = (splitmix(seed ^ splitmix(index as u64 + 0xb0b)) % u64::from(robots)) as u8;
            match &mut f.kind {
                FaultKind::KillAgent { robot } | FaultKind::StopAgent { robot, .. } => {
                    *robot = pick;
                }
                _ => {}
            }
            f.random_robot = false;
        }
        f
    }

    /// The robot whose agent this fault hits, if any.
    pub fn robot(&self) -> Option<u8> {
        match self.kind {
            FaultKind::KillAgent { robot } | FaultKind::StopAgent { robot, .. } => Some(robot),
            _ => None,
        }
    }

    /// The tick this fault fires at in an episode with `horizon` and `seed`
    /// (`index`: its place in the list, so two random faults differ). The
    /// same episode gets the same tick, so a faulted run repeats.
    pub fn tick(&self, index: usize, seed: u64, horizon: u32) -> u64 {
        match self.at {
            FaultAt::Tick(t) => t,
            FaultAt::Random { lo, hi } => {
                let hi = hi.unwrap_or((horizon / 2) as u64).max(lo);
                let r = splitmix(seed ^ splitmix(index as u64 + 0x5eed));
                lo + r % (hi - lo + 1)
            }
        }
    }
}

/// SplitMix64: a well-mixed hash of a seed, for drawing fault ticks.
fn splitmix(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Checks `--fault` values against the team before anything starts.
pub fn check_faults(faults: &[Fault], robots: u8) -> Result<(), FaultSpecError> {
    for f in faults {
        if let Some(r) = f.robot()
            && !f.random_robot
            && r >= robots
        {
            return Err(FaultSpecError {
                given: f.to_string(),
                why: format!(
                    "robot {r} is not in the team of {robots} (robots 0-{})",
                    robots.saturating_sub(1)
                ),
            });
        }
    }
    Ok(())
}

/// What one fault did in an episode, for results and the fault bench.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct FaultRecord {
    /// The fault as given (`kill-agent:0@random`).
    pub fault: String,
    /// The robot whose agent it hit (a `random` one as drawn).
    pub robot: Option<u8>,
    /// The tick it was due at.
    pub due_tick: u64,
    /// The sim tick when it fired; `None`: the episode ended first.
    pub fired_tick: Option<u64>,
    /// Wall clock when it fired, Unix ms.
    pub fired_unix_ms: u64,
    /// From firing to the coordinator declaring the robot lost, ms (agent faults).
    pub detect_ms: Option<u64>,
    /// From firing to the robot re-joining, ms (restarted or resumed agents).
    pub rejoin_ms: Option<u64>,
    /// From firing to the next goal unit satisfied, ms: the team making
    /// progress again (`None`: no further progress).
    pub progress_ms: Option<u64>,
}

/// The reasoner in front of the real one during an `llm-outage`: calls made
/// while the outage lasts fail as a refused connection would.
pub struct Outage {
    inner: Arc<dyn Reasoner>,
    /// Calls fail until this instant (ms since `origin`; 0: no outage).
    until_ms: Arc<AtomicU64>,
    origin: std::time::Instant,
}

/// Starts an outage on an [`Outage`] reasoner from another task.
#[derive(Clone)]
pub struct OutageSwitch {
    until_ms: Arc<AtomicU64>,
    origin: std::time::Instant,
}

impl OutageSwitch {
    /// Every call fails from now for `d`.
    pub fn start(&self, d: Duration) {
        let until = (self.origin.elapsed() + d).as_millis() as u64;
        self.until_ms.store(until.max(1), Ordering::Relaxed);
    }
}

impl Outage {
    /// Wraps `inner`; the switch starts outages.
    pub fn wrap(inner: Arc<dyn Reasoner>) -> (Arc<Outage>, OutageSwitch) {
        let until_ms = Arc::new(AtomicU64::new(0));
        let origin = std::time::Instant::now();
        let switch = OutageSwitch {
            until_ms: Arc::clone(&until_ms),
            origin,
        };
        (
            Arc::new(Outage {
                inner,
                until_ms,
                origin,
            }),
            switch,
        )
    }

    fn out(&self) -> bool {
        self.origin.elapsed().as_millis() as u64 <= self.until_ms.load(Ordering::Relaxed)
    }
}

impl Reasoner for Outage {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        if self.out() {
            return Box::pin(async {
                tokio::time::sleep(Duration::from_millis(100)).await;
                Err(ReasonerError::Transport(
                    "connection refused (injected llm-outage)".into(),
                ))
            });
        }
        self.inner.call(req)
    }
}

mod inject;

pub(crate) use inject::{Action, FaultState};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_print_back() {
        for s in [
            "kill-agent:0@200",
            "kill-agent:2@random",
            "kill-agent:random@random",
            "stop-agent:1@300+2s",
            "stop-agent:1@random:10-90+500ms",
            "restart-coordinator@400",
            "llm-outage@100+10s",
        ] {
            let f: Fault = s.parse().unwrap_or_else(|e| panic!("{s}: {e}"));
            assert_eq!(f.to_string(), s);
        }
        let f: Fault = "stop-agent:1@5".parse().unwrap();
        assert_eq!(
            f.kind,
            FaultKind::StopAgent {
                robot: 1,
                pause: Duration::from_secs(2)
            }
        );
    }

    #[test]
    fn bad_faults_name_the_part() {
        for (s, part) in [
            ("kill-agent:0", "@TICK"),
            ("kill-agent@200", "needs :ROBOT"),
            ("kill-agent:x@200", "`x` is not a robot"),
            ("kill-agent:0@0", "not a tick above 0"),
            ("kill-agent:0@soon", "`soon`"),
            ("kill-agent:0@200+2s", "no +DURATION"),
            ("stop-agent:0@200+2", "`2` is not a duration"),
            ("stop-agent:0@200+-1s", "not a duration"),
            ("restart-coordinator:1@20", "takes no robot"),
            ("explode@20", "unknown fault `explode`"),
            ("kill-agent:0@random:9-3", "empty"),
            ("kill-agent:0@random:a-3", "LOW-HIGH"),
        ] {
            let e = s.parse::<Fault>().expect_err(s).to_string();
            assert!(e.contains(part), "{s}: {e}");
            assert!(e.contains(s), "{s}: {e}");
        }
        let f: Fault = "kill-agent:3@20".parse().unwrap();
        let e = check_faults(&[f], 3).unwrap_err().to_string();
        assert!(e.contains("robot 3 is not in the team of 3"), "{e}");
        assert!(check_faults(&[f], 4).is_ok());
    }

    #[test]
    fn random_robots_are_drawn_per_episode_from_the_team() {
        let f: Fault = "kill-agent:random@100".parse().unwrap();
        assert!(check_faults(&[f], 3).is_ok());
        let picks: Vec<u8> = (0..300)
            .map(|s| f.for_episode(0, s, 3).robot().unwrap())
            .collect();
        for r in 0..3 {
            let n = picks.iter().filter(|p| **p == r).count();
            assert!((60..140).contains(&n), "robot {r} drawn {n} of 300");
        }
        assert_eq!(f.for_episode(0, 7, 3), f.for_episode(0, 7, 3));
        assert!(!f.for_episode(0, 7, 3).random_robot);
    }

    #[test]
    fn random_ticks_repeat_per_episode_and_stay_in_range() {
        let f: Fault = "kill-agent:0@random".parse().unwrap();
        let t = f.tick(0, 42, 1500);
        assert_eq!(t, f.tick(0, 42, 1500));
        let ticks: Vec<u64> = (0..500).map(|s| f.tick(0, s, 1500)).collect();
        assert!(ticks.iter().all(|t| (1..=750).contains(t)), "{ticks:?}");
        // spread over the range, not bunched
        assert!(ticks.iter().any(|t| *t < 100) && ticks.iter().any(|t| *t > 650));
        let g: Fault = "kill-agent:0@random:100-110".parse().unwrap();
        assert!((0..200).all(|s| (100..=110).contains(&g.tick(1, s, 1500))));
        assert_ne!(
            (0..20).map(|s| f.tick(0, s, 1500)).collect::<Vec<_>>(),
            (0..20).map(|s| f.tick(1, s, 1500)).collect::<Vec<_>>()
        );
    }
}
