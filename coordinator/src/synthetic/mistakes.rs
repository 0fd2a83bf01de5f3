//! The mistake model: the kinds, their rates (presets from `MISTAKES.md`,
//! or an explicit list), and what each does to an answer's actions.

use crate::memory::StateEstimate;
use crate::reasoner::ReasonerRequest;
use shared_types::{Action, ObjectId, RobotId, RoomId};
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// One kind of mistake an LLM makes (see `MISTAKES.md` for what catches each).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MistakeKind {
    /// An id nobody knows.
    InvalidId,
    /// An existing name/id that is not in A(ŝ_t).
    Unavailable,
    /// An action whose precondition is false.
    Infeasible,
    /// A target a teammate's chain already claims.
    DoubleClaim,
    /// The `replan` after an `explore` dropped.
    MissingReplan,
    /// Planned on an earlier ŝ_t.
    StaleView,
    /// One robot's proposal missing from a multi-robot answer.
    RobotLeftOut,
    /// The JSON text cut off.
    MalformedJson,
}

impl MistakeKind {
    /// Every kind, in the order of `MISTAKES.md` (and of [`MistakeRates`]).
    pub const ALL: [MistakeKind; 8] = [
        MistakeKind::InvalidId,
        MistakeKind::Unavailable,
        MistakeKind::Infeasible,
        MistakeKind::DoubleClaim,
        MistakeKind::MissingReplan,
        MistakeKind::StaleView,
        MistakeKind::RobotLeftOut,
        MistakeKind::MalformedJson,
    ];

    /// Kebab-case name, as `--mistakes kind=rate` spells it.
    pub const fn name(self) -> &'static str {
        match self {
            MistakeKind::InvalidId => "invalid-id",
            MistakeKind::Unavailable => "unavailable",
            MistakeKind::Infeasible => "infeasible",
            MistakeKind::DoubleClaim => "double-claim",
            MistakeKind::MissingReplan => "missing-replan",
            MistakeKind::StaleView => "stale-view",
            MistakeKind::RobotLeftOut => "robot-left-out",
            MistakeKind::MalformedJson => "malformed-json",
        }
    }

    /// Drawn once per proposal (true) or once per answer (false).
    pub const fn per_proposal(self) -> bool {
        matches!(
            self,
            MistakeKind::InvalidId
                | MistakeKind::Unavailable
                | MistakeKind::Infeasible
                | MistakeKind::DoubleClaim
                | MistakeKind::MissingReplan
        )
    }

    /// Position in [`MistakeKind::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// A rate per kind (probability per proposal or per answer), and the name
/// the run reports (`none`, `low`, `medium`, `high`, or the explicit list).
#[derive(Clone, Debug, PartialEq)]
pub struct MistakeRates {
    /// Indexed by [`MistakeKind::index`].
    pub rates: [f64; 8],
    /// How it was asked for.
    pub label: String,
}

/// Why a `--mistakes` value does not parse.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum MistakeSpecError {
    /// Neither a preset nor `kind=rate` pairs.
    #[error(
        "`{0}`: expected none, low, medium, high, or kind=rate pairs separated by commas (kinds: {kinds})",
        kinds = kind_names()
    )]
    Syntax(String),
    /// An unknown kind name.
    #[error("unknown mistake kind `{0}` (kinds: {kinds})", kinds = kind_names())]
    UnknownKind(String),
    /// A rate that is not a probability.
    #[error("rate of `{kind}` must be a number in [0, 1], got `{value}`")]
    BadRate {
        /// The kind.
        kind: String,
        /// What was written.
        value: String,
    },
}

fn kind_names() -> String {
    let v: Vec<&str> = MistakeKind::ALL.iter().map(|k| k.name()).collect();
    v.join(", ")
}

impl MistakeRates {
    /// No mistakes: the synthetic reasoner answers like the heuristic.
    pub fn none() -> MistakeRates {
        MistakeRates {
            rates: [0.0; 8],
            label: "none".into(),
        }
    }

    /// A preset by name; the numbers and their sources are in `MISTAKES.md`.
    pub fn preset(name: &str) -> Option<MistakeRates> {
        let rates = match name {
            "none" => [0.0; 8],
            "low" => [0.02, 0.02, 0.02, 0.01, 0.005, 0.005, 0.005, 0.005],
            "medium" => [0.21, 0.21, 0.21, 0.11, 0.05, 0.05, 0.05, 0.05],
            "high" => [0.42, 0.80, 0.42, 0.22, 0.10, 0.10, 0.10, 0.73],
            _ => return None,
        };
        Some(MistakeRates {
            rates,
            label: name.into(),
        })
    }

    /// The rate of `kind`.
    pub fn rate(&self, kind: MistakeKind) -> f64 {
        self.rates[kind.index()]
    }

    /// Whether any rate is above zero.
    pub fn any(&self) -> bool {
        self.rates.iter().any(|r| *r > 0.0)
    }
}

impl Default for MistakeRates {
    fn default() -> Self {
        MistakeRates::none()
    }
}

impl fmt::Display for MistakeRates {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.label)
    }
}

impl FromStr for MistakeRates {
    type Err = MistakeSpecError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        if let Some(p) = MistakeRates::preset(&t) {
            return Ok(p);
        }
        let mut out = MistakeRates::none();
        for pair in t.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = pair
                .split_once('=')
                .ok_or_else(|| MistakeSpecError::Syntax(s.to_string()))?;
            let kind = MistakeKind::ALL
                .into_iter()
                .find(|x| x.name() == k.trim())
                .ok_or_else(|| MistakeSpecError::UnknownKind(k.trim().to_string()))?;
            let rate: f64 = v
                .trim()
                .parse()
                .ok()
                .filter(|r: &f64| (0.0..=1.0).contains(r))
                .ok_or_else(|| MistakeSpecError::BadRate {
                    kind: kind.name().into(),
                    value: v.trim().to_string(),
                })?;
            out.rates[kind.index()] = rate;
        }
        if t.trim().is_empty() {
            return Err(MistakeSpecError::Syntax(s.to_string()));
        }
        out.label = t;
        Ok(out)
    }
}

/// The same action aimed at another object or room id.
fn retarget(a: &Action, object: Option<ObjectId>, room: Option<RoomId>) -> Option<Action> {
    Some(match (*a, object, room) {
        (Action::Explore { kind, .. }, _, Some(room)) => Action::Explore { room, kind },
        (Action::Check { class, .. }, Some(object), _) => Action::Check { object, class },
        (Action::Grab { class, .. }, Some(object), _) => Action::Grab { object, class },
        (Action::Put { class, .. }, Some(object), _) => Action::Put { object, class },
        (Action::PutIn { class, .. }, Some(object), _) => Action::PutIn { object, class },
        (Action::Transport { class, .. }, Some(object), _) => Action::Transport { object, class },
        _ => return None,
    })
}

/// `invalid-id`: one action with an id gets an id no one knows; returns
/// where and what it was, so a repair told of the unknown id can undo it.
pub(crate) fn invalid_id(
    s: &StateEstimate,
    acts: &mut [Action],
    rng: &mut fastrand::Rng,
) -> Option<(usize, Action)> {
    let idx: Vec<usize> = (0..acts.len())
        .filter(|i| matches!(acts[*i], Action::Explore { .. }) || acts[*i].object().is_some())
        .collect();
    let &i = idx.get(rng.usize(..idx.len().max(1)))?;
    let max_obj = s
        .objects
        .keys()
        .chain(s.fixtures.keys())
        .map(|o| o.0)
        .max()
        .unwrap_or(0);
    let obj = ObjectId(max_obj.saturating_add(1 + rng.u16(0..500)));
    let room = RoomId(
        u8::try_from(s.rooms.len())
            .unwrap_or(u8::MAX)
            .saturating_add(rng.u8(0..20)),
    );
    let a = retarget(&acts[i], Some(obj), Some(room))?;
    let was = acts[i];
    acts[i] = a;
    Some((i, was))
}

/// `unavailable`: an existing name/id not in A(ŝ_t) for `robot` replaces a
/// random action (explore an explored room, grab an object at its goal or
/// held by a teammate).
pub(crate) fn unavailable(
    s: &StateEstimate,
    robot: RobotId,
    acts: &mut Vec<Action>,
    rng: &mut fastrand::Rng,
) -> bool {
    let mut cands: Vec<Action> = s
        .rooms
        .iter()
        .filter(|r| r.explored)
        .map(|r| Action::Explore {
            room: r.id,
            kind: r.kind,
        })
        .collect();
    cands.extend(
        s.objects
            .values()
            .filter(|o| o.at_goal || o.held_by.is_some_and(|h| h != robot))
            .map(|o| Action::Grab {
                object: o.id,
                class: o.class,
            }),
    );
    place(cands, acts, rng, false)
}

/// `infeasible`: the first action becomes one whose precondition is false
/// now (put with nothing held, grab with both hands full, check an open
/// container).
pub(crate) fn infeasible(
    s: &StateEstimate,
    robot: RobotId,
    acts: &mut Vec<Action>,
    rng: &mut fastrand::Rng,
) -> bool {
    let Some(rb) = s.robots.get(robot.index()) else {
        return false;
    };
    let held = rb.held.iter().flatten().count();
    let mut cands: Vec<Action> = Vec::new();
    if held == 0 {
        cands.extend(s.goals.iter().filter_map(|g| {
            s.fixtures.get(&g.location).map(|f| Action::Put {
                object: f.id,
                class: f.class,
            })
        }));
    }
    if held == 2 {
        cands.extend(
            s.objects
                .values()
                .filter(|o| o.held_by.is_none())
                .map(|o| Action::Grab {
                    object: o.id,
                    class: o.class,
                }),
        );
    }
    cands.extend(
        s.fixtures
            .values()
            .filter(|f| f.is_container && f.open)
            .map(|f| Action::Check {
                object: f.id,
                class: f.class,
            }),
    );
    place(cands, acts, rng, true)
}

/// `double-claim`: the first grab/check/explore becomes a target a
/// teammate's chain or current action claims (prepended if there is none).
pub(crate) fn double_claim(
    req: &ReasonerRequest,
    robot: RobotId,
    acts: &mut Vec<Action>,
    rng: &mut fastrand::Rng,
) -> bool {
    let claims = |a: &Action| {
        matches!(
            a,
            Action::Grab { .. } | Action::Check { .. } | Action::Explore { .. }
        )
    };
    let mut cands: Vec<Action> = Vec::new();
    for (i, c) in req.chains.iter().enumerate() {
        if i == robot.index() {
            continue;
        }
        if let Some(c) = c {
            cands.extend(c.remaining().iter().filter(|a| claims(a)).copied());
        }
        if let Some(d) = req.state.robots.get(i).and_then(|r| r.doing)
            && claims(&d)
        {
            cands.push(d);
        }
    }
    if cands.is_empty() {
        return false;
    }
    let pick = cands[rng.usize(..cands.len())];
    match acts.iter().position(claims) {
        Some(i) => acts[i] = pick,
        None => acts.insert(0, pick),
    }
    true
}

/// `missing-replan`: the `replan` after an `explore` is dropped.
pub(crate) fn missing_replan(acts: &mut Vec<Action>) -> bool {
    let at = acts
        .windows(2)
        .position(|w| matches!(w[0], Action::Explore { .. }) && w[1] == Action::Replan);
    match at {
        Some(i) => {
            acts.remove(i + 1);
            true
        }
        None => false,
    }
}

/// Puts a random candidate in place of an action (the first with `first`,
/// else a random one that is not `replan`).
fn place(cands: Vec<Action>, acts: &mut Vec<Action>, rng: &mut fastrand::Rng, first: bool) -> bool {
    if cands.is_empty() {
        return false;
    }
    let pick = cands[rng.usize(..cands.len())];
    let slots: Vec<usize> = (0..acts.len())
        .filter(|i| acts[*i] != Action::Replan)
        .collect();
    match (first, slots.is_empty()) {
        (_, true) => acts.insert(0, pick),
        (true, false) => acts[slots[0]] = pick,
        (false, false) => acts[slots[rng.usize(..slots.len())]] = pick,
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_explicit_lists_parse_and_bad_ones_name_the_problem() {
        assert_eq!(
            "none".parse::<MistakeRates>().unwrap(),
            MistakeRates::none()
        );
        let m: MistakeRates = "medium".parse().unwrap();
        assert_eq!(m.rate(MistakeKind::InvalidId), 0.21);
        let e: MistakeRates = "invalid-id=0.1, infeasible=0.15".parse().unwrap();
        assert_eq!(e.rate(MistakeKind::InvalidId), 0.1);
        assert_eq!(e.rate(MistakeKind::Infeasible), 0.15);
        assert_eq!(e.rate(MistakeKind::StaleView), 0.0);
        let err = "typo=0.1".parse::<MistakeRates>().unwrap_err().to_string();
        assert!(err.contains("typo") && err.contains("invalid-id"), "{err}");
        let err = "infeasible=2"
            .parse::<MistakeRates>()
            .unwrap_err()
            .to_string();
        assert!(err.contains("[0, 1]"), "{err}");
        assert!("".parse::<MistakeRates>().is_err());
        assert!("extreme".parse::<MistakeRates>().is_err());
    }
}
