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

/// Frames of the HAL provider's clock a motor command stays valid after it
/// was received (the deadman): sim time in lockstep, wall time x `--speedup`
/// in realtime. Agents send one command per frame or faster (100 Hz loop
/// against 10 Hz frames), so 3 frames tolerate two lost or late commands
/// before a robot whose agent froze is stopped.
pub const MOTOR_COMMAND_TTL_FRAMES: u64 = 3;

/// Deceleration an expired command (or an operator stop) brings the base to
/// rest with, m/s². 2 m/s² (0.2 g) is gentle enough not to tip a carried
/// load and stops cruise speed in 0.25 s: with the TTL, a robot whose agent
/// froze while driving at [`ROBOT_SPEED_MPS`] travels at most
/// `v * (TTL + 1) * dt + v² / (2 a)` = 0.2 + 0.0625 m < [`DEADMAN_STOP_BOUND_M`]
/// (one frame more for the command that was already in flight).
pub const DEADMAN_DECEL_MPS2: f32 = 2.0;

/// The fastest realtime speed-up a run is started at: frames every 5 ms.
/// Measured on a 2-core machine (bench/RESULTS.md round 14): x20 left 2 of
/// its robot-ticks' commands expired, x100 9 % of them (TR 0.75), and x1e6
/// never moved a robot; past this the numbers measure the machine, not the
/// planner. Lockstep has no speed-up to bound.
pub const MAX_REALTIME_SPEEDUP: f32 = 20.0;

/// Longest travel after an agent froze at cruise speed that the deadman
/// promises, metres (the bound the TTL and the deceleration are chosen for).
pub const DEADMAN_STOP_BOUND_M: f32 = 0.3;

/// Worst-case travel after the last command at cruise speed, metres: the
/// TTL (plus the frame in flight) at full speed, then the ramp down.
pub const fn deadman_worst_travel_m() -> f32 {
    let v = ROBOT_SPEED_MPS;
    v * (MOTOR_COMMAND_TTL_FRAMES as f32 + 1.0) * FRAME_DT_S + v * v / (2.0 * DEADMAN_DECEL_MPS2)
}

const _: () = assert!(deadman_worst_travel_m() < DEADMAN_STOP_BOUND_M);
