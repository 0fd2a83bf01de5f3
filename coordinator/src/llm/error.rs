//! Why a chat call failed for good, and which failures mean the
//! configuration itself cannot work.

use std::time::Duration;
use thiserror::Error;

/// Why a chat call failed for good.
#[derive(Debug, Error)]
pub enum ChatError {
    /// Timed out on every attempt.
    #[error("timed out after {attempts} attempts")]
    Timeout {
        /// Attempts made.
        attempts: u32,
    },
    /// Could not connect, or the connection dropped, on every attempt.
    #[error("connection failed after {attempts} attempts: {message}")]
    Connection {
        /// Attempts made.
        attempts: u32,
        /// Last error.
        message: String,
    },
    /// The server answered with an error status (after retries for 429/5xx).
    #[error("HTTP {status}: {body}")]
    Status {
        /// Status code.
        status: u16,
        /// Start of the body.
        body: String,
    },
    /// 200, but the body is not a chat completion.
    #[error("bad response body: {0}")]
    BadBody(String),
    /// The request could not be built (bad URL...).
    #[error("request: {0}")]
    Request(String),
    /// The request's total deadline (retries included) passed.
    #[error("no answer within the request deadline of {0:?} (retries included)")]
    Deadline(Duration),
    /// The circuit is open after consecutive failures: the server was not called.
    #[error(
        "circuit open after {0} consecutive failed requests; the server is not called until it cools down"
    )]
    CircuitOpen(u32),
    /// The response body is larger than `max_response_bytes`.
    #[error("response larger than {0} bytes; not read")]
    TooLarge(usize),
    /// No answer after `after`, and the server did not answer a liveness
    /// probe either ([`super::liveness`]).
    #[error("no answer after {after:?} and the server does not answer at all ({why}): hung")]
    Hung {
        /// When the probe was sent.
        after: Duration,
        /// What the probe got.
        why: String,
    },
}

impl ChatError {
    /// Errors that mean "this configuration cannot work" (bad key, wrong URL or model).
    pub fn is_config(&self) -> bool {
        matches!(self, ChatError::Status { status, .. } if matches!(status, 401 | 403 | 404))
            || matches!(self, ChatError::Request(_))
    }
}
