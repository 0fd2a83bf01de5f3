//! The wire's hard limits: team size, rooms, objects, list lengths and the
//! largest message. Fixed per build so every participant (and firmware
//! without std) sizes its buffers the same; `Limits` narrows them per task.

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
