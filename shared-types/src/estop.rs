//! The operator stop's latch, one rule for every receiver (HAL providers,
//! the coordinator): the stop holds while any operator's engagement holds.
//! Engagements are keyed by operator (`OperatorStop.header.source`, see
//! [`operator_id`]), so a resume releases only its sender's own engagement
//! and two operators cannot undo each other by accident; releasing all of
//! them takes an explicit [`StopAction::ReleaseAll`].
//!
//! `no_std` and heap-free: a fixed table of [`MAX_OPERATORS`] holders. An
//! engagement that finds the table full still stops the robots and makes
//! the stop *sticky*: only a release-all lifts it, because a release could
//! no longer be matched to every engagement.

use crate::{OperatorStop, StopAction};

/// Distinct operators a latch tells apart.
pub const MAX_OPERATORS: usize = 16;

/// What one [`StopLatch::apply`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Applied {
    /// The stop went from released to engaged.
    Engaged,
    /// The last engagement was released (or all were): robots may move.
    Released,
    /// An engagement was added or repeated while the stop already held.
    StillEngaged,
    /// A release of an operator that held nothing, or of one of several
    /// holders: the stop holds for the others.
    Kept,
    /// A release while nothing held: nothing to do.
    Idle,
}

/// The set of operators whose stop holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StopLatch {
    holders: [u32; MAX_OPERATORS],
    n: usize,
    sticky: bool,
}

impl StopLatch {
    /// Whether the stop holds.
    pub fn engaged(&self) -> bool {
        self.n > 0 || self.sticky
    }

    /// Operators whose engagement holds (ids as sent).
    pub fn holders(&self) -> &[u32] {
        &self.holders[..self.n]
    }

    /// Whether only a release-all can lift the stop (the table overflowed).
    pub fn sticky(&self) -> bool {
        self.sticky
    }

    /// Applies one (validated) operator-stop message.
    pub fn apply(&mut self, m: &OperatorStop) -> Applied {
        let was = self.engaged();
        let who = m.header.source;
        let at = self.holders().iter().position(|h| *h == who);
        match m.action() {
            Some(StopAction::Engage) => {
                if at.is_none() {
                    if self.n < MAX_OPERATORS {
                        self.holders[self.n] = who;
                        self.n += 1;
                    } else {
                        self.sticky = true;
                    }
                }
            }
            Some(StopAction::Release) => {
                if let Some(i) = at {
                    self.holders.copy_within(i + 1..self.n, i);
                    self.n -= 1;
                }
            }
            Some(StopAction::ReleaseAll) => {
                self.n = 0;
                self.sticky = false;
            }
            None => return if was { Applied::Kept } else { Applied::Idle },
        }
        match (was, self.engaged()) {
            (false, true) => Applied::Engaged,
            (true, false) => Applied::Released,
            (true, true) if m.action() == Some(StopAction::Engage) => Applied::StillEngaged,
            (true, true) => Applied::Kept,
            (false, false) => Applied::Idle,
        }
    }
}

/// The stable id an operator's messages carry in `header.source`: FNV-1a
/// of the operator's name (`elhplan estop --operator`, by default the
/// user), so an engage and a later resume by the same operator pair up
/// while another operator's resume does not touch them.
pub const fn operator_id(name: &str) -> u32 {
    let b = name.as_bytes();
    let mut h: u32 = 0x811c_9dc5;
    let mut i = 0;
    while i < b.len() {
        h = (h ^ b[i] as u32).wrapping_mul(0x0100_0193);
        i += 1;
    }
    // u32::MAX is the sim's and the coordinator's own source
    if h == u32::MAX { 0 } else { h }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Header;

    fn msg(who: &str, action: StopAction) -> OperatorStop {
        OperatorStop::with_action(Header::new(operator_id(who), 1, 0), action, who)
    }

    #[test]
    fn the_stop_holds_while_any_operator_holds_it() {
        let mut l = StopLatch::default();
        assert_eq!(l.apply(&msg("a", StopAction::Engage)), Applied::Engaged);
        assert_eq!(
            l.apply(&msg("a", StopAction::Engage)),
            Applied::StillEngaged
        );
        // B resumes what B never engaged: A's stop holds
        assert_eq!(l.apply(&msg("b", StopAction::Release)), Applied::Kept);
        assert!(l.engaged());
        assert_eq!(
            l.apply(&msg("b", StopAction::Engage)),
            Applied::StillEngaged
        );
        assert_eq!(l.holders().len(), 2);
        assert_eq!(l.apply(&msg("a", StopAction::Release)), Applied::Kept);
        assert_eq!(l.holders(), &[operator_id("b")]);
        assert_eq!(l.apply(&msg("b", StopAction::Release)), Applied::Released);
        assert!(!l.engaged());
        assert_eq!(l.apply(&msg("b", StopAction::Release)), Applied::Idle);
    }

    #[test]
    fn release_all_is_explicit_and_lifts_every_engagement() {
        let mut l = StopLatch::default();
        for who in ["a", "b", "c"] {
            l.apply(&msg(who, StopAction::Engage));
        }
        assert_eq!(
            l.apply(&msg("d", StopAction::ReleaseAll)),
            Applied::Released
        );
        assert!(!l.engaged() && l.holders().is_empty());
    }

    #[test]
    fn a_full_table_makes_the_stop_sticky_never_lost() {
        let mut l = StopLatch::default();
        let names: [&str; MAX_OPERATORS + 1] = [
            "o0", "o1", "o2", "o3", "o4", "o5", "o6", "o7", "o8", "o9", "o10", "o11", "o12", "o13",
            "o14", "o15", "o16",
        ];
        for n in names {
            l.apply(&msg(n, StopAction::Engage));
        }
        assert!(l.sticky());
        for n in names {
            l.apply(&msg(n, StopAction::Release));
        }
        assert!(l.engaged(), "an unmatched engagement must not be lost");
        assert_eq!(
            l.apply(&msg("x", StopAction::ReleaseAll)),
            Applied::Released
        );
    }

    #[test]
    fn operator_ids_are_stable_and_distinct() {
        assert_eq!(operator_id("alice"), operator_id("alice"));
        assert_ne!(operator_id("alice"), operator_id("bob"));
        assert_ne!(operator_id(""), u32::MAX);
    }
}
