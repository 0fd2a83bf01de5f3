//! postcard encoding for everything that leaves shared memory (episode logs,
//! snapshots, a hardware bridge's wire). The same types round-trip through
//! both, so a log replays exactly what crossed the bus.
//!
//! Everything but [`encode`] works without `std` and without a heap: a
//! firmware encodes into a fixed buffer and decodes in place.

use serde::{Serialize, de::DeserializeOwned};
use thiserror::Error;

/// Encoding or decoding failed.
#[derive(Debug, Error)]
pub enum CodecError {
    /// postcard refused the bytes or the buffer was too small.
    #[error("postcard: {0}")]
    Postcard(#[from] postcard::Error),
}

/// Encodes into a fixed-capacity buffer: no heap, usable in control loops.
pub fn encode_fixed<T: Serialize, const N: usize>(
    value: &T,
) -> Result<heapless::Vec<u8, N>, CodecError> {
    Ok(postcard::to_vec::<T, N>(value)?)
}

/// Encodes into a caller-provided buffer, returning the used prefix.
pub fn encode_into<'a, T: Serialize>(
    value: &T,
    buf: &'a mut [u8],
) -> Result<&'a mut [u8], CodecError> {
    Ok(postcard::to_slice(value, buf)?)
}

/// Encodes into a caller-provided buffer as one COBS frame (no zero byte
/// inside, one `0x00` terminator), for byte streams such as a serial line.
pub fn encode_cobs_into<'a, T: Serialize>(
    value: &T,
    buf: &'a mut [u8],
) -> Result<&'a mut [u8], CodecError> {
    Ok(postcard::to_slice_cobs(value, buf)?)
}

/// Decodes one COBS frame in place (the buffer is overwritten); the frame
/// may or may not still carry its `0x00` terminator.
pub fn decode_cobs<T: DeserializeOwned>(frame: &mut [u8]) -> Result<T, CodecError> {
    Ok(postcard::from_bytes_cobs(frame)?)
}

/// Encodes onto the heap (logs, files).
#[cfg(feature = "std")]
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CodecError> {
    Ok(postcard::to_allocvec(value)?)
}

/// Decodes one value; trailing bytes are an error.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CodecError> {
    Ok(postcard::from_bytes(bytes)?)
}
