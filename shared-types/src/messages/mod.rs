//! Fixed-size wire messages, split by direction (as dora does): each file
//! holds what one side sends to the other. All are `#[repr(C)]`,
//! `ZeroCopySend`, versioned by type name, and checked by [`Validate`].
//!
//! Enums travel as raw `u8` tags with typed accessors, because an invalid
//! discriminant written by another process would be undefined behaviour in a
//! Rust enum; the accessor returns a [`WireError`] instead.

pub mod agent_to_coordinator;
pub mod agent_to_sim;
pub mod coordinator_to_agent;
pub mod operator_to_all;
pub mod sim_to_agent;
pub mod sim_to_all;

use crate::validate::{self, Limits, Validate, WireError};
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

pub use agent_to_coordinator::*;
pub use agent_to_sim::*;
pub use coordinator_to_agent::*;
pub use operator_to_all::*;
pub use sim_to_agent::*;
pub use sim_to_all::*;

/// Declares a `u8`-tagged enum with `from_tag`, `COUNT` and `ALL`.
#[macro_export]
macro_rules! wire_enum {
    ($(#[$doc:meta])* $name:ident { $($(#[$vdoc:meta])* $variant:ident = $tag:literal),+ $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
        #[repr(u8)]
        pub enum $name { $($(#[$vdoc])* $variant = $tag),+ }

        impl $name {
            /// Every variant in tag order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];
            /// Number of variants; valid tags are `0..COUNT`.
            pub const COUNT: u8 = $name::ALL.len() as u8;

            /// Decodes a wire tag.
            pub fn from_tag(tag: u8) -> Option<$name> {
                $name::ALL.get(tag as usize).copied()
            }

            /// The wire tag.
            pub const fn tag(self) -> u8 {
                self as u8
            }
        }
    };
}

/// A planar pose on the floor plan (z up, metres, yaw in radians).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct Pose {
    /// East, metres.
    pub x: f32,
    /// North, metres.
    pub y: f32,
    /// Up, metres.
    pub z: f32,
    /// Heading, radians, counter-clockwise from +x.
    pub yaw: f32,
}

impl Pose {
    /// Rejects NaN and infinities.
    pub fn check(&self, field: &'static str) -> Result<(), WireError> {
        validate::finite(field, &[self.x, self.y, self.z, self.yaw])
    }

    /// Planar distance to a point.
    pub fn dist_xy(&self, x: f32, y: f32) -> f32 {
        let d2 = (self.x - x) * (self.x - x) + (self.y - y) * (self.y - y);
        #[cfg(feature = "std")]
        return d2.sqrt();
        #[cfg(not(feature = "std"))]
        return libm::sqrtf(d2);
    }
}

/// Flags of a [`SeenObject`].
pub mod seen_flags {
    /// The object is a container and is open.
    pub const OPEN: u8 = 1 << 0;
    /// Another robot holds the object.
    pub const HELD_BY_OTHER: u8 = 1 << 1;
    /// The object stands on / in a goal location satisfying a goal.
    pub const AT_GOAL: u8 = 1 << 2;
}

/// One thing a robot's sensors saw: what, where, in/on what.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct SeenObject {
    /// Which object.
    pub id: u16,
    /// Its class (index into the catalogue).
    pub class: u16,
    /// Room it is in, or `u8::MAX` if held.
    pub room: u8,
    /// [`seen_flags`] bits.
    pub flags: u8,
    /// Container it lies inside, or `u16::MAX`.
    pub inside: u16,
    /// Furniture it lies on, or `u16::MAX`.
    pub on: u16,
    /// Padding, zero.
    pub _pad: u16,
    /// Position, metres.
    pub x: f32,
    /// Position, metres.
    pub y: f32,
    /// Position, metres.
    pub z: f32,
}

impl Default for SeenObject {
    fn default() -> Self {
        SeenObject {
            id: u16::MAX,
            class: 0,
            room: u8::MAX,
            flags: 0,
            inside: u16::MAX,
            on: u16::MAX,
            _pad: 0,
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }
    }
}

impl Validate for SeenObject {
    fn validate(&self, limits: &Limits) -> Result<(), WireError> {
        validate::object("seen.id", self.id, limits, false)?;
        validate::class("seen.class", self.class)?;
        validate::room("seen.room", self.room, limits, true)?;
        validate::object("seen.inside", self.inside, limits, true)?;
        validate::object("seen.on", self.on, limits, true)?;
        validate::finite("seen.position", &[self.x, self.y, self.z])
    }
}

/// Checks the declared length of a bounded vector before any element is
/// touched, then validates each element.
pub(crate) fn check_items<T: Validate>(
    field: &'static str,
    items: &crate::vec::StaticVec<T, { crate::MAX_SEEN }>,
    limits: &Limits,
) -> Result<(), WireError> {
    use crate::vec::Vector;
    validate::capacity(field, items.len(), crate::MAX_SEEN)?;
    items.iter().try_for_each(|s| s.validate(limits))
}

#[cfg(test)]
mod tests;
