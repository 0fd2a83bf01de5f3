//! The Action grammar: one canonical text form per action, printed by
//! `Display` and read back by a tolerant parser, so LLM text and wire
//! commands describe the same thing.
//!
//! ```text
//! [goexplore] <kitchen> (1)     go to room 1 and look around until covered
//! [gocheck] <fridge> (5)        go to container 5, open it, look inside
//! [gograb] <apple> (23)         go within reach of object 23 and grasp it
//! [goput] <dinnertable> (7)     go to location 7, put held targets on/in it
//! [putin] <wicker_basket> (9)   put the other hand's object into held container 9
//! [transport] <bed> (3)         go to goal location 3 and unload everything there
//! [wait]                        hold still for a while
//! replan                        placeholder: plan the rest here, when we know more
//! ```

use crate::catalog::{self, RoomKind};
use crate::ids::{ClassId, ObjectId, RoomId};
use crate::validate::WireError;
use crate::wire_enum;
use serde::{Deserialize, Serialize};

wire_enum!(
    /// Wire tag of an [`Action`].
    ActionKind {
        /// `[goexplore]`
        Explore = 0,
        /// `[gocheck]`
        Check = 1,
        /// `[gograb]`
        Grab = 2,
        /// `[goput]`
        Put = 3,
        /// `[putin]`
        PutIn = 4,
        /// `[transport]`
        Transport = 5,
        /// `[wait]`
        Wait = 6,
        /// `replan`
        Replan = 7,
    }
);

impl ActionKind {
    /// The verb as written inside brackets.
    pub const fn verb(self) -> &'static str {
        match self {
            ActionKind::Explore => "goexplore",
            ActionKind::Check => "gocheck",
            ActionKind::Grab => "gograb",
            ActionKind::Put => "goput",
            ActionKind::PutIn => "putin",
            ActionKind::Transport => "transport",
            ActionKind::Wait => "wait",
            ActionKind::Replan => "replan",
        }
    }
}

/// A high-level robot action. Targets carry their class (or room kind) so the
/// canonical text form can be printed without a lookup table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Action {
    /// Go to a room and look around until it is covered.
    Explore {
        /// Room id.
        room: RoomId,
        /// Its kind (its name in text).
        kind: RoomKind,
    },
    /// Go to a closed container, open it and look inside.
    Check {
        /// Container id.
        object: ObjectId,
        /// Its class.
        class: ClassId,
    },
    /// Go within reach of an object and grasp it.
    Grab {
        /// Object id.
        object: ObjectId,
        /// Its class.
        class: ClassId,
    },
    /// Go to a location and put the held targets on / in it.
    Put {
        /// Location id (furniture or container).
        object: ObjectId,
        /// Its class.
        class: ClassId,
    },
    /// Put the object in the other hand into this held carry-container.
    PutIn {
        /// The held container.
        object: ObjectId,
        /// Its class.
        class: ClassId,
    },
    /// Go to the goal location and unload everything held there.
    Transport {
        /// Goal location id.
        object: ObjectId,
        /// Its class.
        class: ClassId,
    },
    /// Hold still for a while (nothing useful to do now).
    Wait,
    /// Placeholder: plan this part when the robot knows more.
    Replan,
}

impl Action {
    /// The wire tag.
    pub const fn kind(&self) -> ActionKind {
        match self {
            Action::Explore { .. } => ActionKind::Explore,
            Action::Check { .. } => ActionKind::Check,
            Action::Grab { .. } => ActionKind::Grab,
            Action::Put { .. } => ActionKind::Put,
            Action::PutIn { .. } => ActionKind::PutIn,
            Action::Transport { .. } => ActionKind::Transport,
            Action::Wait => ActionKind::Wait,
            Action::Replan => ActionKind::Replan,
        }
    }

    /// The object this action is about, if any.
    pub const fn object(&self) -> Option<ObjectId> {
        match *self {
            Action::Check { object, .. }
            | Action::Grab { object, .. }
            | Action::Put { object, .. }
            | Action::PutIn { object, .. }
            | Action::Transport { object, .. } => Some(object),
            _ => None,
        }
    }

    /// The room this action is about, if any.
    pub const fn room(&self) -> Option<RoomId> {
        match *self {
            Action::Explore { room, .. } => Some(room),
            _ => None,
        }
    }

    /// `(kind, target, class)` as carried by `ActionCommand`.
    pub fn to_wire(&self) -> (ActionKind, u16, u16) {
        match *self {
            Action::Explore { room, kind } => (ActionKind::Explore, room.0 as u16, kind as u16),
            Action::Check { object, class }
            | Action::Grab { object, class }
            | Action::Put { object, class }
            | Action::PutIn { object, class }
            | Action::Transport { object, class } => (self.kind(), object.0, class.0),
            Action::Wait | Action::Replan => (self.kind(), u16::MAX, u16::MAX),
        }
    }

    /// Inverse of [`Action::to_wire`]; rejects ids and classes out of range.
    pub fn from_wire(kind: ActionKind, target: u16, class: u16) -> Result<Action, WireError> {
        let object = ObjectId(target);
        let cls = ClassId(class);
        let check_obj = || -> Result<(), WireError> {
            if target == u16::MAX {
                return Err(WireError::UnknownId {
                    field: "target",
                    id: target as u32,
                });
            }
            if catalog::class(cls).is_none() {
                return Err(WireError::UnknownId {
                    field: "class",
                    id: class as u32,
                });
            }
            Ok(())
        };
        Ok(match kind {
            ActionKind::Explore => {
                let room = u8::try_from(target).map_err(|_| WireError::UnknownId {
                    field: "target",
                    id: target as u32,
                })?;
                let kind = u8::try_from(class)
                    .ok()
                    .and_then(RoomKind::from_tag)
                    .ok_or(WireError::UnknownTag {
                        field: "class",
                        tag: class.min(255) as u8,
                    })?;
                Action::Explore {
                    room: RoomId(room),
                    kind,
                }
            }
            ActionKind::Check => {
                check_obj()?;
                Action::Check { object, class: cls }
            }
            ActionKind::Grab => {
                check_obj()?;
                Action::Grab { object, class: cls }
            }
            ActionKind::Put => {
                check_obj()?;
                Action::Put { object, class: cls }
            }
            ActionKind::PutIn => {
                check_obj()?;
                Action::PutIn { object, class: cls }
            }
            ActionKind::Transport => {
                check_obj()?;
                Action::Transport { object, class: cls }
            }
            ActionKind::Wait => Action::Wait,
            ActionKind::Replan => Action::Replan,
        })
    }
}

impl core::fmt::Display for Action {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Action::Explore { room, kind } => {
                write!(f, "[goexplore] <{}> ({})", kind.name(), room.0)
            }
            Action::Wait => f.write_str("[wait]"),
            Action::Replan => f.write_str("replan"),
            _ => {
                let (kind, target, class) = self.to_wire();
                write!(
                    f,
                    "[{}] <{}> ({})",
                    kind.verb(),
                    catalog::class_name(ClassId(class)),
                    target
                )
            }
        }
    }
}

#[cfg(feature = "std")]
mod parse;
#[cfg(feature = "std")]
pub use parse::{NameTable, ParseError, parse_action};

#[cfg(test)]
#[cfg(feature = "std")]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn names() -> NameTable {
        NameTable {
            rooms: vec![
                (RoomId(0), RoomKind::Livingroom),
                (RoomId(1), RoomKind::Kitchen),
                (RoomId(2), RoomKind::Livingroom),
            ],
            objects: vec![
                (ObjectId(5), catalog::class_id("fridge").unwrap()),
                (ObjectId(7), catalog::class_id("dinnertable").unwrap()),
                (ObjectId(9), catalog::class_id("wicker_basket").unwrap()),
                (ObjectId(23), catalog::class_id("apple").unwrap()),
                (ObjectId(24), catalog::class_id("apple").unwrap()),
                (ObjectId(30), catalog::class_id("loaf_bread").unwrap()),
            ],
        }
    }

    #[test]
    fn canonical_forms() {
        let n = names();
        let cases = [
            ("[goexplore] <kitchen> (1)", "[goexplore] <kitchen> (1)"),
            ("[gocheck] <fridge> (5)", "[gocheck] <fridge> (5)"),
            ("[gograb] <apple> (23)", "[gograb] <apple> (23)"),
            ("[goput] <dinnertable> (7)", "[goput] <dinnertable> (7)"),
            ("[putin] <wicker_basket> (9)", "[putin] <wicker_basket> (9)"),
            (
                "[transport] <dinnertable> (7)",
                "[transport] <dinnertable> (7)",
            ),
            ("[wait]", "[wait]"),
            ("replan", "replan"),
        ];
        for (input, want) in cases {
            let a = parse_action(input, &n).unwrap_or_else(|e| panic!("{input}: {e}"));
            assert_eq!(a.to_string(), want);
        }
    }

    #[test]
    fn tolerant_forms() {
        let n = names();
        let grab23 = "[gograb] <apple> (23)";
        for input in [
            "[GoGrab] <Apple> (23)",
            "  [gograb]<apple>(23) ",
            "gograb <apple> (23)",
            "go grab apple 23",
            "gograb apple_23",
            "[gograb] apple (23)",
            "\"[gograb] <apple> (23)\",",
            "[go_grab] <apple> #23",
            "[gograb] <apple> (23)",
            "[gograb] (23)",
        ] {
            let a = parse_action(input, &n).unwrap_or_else(|e| panic!("{input}: {e}"));
            assert_eq!(a.to_string(), grab23, "{input}");
        }
        assert_eq!(
            parse_action("[goexplore] <kitchen>", &n)
                .unwrap()
                .to_string(),
            "[goexplore] <kitchen> (1)"
        );
        assert_eq!(
            parse_action("[gograb] <loaf bread>", &n)
                .unwrap()
                .to_string(),
            "[gograb] <loaf_bread> (30)"
        );
        assert_eq!(parse_action("REPLAN", &n).unwrap(), Action::Replan);
    }

    #[test]
    fn typed_rejections() {
        let n = names();
        assert!(matches!(parse_action("", &n), Err(ParseError::Empty)));
        assert!(matches!(
            parse_action("[fly] <apple> (23)", &n),
            Err(ParseError::UnknownVerb(_))
        ));
        assert!(matches!(
            parse_action("[gograb]", &n),
            Err(ParseError::MissingTarget(_))
        ));
        assert!(matches!(
            parse_action("[gograb] <apple>", &n),
            Err(ParseError::Ambiguous { .. })
        ));
        assert!(matches!(
            parse_action("[goexplore] <livingroom>", &n),
            Err(ParseError::Ambiguous { .. })
        ));
        assert!(matches!(
            parse_action("[gograb] <apple> (99)", &n),
            Err(ParseError::UnknownId(99))
        ));
        assert!(matches!(
            parse_action("[gograb] <banana> (23)", &n),
            Err(ParseError::NameMismatch { .. })
        ));
        assert!(matches!(
            parse_action("[gograb] <unicorn>", &n),
            Err(ParseError::UnknownName(_))
        ));
        assert!(matches!(
            parse_action("[gograb] <apple> (70000)", &n),
            Err(ParseError::BadId(_))
        ));
        assert!(matches!(
            parse_action("[gograb] <apple> (23) and then", &n),
            Err(ParseError::Trailing(_))
        ));
        assert!(matches!(
            parse_action("[goexplore] <kitchen> (5)", &n),
            Err(ParseError::UnknownId(5))
        ));
    }

    #[test]
    fn wire_round_trip() {
        let n = names();
        for text in [
            "[goexplore] <kitchen> (1)",
            "[putin] <wicker_basket> (9)",
            "replan",
            "[wait]",
        ] {
            let a = parse_action(text, &n).unwrap();
            let (k, t, c) = a.to_wire();
            assert_eq!(Action::from_wire(k, t, c).unwrap(), a);
        }
        assert!(Action::from_wire(ActionKind::Grab, 3, 9999).is_err());
        assert!(Action::from_wire(ActionKind::Explore, 300, 0).is_err());
        assert!(Action::from_wire(ActionKind::Explore, 1, 77).is_err());
    }

    fn arb_action() -> impl Strategy<Value = Action> {
        let class = 0..catalog::CLASSES.len() as u16;
        prop_oneof![
            (0u8..12, 0usize..RoomKind::ALL.len()).prop_map(|(r, k)| Action::Explore {
                room: RoomId(r),
                kind: RoomKind::ALL[k]
            }),
            (0u16..400, class.clone(), 0usize..5).prop_map(|(o, c, v)| {
                let (object, class) = (ObjectId(o), ClassId(c));
                match v {
                    0 => Action::Check { object, class },
                    1 => Action::Grab { object, class },
                    2 => Action::Put { object, class },
                    3 => Action::PutIn { object, class },
                    _ => Action::Transport { object, class },
                }
            }),
            Just(Action::Wait),
            Just(Action::Replan),
        ]
    }

    fn table_for(a: &Action) -> NameTable {
        let mut t = NameTable::default();
        match *a {
            Action::Explore { room, kind } => t.rooms.push((room, kind)),
            _ => {
                let (_, o, c) = a.to_wire();
                if o != u16::MAX {
                    t.objects.push((ObjectId(o), ClassId(c)));
                }
            }
        }
        t
    }

    proptest! {
        #[test]
        fn print_parse_round_trip(a in arb_action()) {
            let text = a.to_string();
            prop_assert_eq!(parse_action(&text, &table_for(&a)), Ok(a));
            let upper = text.to_uppercase();
            prop_assert_eq!(parse_action(&upper, &table_for(&a)), Ok(a));
        }

        #[test]
        fn parser_never_panics(s in "\\PC{0,60}") {
            let _ = parse_action(&s, &names());
        }

        #[test]
        fn parser_never_panics_on_near_misses(
            verb in "\\[?(go)?[ _]?(grab|explore|check|put|putin|transport|wait|replan)?\\]?",
            name in "<?[a-z_ ]{0,12}>?",
            id in "[(#]?[0-9]{0,7}\\)?",
            tail in "[ a-z)]{0,4}",
        ) {
            let _ = parse_action(&format!("{verb} {name} {id}{tail}"), &names());
        }
    }
}
