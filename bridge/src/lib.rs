//! The HAL as a product. The bridge kit, what a bridge author uses to stand
//! in for the simulator on a run's bus (open the HAL ports, publish the
//! brief, re-sent for late joiners, frames and status, read motor commands
//! with the deadman and the operator stop applied), is the one HAL kit every
//! provider shares, [`shared_types::hal`]: re-exported here so a bridge
//! needs one dependency. [`transport`] carries the wire core's
//! [`shared_types::link`] messages over UDP or a serial line; the
//! `elhplan-bridge` binary joins the two.

#![warn(missing_docs, unreachable_pub)]

/// Real-time scheduling for the relay (shared with the agents).
pub use shared_types::rt;
pub mod transport;

pub use shared_types::hal::relay::HalProvider;
pub use shared_types::hal::{BRIEF_PERIOD, HalError, HalKit, HalStats, Ready};
pub use transport::{Dropped, Link, LinkError, SerialLink, UdpLink};
