//! Per-tick motion: checking and applying a robot's motor command (skills
//! included), moving the capsules with the character controller, and
//! carrying held objects along.

use super::{G_ROBOT, G_STATIC, HELD_Z, ROBOT_CENTRE_Z, World};
use glam::Vec2;
use rapier3d::prelude::*;
use shared_types::physical::{FRAME_DT_S, ROBOT_SPEED_MPS};
use shared_types::validate::Validate;
use shared_types::{MotionMode, MotorCommand, SkillResult};

impl World {
    /// Checks robot `r`'s command, runs its skill request and sets the
    /// motion it asks for; a missing or invalid command holds the robot still.
    pub(super) fn apply_command(&mut self, r: usize, cmd: Option<&MotorCommand>) {
        self.robots[r].desired = Vec2::ZERO;
        let Some(cmd) = cmd else {
            self.stats.missing_commands += 1;
            return;
        };
        let valid = cmd.validate(&self.limits).and(if cmd.robot as usize == r {
            Ok(())
        } else {
            Err(shared_types::WireError::UnknownId {
                field: "robot",
                id: cmd.robot as u32,
            })
        });
        if let Err(e) = valid {
            self.stats.invalid_commands += 1;
            if self.stats.invalid_commands <= 20 || self.stats.invalid_commands.is_power_of_two() {
                tracing::warn!(robot = r, tick = self.tick, "invalid motor command: {e}");
            }
            let rb = &mut self.robots[r];
            if cmd.skill.seq > rb.skill_seq {
                rb.skill_seq = cmd.skill.seq;
                rb.skill_result = SkillResult::InvalidRequest;
            }
            return;
        }
        if cmd.skill.seq > self.robots[r].skill_seq
            && let Ok(kind) = cmd.skill_kind()
            && kind != shared_types::SkillKind::None
        {
            {
                let result = self.run_skill(r, kind, cmd.skill.target, cmd.skill.object);
                self.stats.skills_run += 1;
                if result == SkillResult::Ok {
                    self.stats.skills_ok += 1;
                }
                let rb = &mut self.robots[r];
                rb.skill_seq = cmd.skill.seq;
                rb.skill_result = result;
            }
        }
        let rb = &mut self.robots[r];
        let step = ROBOT_SPEED_MPS * FRAME_DT_S;
        match cmd.mode() {
            Ok(MotionMode::Velocity) => {
                let v = Vec2::new(cmd.vx, cmd.vy).clamp_length_max(ROBOT_SPEED_MPS);
                rb.desired = v * FRAME_DT_S;
                if cmd.wz != 0.0 {
                    rb.yaw = wrap(rb.yaw + cmd.wz * FRAME_DT_S);
                } else if v.length_squared() > 1e-6 {
                    rb.yaw = v.y.atan2(v.x);
                }
            }
            Ok(MotionMode::Waypoint) => {
                let d = Vec2::new(cmd.vx, cmd.vy) - rb.pos;
                rb.desired = d.clamp_length_max(step);
                if d.length_squared() > 1e-6 {
                    rb.yaw = d.y.atan2(d.x);
                }
            }
            _ => {}
        }
    }

    /// Moves every robot's capsule by its desired motion, sliding along walls.
    pub(super) fn move_robots(&mut self) {
        let dt = FRAME_DT_S;
        for r in 0..self.robots.len() {
            let desired = self.robots[r].desired;
            if desired.length_squared() < 1e-10 {
                continue;
            }
            let (body, collider) = (self.robots[r].body, self.robots[r].collider);
            let pos = *self.bodies[body].position();
            let groups = if self.cfg.robots_collide {
                G_STATIC | G_ROBOT
            } else {
                G_STATIC
            };
            let filter = QueryFilter::new()
                .exclude_rigid_body(body)
                .exclude_collider(collider)
                .groups(InteractionGroups::new(
                    G_ROBOT,
                    groups,
                    InteractionTestMode::And,
                ));
            let mv = {
                let qp = self.broad.as_query_pipeline(
                    self.narrow.query_dispatcher(),
                    &self.bodies,
                    &self.colliders,
                    filter,
                );
                self.kcc.move_shape(
                    dt,
                    &qp,
                    &*self.robot_shape,
                    &pos,
                    Vector::new(desired.x, desired.y, 0.0),
                    |_| {},
                )
            };
            let mut t = pos.translation + mv.translation;
            t.z = ROBOT_CENTRE_Z;
            self.bodies[body].set_next_kinematic_translation(t);
        }
    }

    /// Moves held objects along with their robot (virtually: their bodies are disabled).
    pub(super) fn carry_along(&mut self) {
        for r in 0..self.robots.len() {
            let body = self.robots[r].body;
            let next = self.bodies[body].next_position().translation.truncate();
            for hand in 0..2 {
                let id = self.robots[r].hands[hand];
                if id == u16::MAX {
                    continue;
                }
                let side = if hand == 0 { 0.2 } else { -0.2 };
                let yaw = self.robots[r].yaw;
                let off = Vec2::new(-yaw.sin(), yaw.cos()) * side;
                self.objs[id as usize].pos = (next + off).extend(HELD_Z);
            }
        }
    }
}

/// Wraps an angle to `[-pi, pi]`.
fn wrap(a: f32) -> f32 {
    let mut a = a % std::f32::consts::TAU;
    if a > std::f32::consts::PI {
        a -= std::f32::consts::TAU;
    } else if a < -std::f32::consts::PI {
        a += std::f32::consts::TAU;
    }
    a
}
