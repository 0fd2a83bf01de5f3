//! The ROS 2 messages the provider reads and writes, as serde structs in
//! the field order of their `.msg` files (CDR encodes fields in order, so
//! this order is the wire contract). Standard ones from `builtin_interfaces`,
//! `std_msgs`, `geometry_msgs`, `nav_msgs`, `tf2_msgs` and `vision_msgs`
//! (Humble and later), and the project's own `elhplan_msgs`
//! (`ros2/interfaces/elhplan_msgs`, a package a user drops into a colcon
//! workspace).

use ros2_client::Message;
use serde::de::{SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// Wall-clock now (the stamp a driver without a ROS clock gives).
    pub fn now() -> Time {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Time {
            sec: d.as_secs() as i32,
            nanosec: d.subsec_nanos(),
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// REP 105 frame the data is in (`map`, `robot0/odom`, ...).
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3` (also the layout of `Point`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::from_yaw(0.0)
    }
}

impl Quaternion {
    /// A rotation about z only (REP 103: counter-clockwise from +x).
    pub fn from_yaw(yaw: f64) -> Quaternion {
        let h = yaw / 2.0;
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: h.sin(),
            w: h.cos(),
        }
    }

    /// The heading (rotation about z) of this rotation.
    pub fn yaw(&self) -> f64 {
        let (x, y, z, w) = (self.x, self.y, self.z, self.w);
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        [self.x, self.y, self.z, self.w]
            .iter()
            .all(|v| v.is_finite())
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (a `Point`).
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// A row-major 6x6 covariance (`float64[36]`): serde derives arrays up to
/// 32 only, so this one is written by hand, as the fixed array CDR expects
/// (no length prefix).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, slot) in c.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `geometry_msgs/msg/Twist`: REP 103 body frame, x forward, y left.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// m/s.
    pub linear: Vector3,
    /// rad/s.
    pub angular: Vector3,
}
impl Message for Twist {}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `nav_msgs/msg/Odometry`: the pose in `header.frame_id` (REP 105 `odom`),
/// the twist in `child_frame_id` (`base_link`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and pose frame.
    pub header: Header,
    /// Twist frame.
    pub child_frame_id: String,
    /// Pose.
    pub pose: PoseWithCovariance,
    /// Twist.
    pub twist: TwistWithCovariance,
}
impl Message for Odometry {}

/// `geometry_msgs/msg/Transform`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: `child_frame_id` in `header.frame_id`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage` (`/tf`, `/tf_static`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}
impl Message for TfMessage {}

/// `vision_msgs/msg/ObjectHypothesis`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesis {
    /// The class, as the site names classes (`apple`).
    pub class_id: String,
    /// Confidence, 0-1.
    pub score: f64,
}

/// `vision_msgs/msg/ObjectHypothesisWithPose`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesisWithPose {
    /// What.
    pub hypothesis: ObjectHypothesis,
    /// Where, in the detection's frame.
    pub pose: PoseWithCovariance,
}

/// `vision_msgs/msg/BoundingBox3D`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox3D {
    /// Centre.
    pub center: Pose,
    /// Extent, metres.
    pub size: Vector3,
}

/// `vision_msgs/msg/Detection3D`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3D {
    /// Stamp and frame.
    pub header: Header,
    /// Hypotheses, best first.
    pub results: Vec<ObjectHypothesisWithPose>,
    /// Box.
    pub bbox: BoundingBox3D,
    /// The detector's track id (not trusted as an object id).
    pub id: String,
}

/// `vision_msgs/msg/Detection3DArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3DArray {
    /// Stamp and frame.
    pub header: Header,
    /// Detections.
    pub detections: Vec<Detection3D>,
}
impl Message for Detection3DArray {}

/// `elhplan_msgs/action/Skill` goal: a manipulation skill on named things.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SkillGoal {
    /// `SkillKind` tag (1 grasp, 2 put on, 3 put in, 4 put into held, 5 open).
    pub kind: u8,
    /// The site name acted on (grasp, open) or the destination (puts).
    pub target: String,
    /// The held object to place, by site name; empty: any.
    pub object: String,
}
impl Message for SkillGoal {}

/// `elhplan_msgs/action/Skill` result.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SkillOutcome {
    /// `SkillResult` tag (1 ok, 2 out of reach, ...).
    pub code: u8,
    /// What each hand holds afterwards, by site name (empty: nothing).
    pub held: Vec<String>,
}
impl Message for SkillOutcome {}

/// `elhplan_msgs/action/Skill` feedback.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SkillFeedback {
    /// 0-1.
    pub progress: f32,
}
impl Message for SkillFeedback {}

/// `elhplan_msgs/msg/EpisodeTruth`: a fleet that knows where its objects
/// are (a simulator, a fake fleet) says how far the goal is; real robots
/// publish none.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeTruth {
    /// When.
    pub stamp: Time,
    /// Goal objects in place.
    pub satisfied: u16,
    /// Goal objects in all.
    pub total: u16,
    /// Whether every goal holds.
    pub done: bool,
}
impl Message for EpisodeTruth {}

/// `builtin_interfaces/msg/Duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RosDuration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

/// `geometry_msgs/msg/PoseStamped`: a pose in a named frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame (`map` for a navigation goal).
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `nav2_msgs/action/NavigateToPose` goal (Humble to Jazzy): where the
/// robot's own navigation should take it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateGoal {
    /// The goal pose, in `map`.
    pub pose: PoseStamped,
    /// Behaviour tree to use; empty: the navigator's default.
    pub behavior_tree: String,
}
impl Message for NavigateGoal {}

/// `nav2_msgs/action/NavigateToPose` result (Jazzy: an error code, 0 when
/// the goal was reached, and its text).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateOutcome {
    /// 0 none; 9000+ the navigator's codes.
    pub error_code: u16,
    /// Why it failed.
    pub error_msg: String,
}
impl Message for NavigateOutcome {}

/// `nav2_msgs/action/NavigateToPose` feedback.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NavigateFeedback {
    /// Where the robot is.
    pub current_pose: PoseStamped,
    /// Time since the goal started.
    pub navigation_time: RosDuration,
    /// Estimate of the time left.
    pub estimated_time_remaining: RosDuration,
    /// Recovery behaviours run so far.
    pub number_of_recoveries: i16,
    /// Metres left along the path.
    pub distance_remaining: f32,
}
impl Message for NavigateFeedback {}

/// `std_msgs/msg/String`: the driver claim a provider latches per robot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RosString {
    /// The text.
    pub data: String,
}
impl Message for RosString {}
