//! Identifier newtypes. On the wire they are plain integers with a `NONE`
//! sentinel, so messages stay `#[repr(C)]` and every value can be validated.

use serde::{Deserialize, Serialize};

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident, $repr:ty) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default)]
        #[serde(transparent)]
        pub struct $name(pub $repr);

        impl $name {
            /// Sentinel for "no such thing" on the wire.
            pub const NONE: $name = $name(<$repr>::MAX);

            /// Whether this is the `NONE` sentinel.
            pub const fn is_none(self) -> bool {
                self.0 == <$repr>::MAX
            }

            /// `None` for the sentinel, the id otherwise.
            pub const fn get(self) -> Option<$name> {
                if self.is_none() { None } else { Some(self) }
            }

            /// The raw index, for tables indexed by id.
            pub const fn index(self) -> usize {
                self.0 as usize
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "{}", self.0)
            }
        }
    };
}

id_type!(
    /// A robot of the team, `0..robots`.
    RobotId, u8
);
id_type!(
    /// Any physical thing in the house (furniture, container, target), unique per episode.
    ObjectId, u16
);
id_type!(
    /// A room of the floor plan, `0..rooms`.
    RoomId, u8
);
id_type!(
    /// Index into [`crate::catalog::CLASSES`].
    ClassId, u16
);
