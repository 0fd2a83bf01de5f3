//! Everything that crosses a process boundary in ELHPlan-rs, defined once:
//! ids, the fixed-size wire messages, the Action grammar, Action Chains,
//! task specs, and the typed iceoryx2 bus that carries them.
//!
//! Dependency rule: every other crate depends on this one; this one depends
//! on none of them. That is what lets a hardware bridge replace `sim`.
//!
//! Without the default `std` feature the crate is `#![no_std]` and uses no
//! heap: the wire core (messages, ids, catalog, validation, header, postcard
//! codec into fixed buffers) is what a robot's firmware links. The bus,
//! files, signals, task specs, the Action parser and chains need `std`.

#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs, unreachable_pub)]

/// The messages' bounded vector and its `Vector` trait (`push`, `len`, ..):
/// iceoryx2's `StaticVec` with `std`, [`bounded::BoundedVec`] (same layout,
/// same bytes) without it. Write `use shared_types::vec::Vector;` to build
/// messages in code that compiles either way (firmware).
pub mod vec {
    #[cfg(not(feature = "std"))]
    pub use crate::bounded::{BoundedVec as StaticVec, Vector};
    #[cfg(feature = "std")]
    pub use iceoryx2_bb_container::vector::{StaticVec, Vector};
}

pub mod action;
pub mod bounded;
#[cfg(feature = "std")]
pub mod bus;
pub mod catalog;
#[cfg(feature = "std")]
pub mod chain;
pub mod clock;
pub mod codec;
pub mod deadman;
pub mod estop;
#[cfg(feature = "std")]
pub mod hal;
pub mod header;
pub mod ids;
pub mod link;
#[cfg(feature = "logging")]
pub mod logging;
pub mod messages;
#[cfg(feature = "std")]
pub mod outfile;
#[cfg(feature = "std")]
pub mod percentiles;
pub mod physical;
#[cfg(feature = "std")]
pub mod rt;
#[cfg(feature = "std")]
pub mod task;
pub mod validate;

pub use action::{Action, ActionKind};
#[cfg(feature = "std")]
pub use action::{NameTable, ParseError, parse_action};
#[cfg(feature = "std")]
pub use chain::{ActionChain, SubGoal};
pub use clock::ClockMode;
#[cfg(feature = "std")]
pub use header::monotonic_ns;
pub use header::{Header, SCHEMA_VERSION};
pub use ids::{ClassId, ObjectId, RobotId, RoomId};
pub use messages::*;
pub use validate::{Limits, Validate, WireError};

/// The wire's hard limits (`MAX_*`), in one place; re-exported at the root.
pub mod limits;
pub use limits::*;

const _: () = assert!(core::mem::size_of::<SensorFrame>() <= 2048);
const _: () = assert!(core::mem::size_of::<AgentReport>() <= 2048);
const _: () = assert!(core::mem::size_of::<MotorCommand>() <= 64);
const _: () = assert!(core::mem::size_of::<ActionCommand>() <= 64);
const _: () = assert!(core::mem::size_of::<EpisodeStatus>() <= 128);
const _: () = assert!(core::mem::size_of::<OperatorStop>() <= 128);
const _: () = assert!(core::mem::size_of::<TaskBrief>() <= MAX_MESSAGE_BYTES);
