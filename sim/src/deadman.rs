//! The HAL's safety layer, ahead of the world: a motor command is obeyed
//! only while it is fresh ([`MOTOR_COMMAND_TTL_FRAMES`] of the server's
//! clock since it arrived), and not at all while an operator stop is
//! engaged. Either way the robot is ramped down at [`DEADMAN_DECEL_MPS2`]
//! from the velocity it actually had (measured from its poses), never
//! stopped by teleport, and its skill requests are held back.
//!
//! In lockstep the server waits for every robot's command each tick, so a
//! command is always fresh and this layer changes nothing unless a robot
//! stalls past the stall timeout (or the operator stops the run).

use glam::Vec2;
use shared_types::physical::{DEADMAN_DECEL_MPS2, FRAME_DT_S, MOTOR_COMMAND_TTL_FRAMES};
use shared_types::{MotionMode, MotorCommand, SkillRequest, safety_flags};

/// Per-robot state of the deadman.
#[derive(Clone, Copy, Debug, Default)]
struct RobotGuard {
    /// Server tick at which the robot's latest real command arrived.
    received: Option<u64>,
    /// Planar velocity over the last step, m/s (measured, not commanded).
    velocity: Vec2,
    /// Position before the current step.
    before: Vec2,
    /// The command is expired now (a stop is counted once per expiry).
    expired: bool,
    /// Expirations this episode.
    stops: u32,
    /// [`safety_flags`] in force for the last step.
    flags: u8,
}

/// The deadman and operator-stop filter of one HAL provider.
#[derive(Clone, Debug)]
pub struct Guard {
    robots: Vec<RobotGuard>,
    estop: bool,
    expirations: u64,
}

impl Guard {
    /// A guard for a team of `robots`; nothing received yet.
    pub fn new(robots: usize) -> Guard {
        Guard {
            robots: vec![RobotGuard::default(); robots],
            estop: false,
            expirations: 0,
        }
    }

    /// Robot `r`'s command that arrived at server tick `tick` is fresh.
    pub fn received(&mut self, r: usize, tick: u64) {
        if let Some(g) = self.robots.get_mut(r) {
            g.received = Some(tick);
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
        self.robots.get(r).map_or(0, |g| g.stops)
    }

    /// [`safety_flags`] of robot `r` for its next frame.
    pub fn flags(&self, r: usize) -> u8 {
        self.robots.get(r).map_or(0, |g| g.flags)
    }

    /// Before the step of `tick`: replaces robot `r`'s command by a ramp
    /// down when it expired or the operator stop holds; `pos` is where the
    /// robot stands now. A robot that never sent a command is left to the
    /// server's hold-still.
    pub fn filter(&mut self, r: usize, tick: u64, pos: Vec2, cmd: &mut MotorCommand) {
        let estop = self.estop;
        let Some(g) = self.robots.get_mut(r) else {
            return;
        };
        g.before = pos;
        let expired = g
            .received
            .is_some_and(|t| tick.saturating_sub(t) > MOTOR_COMMAND_TTL_FRAMES);
        if expired && !g.expired {
            g.stops += 1;
            self.expirations += 1;
            tracing::warn!(
                robot = r,
                tick,
                "motor command expired ({MOTOR_COMMAND_TTL_FRAMES} frames): stopping the robot"
            );
        }
        g.expired = expired;
        g.flags = (if expired { safety_flags::DEADMAN } else { 0 })
            | (if estop { safety_flags::ESTOP } else { 0 });
        if g.flags == 0 {
            return;
        }
        *cmd = ramp_down(cmd, g.velocity);
    }

    /// After the step: the velocity robot `r` actually had, from where it
    /// stood before and stands now.
    pub fn moved(&mut self, r: usize, pos: Vec2) {
        if let Some(g) = self.robots.get_mut(r) {
            g.velocity = (pos - g.before) / FRAME_DT_S;
        }
    }
}

/// The command that slows a robot moving at `velocity` by at most
/// [`DEADMAN_DECEL_MPS2`] over one frame, with no skill request.
pub fn ramp_down(cmd: &MotorCommand, velocity: Vec2) -> MotorCommand {
    let speed = velocity.length();
    let next = (speed - DEADMAN_DECEL_MPS2 * FRAME_DT_S).max(0.0);
    let mut out = MotorCommand {
        header: cmd.header,
        robot: cmd.robot,
        skill: SkillRequest::default(),
        ..MotorCommand::default()
    };
    if next > 1e-3 && speed.is_finite() {
        let v = velocity * (next / speed);
        out.mode = MotionMode::Velocity.tag();
        out.vx = v.x;
        out.vy = v.y;
    } else {
        out.mode = MotionMode::Stop.tag();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_command_passes_and_an_expired_one_ramps_down() {
        let mut g = Guard::new(1);
        let mut cmd = MotorCommand {
            mode: MotionMode::Velocity.tag(),
            vx: 0.5,
            ..MotorCommand::default()
        };
        g.received(0, 0);
        let mut speeds = Vec::new();
        let mut pos = Vec2::ZERO;
        for t in 0..12 {
            let mut c = cmd;
            g.filter(0, t, pos, &mut c);
            // an ideal base: moves at the commanded velocity
            let v = if c.mode == MotionMode::Velocity.tag() {
                Vec2::new(c.vx, c.vy)
            } else {
                Vec2::ZERO
            };
            pos += v * FRAME_DT_S;
            g.moved(0, pos);
            speeds.push(v.length());
        }
        assert_eq!(&speeds[..4], &[0.5; 4]);
        for w in speeds.windows(2) {
            assert!(
                w[0] - w[1] <= DEADMAN_DECEL_MPS2 * FRAME_DT_S + 1e-5,
                "{speeds:?}"
            );
        }
        assert_eq!(speeds[11], 0.0);
        assert!(
            pos.x < shared_types::physical::DEADMAN_STOP_BOUND_M,
            "{pos}"
        );
        assert_eq!(g.stops(0), 1);
        assert_eq!(g.flags(0), safety_flags::DEADMAN);
        // a new command clears it
        g.received(0, 12);
        cmd.vx = 0.1;
        let mut c = cmd;
        g.filter(0, 12, pos, &mut c);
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
                kind: shared_types::SkillKind::Grasp.tag(),
                ..SkillRequest::default()
            },
            ..MotorCommand::default()
        };
        g.filter(0, 5, Vec2::ZERO, &mut c);
        assert_eq!(c.mode, MotionMode::Stop.tag());
        assert_eq!(c.skill.kind, shared_types::SkillKind::None.tag());
        assert_eq!(g.flags(0), safety_flags::ESTOP);
        assert_eq!(g.stops(0), 0);
    }
}
