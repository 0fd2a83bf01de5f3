//! What a human operator (or a safety PLC bridge) tells every participant:
//! the operator stop. Latched: a late joiner must see an engaged stop.

use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
use crate::wire_enum;
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Bytes of the free-text reason an operator gives.
pub const STOP_REASON_BYTES: usize = 32;

wire_enum!(
    /// What an `OperatorStop` asks (its `engaged` byte).
    StopAction {
        /// Release the sender's own engagement (resume if no other holds).
        Release = 0,
        /// Engage: every robot stops until every engaging operator released.
        Engage = 1,
        /// Release every operator's engagement (`elhplan estop --resume --all`).
        ReleaseAll = 2,
    }
);

/// Operator stop: while any operator's engagement holds, every HAL provider
/// brings all robots to rest within [`crate::physical::DEADMAN_DECEL_MPS2`]
/// and refuses skills, and the planner dispatches nothing. Engagements are
/// keyed by `header.source` (the operator, [`crate::estop::operator_id`]):
/// a release lifts only its sender's own, a release-all every one
/// (receivers latch them in a [`crate::estop::StopLatch`]). Type `/v2`: in
/// `/v1` a release lifted every stop, so a build of one kind must not read
/// the other's (iceoryx2 refuses the mismatched type when the port opens).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::OperatorStop/v2"))]
#[repr(C)]
pub struct OperatorStop {
    /// Common header; `source` is the operator's id
    /// ([`crate::estop::operator_id`] of the operator's name).
    pub header: Header,
    /// A [`StopAction`] tag: 1 engage; 0 release the sender's own; 2
    /// release every operator's.
    pub engaged: u8,
    /// Bytes of `reason` in use.
    pub reason_len: u8,
    /// Padding, zero.
    pub _pad: [u8; 6],
    /// Why, UTF-8, for the logs (truncated at a character boundary).
    pub reason: [u8; STOP_REASON_BYTES],
}

impl OperatorStop {
    /// A stop (`engaged`) or a release of the sender's own with `reason`
    /// (truncated to fit).
    pub fn new(header: Header, engaged: bool, reason: &str) -> OperatorStop {
        let action = if engaged {
            StopAction::Engage
        } else {
            StopAction::Release
        };
        OperatorStop::with_action(header, action, reason)
    }

    /// An operator-stop message asking `action`, with `reason`.
    pub fn with_action(header: Header, action: StopAction, reason: &str) -> OperatorStop {
        let mut end = reason.len().min(STOP_REASON_BYTES);
        while !reason.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; STOP_REASON_BYTES];
        bytes[..end].copy_from_slice(&reason.as_bytes()[..end]);
        OperatorStop {
            header,
            engaged: action.tag(),
            reason_len: end as u8,
            _pad: [0; 6],
            reason: bytes,
        }
    }

    /// Whether this message engages the stop.
    pub fn is_engaged(&self) -> bool {
        self.engaged == StopAction::Engage.tag()
    }

    /// What the message asks; `None` for an unknown tag (refused by
    /// `validate`).
    pub fn action(&self) -> Option<StopAction> {
        StopAction::from_tag(self.engaged)
    }

    /// The reason text (lossy: a bad byte from another process is replaced).
    #[cfg(feature = "std")]
    pub fn reason(&self) -> String {
        let n = (self.reason_len as usize).min(STOP_REASON_BYTES);
        String::from_utf8_lossy(&self.reason[..n]).into_owned()
    }
}

impl Validate for OperatorStop {
    fn validate(&self, _limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        validate::tag("engaged", self.engaged, StopAction::COUNT)?;
        validate::capacity("reason", self.reason_len as usize, STOP_REASON_BYTES)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_keeps_its_reason_and_rejects_bad_tags() {
        let s = OperatorStop::new(Header::new(1, 1, 0), true, "bumper hit in kitchen");
        assert!(s.is_engaged());
        assert_eq!(s.reason(), "bumper hit in kitchen");
        assert!(s.validate(&Limits::MAX).is_ok());
        let long = OperatorStop::new(Header::new(1, 1, 0), false, &"é".repeat(40));
        assert_eq!(long.reason().chars().count(), 16);
        let all = OperatorStop::with_action(Header::new(1, 2, 0), StopAction::ReleaseAll, "");
        assert_eq!(all.action(), Some(StopAction::ReleaseAll));
        assert!(!all.is_engaged() && all.validate(&Limits::MAX).is_ok());
        let mut bad = s;
        bad.engaged = 3;
        assert!(bad.validate(&Limits::MAX).is_err());
    }
}
