//! The HAL as a product. [`kit`] is what a bridge author uses to stand in
//! for the simulator on a run's bus: open the HAL ports, publish the brief
//! (re-sent for late joiners), frames and status, read motor commands with
//! the shared deadman applied. [`transport`] carries the wire core's
//! [`shared_types::link`] messages over UDP or a serial line; the
//! `elhplan-bridge` binary joins the two.

#![warn(missing_docs, unreachable_pub)]

pub mod kit;
/// Real-time scheduling for the relay (shared with the agents).
pub use shared_types::rt;
pub mod transport;

pub use kit::{HalProvider, KitError, KitStats, Ready};
pub use transport::{Dropped, Link, LinkError, SerialLink, UdpLink};
