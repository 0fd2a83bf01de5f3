//! `elhplan-ros2`: a HAL provider whose robots speak ROS 2. It joins a DDS
//! graph with no ROS installation (ros2-client on RustDDS), turns each
//! robot's odometry, `/tf` and detections into `SensorFrame`s on the run's
//! bus, and the agents' `MotorCommand`s into `cmd_vel` twists and skill
//! action goals. The brief comes from a site file (`elhplan-site`). On the
//! HAL kit (`shared_types::hal`), so the deadman and the operator stop are
//! the simulator's own; a robot whose odometry is stale, not finite or
//! jumps is held still with a warning naming robot and topic.

pub mod fleet;
pub mod msgs;
pub mod nav;
pub mod node;
pub mod skill;
