//! Receiver-side checks. Shared memory is written by another process, so
//! nothing read from it is trusted until `validate()` said yes.

use crate::header::{Header, SCHEMA_VERSION};
use thiserror::Error;

/// Why a received message was dropped. `Copy` and allocation-free so control
/// loops can count and log it without touching the heap.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum WireError {
    /// The sender speaks another schema version.
    #[error("schema version {got}, expected {expected}")]
    SchemaVersion {
        /// What the message said.
        got: u32,
        /// What this build speaks.
        expected: u32,
    },
    /// A float field is NaN or infinite.
    #[error("field `{0}` is not a finite number")]
    NotFinite(&'static str),
    /// An enum tag outside its range.
    #[error("field `{field}` has unknown tag {tag}")]
    UnknownTag {
        /// Which field.
        field: &'static str,
        /// The offending raw value.
        tag: u8,
    },
    /// An id outside the range this run knows.
    #[error("field `{field}` names unknown id {id}")]
    UnknownId {
        /// Which field.
        field: &'static str,
        /// The offending raw id.
        id: u32,
    },
    /// A bounded collection claims more elements than it can hold.
    #[error("field `{field}` holds {len} items, capacity {capacity}")]
    OverCapacity {
        /// Which field.
        field: &'static str,
        /// Claimed length.
        len: usize,
        /// Declared capacity.
        capacity: usize,
    },
    /// A value outside its physical range (speeds, extents).
    #[error("field `{0}` is out of range")]
    OutOfRange(&'static str),
}

impl WireError {
    /// Stable short label for counters and logs.
    pub const fn label(&self) -> &'static str {
        match self {
            WireError::SchemaVersion { .. } => "schema-version",
            WireError::NotFinite(_) => "not-finite",
            WireError::UnknownTag { .. } => "unknown-tag",
            WireError::UnknownId { .. } => "unknown-id",
            WireError::OverCapacity { .. } => "over-capacity",
            WireError::OutOfRange(_) => "out-of-range",
        }
    }
}

/// The id ranges of one run, learned from the task brief. `Limits::MAX`
/// checks only the static capacities.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Robots in the team.
    pub robots: u8,
    /// Objects in the house (ids are `0..objects`).
    pub objects: u16,
    /// Rooms in the floor plan.
    pub rooms: u8,
}

impl Limits {
    /// Only the compile-time capacities.
    pub const MAX: Limits = Limits {
        robots: crate::MAX_ROBOTS as u8,
        objects: crate::MAX_OBJECTS as u16,
        rooms: crate::MAX_ROOMS as u8,
    };
}

impl Default for Limits {
    fn default() -> Self {
        Limits::MAX
    }
}

/// Implemented by every wire message.
pub trait Validate {
    /// Checks everything a receiver relies on; `Ok` means the message may be used.
    fn validate(&self, limits: &Limits) -> Result<(), WireError>;
}

pub(crate) fn header(h: &Header) -> Result<(), WireError> {
    if h.schema_version != SCHEMA_VERSION {
        return Err(WireError::SchemaVersion {
            got: h.schema_version,
            expected: SCHEMA_VERSION,
        });
    }
    Ok(())
}

pub(crate) fn finite(field: &'static str, values: &[f32]) -> Result<(), WireError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(WireError::NotFinite(field))
    }
}

pub(crate) fn capacity(field: &'static str, len: usize, cap: usize) -> Result<(), WireError> {
    if len <= cap {
        Ok(())
    } else {
        Err(WireError::OverCapacity {
            field,
            len,
            capacity: cap,
        })
    }
}

pub(crate) fn object(
    field: &'static str,
    id: u16,
    limits: &Limits,
    none_ok: bool,
) -> Result<(), WireError> {
    if (none_ok && id == u16::MAX) || id < limits.objects {
        Ok(())
    } else {
        Err(WireError::UnknownId {
            field,
            id: id as u32,
        })
    }
}

pub(crate) fn room(
    field: &'static str,
    id: u8,
    limits: &Limits,
    none_ok: bool,
) -> Result<(), WireError> {
    if (none_ok && id == u8::MAX) || id < limits.rooms {
        Ok(())
    } else {
        Err(WireError::UnknownId {
            field,
            id: id as u32,
        })
    }
}

pub(crate) fn robot(field: &'static str, id: u8, limits: &Limits) -> Result<(), WireError> {
    if id < limits.robots {
        Ok(())
    } else {
        Err(WireError::UnknownId {
            field,
            id: id as u32,
        })
    }
}

pub(crate) fn tag(field: &'static str, tag: u8, count: u8) -> Result<(), WireError> {
    if tag < count {
        Ok(())
    } else {
        Err(WireError::UnknownTag { field, tag })
    }
}

pub(crate) fn class(field: &'static str, id: u16) -> Result<(), WireError> {
    if (id as usize) < crate::catalog::CLASSES.len() {
        Ok(())
    } else {
        Err(WireError::UnknownId {
            field,
            id: id as u32,
        })
    }
}
