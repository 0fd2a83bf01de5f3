//! The bus-free agent core: map + sightings + executor + report state. An
//! in-process driver calls [`Agent::on_frame`] once per tick; the bus
//! runtime wraps the same calls. After construction nothing here allocates
//! except A* when a new goal is set (see `nav`).

use crate::executor::{ExecConfig, Executor, Verdict};
use crate::map::{Map, MapError, SiteMap};
use crate::sightings::Sightings;
use iceoryx2_bb_container::vector::Vector;
use shared_types::messages::report_flags;
use shared_types::validate::{Validate, WireError};
use shared_types::{
    ActionCommand, AgentReport, Header, MAX_CARRIED, MotionMode, MotorCommand, RobotId,
    SensorFrame, TaskBrief,
};

/// Tunables of the agent core, and the site map it overlays (if any).
#[derive(Debug, Clone, PartialEq)]
pub struct AgentConfig {
    /// Grid cell size, metres.
    pub grid_res_m: f32,
    /// Extra clearance beyond the robot radius, metres.
    pub clearance_m: f32,
    /// Executor tunables.
    pub exec: ExecConfig,
    /// The site's occupancy map (`elhplan-agent --site FILE`), laid over
    /// the brief's grid when the map is built; it must match the brief's
    /// `map_digest` (`None` needs a digest of 0: a generated house).
    pub site: Option<std::sync::Arc<SiteMap>>,
}

impl Default for AgentConfig {
    fn default() -> Self {
        AgentConfig {
            grid_res_m: 0.1,
            clearance_m: 0.02,
            exec: ExecConfig::default(),
            site: None,
        }
    }
}

impl AgentConfig {
    /// The default tunables with the site file at `site` read (`None`: no
    /// site), for a command line's `--site`; a site that fails its check
    /// is refused here, before the brief is waited for.
    pub fn with_site(site: Option<&std::path::Path>) -> Result<AgentConfig, MapError> {
        Ok(AgentConfig {
            site: site
                .map(SiteMap::load)
                .transpose()?
                .map(std::sync::Arc::new),
            ..AgentConfig::default()
        })
    }
}

/// Counters of what was received and dropped, for logs and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames accepted.
    pub frames: u64,
    /// Frames dropped by `validate()` (or addressed to another robot).
    pub frames_invalid: u64,
    /// Commands that pre-empted.
    pub commands_accepted: u64,
    /// Commands with a `command_seq` not above the current one.
    pub commands_stale: u64,
    /// Commands dropped by `validate()` (or addressed to another robot).
    pub commands_invalid: u64,
    /// Commands whose `command_seq` jumped ahead by more than
    /// [`MAX_SEQ_STEP`]: a forged or corrupt number that, once accepted,
    /// would make every later genuine command look stale.
    pub commands_implausible: u64,
    /// Reports built.
    pub reports: u64,
    /// Coordinator heartbeats received (`ActionCommand` with
    /// `command_flags::HEARTBEAT`; never executed).
    pub heartbeats: u64,
    /// Full states sent (on a coordinator's `RESYNC`, or periodically).
    pub full_states: u64,
    /// The last validation error seen, for a rate-limited log.
    pub last_error: Option<WireError>,
}

impl Counters {
    /// The counters as the flat JSON object an agent writes with
    /// `--metrics` (and the in-process runner per agent thread), so the
    /// launcher puts every dropped message into the episode's results.
    pub fn to_json(&self) -> String {
        format!(
            "{{\n  \"frames\": {},\n  \"frames_invalid\": {},\n  \"commands_accepted\": {},\n  \"commands_stale\": {},\n  \"commands_invalid\": {},\n  \"commands_implausible\": {},\n  \"reports\": {}\n}}\n",
            self.frames,
            self.frames_invalid,
            self.commands_accepted,
            self.commands_stale,
            self.commands_invalid,
            self.commands_implausible,
            self.reports
        )
    }
}

/// The largest forward step of `command_seq` an agent accepts. The planner
/// numbers one robot's commands consecutively (re-sends repeat a number), so
/// a genuine jump is small; a huge one would take the robot out of the team.
pub const MAX_SEQ_STEP: u32 = 1024;

/// One robot's brain without the bus.
#[derive(Debug)]
pub struct Agent {
    robot: RobotId,
    map: Map,
    seen: Sightings,
    exec: Executor,
    counters: Counters,
    /// Change flags since the last report.
    pending: u8,
    last_room: u8,
    last_held: ([u16; 2], [u16; MAX_CARRIED]),
    last_status: (u8, u32),
    last_frame: SensorFrame,
    have_frame: bool,
    /// A full state was asked for and its first report is not out yet.
    full_pending: bool,
    /// Rooms this robot explored (bit per room), for a full state.
    explored: u16,
    /// Lockstep: the coordinator's newest tick mark (every tick below it
    /// handled, `command_flags::TICK_DONE`), once it sent one.
    done_below: Option<u64>,
    /// A mark below the newest arrived: the coordinator restarted (its
    /// marks begin at 0) and knows nothing of this robot yet.
    coordinator_new: bool,
}

impl Agent {
    /// Builds the agent for `robot` on the map of `brief` (validated here),
    /// with `config.site` laid over it (checked against the brief's
    /// `map_digest`).
    pub fn new(robot: RobotId, brief: &TaskBrief, config: AgentConfig) -> Result<Agent, MapError> {
        let map = Map::from_brief_with(
            brief,
            config.grid_res_m,
            config.clearance_m,
            config.site.as_deref(),
        )?;
        Ok(Agent {
            robot,
            map,
            seen: Sightings::new(),
            exec: Executor::new(config.exec),
            counters: Counters::default(),
            pending: report_flags::STATUS,
            last_room: u8::MAX,
            last_held: ([u16::MAX; 2], [u16::MAX; MAX_CARRIED]),
            last_status: (0, 0),
            last_frame: SensorFrame::default(),
            have_frame: false,
            full_pending: false,
            explored: 0,
            done_below: None,
            coordinator_new: false,
        })
    }

    /// The robot this agent drives.
    pub fn robot(&self) -> RobotId {
        self.robot
    }

    /// The building map.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The executor (status, path, counters).
    pub fn executor(&self) -> &Executor {
        &self.exec
    }

    /// What this robot has seen.
    pub fn sightings(&self) -> &Sightings {
        &self.seen
    }

    /// Receive/drop counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Lockstep: whether the coordinator has handled every tick before
    /// `tick` (its tick mark says so), so frame `tick` may be stepped. True
    /// until a coordinator sent a mark at all (a scripted driver, an older
    /// coordinator: the robot is not held for marks that never come).
    pub fn coordinator_done(&self, tick: u64) -> bool {
        self.done_below.is_none_or(|d| d >= tick)
    }

    /// Whether a restarted coordinator showed itself (a tick mark older than
    /// the newest) since the last call: it hears nothing of a robot held at
    /// the barrier until that robot reports again.
    pub fn take_coordinator_restart(&mut self) -> bool {
        std::mem::take(&mut self.coordinator_new)
    }

    /// Whether a full state was asked for and is not reported yet.
    pub fn full_state_pending(&self) -> bool {
        self.full_pending
    }

    /// Whether the robot has no action to run (lockstep waits for a command).
    pub fn needs_command(&self) -> bool {
        self.exec.needs_command()
    }

    /// Whether something changed since the last report (realtime reports then).
    pub fn report_due(&self) -> bool {
        self.pending != 0 || self.seen.backlog() > 0
    }

    /// Validates and offers a command; a higher `command_seq` pre-empts.
    pub fn offer_command(&mut self, cmd: &ActionCommand) -> Verdict {
        let valid = cmd.validate(&self.map.limits()).is_ok() && cmd.robot == self.robot.0;
        if !valid {
            self.counters.commands_invalid += 1;
            return Verdict::Invalid;
        }
        if cmd.is_heartbeat() {
            // The coordinator is alive; never an action (and never stale).
            self.counters.heartbeats += 1;
            if let Some(m) = cmd.done_below() {
                self.coordinator_new |= self.done_below.is_some_and(|d| m < d);
                self.done_below = Some(self.done_below.map_or(m, |d| d.max(m)));
            }
            if cmd.wants_resync() {
                self.request_full_state();
            }
            return Verdict::Stale;
        }
        let current = self.exec.command_seq();
        if cmd.command_seq > current && cmd.command_seq - current > MAX_SEQ_STEP {
            if self.counters.commands_implausible == 0 {
                tracing::warn!(
                    robot = self.robot.0,
                    current,
                    offered = cmd.command_seq,
                    "dropped an ActionCommand whose command_seq jumps by more than {MAX_SEQ_STEP} (logged once; counted)"
                );
            }
            self.counters.commands_implausible += 1;
            return Verdict::Invalid;
        }
        let v = self.exec.offer(cmd);
        match v {
            Verdict::Accepted => self.counters.commands_accepted += 1,
            Verdict::Stale => self.counters.commands_stale += 1,
            Verdict::Invalid => self.counters.commands_invalid += 1,
        }
        self.note_status();
        v
    }

    /// Queues the full known state for the next reports: every sighting,
    /// room, holdings and status, the first report flagged
    /// `report_flags::FULL`. Asked again before that report went out, it
    /// does nothing more.
    pub fn request_full_state(&mut self) {
        if self.full_pending {
            return;
        }
        self.full_pending = true;
        self.seen.requeue_all();
        self.pending |= report_flags::STATUS | report_flags::ROOM | report_flags::HOLDINGS;
    }

    /// Validates and takes in a frame without stepping (sightings, room,
    /// holdings). `Err` means dropped and counted.
    pub fn ingest(&mut self, frame: &SensorFrame) -> Result<(), WireError> {
        let wrong_robot = WireError::UnknownId {
            field: "robot",
            id: frame.robot as u32,
        };
        let check = frame.validate(&self.map.limits()).and(
            (frame.robot == self.robot.0)
                .then_some(())
                .ok_or(wrong_robot),
        );
        if let Err(e) = check {
            self.counters.frames_invalid += 1;
            self.counters.last_error = Some(e);
            return Err(e);
        }
        self.counters.frames += 1;
        if self
            .seen
            .ingest(frame.visible.as_slice(), frame.header.tick)
        {
            self.pending |= report_flags::SIGHTINGS;
        }
        if frame.room != self.last_room {
            self.last_room = frame.room;
            self.pending |= report_flags::ROOM;
        }
        let held = (frame.held, frame.carried);
        if held != self.last_held {
            self.last_held = held;
            self.pending |= report_flags::HOLDINGS;
        }
        self.last_frame.clone_from(frame);
        self.have_frame = true;
        Ok(())
    }

    /// Steps the executor on the last ingested frame and returns the motor
    /// command for its tick.
    pub fn step(&mut self) -> MotorCommand {
        let out = self.exec.step(&self.map, &self.seen, &self.last_frame);
        self.note_status();
        MotorCommand {
            header: Header::new(self.robot.0 as u32, 0, self.last_frame.header.tick),
            robot: self.robot.0,
            mode: out.mode as u8,
            vx: out.vel.vx,
            vy: out.vel.vy,
            wz: out.vel.wz,
            skill: out.skill,
            ..MotorCommand::default()
        }
    }

    fn note_status(&mut self) {
        let s = (self.exec.status() as u8, self.exec.command_seq());
        if s != self.last_status {
            self.last_status = s;
            self.pending |= report_flags::STATUS;
        }
    }

    /// A hold-still command for `tick` (invalid frames, lost frames, shutdown).
    pub fn stop_command(&self, tick: u64) -> MotorCommand {
        MotorCommand {
            header: Header::new(self.robot.0 as u32, 0, tick),
            robot: self.robot.0,
            mode: MotionMode::Stop as u8,
            ..MotorCommand::default()
        }
    }

    /// Writes the report for `tick` in place (e.g. into a loaned sample):
    /// flags say what changed since the last one, `HEARTBEAT` if nothing;
    /// up to `MAX_SEEN` queued sightings go along.
    pub fn fill_report(&mut self, tick: u64, out: &mut AgentReport) {
        let f = &self.last_frame;
        out.header = Header::new(self.robot.0 as u32, out.header.seq, tick);
        out.robot = self.robot.0;
        out.status = self.exec.status() as u8;
        out.reason = self.exec.reason() as u8;
        out.room = if self.have_frame { f.room } else { u8::MAX };
        out.command_seq = self.exec.command_seq();
        out.explored_room = self.exec.explored_room();
        if let Some(bit) = 1u16.checked_shl(u32::from(out.explored_room)) {
            self.explored |= bit;
        }
        out.explored = 0;
        out._pad2 = 0;
        out.pose = f.pose;
        out.held = if self.have_frame {
            f.held
        } else {
            [u16::MAX; 2]
        };
        out.carried = if self.have_frame {
            f.carried
        } else {
            [u16::MAX; MAX_CARRIED]
        };
        out.distance_m = f.distance_m;
        self.seen.drain_into(&mut out.sightings);
        let mut flags = self.pending;
        if self.full_pending {
            self.full_pending = false;
            self.counters.full_states += 1;
            flags |= report_flags::FULL;
            out.explored = self.explored;
        }
        if !out.sightings.is_empty() {
            flags |= report_flags::SIGHTINGS;
        }
        out.flags = if flags == 0 {
            report_flags::HEARTBEAT
        } else {
            flags
        };
        self.pending = 0;
        self.counters.reports += 1;
    }

    /// One tick for an in-process driver: offers `cmd` (if any), takes in the
    /// frame, steps, and returns the motor command and the report for the
    /// frame's tick. A frame failing `validate()` is dropped and counted; the
    /// robot is then told to hold still and the report is a heartbeat.
    pub fn on_frame(
        &mut self,
        frame: &SensorFrame,
        cmd: Option<&ActionCommand>,
    ) -> (MotorCommand, AgentReport) {
        if let Some(c) = cmd {
            self.offer_command(c);
        }
        let tick = frame.header.tick;
        let motor = match self.ingest(frame) {
            Ok(()) => self.step(),
            Err(_) => self.stop_command(tick),
        };
        let mut report = AgentReport::default();
        self.fill_report(tick, &mut report);
        (motor, report)
    }
}
