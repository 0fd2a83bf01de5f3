//! Goal predicates checked on the true world state (for metrics only:
//! planners never see this, they see `SeenObject::flags` AT_GOAL at most).

use crate::house::Goal;
use crate::world::{Place, World};
use shared_types::Relation;

impl World {
    /// Whether object `id` satisfies `relation` with `location` right now:
    /// `on` = resting on the location's footprint at its top height and not
    /// held (inside a carry-container that rests there counts); `inside` =
    /// in the container (or in a carry-container that is).
    pub fn satisfies(&self, id: u16, relation: Relation, location: u16) -> bool {
        let o = &self.objs[id as usize];
        let root = match o.place {
            Place::InCarry(c) => c,
            _ => id,
        };
        let rp = self.objs[root as usize].place;
        match relation {
            Relation::On => {
                if rp != Place::Free {
                    return false;
                }
                let spec = &self.house.objects[location as usize];
                let p = self.objs[root as usize].pos;
                spec.footprint().inflate(0.02).contains(p.truncate())
                    && p.z >= spec.top() - 0.05
                    && p.z <= spec.top() + 0.5
            }
            Relation::Inside => rp == Place::InClosed(location) || root == location,
        }
    }

    /// Goal units satisfied per predicate, capped at each count.
    pub fn goal_progress(&self, goal: &Goal) -> u16 {
        let n = self
            .house
            .objects
            .iter()
            .filter(|o| o.class == goal.class)
            .filter(|o| self.satisfies(o.id, goal.relation, goal.location))
            .count();
        (n as u16).min(goal.count)
    }

    /// Checks every goal after tick `t` and fills the status.
    pub(crate) fn evaluate_goals(&mut self, t: u64) {
        let mut satisfied = 0u16;
        let mut total = 0u16;
        for o in self.objs.iter_mut() {
            o.at_goal = false;
        }
        for gi in 0..self.house.goals.len() {
            let g = self.house.goals[gi];
            total += g.count;
            let mut n = 0u16;
            for i in 0..self.house.objects.len() {
                if self.house.objects[i].class == g.class
                    && self.satisfies(i as u16, g.relation, g.location)
                {
                    n += 1;
                    self.objs[i].at_goal = true;
                }
            }
            satisfied += n.min(g.count);
        }
        self.fill_status(t, satisfied, total);
    }
}
