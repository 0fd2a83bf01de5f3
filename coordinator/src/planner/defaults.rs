//! Realtime: a robot whose next action waits on a reasoner call is not left
//! standing. It goes on with safe, useful work nobody claims (the nearest
//! unexplored room, else the nearest unchecked container), which the
//! answer pre-empts when it lands. In lockstep nothing moves while a call
//! is in flight, so defaults are off there (they would make results depend
//! on call latency). Every planner mode gets them, the stepwise baseline
//! too, so comparisons stay fair.

use super::free_work::{Target, claimed_by_others};
use super::{Phase, Planner, PlannerOutput};
use crate::space::feasible;
use shared_types::{Action, RobotId};

impl Planner {
    /// The default for robot `r`: the nearest explore (else check) that is
    /// feasible, claimed by no teammate's chain or action, and in conflict
    /// with none.
    fn default_for(&self, r: RobotId) -> Option<Action> {
        let rb = self.state.robots.get(r.index())?;
        let here = (rb.pose.x, rb.pose.y);
        let others = claimed_by_others(&self.state, &self.chains, r);
        let claimed = |t: Target| others.contains(&t);
        let ok = |a: &Action| feasible(&self.state, r, a).is_ok() && self.conflict(r, a).is_none();
        let rooms = self
            .state
            .rooms
            .iter()
            .filter(|x| !x.explored)
            .filter_map(|x| {
                let a = Action::Explore {
                    room: x.id,
                    kind: x.kind,
                };
                let (cx, cy) = self.state.room_center(x.id)?;
                (!claimed(Target::Room(x.id)) && ok(&a))
                    .then(|| (self.state.travel_m(here, (cx, cy)), a))
            });
        let nearest = |v: &mut dyn Iterator<Item = (f32, Action)>| {
            v.min_by(|a, b| a.0.total_cmp(&b.0)).map(|(_, a)| a)
        };
        if let Some(a) = nearest(&mut { rooms }) {
            return Some(a);
        }
        let mut checks = self
            .state
            .fixtures
            .values()
            .filter(|f| f.is_container && !f.open && !f.checked)
            .filter_map(|f| {
                let a = Action::Check {
                    object: f.id,
                    class: f.class,
                };
                let (_, x, y) = self.state.locate(f.id)?;
                (!claimed(Target::Obj(f.id)) && ok(&a))
                    .then(|| (self.state.travel_m(here, (x, y)), a))
            });
        nearest(&mut checks)
    }

    /// Puts every robot that waits on a call onto its default (realtime,
    /// when enabled); called at the end of `poll`.
    pub(super) fn dispatch_defaults(&mut self, out: &mut Vec<PlannerOutput>) {
        if !(self.config.wait_defaults && self.realtime) {
            return;
        }
        for i in 0..self.slots.len() {
            let r = RobotId(i as u8);
            let s = &self.slots[i];
            let waits =
                s.phase == Phase::Ready && (s.in_flight.is_some() || self.awaits_construct(r));
            if !waits {
                continue;
            }
            if let Some(a) = self.default_for(r) {
                self.verdict(r, super::Verdict::Default(a), out);
                self.dispatch(r, a, out);
                self.slots[i].on_default = Some(self.tick);
                self.metrics.default_dispatches += 1;
            }
        }
    }

    /// `r` needs a chain and waits for a construction another call holds up.
    fn awaits_construct(&self, r: RobotId) -> bool {
        self.construct_in_flight.is_some()
            && self.chains[r.index()]
                .as_ref()
                .is_none_or(|c| c.next().is_none())
    }

    /// A default ended (pre-empted, done or failed) at `tick`: its robot
    /// time is counted.
    pub(super) fn end_default(&mut self, r: RobotId) {
        if let Some(since) = self.slots[r.index()].on_default.take() {
            self.metrics.default_ticks += self.tick.saturating_sub(since);
        }
    }

    /// An answer installed a chain for `r`: a robot on a default takes the
    /// chain at once (the new command pre-empts the default's).
    pub(super) fn preempt_default(&mut self, r: RobotId) {
        let s = &mut self.slots[r.index()];
        if s.on_default.is_some() && s.phase == Phase::Busy {
            s.phase = Phase::Ready;
            self.metrics.default_preemptions += 1;
        }
    }
}
