//! Port bundles: every port one participant of a run needs, opened in one
//! call from the service table. A HAL provider (the simulator or a hardware
//! bridge), an agent and the planner each hold one bundle, so who writes
//! what is decided here and nowhere else.

use super::{Bus, BusError, Rx, Topic, Tx, WaitPoint, Waker};
use crate::ids::RobotId;
use crate::{
    ActionCommand, AgentReport, EpisodeStatus, MotorCommand, OperatorStop, SensorFrame, TaskBrief,
};
use iceoryx2::prelude::Service;

/// The ports of a HAL provider: frames and status out, motor commands in,
/// the brief latched, wake-ups for agents and the coordinator.
pub struct HalPorts<S: Service> {
    /// Per robot: its sensor frames.
    pub sensors: Vec<Tx<S, SensorFrame>>,
    /// Per robot: its motor commands.
    pub motors: Vec<Rx<S, MotorCommand>>,
    /// Per robot: wakes its agent when a frame is out.
    pub wake_robots: Vec<Waker<S>>,
    /// Woken when a motor command arrives (lockstep).
    pub wake_me: WaitPoint<S>,
    /// Ground-truth progress.
    pub status: Tx<S, EpisodeStatus>,
    /// Wakes the coordinator after a status.
    pub wake_coordinator: Waker<S>,
    /// The latched task brief.
    pub brief: Tx<S, TaskBrief>,
    /// The operator stop, obeyed ahead of every motor command.
    pub estop: Rx<S, OperatorStop>,
}

impl<S: Service> HalPorts<S> {
    /// Opens every HAL port for a team of `robots`.
    pub fn open(bus: &Bus<S>, robots: usize) -> Result<HalPorts<S>, BusError> {
        let mut sensors = Vec::with_capacity(robots);
        let mut motors = Vec::with_capacity(robots);
        let mut wake_robots = Vec::with_capacity(robots);
        for r in 0..robots {
            let id = RobotId(r as u8);
            sensors.push(bus.publisher(Topic::Sensor(id))?);
            motors.push(bus.subscriber(Topic::Motor(id))?);
            wake_robots.push(bus.waker(Topic::WakeRobot(id))?);
        }
        Ok(HalPorts {
            sensors,
            motors,
            wake_robots,
            wake_me: bus.wait_point(Topic::WakeSim)?,
            status: bus.publisher(Topic::Status)?,
            wake_coordinator: bus.waker(Topic::WakeCoordinator)?,
            brief: bus.publisher(Topic::Brief)?,
            estop: bus.subscriber(Topic::Estop)?,
        })
    }
}

/// The ports of one robot's agent runtime: between its HAL services and the
/// planner's.
pub struct AgentPorts<S: Service> {
    /// Its sensor frames.
    pub sensor: Rx<S, SensorFrame>,
    /// Its motor commands.
    pub motor: Tx<S, MotorCommand>,
    /// Its reports; never blocks the control loop on a slow coordinator.
    pub report: Tx<S, AgentReport>,
    /// Its actions from the coordinator.
    pub actions: Rx<S, ActionCommand>,
    /// Wakes the HAL provider after a motor command (lockstep).
    pub wake_hal: Waker<S>,
    /// Wakes the coordinator after a report.
    pub wake_coordinator: Waker<S>,
    /// Woken by a frame or an action.
    pub wake_me: WaitPoint<S>,
    /// The latched task brief.
    pub brief: Rx<S, TaskBrief>,
    /// Ground-truth progress: the agent exits once it says `done`.
    pub status: Rx<S, EpisodeStatus>,
}

impl<S: Service> AgentPorts<S> {
    /// Opens every port of robot `robot`.
    pub fn open(bus: &Bus<S>, robot: RobotId) -> Result<AgentPorts<S>, BusError> {
        Ok(AgentPorts {
            sensor: bus.subscriber(Topic::Sensor(robot))?,
            motor: bus.publisher(Topic::Motor(robot))?,
            report: bus.publisher_nonblocking(Topic::Report(robot))?,
            actions: bus.subscriber(Topic::Action(robot))?,
            wake_hal: bus.waker(Topic::WakeSim)?,
            wake_coordinator: bus.waker(Topic::WakeCoordinator)?,
            wake_me: bus.wait_point(Topic::WakeRobot(robot))?,
            brief: bus.subscriber(Topic::Brief)?,
            status: bus.subscriber(Topic::Status)?,
        })
    }
}

/// The planner's run-wide ports, open before the team size is known.
pub struct PlannerPorts<S: Service> {
    /// The latched task brief.
    pub brief: Rx<S, TaskBrief>,
    /// Ground-truth progress (metrics only).
    pub status: Rx<S, EpisodeStatus>,
    /// Woken by reports and statuses.
    pub wake_me: WaitPoint<S>,
    /// The operator stop: nothing is dispatched while it is engaged.
    pub estop: Rx<S, OperatorStop>,
    /// Per robot, once the brief says how many: reports in.
    pub reports: Vec<Rx<S, AgentReport>>,
}

/// The planner's outgoing side, on a node of its own: its thread blocks on
/// the planner's queue and publishes a command the moment it is queued,
/// instead of waiting for the inbound thread's next wake-up.
pub struct CommandPorts<S: Service> {
    /// Per robot: actions out.
    pub actions: Vec<Tx<S, ActionCommand>>,
    /// Per robot: wakes its agent after an action.
    pub wake_robots: Vec<Waker<S>>,
}

impl<S: Service> CommandPorts<S> {
    /// Opens every robot's action service and wake-up for a team of `robots`.
    pub fn open(bus: &Bus<S>, robots: usize) -> Result<CommandPorts<S>, BusError> {
        let mut ports = CommandPorts {
            actions: Vec::with_capacity(robots),
            wake_robots: Vec::with_capacity(robots),
        };
        for r in 0..robots {
            let id = RobotId(r as u8);
            // Never blocks: a dead agent's full buffer (its port stays until
            // a dead-node cleanup) must not stall the heartbeats and commands
            // of the whole team; a lost command is re-sent by the planner.
            ports
                .actions
                .push(bus.publisher_nonblocking(Topic::Action(id))?);
            ports.wake_robots.push(bus.waker(Topic::WakeRobot(id))?);
        }
        Ok(ports)
    }
}

impl<S: Service> PlannerPorts<S> {
    /// Opens the run-wide ports (brief, status, wake-up).
    pub fn open(bus: &Bus<S>) -> Result<PlannerPorts<S>, BusError> {
        Ok(PlannerPorts {
            brief: bus.subscriber(Topic::Brief)?,
            status: bus.subscriber(Topic::Status)?,
            wake_me: bus.wait_point(Topic::WakeCoordinator)?,
            estop: bus.subscriber(Topic::Estop)?,
            reports: Vec::new(),
        })
    }

    /// Opens the per-robot ports for a team of `robots` (from the brief).
    pub fn open_team(&mut self, bus: &Bus<S>, robots: usize) -> Result<(), BusError> {
        for r in self.reports.len()..robots {
            let id = RobotId(r as u8);
            self.reports.push(bus.subscriber(Topic::Report(id))?);
        }
        Ok(())
    }
}
