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

/// Most robots in one run. 16 keeps `EpisodeStatus` at 112 bytes (one
/// `f32` per robot) and the per-robot services of a run under 100.
pub const MAX_ROBOTS: usize = 16;
/// Most rooms in one floor plan.
pub const MAX_ROOMS: usize = 12;
/// Object ids of one house are `0..MAX_OBJECTS`.
pub const MAX_OBJECTS: usize = 512;
/// Most objects one frame or report lists.
pub const MAX_SEEN: usize = 48;
/// Most objects a held carry-container holds.
pub const MAX_CARRIED: usize = 3;
/// Most door gaps in one plan.
pub const MAX_DOORS: usize = 24;
/// Most static furniture pieces and closed containers in one house.
pub const MAX_FURNITURE: usize = 96;
/// Most goal predicates in one task.
pub const MAX_GOALS: usize = 12;

/// Largest message on the bus; shared-memory segments are sized from it.
pub const MAX_MESSAGE_BYTES: usize = 8192;

const _: () = assert!(core::mem::size_of::<SensorFrame>() <= 2048);
const _: () = assert!(core::mem::size_of::<AgentReport>() <= 2048);
const _: () = assert!(core::mem::size_of::<MotorCommand>() <= 64);
const _: () = assert!(core::mem::size_of::<ActionCommand>() <= 64);
const _: () = assert!(core::mem::size_of::<EpisodeStatus>() <= 128);
const _: () = assert!(core::mem::size_of::<OperatorStop>() <= 128);
const _: () = assert!(core::mem::size_of::<TaskBrief>() <= MAX_MESSAGE_BYTES);
