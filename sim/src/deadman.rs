//! The sim's view of the HAL safety layer, whose logic lives once in
//! [`shared_types::deadman`] (bridges and firmware use the same code): this
//! adapter takes `glam` positions and logs each expiry.
//!
//! In lockstep the server waits for every robot's command each tick, so a
//! command is always fresh and this layer changes nothing unless a robot
//! stalls past the stall timeout (or the operator stops the run).

use glam::Vec2;
use shared_types::MotorCommand;
use shared_types::deadman::{self, Verdict};
use shared_types::physical::MOTOR_COMMAND_TTL_FRAMES;
#[cfg(test)]
use shared_types::physical::{DEADMAN_DECEL_MPS2, FRAME_DT_S};
#[cfg(test)]
use shared_types::{MotionMode, SkillRequest, safety_flags};

/// The deadman and operator-stop filter of one HAL provider.
#[derive(Clone, Debug)]
pub struct Guard(deadman::Guard);

impl Guard {
    /// A guard for a team of `robots`; nothing received yet.
    pub fn new(robots: usize) -> Guard {
        Guard(deadman::Guard::new(robots))
    }

    /// Robot `r`'s command that arrived at server tick `tick` is fresh.
    pub fn received(&mut self, r: usize, tick: u64) {
        self.0.received(r, tick);
    }

    /// Latches the operator stop (`true` engaged, `false` released).
    pub fn set_estop(&mut self, engaged: bool) {
        self.0.set_estop(engaged);
    }

    /// Whether the operator stop is engaged.
    pub fn estop(&self) -> bool {
        self.0.estop()
    }

    /// Expirations of all robots this episode.
    pub fn expirations(&self) -> u64 {
        self.0.expirations()
    }

    /// Robot `r`'s expirations this episode.
    pub fn stops(&self, r: usize) -> u32 {
        self.0.stops(r)
    }

    /// [`shared_types::safety_flags`] of robot `r` for its next frame.
    pub fn flags(&self, r: usize) -> u8 {
        self.0.flags(r)
    }

    /// Before the step of `tick`: replaces robot `r`'s command by a ramp
    /// down when it expired or the operator stop holds; `pos` is where the
    /// robot stands now.
    pub fn filter(&mut self, r: usize, tick: u64, pos: Vec2, cmd: &mut MotorCommand) {
        if self.0.filter(r, tick, pos.to_array(), cmd) == Verdict::Expired {
            tracing::warn!(
                robot = r,
                tick,
                "motor command expired ({MOTOR_COMMAND_TTL_FRAMES} frames): stopping the robot"
            );
        }
    }

    /// After the step: the velocity robot `r` actually had.
    pub fn moved(&mut self, r: usize, pos: Vec2) {
        self.0.moved(r, pos.to_array());
    }
}

/// The command that slows a robot moving at `velocity` by at most
/// [`shared_types::physical::DEADMAN_DECEL_MPS2`] over one frame, with no skill request.
pub fn ramp_down(cmd: &MotorCommand, velocity: Vec2) -> MotorCommand {
    deadman::ramp_down(cmd, velocity.to_array())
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
