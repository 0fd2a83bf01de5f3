//! Beyond one host: a relay per host carries a run's planning services
//! between the local iceoryx2 bus and zenoh, so each robot's HAL and agent
//! runtime stay on board (their control loops never wait on a network)
//! while the coordinator and its LLM run on a server.
//!
//! * [`routes`]: what crosses and which way (HAL services never do).
//! * [`link`]: the zenoh session's endpoints, TLS and access control.
//! * [`relay`]: the two threads that move samples and re-raise wake-ups.

pub mod certs;
pub mod link;
pub mod relay;
pub mod routes;

pub use link::{LinkConfig, LinkConfigError, TlsFiles};
pub use relay::{Relay, RelayError, RelaySpec, Stats};
pub use routes::{Direction, Route, Side, crosses, key, routes};
