//! The bridge link: what a robot-side controller (firmware, a remote
//! controller) and `elhplan-bridge` say to each other over UDP or a serial
//! line. Every message is one postcard-encoded [`LinkMsg`] in one COBS frame
//! (a `0x00` ends each frame), on both transports: a datagram carries
//! exactly one frame, a byte stream is cut at the zeros by [`FrameReader`].
//!
//! `no_std` and heap-free, so the same code runs in a firmware. The far side
//! speaks only frames, heartbeats and (if it knows its goal) status; the
//! bridge publishes the brief itself (see `shared-types/wire/protocol.md`).

use crate::codec::{self, CodecError};
use crate::{EpisodeStatus, MotorCommand, SensorFrame};
use serde::{Deserialize, Serialize};

/// Largest encoded link frame, bytes: a full `SensorFrame` in postcard
/// (varints can grow a `u64` to 10 bytes) plus COBS overhead, with margin.
pub const LINK_MAX_FRAME: usize = 4096;
/// Each side sends a heartbeat this often, ms, whatever else it sends.
pub const LINK_HEARTBEAT_MS: u64 = 100;
/// A side that heard nothing for this long, ms, declares the link lost.
pub const LINK_TIMEOUT_MS: u64 = 500;

/// One message on the link.
// No heap in the core, so the frame is held inline rather than boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LinkMsg {
    /// Either side: "alive"; `seq` counts the sender's heartbeats.
    Heartbeat {
        /// Sender's heartbeat counter.
        seq: u32,
    },
    /// Far side to bridge: one robot's sensor frame (its own tick and seq).
    Frame(SensorFrame),
    /// Bridge to far side: one robot's motor command, already validated and
    /// passed through the bridge's deadman.
    Motor(MotorCommand),
    /// Far side to bridge, optional: progress as the far side measures it
    /// (a world that knows its objects and goal); the bridge republishes it.
    Status(EpisodeStatus),
    /// Bridge to far side: the operator stop's latched state.
    Estop {
        /// 1 engaged, 0 released.
        engaged: u8,
    },
}

/// Encodes `msg` as one COBS frame (terminator included) into `buf`.
pub fn encode<'a>(msg: &LinkMsg, buf: &'a mut [u8]) -> Result<&'a mut [u8], CodecError> {
    codec::encode_cobs_into(msg, buf)
}

/// Decodes one COBS frame in place (with or without its terminator).
pub fn decode(frame: &mut [u8]) -> Result<LinkMsg, CodecError> {
    codec::decode_cobs(frame)
}

/// What [`FrameReader::push`] found in a byte.
#[allow(clippy::large_enum_variant)] // inline for the same reason as `LinkMsg`
#[derive(Debug, PartialEq)]
pub enum Pushed {
    /// The byte belongs to a frame still being read.
    More,
    /// A frame ended and decoded.
    Msg(LinkMsg),
    /// A frame ended but did not decode (line noise, a torn frame): dropped.
    Bad,
    /// A frame grew past [`LINK_MAX_FRAME`] without a terminator: dropped,
    /// reading resumes after the next zero.
    Overflow,
}

/// Cuts a byte stream (a serial line) into COBS frames in a fixed buffer.
#[derive(Debug)]
pub struct FrameReader {
    buf: [u8; LINK_MAX_FRAME],
    len: usize,
    overflowed: bool,
}

impl Default for FrameReader {
    fn default() -> Self {
        FrameReader {
            buf: [0; LINK_MAX_FRAME],
            len: 0,
            overflowed: false,
        }
    }
}

impl FrameReader {
    /// Takes one byte of the stream.
    pub fn push(&mut self, byte: u8) -> Pushed {
        if byte == 0 {
            let (len, overflowed) = (self.len, self.overflowed);
            self.len = 0;
            self.overflowed = false;
            if overflowed {
                return Pushed::Overflow;
            }
            if len == 0 {
                return Pushed::More; // an empty frame: a resync zero
            }
            return match decode(&mut self.buf[..len]) {
                Ok(m) => Pushed::Msg(m),
                Err(_) => Pushed::Bad,
            };
        }
        if self.len == LINK_MAX_FRAME {
            self.overflowed = true;
            return Pushed::More;
        }
        self.buf[self.len] = byte;
        self.len += 1;
        Pushed::More
    }
}

#[cfg(test)]
#[cfg(feature = "std")]
mod tests {
    use super::*;
    use crate::{Header, SeenObject};

    #[test]
    fn a_stream_of_frames_with_noise_decodes_what_is_whole() {
        let mut f = SensorFrame {
            header: Header::stamped(0, 1, 2, 3),
            ..SensorFrame::default()
        };
        for i in 0..crate::MAX_SEEN {
            iceoryx2_bb_container::vector::Vector::push(
                &mut f.visible,
                SeenObject {
                    id: i as u16,
                    x: -1.5,
                    ..SeenObject::default()
                },
            )
            .unwrap();
        }
        let msgs = [
            LinkMsg::Heartbeat { seq: 7 },
            LinkMsg::Frame(f),
            LinkMsg::Estop { engaged: 1 },
        ];
        let mut stream = vec![0x11, 0x22, 0]; // noise, then a zero: one Bad frame
        let mut buf = [0u8; LINK_MAX_FRAME];
        for m in &msgs {
            stream.extend_from_slice(encode(m, &mut buf).unwrap());
        }
        stream.extend(std::iter::repeat_n(5u8, LINK_MAX_FRAME + 3));
        stream.push(0);
        stream.extend_from_slice(encode(&msgs[0], &mut buf).unwrap());
        let mut r = FrameReader::default();
        let got: Vec<Pushed> = stream
            .into_iter()
            .map(|b| r.push(b))
            .filter(|p| *p != Pushed::More)
            .collect();
        assert_eq!(got.len(), 6, "{got:?}");
        assert_eq!(got[0], Pushed::Bad);
        for (g, m) in got[1..4].iter().zip(&msgs) {
            assert_eq!(g, &Pushed::Msg(m.clone()));
        }
        assert_eq!(got[4], Pushed::Overflow);
        assert_eq!(got[5], Pushed::Msg(msgs[0].clone()));
    }

    #[test]
    fn the_largest_frame_fits_the_link_buffer() {
        let mut f = SensorFrame {
            header: Header::stamped(u32::MAX, u64::MAX, u64::MAX, u64::MAX),
            ..SensorFrame::default()
        };
        for _ in 0..crate::MAX_SEEN {
            iceoryx2_bb_container::vector::Vector::push(
                &mut f.visible,
                SeenObject {
                    id: u16::MAX,
                    class: u16::MAX,
                    inside: u16::MAX,
                    on: u16::MAX,
                    _pad: u16::MAX,
                    x: f32::MAX,
                    y: f32::MAX,
                    z: f32::MAX,
                    ..SeenObject::default()
                },
            )
            .unwrap();
        }
        let mut buf = [0u8; LINK_MAX_FRAME];
        assert!(encode(&LinkMsg::Frame(f), &mut buf).is_ok());
    }
}
