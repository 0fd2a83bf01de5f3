//! The provider's ROS 2 node: per robot, under its namespace, the topics
//! and the skill action a ROS 2 driver offers, with the QoS such drivers
//! use (sensor data best effort, commands and actions reliable). Nothing
//! here blocks: every read is a `take` of what has arrived, every reliable
//! write fails at once (counted) instead of waiting for a full window.

use crate::msgs::{
    Detection3DArray, EpisodeTruth, NavigateFeedback, NavigateGoal, NavigateOutcome, Odometry,
    RosString, SkillFeedback, SkillGoal, SkillOutcome, TfMessage, Twist, Vector3,
};
use ros2_client::action::{ActionClient, ActionClientQosPolicies};
use ros2_client::qos::{Durability, History, QosProfile, WhenFull};
use ros2_client::{
    ActionTypeName, Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions,
    Publisher, ServiceMapping, Subscription,
};
use std::time::Duration;

/// Why the node could not be made.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// A name ROS 2 refuses (a namespace with odd characters).
    #[error("ROS 2 name `{0}`: {1}")]
    Name(String, String),
    /// DDS refused an entity.
    #[error("DDS: {0}")]
    Dds(String),
    /// Someone else already publishes this robot's `cmd_vel`.
    #[error(
        "{ns}/cmd_vel already has {writers} publisher(s) on this ROS 2 domain (another elhplan-ros2, a teleop or a navigation stack): refusing to drive {ns} too"
    )]
    Driven {
        /// The robot's namespace.
        ns: String,
        /// Publishers found.
        writers: usize,
    },
    /// Another `elhplan-ros2` has claimed this robot (its `elhplan_driver`
    /// topic has a publisher).
    #[error(
        "{ns}/elhplan_driver has {writers} publisher(s): another elhplan-ros2 drives {ns} on this ROS 2 domain; refusing to drive it too"
    )]
    Claimed {
        /// The robot's namespace.
        ns: String,
        /// Publishers found.
        writers: usize,
    },
}

fn dds<E: std::fmt::Debug>(e: E) -> NodeError {
    NodeError::Dds(format!("{e:?}"))
}

/// The topic `<ns>/<base>` of ROS 2 type `package/msg/ty` with `qos`.
pub fn topic(
    node: &Node,
    ns: &str,
    base: &str,
    (package, ty): (&str, &str),
    qos: &QosProfile,
) -> Result<ros2_client::dds::rustdds::Topic, NodeError> {
    node.create_topic(&name(ns, base)?, MessageTypeName::new(package, ty), qos)
        .map_err(dds)
}

fn name(ns: &str, base: &str) -> Result<Name, NodeError> {
    Name::new(ns, base).map_err(|e| NodeError::Name(format!("{ns}/{base}"), format!("{e:?}")))
}

/// Sensor data: best effort, newest few (REP 2003 / `rclcpp::SensorDataQoS`).
pub fn sensor_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 5 })
}

/// Commands: reliable, volatile, a short queue; a full window fails the
/// write instead of blocking the provider's loop.
pub fn command_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .history(History::KeepLast { depth: 10 })
}

/// `/tf_static`: reliable and latched (transient local), as tf2 publishes it.
fn tf_static_qos() -> QosProfile {
    command_qos()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 100 })
}

/// The skill action's client.
pub type SkillClient = ActionClient<SkillGoal, SkillOutcome, SkillFeedback>;

/// Nav2's `navigate_to_pose` action client.
pub type NavClient = ActionClient<NavigateGoal, NavigateOutcome, NavigateFeedback>;

/// The driver claim: latched, so a provider started later sees it.
fn claim_qos() -> QosProfile {
    command_qos()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// QoS of an action's services and topics as ROS 2 clients use them.
fn action_qos() -> ActionClientQosPolicies {
    let service = command_qos();
    ActionClientQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service.clone(),
        feedback_subscription: sensor_qos(),
        status_subscription: service,
    }
}

/// The client of action `<ns>/<base>` of type `package/action/ty`, on
/// Cyclone's request/reply mapping: what rmw_cyclonedds (and a plain
/// Cyclone DDS peer) speaks for ROS 2 services.
fn action_client<G, R, F>(
    node: &mut Node,
    ns: &str,
    base: &str,
    (package, ty): (&str, &str),
) -> Result<ActionClient<G, R, F>, NodeError>
where
    G: ros2_client::Message + Clone + 'static,
    R: ros2_client::Message + Clone + 'static,
    F: ros2_client::Message + 'static,
{
    node.create_action_client::<G, R, F>(
        ServiceMapping::Cyclone,
        &name(ns, base)?,
        &ActionTypeName::new(package, ty),
        action_qos(),
    )
    .map_err(dds)
}

/// The first namespace whose probe has a publisher, with how many: the
/// one-driver check's look at the graph.
fn first_written<M: 'static>(
    node: &Node,
    namespaces: &[String],
    probes: &[Subscription<M>],
) -> Option<(String, usize)> {
    namespaces
        .iter()
        .zip(probes)
        .map(|(ns, p)| (ns.clone(), p.get_publisher_count(node)))
        .find(|(_, writers)| *writers > 0)
}

/// One robot's ROS 2 endpoints.
pub struct RobotPorts {
    /// `<ns>/odom`, in.
    pub odom: Subscription<Odometry>,
    /// `<ns>/detections`, in.
    pub detections: Subscription<Detection3DArray>,
    /// `<ns>/cmd_vel`, out.
    pub cmd_vel: Publisher<Twist>,
    /// `<ns>/skill`, an action this provider is a client of.
    pub skill: SkillClient,
    /// `<ns>/navigate_to_pose` (Nav2), for waypoint commands.
    pub navigate: NavClient,
    /// `<ns>/elhplan_driver`: this provider's latched claim on the robot.
    pub _claim: Publisher<RosString>,
}

/// The node and every endpoint.
pub struct RosNode {
    _context: Context,
    _node: Node,
    /// Per robot.
    pub robots: Vec<RobotPorts>,
    /// `/tf`.
    pub tf: Subscription<TfMessage>,
    /// `/tf_static`.
    pub tf_static: Subscription<TfMessage>,
    /// `/elhplan/truth`: a fleet's own ground truth, if it has one.
    pub truth: Subscription<EpisodeTruth>,
    /// cmd_vel writes refused (full window, no reader matched yet).
    pub write_failures: u64,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode")
            .field("robots", &self.robots.len())
            .finish()
    }
}

impl RosNode {
    /// Joins ROS 2 domain `domain` as node `/elhplan/<node_name>` with the
    /// endpoints of every robot namespace (`/robot0`, ...), after listening
    /// `exclusive` for another provider's claim on one of them and, unless
    /// the robots navigate themselves (`nav2`: Nav2's controller publishes
    /// their `cmd_vel`), for anyone else publishing a `cmd_vel`: a robot has
    /// one driver.
    pub fn open(
        domain: u16,
        node_name: &str,
        namespaces: &[String],
        exclusive: Duration,
        nav2: bool,
    ) -> Result<RosNode, NodeError> {
        let context =
            Context::with_options(ContextOptions::new().domain_id(domain)).map_err(dds)?;
        let node_name_text = format!("/elhplan/{node_name}");
        let node_name = NodeName::new("/elhplan", node_name)
            .map_err(|e| NodeError::Name(node_name.to_string(), format!("{e:?}")))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(dds)?;
        // the spinner keeps the node's view of the graph (matched publishers)
        let spinner = node.spinner().map_err(dds)?;
        std::thread::Builder::new()
            .name("ros2-spinner".into())
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    tracing::warn!("ROS 2 spinner stopped: {e:?}");
                }
            })
            .map_err(|e| NodeError::Dds(format!("spinner thread: {e}")))?;
        // best effort matches every writer, reliable or not
        let probes = if nav2 {
            Vec::new()
        } else {
            namespaces
                .iter()
                .map(|ns| {
                    let t = topic(
                        &node,
                        ns,
                        "cmd_vel",
                        ("geometry_msgs", "Twist"),
                        &sensor_qos(),
                    )?;
                    node.create_subscription::<Twist>(&t, None).map_err(dds)
                })
                .collect::<Result<Vec<_>, _>>()?
        };
        let claims = namespaces
            .iter()
            .map(|ns| {
                let t = topic(
                    &node,
                    ns,
                    "elhplan_driver",
                    ("std_msgs", "String"),
                    &claim_qos(),
                )?;
                node.create_subscription::<RosString>(&t, None).map_err(dds)
            })
            .collect::<Result<Vec<_>, _>>()?;
        // discovery first, then one look (the node knows a probe only once
        // the spinner has seen its matches; asking earlier logs an error)
        std::thread::sleep(exclusive);
        if let Some((ns, writers)) = first_written(&node, namespaces, &probes) {
            return Err(NodeError::Driven { ns, writers });
        }
        if let Some((ns, writers)) = first_written(&node, namespaces, &claims) {
            return Err(NodeError::Claimed { ns, writers });
        }
        drop(probes);
        drop(claims);
        let mut robots = Vec::with_capacity(namespaces.len());
        for ns in namespaces {
            let odom_t = topic(&node, ns, "odom", ("nav_msgs", "Odometry"), &sensor_qos())?;
            let det_t = topic(
                &node,
                ns,
                "detections",
                ("vision_msgs", "Detection3DArray"),
                &sensor_qos(),
            )?;
            let cmd_t = topic(
                &node,
                ns,
                "cmd_vel",
                ("geometry_msgs", "Twist"),
                &command_qos(),
            )?;
            let skill = action_client(&mut node, ns, "skill", ("elhplan_msgs", "Skill"))?;
            let navigate = action_client(
                &mut node,
                ns,
                "navigate_to_pose",
                ("nav2_msgs", "NavigateToPose"),
            )?;
            let claim_t = topic(
                &node,
                ns,
                "elhplan_driver",
                ("std_msgs", "String"),
                &claim_qos(),
            )?;
            let claim: Publisher<RosString> = node.create_publisher(&claim_t, None).map_err(dds)?;
            claim
                .publish(RosString {
                    data: node_name_text.clone(),
                })
                .map_err(dds)?;
            robots.push(RobotPorts {
                odom: node.create_subscription(&odom_t, None).map_err(dds)?,
                detections: node.create_subscription(&det_t, None).map_err(dds)?,
                cmd_vel: node.create_publisher(&cmd_t, None).map_err(dds)?,
                skill,
                navigate,
                _claim: claim,
            });
        }
        let tf_t = topic(
            &node,
            "/",
            "tf",
            ("tf2_msgs", "TFMessage"),
            &command_qos().history(History::KeepLast { depth: 100 }),
        )?;
        let tf_static_t = topic(
            &node,
            "/",
            "tf_static",
            ("tf2_msgs", "TFMessage"),
            &tf_static_qos(),
        )?;
        let truth_t = topic(
            &node,
            "/elhplan",
            "truth",
            ("elhplan_msgs", "EpisodeTruth"),
            &command_qos(),
        )?;
        Ok(RosNode {
            tf: node.create_subscription(&tf_t, None).map_err(dds)?,
            tf_static: node.create_subscription(&tf_static_t, None).map_err(dds)?,
            truth: node.create_subscription(&truth_t, None).map_err(dds)?,
            robots,
            _context: context,
            _node: node,
            write_failures: 0,
        })
    }

    /// Puts a body-frame twist on robot `r`'s `cmd_vel` (never waits).
    pub fn drive(&mut self, r: usize, forward: f32, left: f32, turn: f32) {
        let t = Twist {
            linear: Vector3 {
                x: f64::from(forward),
                y: f64::from(left),
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: f64::from(turn),
            },
        };
        if self.robots[r].cmd_vel.publish(t).is_err() {
            self.write_failures += 1;
        }
    }
}
