//! Recordings of runs: every sample of every bus service, and the
//! reasoner exchanges, into one MCAP file a foreign reader opens with the
//! JSON Schemas it carries ([`recorder`]), and the report a person reads
//! from one ([`inspect`]), and its samples typed for playing it back
//! ([`playback`]).
//!
//! The recorder is one more subscriber of the run (the service table's
//! `Observer` role): it never blocks a publisher or a control loop, and
//! it counts what it misses.

pub mod channels;
mod handoff;
pub mod inspect;
pub mod playback;
pub mod proto;
pub mod recorder;
pub mod report;
pub mod scene;
pub mod schema;
mod tap;
mod writer;

pub use inspect::{InspectError, Inspection, inspect};
pub use playback::{PlaybackError, Recorded, read_recorded};
pub use recorder::{EventTap, RecordError, RecordOptions, RecordStats, Recording};
