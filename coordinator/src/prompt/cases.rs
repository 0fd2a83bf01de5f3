//! Rule-based few-shot retrieval: a small case library of worked examples,
//! each tagged with the situations it teaches, selected by rules over the
//! request and ŝ_t (paper: "rule-based retrieval ... from a predefined case
//! library"). Files are embedded so the binary works from any directory;
//! `ELHPLAN_PROMPTS_DIR` overrides them for experiments. It lives beside the
//! templates because it decides what a prompt shows, not what ŝ_t holds
//! (under `memory/` it and the reasoner seam imported each other).

use super::templates::prompt_text;
use crate::memory::StateEstimate;
use crate::reasoner::{ReasonerRequest, RequestKind};
use shared_types::catalog::role;

/// Most cases included in one prompt.
pub const MAX_CASES: usize = 2;

const EMBEDDED_CASES: &[(&str, &str)] = &[
    (
        "replan-insertion",
        include_str!("../../../prompts/cases/replan-insertion.txt"),
    ),
    (
        "resolve-conflict",
        include_str!("../../../prompts/cases/resolve-conflict.txt"),
    ),
    (
        "refine-not-found",
        include_str!("../../../prompts/cases/refine-not-found.txt"),
    ),
    (
        "explore-then-replan",
        include_str!("../../../prompts/cases/explore-then-replan.txt"),
    ),
    (
        "check-closed-container",
        include_str!("../../../prompts/cases/check-closed-container.txt"),
    ),
    (
        "carry-container",
        include_str!("../../../prompts/cases/carry-container.txt"),
    ),
];

/// One worked example.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Case {
    /// File stem.
    pub name: String,
    /// Situations it applies to (first line `tags: a, b`).
    pub tags: Vec<String>,
    /// The example text (rest of the file).
    pub text: String,
}

impl Case {
    /// Parses `tags: a, b` + body.
    pub fn parse(name: &str, file: &str) -> Case {
        let (first, rest) = file.split_once('\n').unwrap_or((file, ""));
        let tags = first
            .strip_prefix("tags:")
            .map(|t| {
                t.split(',')
                    .map(|x| x.trim().to_string())
                    .filter(|x| !x.is_empty())
                    .collect()
            })
            .unwrap_or_default();
        Case {
            name: name.to_string(),
            tags,
            text: rest.trim().to_string(),
        }
    }
}

/// The case library, in priority order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CaseLibrary {
    /// Cases, earlier ones preferred when several apply.
    pub cases: Vec<Case>,
}

impl CaseLibrary {
    /// The embedded cases, each overridable by `$ELHPLAN_PROMPTS_DIR/cases/<name>.txt`.
    pub fn load() -> CaseLibrary {
        CaseLibrary {
            cases: EMBEDDED_CASES
                .iter()
                .map(|(n, t)| Case::parse(n, &prompt_text(&format!("cases/{n}.txt"), t)))
                .collect(),
        }
    }

    /// Situation tags that apply to a request (see the case files' tags).
    pub fn situation_tags(req: &ReasonerRequest) -> Vec<&'static str> {
        let s: &StateEstimate = &req.state;
        let mut tags = Vec::new();
        match &req.kind {
            RequestKind::Insert { .. } => tags.push("replan"),
            RequestKind::Resolve { .. } => tags.push("conflict"),
            RequestKind::Refine { .. } => tags.push("refine-not-found"),
            _ => {}
        }
        let known_targets = s
            .objects
            .values()
            .filter(|o| !o.at_goal && o.held_by.is_none() && !s.open_goals_for(o.class).is_empty())
            .count();
        if s.rooms.iter().any(|r| !r.explored) && known_targets < 2 {
            tags.push("unexplored-rooms");
        }
        let unchecked = s
            .fixtures
            .values()
            .any(|f| f.is_container && !f.checked && !f.open);
        if unchecked && (!s.transport || s.rooms.iter().all(|r| r.explored)) {
            tags.push("closed-container");
        }
        let carry_known = s.objects.values().any(|o| {
            o.held_by.is_none()
                && shared_types::catalog::class(o.class).is_some_and(|c| c.has(role::CARRY))
        });
        if s.transport && carry_known && known_targets >= 3 {
            tags.push("carry-container");
        }
        tags
    }

    /// At most [`MAX_CASES`] cases for this request, by tag rules and priority.
    pub fn select(&self, req: &ReasonerRequest) -> Vec<&Case> {
        let tags = Self::situation_tags(req);
        let mut out: Vec<&Case> = Vec::new();
        for t in &tags {
            if let Some(c) = self
                .cases
                .iter()
                .find(|c| c.tags.iter().any(|x| x == t) && !out.contains(c))
            {
                out.push(c);
            }
            if out.len() == MAX_CASES {
                break;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_cases_parse_with_tags() {
        let lib = CaseLibrary::load();
        assert_eq!(lib.cases.len(), 6);
        for c in &lib.cases {
            assert!(!c.tags.is_empty(), "{}", c.name);
            assert!(c.text.contains("robot"), "{}", c.name);
        }
    }
}
