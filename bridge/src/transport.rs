//! The two link transports of a bridge, carrying [`shared_types::link`]
//! frames (postcard + COBS): UDP (one frame per datagram) and a serial
//! device (a byte stream cut at the frame terminators). Both send from and
//! read into fixed buffers, so relaying allocates nothing per message.

use shared_types::link::{self, FrameReader, LINK_MAX_FRAME, LinkMsg, Pushed};
use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::Duration;

/// Why the link could not send or read.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The socket or device failed.
    #[error("link i/o: {0}")]
    Io(#[from] std::io::Error),
    /// A message did not fit a link frame (a bug: every message fits).
    #[error("link encode: {0}")]
    Encode(#[from] shared_types::codec::CodecError),
    /// The serial device's output buffer is full: the frame was dropped.
    #[error("serial output full: frame dropped")]
    Full,
}

/// What one [`Link::recv`] call dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Dropped {
    /// Frames that did not decode (noise, torn or foreign datagrams).
    pub bad: u32,
    /// Frames longer than [`LINK_MAX_FRAME`].
    pub overflow: u32,
}

/// One bridge link, either transport.
pub trait Link {
    /// Sends one message as one frame. Before a UDP listener heard its
    /// peer there is no one to send to: that is `Ok` and sends nothing.
    fn send(&mut self, msg: &LinkMsg) -> Result<(), LinkError>;
    /// Hands every whole message that already arrived to `on_msg`, without
    /// waiting (call it once [`Link::raw_fd`] polled readable).
    fn read_ready(&mut self, on_msg: &mut dyn FnMut(LinkMsg)) -> Result<Dropped, LinkError>;
    /// The descriptor that turns readable when input arrives, so a relay
    /// can wait on it and on the bus in one `poll` (see
    /// [`shared_types::hal::relay::HalProvider::wait`]). Poll it only; the link owns it.
    fn raw_fd(&self) -> RawFd;
    /// Waits up to `timeout` for input, then hands every whole message
    /// that arrived to `on_msg`.
    fn recv(
        &mut self,
        timeout: Duration,
        on_msg: &mut dyn FnMut(LinkMsg),
    ) -> Result<Dropped, LinkError> {
        if !wait_readable(self.raw_fd(), timeout)? {
            return Ok(Dropped::default());
        }
        self.read_ready(on_msg)
    }
}

/// Waits up to `timeout` for `fd` to be readable.
fn wait_readable(fd: RawFd, timeout: Duration) -> Result<bool, LinkError> {
    let mut p = [readable(fd)];
    Ok(poll_readable(&mut p, timeout)? > 0)
}

pub(crate) use shared_types::rt::{poll_readable, readable};

/// The UDP transport: one frame per datagram.
pub struct UdpLink {
    sock: UdpSocket,
    peer: Option<SocketAddr>,
    /// A fixed peer is never replaced by whoever sends a datagram.
    fixed: bool,
    buf: Box<[u8; LINK_MAX_FRAME]>,
}

impl UdpLink {
    /// Listens on `local`; the peer is whoever sent the latest valid frame
    /// (a firmware that reboots on another port is followed).
    pub fn listen(local: SocketAddr) -> Result<UdpLink, LinkError> {
        UdpLink::new(local, None)
    }

    /// Binds `local` and talks to `peer` only.
    pub fn connect(local: SocketAddr, peer: SocketAddr) -> Result<UdpLink, LinkError> {
        UdpLink::new(local, Some(peer))
    }

    fn new(local: SocketAddr, peer: Option<SocketAddr>) -> Result<UdpLink, LinkError> {
        let sock = UdpSocket::bind(local)?;
        sock.set_nonblocking(true)?;
        Ok(UdpLink {
            sock,
            fixed: peer.is_some(),
            peer,
            buf: Box::new([0; LINK_MAX_FRAME]),
        })
    }

    /// The bound local address (port 0 resolved).
    pub fn local_addr(&self) -> Result<SocketAddr, LinkError> {
        Ok(self.sock.local_addr()?)
    }
}

impl Link for UdpLink {
    fn send(&mut self, msg: &LinkMsg) -> Result<(), LinkError> {
        let Some(peer) = self.peer else {
            return Ok(());
        };
        let frame = link::encode(msg, &mut self.buf[..])?;
        match self.sock.send_to(frame, peer) {
            Ok(_) => Ok(()),
            // a peer that is not up yet (ICMP refused) or a full socket buffer:
            // the link is lossy by design, heartbeats tell the story
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::ConnectionRefused | ErrorKind::WouldBlock
                ) =>
            {
                Ok(())
            }
            Err(e) => Err(e.into()),
        }
    }

    fn raw_fd(&self) -> RawFd {
        self.sock.as_raw_fd()
    }

    fn read_ready(&mut self, on_msg: &mut dyn FnMut(LinkMsg)) -> Result<Dropped, LinkError> {
        let mut dropped = Dropped::default();
        loop {
            match self.sock.recv_from(&mut self.buf[..]) {
                Ok((n, from)) => {
                    if self.fixed && Some(from) != self.peer {
                        dropped.bad += 1;
                        continue;
                    }
                    match link::decode(&mut self.buf[..n]) {
                        Ok(m) => {
                            self.peer = Some(from);
                            on_msg(m);
                        }
                        Err(_) => dropped.bad += 1,
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(dropped),
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => return Ok(dropped),
                Err(e) => return Err(e.into()),
            }
        }
    }
}

/// The serial transport: a tty device (or one end of a pseudo-terminal) in
/// raw mode, frames cut at their `0x00` terminators.
pub struct SerialLink {
    dev: File,
    reader: Box<FrameReader>,
    out: Box<[u8; LINK_MAX_FRAME]>,
    inbuf: Box<[u8; 1024]>,
}

impl SerialLink {
    /// Opens `path` read-write, non-blocking, as no controlling terminal,
    /// switches it to raw mode (no echo, no line editing, 8 bit clean) and
    /// drops whatever was buffered before.
    #[allow(unsafe_code)]
    pub fn open(path: &Path) -> Result<SerialLink, LinkError> {
        let dev = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(path)?;
        let fd = dev.as_raw_fd();
        // SAFETY: termios is plain data; `fd` is an open descriptor we own.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(fd, &mut t) != 0 {
                return Err(std::io::Error::last_os_error().into());
            }
            libc::cfmakeraw(&mut t);
            if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
                return Err(std::io::Error::last_os_error().into());
            }
            libc::tcflush(fd, libc::TCIFLUSH);
        }
        Ok(SerialLink {
            dev,
            reader: Box::default(),
            out: Box::new([0; LINK_MAX_FRAME]),
            inbuf: Box::new([0; 1024]),
        })
    }
}

impl Link for SerialLink {
    fn send(&mut self, msg: &LinkMsg) -> Result<(), LinkError> {
        let frame = link::encode(msg, &mut self.out[..])?;
        match self.dev.write_all(frame) {
            Ok(()) => Ok(()),
            // a torn frame is resynchronised by the reader at the next zero
            Err(e) if e.kind() == ErrorKind::WouldBlock => Err(LinkError::Full),
            Err(e) => Err(e.into()),
        }
    }

    fn raw_fd(&self) -> RawFd {
        self.dev.as_raw_fd()
    }

    fn read_ready(&mut self, on_msg: &mut dyn FnMut(LinkMsg)) -> Result<Dropped, LinkError> {
        let mut dropped = Dropped::default();
        loop {
            match self.dev.read(&mut self.inbuf[..]) {
                Ok(0) => return Ok(dropped),
                Ok(n) => {
                    for &b in &self.inbuf[..n] {
                        match self.reader.push(b) {
                            Pushed::More => {}
                            Pushed::Msg(m) => on_msg(m),
                            Pushed::Bad => dropped.bad += 1,
                            Pushed::Overflow => dropped.overflow += 1,
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(dropped),
                Err(e) => return Err(e.into()),
            }
        }
    }
}
