//! What the coordinator tells one robot to do next.

use crate::action::{Action, ActionKind};
use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Flags of an [`ActionCommand`] (`/v2`: the first padding byte of `/v1`).
pub mod command_flags {
    /// No action: the coordinator is alive (sent to every robot every
    /// [`HEARTBEAT_PERIOD_MS`]). `command_seq` is the newest number the
    /// coordinator sent this robot; the action fields are a `wait` and are
    /// never executed.
    pub const HEARTBEAT: u8 = 1 << 0;
    /// With [`HEARTBEAT`]: send your full known state (every sighting, room,
    /// holdings, status) in the next reports, the first flagged
    /// `report_flags::FULL`. A coordinator that started late or restarted
    /// asks until it sees that flag.
    pub const RESYNC: u8 = 1 << 1;
    /// With [`HEARTBEAT`], lockstep only: the coordinator has handled every
    /// tick below `header.tick` and published every command it decided
    /// there before this heartbeat. An agent that has seen one steps frame
    /// `t` only once it holds the mark for `t` (`header.tick >= t`), so an
    /// answer lands at the tick after the one it was asked at, however long
    /// the reasoner took and however loaded the host is.
    pub const TICK_DONE: u8 = 1 << 2;
    /// Period of coordinator heartbeats, milliseconds.
    pub const HEARTBEAT_PERIOD_MS: u64 = 200;
    /// A realtime agent that saw a heartbeat and none for this long holds
    /// its robot still until the next one, milliseconds.
    pub const COORDINATOR_TIMEOUT_MS: u64 = 1000;
}

/// A validated high-level action for one robot. A higher `command_seq`
/// pre-empts whatever the robot is doing; equal or lower ones are stale.
/// With [`command_flags::HEARTBEAT`] it carries no action at all.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::ActionCommand/v2"))]
#[repr(C)]
pub struct ActionCommand {
    /// Common header; `tick` is the coordinator's view of the sim tick.
    pub header: Header,
    /// Robot addressed.
    pub robot: u8,
    /// [`ActionKind`] tag.
    pub kind: u8,
    /// Target id (room id for explore, object id otherwise, `u16::MAX` for none).
    pub target: u16,
    /// Class of the target object (for the canonical text form).
    pub class: u16,
    /// Planning iteration that produced the action (chain provenance).
    pub chain_iteration: u16,
    /// Monotonic per-robot command number.
    pub command_seq: u32,
    /// Room where the coordinator last saw the target, or `u8::MAX`.
    pub hint_room: u8,
    /// [`command_flags`]: 0 for an action; `HEARTBEAT` (and `RESYNC`) for a
    /// coordinator heartbeat.
    pub flags: u8,
    /// Padding, zero.
    pub _pad: [u8; 2],
    /// Last known target position x (the robot may never have seen it itself).
    pub hint_x: f32,
    /// Last known target position y.
    pub hint_y: f32,
}

impl ActionCommand {
    /// Builds the wire form of an action.
    pub fn new(
        header: Header,
        robot: u8,
        command_seq: u32,
        chain_iteration: u16,
        action: &Action,
    ) -> Self {
        let (kind, target, class) = action.to_wire();
        ActionCommand {
            header,
            robot,
            kind: kind as u8,
            target,
            class,
            chain_iteration,
            command_seq,
            hint_room: u8::MAX,
            flags: 0,
            _pad: [0; 2],
            hint_x: 0.0,
            hint_y: 0.0,
        }
    }

    /// A coordinator heartbeat for `robot` (no action; see
    /// [`command_flags::HEARTBEAT`]), asking for a full state if `resync`.
    pub fn heartbeat(header: Header, robot: u8, command_seq: u32, resync: bool) -> Self {
        let mut c = ActionCommand::new(header, robot, command_seq, 0, &Action::Wait);
        c.flags = command_flags::HEARTBEAT;
        if resync {
            c.flags |= command_flags::RESYNC;
        }
        c
    }

    /// Whether this is a heartbeat (no action to execute).
    pub fn is_heartbeat(&self) -> bool {
        self.flags & command_flags::HEARTBEAT != 0
    }

    /// The heartbeat as a lockstep tick mark: every tick below `done_below`
    /// is handled ([`command_flags::TICK_DONE`]).
    pub fn with_done_below(mut self, done_below: u64) -> Self {
        self.flags |= command_flags::TICK_DONE;
        self.header.tick = done_below;
        self
    }

    /// The ticks a lockstep tick mark says are handled (all below it).
    pub fn done_below(&self) -> Option<u64> {
        (self.is_heartbeat() && self.flags & command_flags::TICK_DONE != 0)
            .then_some(self.header.tick)
    }

    /// Whether this heartbeat asks for the robot's full state.
    pub fn wants_resync(&self) -> bool {
        self.is_heartbeat() && self.flags & command_flags::RESYNC != 0
    }

    /// Adds where the coordinator believes the target is.
    pub fn with_hint(mut self, room: u8, x: f32, y: f32) -> Self {
        self.hint_room = room;
        self.hint_x = x;
        self.hint_y = y;
        self
    }

    /// The typed action, if the wire fields make one.
    pub fn action(&self) -> Result<Action, WireError> {
        let kind = ActionKind::from_tag(self.kind).ok_or(WireError::UnknownTag {
            field: "kind",
            tag: self.kind,
        })?;
        Action::from_wire(kind, self.target, self.class)
    }
}

impl Validate for ActionCommand {
    fn validate(&self, limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        validate::robot("robot", self.robot, limits)?;
        let action = self.action()?;
        validate::room("hint_room", self.hint_room, limits, true)?;
        validate::finite("hint", &[self.hint_x, self.hint_y])?;
        match action.room() {
            Some(room) => validate::room("target", room.0, limits, false)?,
            None => {
                if let Some(obj) = action.object() {
                    validate::object("target", obj.0, limits, false)?;
                }
            }
        }
        Ok(())
    }
}
