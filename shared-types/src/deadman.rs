//! The HAL's safety layer, defined once for every provider (the simulator,
//! a bridge, a robot's firmware behind a link): a motor command is obeyed
//! only while it is fresh ([`MOTOR_COMMAND_TTL_FRAMES`] of the provider's
//! clock since it arrived), and not at all while an operator stop is
//! engaged. Either way the robot is ramped down at [`DEADMAN_DECEL_MPS2`]
//! from the velocity it actually had (measured from its poses), never
//! stopped by teleport, and its skill requests are held back.
//!
//! `no_std` and heap-free: a fixed table of [`MAX_ROBOTS`] guards, plain
//! `f32` pairs for positions, and expiries reported as return values so the
//! caller logs them with whatever it has.

use crate::MAX_ROBOTS;
use crate::physical::{DEADMAN_DECEL_MPS2, FRAME_DT_S, MOTOR_COMMAND_TTL_FRAMES};
use crate::{MotionMode, MotorCommand, SkillRequest, safety_flags};

/// A planar position or velocity, metres or m/s.
pub type Planar = [f32; 2];

/// Per-robot state of the deadman.
#[derive(Clone, Copy, Debug, Default)]
pub struct RobotGuard {
    /// Provider tick at which the robot's latest real command arrived.
    received: Option<u64>,
    /// Planar velocity over the last step, m/s (measured, not commanded).
    velocity: Planar,
    /// Position before the current step.
    before: Planar,
    /// The command is expired now (a stop is counted once per expiry).
    expired: bool,
    /// Expirations this episode.
    stops: u32,
    /// [`safety_flags`] in force for the last step.
    flags: u8,
}

/// What [`RobotGuard::filter`] did, so the caller can log an expiry once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The command passes unchanged.
    Pass,
    /// The command was replaced by a ramp down (deadman or operator stop).
    RampDown,
    /// As `RampDown`, and the command expired just now (log this one).
    Expired,
}

impl RobotGuard {
    /// A real command arrived at provider tick `tick`: it is fresh.
    pub fn received(&mut self, tick: u64) {
        self.received = Some(tick);
    }

    /// Expirations this episode.
    pub fn stops(&self) -> u32 {
        self.stops
    }

    /// [`safety_flags`] for the robot's next frame.
    pub fn flags(&self) -> u8 {
        self.flags
    }

    /// Before the step of `tick`: replaces `cmd` by a ramp down when it
    /// expired or `estop` holds; `pos` is where the robot stands now. A
    /// robot that never sent a command is left to the provider's hold-still.
    pub fn filter(
        &mut self,
        tick: u64,
        pos: Planar,
        estop: bool,
        cmd: &mut MotorCommand,
    ) -> Verdict {
        self.before = pos;
        let expired = self
            .received
            .is_some_and(|t| tick.saturating_sub(t) > MOTOR_COMMAND_TTL_FRAMES);
        let fresh_expiry = expired && !self.expired;
        if fresh_expiry {
            self.stops += 1;
        }
        self.expired = expired;
        self.flags = (if expired { safety_flags::DEADMAN } else { 0 })
            | (if estop { safety_flags::ESTOP } else { 0 });
        if self.flags == 0 {
            return Verdict::Pass;
        }
        *cmd = ramp_down(cmd, self.velocity);
        if fresh_expiry {
            Verdict::Expired
        } else {
            Verdict::RampDown
        }
    }

    /// After the step: the velocity the robot actually had, from where it
    /// stood before and stands now.
    pub fn moved(&mut self, pos: Planar) {
        self.moved_over(pos, 1);
    }

    /// As [`Self::moved`] when `frames` steps passed since the last
    /// [`Self::filter`] (a far side's frames arrive with gaps: a lost
    /// datagram, a link blackout): the mean velocity over them, so a gap
    /// never reads as a burst of speed that a ramp down would command.
    pub fn moved_over(&mut self, pos: Planar, frames: u64) {
        let dt = FRAME_DT_S * frames.max(1) as f32;
        self.velocity = [
            (pos[0] - self.before[0]) / dt,
            (pos[1] - self.before[1]) / dt,
        ];
    }
}

/// The deadman and operator-stop filter of one HAL provider (a team).
#[derive(Clone, Debug)]
pub struct Guard {
    robots: [RobotGuard; MAX_ROBOTS],
    team: usize,
    estop: bool,
    expirations: u64,
}

impl Guard {
    /// A guard for a team of `robots` (at most [`MAX_ROBOTS`]); nothing received yet.
    pub fn new(robots: usize) -> Guard {
        Guard {
            robots: [RobotGuard::default(); MAX_ROBOTS],
            team: robots.min(MAX_ROBOTS),
            estop: false,
            expirations: 0,
        }
    }

    fn robot(&mut self, r: usize) -> Option<&mut RobotGuard> {
        self.robots[..self.team].get_mut(r)
    }

    /// Robot `r`'s command that arrived at provider tick `tick` is fresh.
    pub fn received(&mut self, r: usize, tick: u64) {
        if let Some(g) = self.robot(r) {
            g.received(tick);
        }
    }

    /// Latches the operator stop (`true` engaged, `false` released).
    pub fn set_estop(&mut self, engaged: bool) {
        self.estop = engaged;
    }

    /// Whether the operator stop is engaged.
    pub fn estop(&self) -> bool {
        self.estop
    }

    /// Expirations of all robots this episode.
    pub fn expirations(&self) -> u64 {
        self.expirations
    }

    /// Robot `r`'s expirations this episode.
    pub fn stops(&self, r: usize) -> u32 {
        self.robots[..self.team].get(r).map_or(0, |g| g.stops)
    }

    /// [`safety_flags`] of robot `r` for its next frame.
    pub fn flags(&self, r: usize) -> u8 {
        self.robots[..self.team].get(r).map_or(0, |g| g.flags)
    }

    /// [`RobotGuard::filter`] for robot `r` under the team's operator stop.
    pub fn filter(&mut self, r: usize, tick: u64, pos: Planar, cmd: &mut MotorCommand) -> Verdict {
        let estop = self.estop;
        let Some(g) = self.robot(r) else {
            return Verdict::Pass;
        };
        let v = g.filter(tick, pos, estop, cmd);
        if v == Verdict::Expired {
            self.expirations += 1;
        }
        v
    }

    /// [`RobotGuard::moved`] for robot `r`.
    pub fn moved(&mut self, r: usize, pos: Planar) {
        self.moved_over(r, pos, 1);
    }

    /// [`RobotGuard::moved_over`] for robot `r`.
    pub fn moved_over(&mut self, r: usize, pos: Planar, frames: u64) {
        if let Some(g) = self.robot(r) {
            g.moved_over(pos, frames);
        }
    }
}

fn sqrt(x: f32) -> f32 {
    #[cfg(feature = "std")]
    return x.sqrt();
    #[cfg(not(feature = "std"))]
    return libm::sqrtf(x);
}

/// The command that slows a robot moving at `velocity` by at most
/// [`DEADMAN_DECEL_MPS2`] over one frame, with no skill request.
pub fn ramp_down(cmd: &MotorCommand, velocity: Planar) -> MotorCommand {
    let speed = sqrt(velocity[0] * velocity[0] + velocity[1] * velocity[1]);
    let next = (speed - DEADMAN_DECEL_MPS2 * FRAME_DT_S).max(0.0);
    let mut out = MotorCommand {
        header: cmd.header,
        robot: cmd.robot,
        skill: SkillRequest::default(),
        ..MotorCommand::default()
    };
    if next > 1e-3 && speed.is_finite() {
        let k = next / speed;
        out.mode = MotionMode::Velocity.tag();
        out.vx = velocity[0] * k;
        out.vy = velocity[1] * k;
    } else {
        out.mode = MotionMode::Stop.tag();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physical::DEADMAN_STOP_BOUND_M;

    #[test]
    fn a_fresh_command_passes_and_an_expired_one_ramps_down() {
        let mut g = Guard::new(1);
        let mut cmd = MotorCommand {
            mode: MotionMode::Velocity.tag(),
            vx: 0.5,
            ..MotorCommand::default()
        };
        g.received(0, 0);
        let mut speeds = [0.0f32; 12];
        let mut pos = [0.0f32; 2];
        let mut verdicts = [Verdict::Pass; 12];
        for t in 0..12 {
            let mut c = cmd;
            verdicts[t] = g.filter(0, t as u64, pos, &mut c);
            // an ideal base: moves at the commanded velocity
            let v = if c.mode == MotionMode::Velocity.tag() {
                [c.vx, c.vy]
            } else {
                [0.0, 0.0]
            };
            pos = [pos[0] + v[0] * FRAME_DT_S, pos[1] + v[1] * FRAME_DT_S];
            g.moved(0, pos);
            speeds[t] = sqrt(v[0] * v[0] + v[1] * v[1]);
        }
        assert_eq!(&speeds[..4], &[0.5; 4]);
        for w in speeds.windows(2) {
            assert!(
                w[0] - w[1] <= DEADMAN_DECEL_MPS2 * FRAME_DT_S + 1e-5,
                "{speeds:?}"
            );
        }
        assert_eq!(speeds[11], 0.0);
        assert!(pos[0] < DEADMAN_STOP_BOUND_M, "{pos:?}");
        assert_eq!(verdicts[4], Verdict::Expired);
        assert_eq!(verdicts[5], Verdict::RampDown);
        assert_eq!((g.stops(0), g.expirations()), (1, 1));
        assert_eq!(g.flags(0), safety_flags::DEADMAN);
        // a new command clears it
        g.received(0, 12);
        cmd.vx = 0.1;
        let mut c = cmd;
        assert_eq!(g.filter(0, 12, pos, &mut c), Verdict::Pass);
        assert_eq!((c.vx, g.flags(0)), (0.1, 0));
    }

    #[test]
    fn the_operator_stop_overrides_fresh_commands_and_drops_skills() {
        let mut g = Guard::new(1);
        g.set_estop(true);
        g.received(0, 5);
        let mut c = MotorCommand {
            mode: MotionMode::Velocity.tag(),
            vx: 0.5,
            skill: SkillRequest {
                seq: 3,
                kind: crate::SkillKind::Grasp.tag(),
                ..SkillRequest::default()
            },
            ..MotorCommand::default()
        };
        g.filter(0, 5, [0.0, 0.0], &mut c);
        assert_eq!(c.mode, MotionMode::Stop.tag());
        assert_eq!(c.skill.kind, crate::SkillKind::None.tag());
        assert_eq!(g.flags(0), safety_flags::ESTOP);
        assert_eq!(g.stops(0), 0);
    }

    #[test]
    fn a_gap_in_the_frames_is_not_read_as_speed() {
        // A far side behind a link: the frame after a 40-frame blackout
        // shows the robot 0.24 m on (it drove out its last command, then
        // stopped). Over one frame that would be 2.4 m/s, and the ramp down
        // would command 2.2 m/s to a robot at rest.
        let mut g = Guard::new(1);
        let mut c = MotorCommand::default();
        g.received(0, 0);
        g.filter(0, 1, [0.0, 0.0], &mut c);
        g.moved_over(0, [0.24, 0.0], 40);
        let mut c = MotorCommand {
            mode: MotionMode::Velocity.tag(),
            vx: 0.5,
            ..MotorCommand::default()
        };
        assert_eq!(g.filter(0, 41, [0.24, 0.0], &mut c), Verdict::Expired);
        assert_eq!(c.mode, MotionMode::Stop.tag(), "{c:?}");
        // two frames apart at 0.5 m/s: still 0.5 m/s, ramped to 0.3
        g.moved_over(0, [0.34, 0.0], 2);
        let mut c = MotorCommand::default();
        g.filter(0, 43, [0.34, 0.0], &mut c);
        assert!((c.vx - 0.3).abs() < 1e-5, "{c:?}");
    }

    #[test]
    fn robots_outside_the_team_are_ignored() {
        let mut g = Guard::new(2);
        g.received(5, 0);
        let mut c = MotorCommand::default();
        assert_eq!(g.filter(5, 100, [0.0, 0.0], &mut c), Verdict::Pass);
        assert_eq!((g.stops(5), g.flags(5)), (0, 0));
    }
}
