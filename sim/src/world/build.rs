//! Building the physics of a house: floor, walls, static furniture, dynamic
//! objects, robot capsules, and the first settle and sensor reading.

use super::{
    G_FLOOR, G_OBJECT, G_ROBOT, G_STATIC, ObjState, Place, ROBOT_CENTRE_Z, ROBOT_HALF_HEIGHT_M,
    ROBOT_TAG, RobotState, World, WorldConfig, WorldStats,
};
use crate::house::{House, ObjKind, Start};
use glam::{Quat, Vec2};
use rapier3d::control::{CharacterLength, KinematicCharacterController};
use rapier3d::prelude::*;
use shared_types::physical::{FRAME_DT_S, ROBOT_RADIUS_M, ROOM_INSET_M};
use shared_types::validate::Limits;
use shared_types::{EpisodeStatus, MAX_ROBOTS, SensorFrame, SkillResult};

impl World {
    /// Builds the physics of a house, places the robots and takes the first
    /// sensor reading.
    pub fn new(house: House, cfg: WorldConfig) -> World {
        let mut params = IntegrationParameters::default();
        let substeps = cfg.substeps.max(1);
        params.dt = FRAME_DT_S / substeps as f32;
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let static_groups = InteractionGroups::new(G_STATIC, Group::ALL, InteractionTestMode::And);
        // floor
        let b = house.bounds;
        let c = b.centre();
        let h = b.half();
        colliders.insert(
            ColliderBuilder::cuboid(h.x, h.y, 0.1)
                .translation(Vector::new(c.x, c.y, -0.1))
                .friction(0.9)
                .collision_groups(InteractionGroups::new(
                    G_FLOOR,
                    Group::ALL,
                    InteractionTestMode::And,
                )),
        );
        for w in &house.walls {
            let (c, h) = (w.centre(), w.half());
            colliders.insert(
                ColliderBuilder::cuboid(h.x, h.y, crate::house::WALL_HEIGHT_M / 2.0)
                    .translation(Vector::new(c.x, c.y, crate::house::WALL_HEIGHT_M / 2.0))
                    .collision_groups(static_groups),
            );
        }
        let mut objs = Vec::with_capacity(house.objects.len());
        let object_groups = InteractionGroups::new(
            G_OBJECT,
            G_STATIC | G_FLOOR | G_OBJECT,
            InteractionTestMode::And,
        );
        for o in &house.objects {
            let tag = o.id as u128 + 1;
            let shape = ColliderBuilder::cuboid(o.half.x, o.half.y, o.half.z).user_data(tag);
            let (body, place) = match o.kind {
                ObjKind::Furniture | ObjKind::Closed => {
                    colliders.insert(
                        shape
                            .translation(Vector::new(o.pos.x, o.pos.y, o.pos.z))
                            .collision_groups(static_groups),
                    );
                    (None, Place::Fixed)
                }
                ObjKind::Carry | ObjKind::Target => {
                    let place = match o.start {
                        Start::InClosed(c) => Place::InClosed(c),
                        _ => Place::Free,
                    };
                    let bh = bodies.insert(
                        RigidBodyBuilder::dynamic()
                            .translation(Vector::new(o.pos.x, o.pos.y, o.pos.z))
                            .linear_damping(0.5)
                            .angular_damping(1.0)
                            .enabled(place == Place::Free)
                            .user_data(tag),
                    );
                    colliders.insert_with_parent(
                        shape
                            .density(300.0)
                            .friction(0.9)
                            .restitution(0.0)
                            .collision_groups(object_groups),
                        bh,
                        &mut bodies,
                    );
                    (Some(bh), place)
                }
            };
            objs.push(ObjState {
                body,
                place,
                pos: o.pos,
                rot: Quat::IDENTITY,
                room: o.room,
                on: match o.start {
                    Start::On(f) => f,
                    _ => u16::MAX,
                },
                open: false,
                contents: [u16::MAX; shared_types::MAX_CARRIED],
                at_goal: false,
            });
        }
        let robot_filter = if cfg.robots_collide {
            G_STATIC | G_ROBOT
        } else {
            G_STATIC
        };
        let mut robots = Vec::with_capacity(house.robot_starts.len());
        for (r, s) in house.robot_starts.iter().enumerate() {
            let bh = bodies.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .translation(Vector::new(s.x, s.y, ROBOT_CENTRE_Z))
                    .user_data(ROBOT_TAG + r as u128),
            );
            let ch = colliders.insert_with_parent(
                ColliderBuilder::capsule_z(ROBOT_HALF_HEIGHT_M, ROBOT_RADIUS_M)
                    .user_data(ROBOT_TAG + r as u128)
                    .collision_groups(InteractionGroups::new(
                        G_ROBOT,
                        robot_filter,
                        InteractionTestMode::And,
                    )),
                bh,
                &mut bodies,
            );
            let room = house.room_at(*s, ROOM_INSET_M).unwrap_or(0);
            let mut trail = Vec::with_capacity(house.horizon as usize / 2 + 16);
            trail.push(*s);
            robots.push(RobotState {
                body: bh,
                collider: ch,
                pos: *s,
                yaw: 0.0,
                hands: [u16::MAX; 2],
                skill_seq: 0,
                skill_result: SkillResult::None,
                distance: 0.0,
                room,
                last_room: room,
                trail,
                desired: Vec2::ZERO,
            });
        }
        let mut room_statics = vec![Vec::new(); house.rooms.len()];
        for o in &house.objects {
            if o.kind == ObjKind::Furniture
                && let Some(v) = room_statics.get_mut(o.room as usize)
            {
                v.push(o.id);
            }
        }
        let n = house.objects.len();
        let nr = robots.len();
        let kcc = KinematicCharacterController {
            up: Vector::Z,
            offset: CharacterLength::Absolute(0.02),
            slide: true,
            autostep: None,
            snap_to_ground: None,
            ..Default::default()
        };
        let limits = Limits {
            robots: nr as u8,
            objects: n as u16,
            rooms: house.rooms.len() as u8,
        };
        let mut world = World {
            limits,
            cfg: WorldConfig {
                substeps,
                perception_every: cfg.perception_every.max(1),
                ..cfg
            },
            pipeline: PhysicsPipeline::new(),
            params,
            islands: IslandManager::new(),
            broad: BroadPhaseBvh::new(),
            narrow: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            kcc,
            robot_shape: SharedShape::capsule_z(ROBOT_HALF_HEIGHT_M, ROBOT_RADIUS_M),
            objs,
            robots,
            room_statics,
            tick: 0,
            frames: vec![SensorFrame::default(); nr],
            status: EpisodeStatus {
                finished_tick: u32::MAX,
                ..Default::default()
            },
            stats: WorldStats::default(),
            scratch_seen: Vec::with_capacity(n + MAX_ROBOTS),
            scratch_mask: vec![false; n],
            house,
        };
        // Let everything settle and fill the broad phase before the first query.
        for _ in 0..3 {
            world.physics_step();
        }
        world.after_step();
        world.evaluate_goals(0);
        world.status.header.tick = 0;
        world.status.done = 0;
        world.status.finished_tick = u32::MAX;
        world.perceive_all();
        world
    }
}
