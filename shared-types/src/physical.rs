//! Physical constants every participant must agree on: the simulator
//! enforces them, the agent runtime plans with them, a hardware bridge maps
//! its robot onto them.

/// Simulated time per frame (tick), seconds. Horizons are in frames.
pub const FRAME_DT_S: f32 = 0.1;
/// Robot base radius, metres (a capsule standing on the floor).
pub const ROBOT_RADIUS_M: f32 = 0.25;
/// Cruise speed of the base, m/s (a typical indoor mobile manipulator;
/// calibrated with the suite horizons, see `sim::suite`).
pub const ROBOT_SPEED_MPS: f32 = 0.5;
/// Planar distance from the robot centre to an object's centre (or to the
/// nearest point of a furniture/container footprint) within which skills work.
pub const REACH_M: f32 = 1.2;
/// Wall thickness; walls are centred on room boundaries.
pub const WALL_THICKNESS_M: f32 = 0.1;
/// A robot counts as inside a room when its centre is at least this far
/// inside the room's rectangle (in a door gap nearer the edge it is in no
/// room, and skills keep its last room). Agents choose standing spots
/// deeper than this so the HAL agrees which room they are in.
pub const ROOM_INSET_M: f32 = 0.15;
/// Width of a door gap.
pub const DOOR_WIDTH_M: f32 = 1.2;
/// Objects a held carry-container holds.
pub const CONTAINER_CAPACITY: usize = crate::MAX_CARRIED;
/// Range of the robot's object sensor, metres.
pub const SENSOR_RANGE_M: f32 = 8.0;
/// Frames a `[wait]` action holds still before it succeeds.
pub const WAIT_FRAMES: u32 = 20;
