//! The stall detector: frames during which every robot waited (told
//! `[wait]`, or without a command and without a call in flight) while ŝ_t
//! still knew work. A livelock (robots told to wait forever with goals open
//! and targets known) shows here in every planner mode, so no benchmark
//! silently averages one in.

use super::{Phase, Planner};
use crate::memory::StateEstimate;
use shared_types::{Action, RobotId};

/// The goal class of `class` has units left.
fn open(s: &StateEstimate, class: shared_types::ClassId) -> bool {
    s.goals
        .iter()
        .any(|g| g.class == class && g.done.len() < g.count as usize)
}

/// Whether ŝ_t knows work someone could do now, whoever claims it: a held
/// target to deliver (its holder not barred from anything), a target to
/// grab that not every robot is barred from, an unexplored room or an
/// unchecked closed container while goals are open. Robots `lost` says are
/// gone count for nothing: an object a dead robot holds is no one's work.
/// Allocates nothing.
pub(crate) fn work_known(s: &StateEstimate, lost: impl Fn(RobotId) -> bool) -> bool {
    if s.goals.iter().all(|g| g.done.len() >= g.count as usize) {
        return false;
    }
    let barred_now = |r: RobotId| s.barred.iter().any(|b| b.robot == r && s.tick < b.until);
    let deliver = s.robots.iter().any(|rb| {
        !lost(rb.id)
            && !barred_now(rb.id)
            && rb.held.iter().flatten().chain(rb.carried.iter()).any(|h| {
                s.objects
                    .get(h)
                    .is_some_and(|o| !o.at_goal && open(s, o.class))
            })
    });
    let grab = s
        .objects
        .values()
        .filter(|o| o.held_by.is_none() && !o.at_goal && !o.lost && open(s, o.class))
        .filter(|o| s.hidden_in(o.id).is_none())
        .any(|o| {
            let a = Action::Grab {
                object: o.id,
                class: o.class,
            };
            s.robots
                .iter()
                .any(|rb| !lost(rb.id) && !s.is_barred(rb.id, &a))
        });
    let search = s.rooms.iter().any(|r| !r.explored)
        || s.fixtures
            .values()
            .any(|f| f.is_container && !f.open && !f.checked);
    deliver || grab || search
}

/// Running stall: (tick it began, tick accounted up to).
pub(super) type Stall = Option<(u64, u64)>;

impl Planner {
    /// Counts the frames since the last poll if the team was stalled then.
    pub(super) fn account_stall(&mut self, tick: u64) {
        if let Some((since, last)) = self.stall {
            let t = tick.max(last);
            self.metrics.stalled_frames += t - last;
            self.metrics.longest_stall_frames = self.metrics.longest_stall_frames.max(t - since);
            self.stall = Some((since, t));
        }
    }

    /// Every robot waits now and work is known: a stall starts (or goes on).
    /// A robot without a command whose call is in flight neither starts a
    /// stall nor ends one (a livelock re-asks between its waits); one
    /// executing anything but `[wait]` ends it.
    pub(super) fn observe_stall(&mut self, tick: u64) {
        let mut asking = false;
        let mut working = false;
        for (i, s) in self.slots.iter().enumerate() {
            match self.state.robots[i].doing {
                Some(Action::Wait) => {}
                Some(_) => working = true,
                None if s.in_flight.is_some() || s.phase == Phase::Starting => asking = true,
                None => {}
            }
        }
        if working || !work_known(&self.state, |r| self.is_lost(r)) {
            self.stall = None;
        } else if !asking {
            self.stall.get_or_insert((tick, tick));
        }
    }
}
