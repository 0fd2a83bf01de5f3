//! Proactive re-validation: while a robot executes, the rest of its chain
//! is checked against what teammates just observed (on a copy of ŝ_t moved
//! on by the actions before it), and a background Refine fixes it before the
//! robot gets there. Also the search rounds that restart exploration when
//! every place was searched and goals are still open.

use super::{Phase, Planner, PlannerOutput};
use crate::reasoner::RequestKind;
use crate::space::{self, Infeasible, feasible};
use shared_types::{Action, RobotId};

/// Shortest spacing of two search rounds, ticks.
pub const SEARCH_ROUND_TICKS: u64 = 300;

impl Planner {
    /// Re-validates the rest of every busy robot's chain against new
    /// observations and refines it in the background.
    pub(super) fn proactive(&mut self, out: &mut Vec<PlannerOutput>) {
        for i in 0..self.slots.len() {
            let r = RobotId(i as u8);
            let slot = &self.slots[i];
            if slot.phase != Phase::Busy || slot.in_flight.is_some() {
                continue;
            }
            let Some(c) = self.chains[i].clone() else {
                continue;
            };
            let mut s = space::after_running(&self.state, r);
            for (k, a) in c.remaining().iter().enumerate() {
                if *a == Action::Replan {
                    break;
                }
                if let Err(e) = feasible(&s, r, a) {
                    // A teammate already served this search step: the
                    // robot passes over it when it gets there.
                    if matches!(
                        e,
                        Infeasible::AlreadyExplored(_) | Infeasible::AlreadyChecked(_)
                    ) && k + 1 < c.remaining().len()
                    {
                        continue;
                    }
                    let key = (slot.version, c.cursor, *a);
                    if slot.last_proactive == Some(key) {
                        break;
                    }
                    self.slots[i].last_proactive = Some(key);
                    self.metrics.proactive_refinements += 1;
                    let fix = Some(c.cursor + k);
                    let kind = RequestKind::Refine {
                        robot: r,
                        chain: c.clone(),
                        failed: *a,
                        reason: format!("predicted when the robot gets there: {e}"),
                    };
                    out.push(self.ask(kind, vec![r], fix));
                    break;
                }
                space::predict(&mut s, r, a);
            }
        }
    }

    /// When goals remain open, a robot idles (`[wait]`), and every room is
    /// explored and every closed container checked, starts a new search
    /// round: rooms count as unexplored again (at most every
    /// [`SEARCH_ROUND_TICKS`]). Explore coverage is not perfect, and targets
    /// can be moved by teammates.
    pub(super) fn maybe_new_search_round(&mut self) {
        let s = &self.state;
        if self.tick < self.search_round_at + SEARCH_ROUND_TICKS {
            return;
        }
        let open = s.goals.iter().any(|g| g.done.len() < g.count as usize);
        let idle = s.robots.iter().any(|rb| rb.doing == Some(Action::Wait));
        let unexplored = s.rooms.iter().any(|r| !r.explored);
        let unchecked = s
            .fixtures
            .values()
            .any(|f| f.is_container && !f.open && !f.checked);
        if !open || !idle || unexplored || unchecked {
            return;
        }
        self.search_round_at = self.tick;
        for r in &mut self.state.rooms {
            r.explored = false;
        }
        self.dirty = true;
    }
}
