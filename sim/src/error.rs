//! Error types of the simulator library. Task errors name the offending
//! field so a hand-written task file can be fixed without reading code.

use thiserror::Error;

/// Why a task file or task spec was rejected.
#[derive(Debug, Error)]
pub enum TaskError {
    /// The file could not be read.
    #[error("cannot read task file `{path}`: {source}")]
    Io {
        /// File path.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
    /// The file is not valid JSON for a task spec.
    #[error("task file `{path}` is not a valid task: {source}")]
    Json {
        /// File path (or `<memory>`).
        path: String,
        /// serde's reason, with line and column.
        source: serde_json::Error,
    },
    /// A field's value has the wrong type or is out of its type's range.
    #[error("task file `{path}`: field `{field}`: {source}")]
    Field {
        /// File path (or `<memory>`).
        path: String,
        /// Field path, e.g. `goal[0].count`.
        field: String,
        /// serde's reason.
        source: serde_json::Error,
    },
    /// A class name is not in the catalogue.
    #[error("field `{field}`: unknown class `{name}`")]
    UnknownClass {
        /// Field path, e.g. `goal[1].class`.
        field: String,
        /// The name given.
        name: String,
    },
    /// A room kind name is not known.
    #[error("field `{field}`: unknown room type `{name}`")]
    UnknownRoom {
        /// Field path, e.g. `house.rooms[2]`.
        field: String,
        /// The name given.
        name: String,
    },
    /// A class exists but cannot play the role asked of it.
    #[error("field `{field}`: class `{name}` cannot be used here ({expected})")]
    WrongRole {
        /// Field path.
        field: String,
        /// The class name.
        name: String,
        /// What the field needs.
        expected: &'static str,
    },
    /// The goal location class does not occur in the house.
    #[error("field `{field}`: the house has no `{name}` (add a room that holds one)")]
    MissingLocation {
        /// Field path.
        field: String,
        /// The class name.
        name: String,
    },
    /// More objects were asked for than fit.
    #[error("field `{field}`: asks for {requested}, at most {capacity} fit")]
    TooMany {
        /// Field path.
        field: String,
        /// What was asked.
        requested: usize,
        /// What fits.
        capacity: usize,
    },
    /// A command-line value the task cannot take (`--index 99`).
    #[error("`{flag}`: {reason}")]
    Flag {
        /// The flag, e.g. `--index`.
        flag: &'static str,
        /// What is allowed.
        reason: String,
    },
    /// A number outside its allowed range.
    #[error("field `{field}`: {reason}")]
    OutOfRange {
        /// Field path.
        field: String,
        /// What is allowed.
        reason: String,
    },
}

/// Errors of the HAL server and of writing outputs.
#[derive(Debug, Error)]
pub enum SimError {
    /// The task could not be built.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] shared_types::bus::BusError),
    /// The HAL kit refused the brief or a message it was handed.
    #[error(transparent)]
    Hal(shared_types::hal::HalError),
    /// Writing a picture failed.
    #[error("cannot draw `{path}`: {reason}")]
    Svg {
        /// Output path.
        path: String,
        /// plotters' reason.
        reason: String,
    },
    /// Writing an output file failed.
    #[error("cannot write `{path}`: {source}")]
    Io {
        /// Output path.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
}

impl From<shared_types::hal::HalError> for SimError {
    /// A bus failure stays a bus failure, whichever layer met it.
    fn from(e: shared_types::hal::HalError) -> SimError {
        match e {
            shared_types::hal::HalError::Bus(b) => SimError::Bus(b),
            other => SimError::Hal(other),
        }
    }
}
