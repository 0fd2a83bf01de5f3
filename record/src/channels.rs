//! What a recording holds: one channel per bus service and robot (the
//! service's name without the run id, `/elhplan/robot0/sensor`), and the
//! samples the tap hands the writer.

use serde::Serialize;
use shared_types::bus::Topic;
use shared_types::{
    ActionCommand, AgentReport, EpisodeStatus, Header, MotorCommand, OperatorStop, RobotId,
    SensorFrame, TaskBrief,
};

/// MCAP message encoding of every channel here.
pub const ENCODING: &str = "json";

/// MCAP schema encoding of every channel here.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// The channel topic of a bus service: its name under the run, so two
/// recordings of different runs have the same channels.
pub fn topic_of(t: Topic) -> String {
    let def = t.def();
    match t.robot() {
        Some(r) => format!(
            "/elhplan/{}",
            def.name.replace("{robot}", &format!("robot{}", r.0))
        ),
        None => format!("/elhplan/{}", def.name),
    }
}

/// The sample services of a run with `robots` robots, in recording order,
/// with the message each carries (events carry no data and are not recorded).
pub fn bus_topics(robots: usize) -> Vec<(Topic, &'static str)> {
    let mut v = vec![
        (Topic::Brief, "TaskBrief"),
        (Topic::Status, "EpisodeStatus"),
        (Topic::Estop, "OperatorStop"),
    ];
    for r in 0..robots.min(shared_types::MAX_ROBOTS) {
        let id = RobotId(r as u8);
        v.push((Topic::Sensor(id), "SensorFrame"));
        v.push((Topic::Motor(id), "MotorCommand"));
        v.push((Topic::Report(id), "AgentReport"));
        v.push((Topic::Action(id), "ActionCommand"));
    }
    v
}

/// One sample as it came off the bus (a copy: the loan goes back at once).
#[derive(Clone, Debug)]
pub enum Sample {
    /// The latched brief (boxed: 8 KiB).
    Brief(Box<TaskBrief>),
    /// Ground-truth progress.
    Status(EpisodeStatus),
    /// An operator stop.
    Stop(OperatorStop),
    /// One robot's frame.
    Frame(Box<SensorFrame>),
    /// One robot's motor command.
    Motor(MotorCommand),
    /// One robot's report.
    Report(Box<AgentReport>),
    /// One robot's validated action (or heartbeat).
    Action(ActionCommand),
}

impl Sample {
    /// The sample's header (its publisher's stamp and sequence number).
    pub fn header(&self) -> &Header {
        match self {
            Sample::Brief(m) => &m.header,
            Sample::Status(m) => &m.header,
            Sample::Stop(m) => &m.header,
            Sample::Frame(m) => &m.header,
            Sample::Motor(m) => &m.header,
            Sample::Report(m) => &m.header,
            Sample::Action(m) => &m.header,
        }
    }

    /// The JSON the channel's schema describes.
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        fn j<T: Serialize>(m: &T) -> serde_json::Result<Vec<u8>> {
            serde_json::to_vec(m)
        }
        match self {
            Sample::Brief(m) => j(m.as_ref()),
            Sample::Status(m) => j(m),
            Sample::Stop(m) => j(m),
            Sample::Frame(m) => j(m.as_ref()),
            Sample::Motor(m) => j(m),
            Sample::Report(m) => j(m.as_ref()),
            Sample::Action(m) => j(m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_drop_the_run_and_name_the_robot() {
        assert_eq!(
            topic_of(Topic::Sensor(RobotId(1))),
            "/elhplan/robot1/sensor"
        );
        assert_eq!(topic_of(Topic::Brief), "/elhplan/brief");
        assert_eq!(bus_topics(2).len(), 3 + 2 * 4);
    }
}
