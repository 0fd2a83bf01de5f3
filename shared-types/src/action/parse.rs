//! The tolerant parser from LLM text to [`Action`] (needs the heap, so `std`).

use super::{Action, ActionKind};
use crate::catalog::{self, RoomKind};
use crate::ids::{ClassId, ObjectId, RoomId};
use thiserror::Error;

/// Why a piece of text is not an action of the current action space.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum ParseError {
    /// Nothing to parse.
    #[error("empty action")]
    Empty,
    /// The verb is not one of the grammar's.
    #[error(
        "unknown verb `{0}` (expected goexplore, gocheck, gograb, goput, putin, transport, wait or replan)"
    )]
    UnknownVerb(String),
    /// The verb needs a target and none was written.
    #[error("`{0}` needs a target like <name> (id)")]
    MissingTarget(String),
    /// The id is not a number that fits.
    #[error("bad id `{0}`")]
    BadId(String),
    /// No known room or object has this name.
    #[error("unknown name `{0}`")]
    UnknownName(String),
    /// Several known things have this name and no id was given.
    #[error("`{name}` is ambiguous: ids {candidates:?}; write the id")]
    Ambiguous {
        /// The name written.
        name: String,
        /// Matching ids.
        candidates: Vec<u16>,
    },
    /// The id exists, but it is something else than the name says.
    #[error("id {id} is a {actual}, not a {written}")]
    NameMismatch {
        /// The id written.
        id: u16,
        /// What the text called it.
        written: String,
        /// What it is.
        actual: String,
    },
    /// No known room or object has this id.
    #[error("unknown id {0}")]
    UnknownId(u16),
    /// Text after the action that does not belong to it.
    #[error("unexpected text `{0}`")]
    Trailing(String),
}

/// The names a parser may resolve: rooms of the plan and objects known so far.
/// Built by the coordinator from its state estimate.
#[derive(Clone, Debug, Default)]
pub struct NameTable {
    /// `(id, kind)` of every room.
    pub rooms: Vec<(RoomId, RoomKind)>,
    /// `(id, class)` of every known object.
    pub objects: Vec<(ObjectId, ClassId)>,
}

impl NameTable {
    fn room(&self, name: &str, id: Option<u16>) -> Result<Action, ParseError> {
        let kind = RoomKind::from_name(name);
        match id {
            Some(id) => {
                let (rid, actual) = self
                    .rooms
                    .iter()
                    .copied()
                    .find(|(r, _)| r.0 as u16 == id)
                    .ok_or(ParseError::UnknownId(id))?;
                if !name.is_empty() && kind != Some(actual) {
                    return Err(ParseError::NameMismatch {
                        id,
                        written: name.to_string(),
                        actual: actual.name().to_string(),
                    });
                }
                Ok(Action::Explore {
                    room: rid,
                    kind: actual,
                })
            }
            None => {
                let kind = kind.ok_or_else(|| ParseError::UnknownName(name.to_string()))?;
                let hits: Vec<_> = self.rooms.iter().filter(|(_, k)| *k == kind).collect();
                match hits.as_slice() {
                    [] => Err(ParseError::UnknownName(name.to_string())),
                    [(room, kind)] => Ok(Action::Explore {
                        room: *room,
                        kind: *kind,
                    }),
                    many => Err(ParseError::Ambiguous {
                        name: name.to_string(),
                        candidates: many.iter().map(|(r, _)| r.0 as u16).collect(),
                    }),
                }
            }
        }
    }

    fn object(&self, name: &str, id: Option<u16>) -> Result<(ObjectId, ClassId), ParseError> {
        let class = catalog::class_id(name);
        match id {
            Some(id) => {
                let (oid, actual) = self
                    .objects
                    .iter()
                    .copied()
                    .find(|(o, _)| o.0 == id)
                    .ok_or(ParseError::UnknownId(id))?;
                if !name.is_empty() && class != Some(actual) {
                    return Err(ParseError::NameMismatch {
                        id,
                        written: name.to_string(),
                        actual: catalog::class_name(actual).to_string(),
                    });
                }
                Ok((oid, actual))
            }
            None => {
                let class = class.ok_or_else(|| ParseError::UnknownName(name.to_string()))?;
                let hits: Vec<_> = self.objects.iter().filter(|(_, c)| *c == class).collect();
                match hits.as_slice() {
                    [] => Err(ParseError::UnknownName(name.to_string())),
                    [(o, c)] => Ok((*o, *c)),
                    many => Err(ParseError::Ambiguous {
                        name: name.to_string(),
                        candidates: many.iter().map(|(o, _)| o.0).collect(),
                    }),
                }
            }
        }
    }
}

/// Splits text into `(verb, name, id)`; tolerant of case, spacing, missing
/// brackets, `go grab` / `go_grab`, and `name_23` / `name 23` / `name(23)`.
fn split(text: &str) -> Result<(String, String, Option<u16>), ParseError> {
    let t = text
        .trim()
        .trim_matches(|c| c == '"' || c == '\'' || c == ',' || c == '.');
    if t.is_empty() {
        return Err(ParseError::Empty);
    }
    let lower = t.to_ascii_lowercase();
    // Verb: bracketed, or the first word (joined with the next one after "go").
    let (verb, rest) = if let Some(stripped) = lower.strip_prefix('[') {
        match stripped.find(']') {
            Some(end) => (stripped[..end].to_string(), stripped[end + 1..].to_string()),
            None => return Err(ParseError::UnknownVerb(lower.clone())),
        }
    } else {
        let mut words = lower.splitn(2, char::is_whitespace);
        let first = words.next().unwrap_or_default().to_string();
        let rest = words.next().unwrap_or_default().to_string();
        if first == "go" {
            let mut w2 = rest
                .trim_start()
                .splitn(2, |c: char| c.is_whitespace() || c == '<');
            let second = w2.next().unwrap_or_default().to_string();
            let rest2 = rest.trim_start()[second.len()..].to_string();
            (format!("go{second}"), rest2)
        } else {
            match first.find('<') {
                Some(i) => (first[..i].to_string(), lower[i..].to_string()),
                None => (first, rest),
            }
        }
    };
    let verb: String = verb.chars().filter(|c| c.is_ascii_alphanumeric()).collect();
    let rest = rest.trim();
    // Name: inside <>, or leading word characters.
    let (name, after) = if let Some(stripped) = rest.strip_prefix('<') {
        match stripped.find('>') {
            Some(end) => (
                stripped[..end].trim().to_string(),
                stripped[end + 1..].trim().to_string(),
            ),
            None => (stripped.trim().to_string(), String::new()),
        }
    } else {
        let end = rest.find(['(', '#']).unwrap_or(rest.len());
        let head = rest[..end].trim();
        // A trailing bare number is the id: "apple 23", "apple_23".
        let (n, id_text) = match head.rfind([' ', '_']) {
            Some(i) if head[i + 1..].chars().all(|c| c.is_ascii_digit()) && i + 1 < head.len() => {
                (head[..i].trim().to_string(), head[i + 1..].to_string())
            }
            _ => (head.to_string(), String::new()),
        };
        let after = if id_text.is_empty() {
            rest[end..].trim().to_string()
        } else {
            format!("({id_text}) {}", &rest[end..])
        };
        (n, after)
    };
    // Id: inside (), after '#', or a bare number.
    let after = after.trim();
    let (id, trailing) = if after.is_empty() {
        (None, "")
    } else {
        let body = after.trim_start_matches(['(', '#']);
        let digits_end = body
            .find(|c: char| !c.is_ascii_digit())
            .unwrap_or(body.len());
        if digits_end == 0 {
            return Err(ParseError::BadId(after.to_string()));
        }
        let id: u16 = body[..digits_end]
            .parse()
            .map_err(|_| ParseError::BadId(body[..digits_end].to_string()))?;
        let tail = body[digits_end..]
            .trim_start()
            .trim_start_matches(')')
            .trim();
        (Some(id), tail)
    };
    if !trailing.is_empty() {
        return Err(ParseError::Trailing(trailing.to_string()));
    }
    Ok((verb, catalog::normalize_name(&name), id))
}

/// Parses one action against the names known now. This is how LLM text is
/// matched to the dynamic action space: anything it cannot pin to exactly one
/// room or object is rejected with a reason that can be quoted back.
pub fn parse_action(text: &str, names: &NameTable) -> Result<Action, ParseError> {
    let (verb, name, id) = split(text)?;
    let kind = match verb.as_str() {
        "goexplore" | "explore" => ActionKind::Explore,
        "gocheck" | "check" | "open" | "goopen" => ActionKind::Check,
        "gograb" | "grab" | "grasp" | "gograsp" | "pick" | "pickup" => ActionKind::Grab,
        "goput" | "put" | "puton" | "place" => ActionKind::Put,
        "putin" | "putinto" | "putinside" => ActionKind::PutIn,
        "transport" | "gotransport" => ActionKind::Transport,
        "wait" | "gowait" | "idle" => ActionKind::Wait,
        "replan" => ActionKind::Replan,
        _ => return Err(ParseError::UnknownVerb(verb)),
    };
    match kind {
        ActionKind::Wait | ActionKind::Replan => {
            if name.is_empty() && id.is_none() {
                Ok(if kind == ActionKind::Wait {
                    Action::Wait
                } else {
                    Action::Replan
                })
            } else {
                Err(ParseError::Trailing(name))
            }
        }
        _ if name.is_empty() && id.is_none() => Err(ParseError::MissingTarget(verb)),
        ActionKind::Explore => names.room(&name, id),
        _ => {
            let (object, class) = names.object(&name, id)?;
            Ok(match kind {
                ActionKind::Check => Action::Check { object, class },
                ActionKind::Grab => Action::Grab { object, class },
                ActionKind::Put => Action::Put { object, class },
                ActionKind::PutIn => Action::PutIn { object, class },
                _ => Action::Transport { object, class },
            })
        }
    }
}
