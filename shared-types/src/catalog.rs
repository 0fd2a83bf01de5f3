//! The closed vocabulary of object classes and room kinds. Every process
//! shares it, so a class id on the wire means the same thing everywhere and
//! names in LLM text can be resolved without another message.

use crate::ids::ClassId;
use serde::{Deserialize, Serialize};

/// What a class can do; a class may have several roles (an apple is food and
/// a household target, a plate carries things and is a household target).
pub mod role {
    /// A food target of the transport suite.
    pub const FOOD: u8 = 1 << 0;
    /// A "stuff" target of the transport suite.
    pub const STUFF: u8 = 1 << 1;
    /// A target of the household suite.
    pub const HOUSEHOLD: u8 = 1 << 2;
    /// A container a robot can pick up and carry (holds up to three more).
    pub const CARRY: u8 = 1 << 3;
    /// A static container with a door that must be opened (fridge, cabinet).
    pub const CLOSED: u8 = 1 << 4;
    /// Static furniture with a surface (tables, bed, sofa).
    pub const FURNITURE: u8 = 1 << 5;
}

/// One entry of the class table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassInfo {
    /// Canonical lower-case name, as it appears in actions (`<apple>`).
    pub name: &'static str,
    /// Bit set of [`role`] flags.
    pub roles: u8,
    /// Half extents in metres (x, y, z) of the body the simulator builds.
    pub half_extents: [f32; 3],
}

impl ClassInfo {
    /// Whether the class has every role in `mask`.
    pub const fn has(&self, mask: u8) -> bool {
        self.roles & mask == mask
    }
}

const fn c(name: &'static str, roles: u8, half_extents: [f32; 3]) -> ClassInfo {
    ClassInfo {
        name,
        roles,
        half_extents,
    }
}

use role::*;

/// The class table; a [`ClassId`] is an index into it. Append only: ids are
/// part of the wire contract.
pub const CLASSES: &[ClassInfo] = &[
    // transport food
    c("bread", FOOD, [0.08, 0.06, 0.05]),
    c("burger", FOOD, [0.06, 0.06, 0.04]),
    c("loaf_bread", FOOD, [0.12, 0.06, 0.06]),
    c("apple", FOOD | HOUSEHOLD, [0.04, 0.04, 0.04]),
    c("banana", FOOD, [0.09, 0.03, 0.03]),
    c("orange", FOOD, [0.04, 0.04, 0.04]),
    // transport stuff
    c("calculator", STUFF, [0.08, 0.05, 0.01]),
    c("mouse", STUFF, [0.05, 0.03, 0.02]),
    c("pen", STUFF, [0.07, 0.01, 0.01]),
    c("lighter", STUFF, [0.02, 0.01, 0.04]),
    c("purse", STUFF, [0.09, 0.03, 0.06]),
    c("iphone", STUFF, [0.07, 0.04, 0.01]),
    // carry containers
    c("bowl", CARRY, [0.1, 0.1, 0.05]),
    c("plate", CARRY | HOUSEHOLD, [0.12, 0.12, 0.02]),
    c("tea_tray", CARRY, [0.2, 0.15, 0.02]),
    c("plastic_basket", CARRY, [0.18, 0.14, 0.1]),
    c("wicker_basket", CARRY, [0.18, 0.14, 0.1]),
    c("wood_basket", CARRY, [0.18, 0.14, 0.1]),
    // household targets
    c("cupcake", HOUSEHOLD, [0.04, 0.04, 0.04]),
    c("pudding", HOUSEHOLD, [0.05, 0.05, 0.04]),
    c("juice", HOUSEHOLD, [0.04, 0.04, 0.1]),
    c("wine", HOUSEHOLD, [0.04, 0.04, 0.15]),
    c("cutleryfork", HOUSEHOLD, [0.09, 0.01, 0.01]),
    c("coffeepot", HOUSEHOLD, [0.08, 0.08, 0.1]),
    c("pancake", HOUSEHOLD, [0.08, 0.08, 0.01]),
    c("poundcake", HOUSEHOLD, [0.1, 0.05, 0.05]),
    // closed containers (static, with a door)
    c("fridge", CLOSED, [0.4, 0.35, 0.9]),
    c("kitchencabinet", CLOSED, [0.5, 0.3, 0.45]),
    c("bathroomcabinet", CLOSED, [0.35, 0.2, 0.4]),
    c("cabinet", CLOSED, [0.45, 0.25, 0.5]),
    c("stove", CLOSED, [0.35, 0.3, 0.45]),
    c("dishwasher", CLOSED, [0.3, 0.3, 0.42]),
    c("microwave", CLOSED, [0.25, 0.2, 0.15]),
    // furniture with a surface
    c("bed", FURNITURE, [1.0, 0.8, 0.3]),
    c("coffeetable", FURNITURE, [0.6, 0.4, 0.22]),
    c("dinnertable", FURNITURE, [0.9, 0.5, 0.38]),
    c("sofa", FURNITURE, [1.0, 0.45, 0.22]),
    c("desk", FURNITURE, [0.7, 0.4, 0.38]),
    c("kitchencounter", FURNITURE, [0.9, 0.3, 0.45]),
    c("tvstand", FURNITURE, [0.7, 0.25, 0.25]),
    c("bookshelf", FURNITURE, [0.5, 0.2, 0.5]),
];

/// The class with this id, or `None` for an out-of-range id.
pub fn class(id: ClassId) -> Option<&'static ClassInfo> {
    CLASSES.get(id.index())
}

/// The class id for a canonical name (case-insensitive, `-`/space as `_`).
#[cfg(feature = "std")]
pub fn class_id(name: &str) -> Option<ClassId> {
    let norm = normalize_name(name);
    CLASSES
        .iter()
        .position(|c| c.name == norm || c.name.replace('_', "") == norm.replace('_', ""))
        .map(|i| ClassId(i as u16))
}

/// Display name of a class id; `"unknown"` for ids outside the table.
pub fn class_name(id: ClassId) -> &'static str {
    class(id).map_or("unknown", |c| c.name)
}

/// Lower-cases a name and folds spaces and dashes into underscores.
#[cfg(feature = "std")]
pub fn normalize_name(name: &str) -> String {
    name.trim()
        .chars()
        .map(|ch| match ch {
            ' ' | '-' => '_',
            other => other.to_ascii_lowercase(),
        })
        .collect()
}

/// Kinds of room. The numeric value is the wire tag. In a task file a kind
/// is read case-insensitively (`kitchen`, `Kitchen`, `living room`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[repr(u8)]
pub enum RoomKind {
    /// A living room (sofa, coffee table, cabinets).
    Livingroom = 0,
    /// A bedroom (bed, cabinet).
    Bedroom = 1,
    /// An office (desk, bookshelf).
    Office = 2,
    /// A kitchen (fridge, counters, stove, dishwasher).
    Kitchen = 3,
    /// A bathroom (bathroom cabinet).
    Bathroom = 4,
    /// A dining room (dinner table).
    Diningroom = 5,
}

impl RoomKind {
    /// Every kind, in tag order.
    pub const ALL: [RoomKind; 6] = [
        RoomKind::Livingroom,
        RoomKind::Bedroom,
        RoomKind::Office,
        RoomKind::Kitchen,
        RoomKind::Bathroom,
        RoomKind::Diningroom,
    ];

    /// Lower-case name used in actions (`<kitchen>`).
    pub const fn name(self) -> &'static str {
        match self {
            RoomKind::Livingroom => "livingroom",
            RoomKind::Bedroom => "bedroom",
            RoomKind::Office => "office",
            RoomKind::Kitchen => "kitchen",
            RoomKind::Bathroom => "bathroom",
            RoomKind::Diningroom => "diningroom",
        }
    }

    /// Decodes a wire tag.
    pub fn from_tag(tag: u8) -> Option<RoomKind> {
        RoomKind::ALL.get(tag as usize).copied()
    }

    /// Parses a room name (case-insensitive, `living room` and `living_room` accepted).
    pub fn from_name(name: &str) -> Option<RoomKind> {
        // Allocation-free form of `normalize_name(name).replace('_', "")`.
        let folded = || {
            name.trim()
                .chars()
                .filter(|c| !matches!(c, ' ' | '-' | '_'))
                .map(|c| c.to_ascii_lowercase())
        };
        RoomKind::ALL
            .into_iter()
            .find(|k| folded().eq(k.name().chars()))
    }
}

impl<'de> Deserialize<'de> for RoomKind {
    /// Human-readable formats (task files) take any spelling
    /// [`RoomKind::from_name`] takes; binary formats the variant as derived.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(rename = "RoomKind")]
        enum Derived {
            Livingroom,
            Bedroom,
            Office,
            Kitchen,
            Bathroom,
            Diningroom,
        }
        #[cfg(feature = "std")]
        if d.is_human_readable() {
            let name = <std::borrow::Cow<'de, str>>::deserialize(d)?;
            return RoomKind::from_name(&name).ok_or_else(|| {
                serde::de::Error::custom(format!(
                    "unknown room kind `{name}` (one of livingroom, bedroom, office, kitchen, bathroom, diningroom)"
                ))
            });
        }
        Ok(match Derived::deserialize(d)? {
            Derived::Livingroom => RoomKind::Livingroom,
            Derived::Bedroom => RoomKind::Bedroom,
            Derived::Office => RoomKind::Office,
            Derived::Kitchen => RoomKind::Kitchen,
            Derived::Bathroom => RoomKind::Bathroom,
            Derived::Diningroom => RoomKind::Diningroom,
        })
    }
}

impl core::fmt::Display for RoomKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
#[cfg(feature = "std")]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_resolve() {
        for (i, c) in CLASSES.iter().enumerate() {
            assert_eq!(class_id(c.name), Some(ClassId(i as u16)), "{}", c.name);
        }
        assert_eq!(class_id("Loaf Bread"), Some(ClassId(2)));
        assert_eq!(class_id("teatray"), class_id("tea_tray"));
        assert_eq!(class_id("spaceship"), None);
    }

    #[test]
    fn room_kinds_round_trip() {
        for k in RoomKind::ALL {
            assert_eq!(RoomKind::from_tag(k as u8), Some(k));
            assert_eq!(RoomKind::from_name(k.name()), Some(k));
        }
        assert_eq!(
            RoomKind::from_name("Living Room"),
            Some(RoomKind::Livingroom)
        );
        assert_eq!(RoomKind::from_tag(6), None);
    }

    #[test]
    fn room_kinds_read_case_insensitively_from_json() {
        for text in ["\"kitchen\"", "\"Kitchen\"", "\"KITCHEN\""] {
            let k: RoomKind = serde_json::from_str(text).unwrap();
            assert_eq!(k, RoomKind::Kitchen, "{text}");
        }
        let k: RoomKind = serde_json::from_str("\"living room\"").unwrap();
        assert_eq!(k, RoomKind::Livingroom);
        let e = serde_json::from_str::<RoomKind>("\"garage\"").unwrap_err();
        assert!(e.to_string().contains("garage"), "{e}");
        // written as before, so committed suite files stay byte-equal
        assert_eq!(
            serde_json::to_string(&RoomKind::Kitchen).unwrap(),
            "\"Kitchen\""
        );
    }
}
