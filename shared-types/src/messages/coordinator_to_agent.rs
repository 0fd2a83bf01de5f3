//! What the coordinator tells one robot to do next.

use crate::action::{Action, ActionKind};
use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// A validated high-level action for one robot. A higher `command_seq`
/// pre-empts whatever the robot is doing; equal or lower ones are stale.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::ActionCommand/v1"))]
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
    /// Padding, zero.
    pub _pad: [u8; 3],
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
            _pad: [0; 3],
            hint_x: 0.0,
            hint_y: 0.0,
        }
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
