"""ROS 2 message types as plain Cyclone DDS IDL structs, named as rmw
names them on the wire (`geometry_msgs::msg::dds_::Twist_`), field order
as in their .msg files. No ROS installation: this is what a ROS 2 node's
data looks like to any DDS implementation.

Services and actions follow rmw_cyclonedds' request/reply mapping: topics
`rq/<name>Request` and `rr/<name>Reply`, and every request and reply starts
with a 16-byte header (the client's id and the request's sequence number),
which a server copies from the request into its reply."""

from dataclasses import dataclass, field

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


def _zeros36():
    return [0.0] * 36


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: t.array[t.float64, 36] = field(default_factory=_zeros36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: t.array[t.float64, 36] = field(default_factory=_zeros36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: t.sequence[TransformStamped] = field(default_factory=list)


@dataclass
class ObjectHypothesis(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesis_"):
    class_id: str = ""
    score: t.float64 = 0.0


@dataclass
class ObjectHypothesisWithPose(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesisWithPose_"):
    hypothesis: ObjectHypothesis = field(default_factory=ObjectHypothesis)
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)


@dataclass
class BoundingBox3D(IdlStruct, typename="vision_msgs::msg::dds_::BoundingBox3D_"):
    center: Pose = field(default_factory=Pose)
    size: Vector3 = field(default_factory=Vector3)


@dataclass
class Detection3D(IdlStruct, typename="vision_msgs::msg::dds_::Detection3D_"):
    header: Header = field(default_factory=Header)
    results: t.sequence[ObjectHypothesisWithPose] = field(default_factory=list)
    bbox: BoundingBox3D = field(default_factory=BoundingBox3D)
    id: str = ""


@dataclass
class Detection3DArray(IdlStruct, typename="vision_msgs::msg::dds_::Detection3DArray_"):
    header: Header = field(default_factory=Header)
    detections: t.sequence[Detection3D] = field(default_factory=list)


@dataclass
class EpisodeTruth(IdlStruct, typename="elhplan_msgs::msg::dds_::EpisodeTruth_"):
    stamp: Time = field(default_factory=Time)
    satisfied: t.uint16 = 0
    total: t.uint16 = 0
    done: bool = False


# --- the Skill action (elhplan_msgs/action/Skill) over the Cyclone mapping


def _zeros16():
    return [0] * 16


@dataclass
class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
    uuid: t.array[t.uint8, 16] = field(default_factory=_zeros16)


@dataclass
class SkillGoal(IdlStruct, typename="elhplan_msgs::action::dds_::Skill_Goal_"):
    kind: t.uint8 = 0
    target: str = ""
    object: str = ""


@dataclass
class SkillResult(IdlStruct, typename="elhplan_msgs::action::dds_::Skill_Result_"):
    code: t.uint8 = 0
    held: t.sequence[str] = field(default_factory=list)


@dataclass
class SendGoalRequest(IdlStruct, typename="elhplan_msgs::action::dds_::Skill_SendGoal_Request_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    goal_id: UUID = field(default_factory=UUID)
    goal: SkillGoal = field(default_factory=SkillGoal)


@dataclass
class SendGoalResponse(IdlStruct, typename="elhplan_msgs::action::dds_::Skill_SendGoal_Response_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    accepted: bool = False
    stamp: Time = field(default_factory=Time)


@dataclass
class GetResultRequest(IdlStruct, typename="elhplan_msgs::action::dds_::Skill_GetResult_Request_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    goal_id: UUID = field(default_factory=UUID)


@dataclass
class GetResultResponse(IdlStruct, typename="elhplan_msgs::action::dds_::Skill_GetResult_Response_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    status: t.int8 = 0
    result: SkillResult = field(default_factory=SkillResult)


# --- the action's cancel service (action_msgs/srv/CancelGoal), any action


@dataclass
class GoalInfo(IdlStruct, typename="action_msgs::msg::dds_::GoalInfo_"):
    goal_id: UUID = field(default_factory=UUID)
    stamp: Time = field(default_factory=Time)


@dataclass
class CancelGoalRequest(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Request_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    goal_info: GoalInfo = field(default_factory=GoalInfo)


@dataclass
class CancelGoalResponse(IdlStruct, typename="action_msgs::srv::dds_::CancelGoal_Response_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    return_code: t.int8 = 0
    goals_canceling: t.sequence[GoalInfo] = field(default_factory=list)


# --- Nav2's navigate_to_pose (nav2_msgs/action/NavigateToPose, Jazzy)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class NavigateGoal(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Goal_"):
    pose: PoseStamped = field(default_factory=PoseStamped)
    behavior_tree: str = ""


@dataclass
class NavigateResult(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_Result_"):
    error_code: t.uint16 = 0
    error_msg: str = ""


@dataclass
class NavSendGoalRequest(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_SendGoal_Request_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    goal_id: UUID = field(default_factory=UUID)
    goal: NavigateGoal = field(default_factory=NavigateGoal)


@dataclass
class NavSendGoalResponse(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_SendGoal_Response_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    accepted: bool = False
    stamp: Time = field(default_factory=Time)


@dataclass
class NavGetResultRequest(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Request_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    goal_id: UUID = field(default_factory=UUID)


@dataclass
class NavGetResultResponse(IdlStruct, typename="nav2_msgs::action::dds_::NavigateToPose_GetResult_Response_"):
    header: t.array[t.uint8, 16] = field(default_factory=_zeros16)
    status: t.int8 = 0
    result: NavigateResult = field(default_factory=NavigateResult)
