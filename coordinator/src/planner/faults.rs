//! Robots that fall silent, come back, or were already at work when this
//! planner started: a lost robot's claims (its chain and current action) are
//! released so teammates take its work; a robot that speaks again gets a
//! fresh chain; a robot met mid-episode keeps its command numbering.

use super::{Phase, Planner};
use shared_types::{ActionStatus, AgentReport, RobotId};

impl Planner {
    /// The shell declared `robot` lost: cancel its call, drop its chain and
    /// current action (the claims teammates' planning respects), and plan
    /// for it no more until it reports again. Idempotent.
    pub fn robot_lost(&mut self, robot: RobotId) {
        let r = robot.index();
        if r >= self.slots.len() || self.slots[r].phase == Phase::Lost {
            return;
        }
        self.forget_robot(robot, Phase::Lost);
        // What it holds is out of the team's reach until it speaks again
        // (its report then says what it holds): lost, so teammates look for
        // other objects of the class instead of waiting for a delivery.
        let rb = &mut self.state.robots[r];
        let carried: Vec<_> = rb
            .held
            .iter()
            .flatten()
            .chain(&rb.carried)
            .copied()
            .collect();
        rb.held = [None; 2];
        rb.carried.clear();
        for o in self.state.objects.values_mut() {
            if carried.contains(&o.id) {
                o.held_by = None;
                o.lost = true;
            }
        }
        self.forget_holdings_of_lost();
        // Teammates' plans counted on the lost robot's work: a waiting one
        // plans again (its snapshot of free work no longer stands).
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if i != r {
                slot.known = None;
            }
        }
        self.metrics.robots_lost += 1;
    }

    /// `robot` speaks again after it was lost, or its agent restarted: it
    /// needs a fresh chain. Its command numbering goes on from the newest
    /// number sent (an agent takes any higher number), so a copy of an older
    /// command can never pre-empt the new one.
    /// `reported_seq`: the command number its report names (a robot met
    /// first while lost, by a restarted coordinator, may be far ahead).
    pub fn robot_rejoined(&mut self, robot: RobotId, reported_seq: u32) {
        let r = robot.index();
        if r >= self.slots.len() {
            return;
        }
        self.slots[r].seq = self.slots[r].seq.max(reported_seq);
        self.forget_robot(robot, Phase::Ready);
        self.metrics.robots_rejoined += 1;
    }

    /// Drops everything planned for `robot` (its call, chain, current
    /// action and slot history) and puts its slot in `phase`; the command
    /// numbering stays. `robot` must be in the team.
    fn forget_robot(&mut self, robot: RobotId, phase: Phase) {
        let r = robot.index();
        self.cancel_for(robot);
        self.chains[r] = None;
        self.state.robots[r].doing = None;
        let slot = &mut self.slots[r];
        slot.phase = phase;
        slot.version += 1;
        slot.handled = None;
        slot.attempts = 0;
        slot.last_proactive = None;
        slot.known = None;
        slot.on_default = None;
        self.dirty = true;
    }

    /// A full state from `robot` arrived (a resync after this planner
    /// started late or restarted): what it holds and has seen is only now
    /// known, so a plan made before (a wait-only chain, typically: it held
    /// an object of a class not known yet) no longer stands.
    /// `explored`: the rooms it names as explored, when this coordinator
    /// asked for the full state (a resync or a late start).
    pub fn full_state_received(&mut self, robot: RobotId, explored: Option<u16>) {
        if let Some(mask) = explored {
            self.state.apply_explored(mask);
        }
        if let Some(slot) = self.slots.get_mut(robot.index()) {
            slot.known = None;
            self.dirty = true;
        }
    }

    /// Objects ŝ_t says a lost robot holds are lost to the team. Called
    /// when a robot is lost and after every report while one is: a
    /// teammate that sees the object in the dead robot's gripper would
    /// try to grab it, fail (held by someone) and mark it held, and the team
    /// would wait for a delivery that never comes (household-00, agent 0
    /// killed at tick 200: 1 291 stalled frames in most runs).
    pub(super) fn forget_holdings_of_lost(&mut self) {
        if !self.slots.iter().any(|s| s.phase == Phase::Lost) {
            return;
        }
        // `NONE`: a grab failed because someone holds it, and every live
        // robot says what it holds, so that someone is the lost robot.
        let slots = &self.slots;
        let lost = |r: RobotId| {
            r == RobotId::NONE || slots.get(r.index()).is_some_and(|s| s.phase == Phase::Lost)
        };
        for o in self.state.objects.values_mut() {
            if o.held_by.is_some_and(lost) {
                o.held_by = None;
                o.lost = true;
            }
        }
    }

    /// Whether `robot` is lost.
    pub fn is_lost(&self, robot: RobotId) -> bool {
        self.slots
            .get(robot.index())
            .is_some_and(|s| s.phase == Phase::Lost)
    }

    /// The first report of a robot already at work (a late or restarted
    /// coordinator): adopt its command number and plan afresh for it. A
    /// robot still at command 0 starts as usual. `true` if adopted.
    pub(super) fn adopt(&mut self, report: &AgentReport) -> bool {
        let r = report.robot as usize;
        let Some(slot) = self.slots.get_mut(r) else {
            return false;
        };
        if slot.phase != Phase::Starting || report.command_seq <= slot.seq {
            return false;
        }
        slot.seq = report.command_seq;
        slot.phase = Phase::Ready;
        slot.handled = report.status().ok().map(|s| (slot.seq, s));
        if slot.handled.is_none() {
            slot.handled = Some((slot.seq, ActionStatus::Idle));
        }
        self.state.robots[r].doing = None;
        self.metrics.robots_adopted += 1;
        self.dirty = true;
        true
    }
}
