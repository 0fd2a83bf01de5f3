//! The scene's moving parts in Protobuf: `/tf` (`foxglove.FrameTransforms`)
//! and `/elhplan/robotN/pose` (`foxglove.PoseInFrame`). Foxglove reads them
//! in either encoding, the Rerun viewer only in this one. Each channel's
//! schema is Foxglove's published definition as a `FileDescriptorSet`
//! (`record/schemas/*.fds`, written by `scripts/foxglove-proto.py` from
//! PyPI's `foxglove-schemas-protobuf`; CI checks the copy against it).
//!
//! The encoder is the few lines of the Protobuf wire format these two
//! messages need (varints, 64-bit doubles, length-delimited fields), not a
//! Protobuf library and its build-time code generator.

use shared_types::SensorFrame;

/// MCAP message and schema encoding of these channels.
pub const ENCODING: &str = "protobuf";

/// `foxglove.FrameTransforms` and its imports.
pub const FRAME_TRANSFORMS_FDS: &[u8] = include_bytes!("../schemas/foxglove.FrameTransforms.fds");

/// `foxglove.PoseInFrame` and its imports.
pub const POSE_IN_FRAME_FDS: &[u8] = include_bytes!("../schemas/foxglove.PoseInFrame.fds");

const VARINT: u64 = 0;
const FIXED64: u64 = 1;
const LEN: u64 = 2;

fn varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

fn key(buf: &mut Vec<u8>, field: u64, wire: u64) {
    varint(buf, (field << 3) | wire);
}

fn double(buf: &mut Vec<u8>, field: u64, v: f64) {
    key(buf, field, FIXED64);
    buf.extend_from_slice(&v.to_le_bytes());
}

fn string(buf: &mut Vec<u8>, field: u64, s: &str) {
    key(buf, field, LEN);
    varint(buf, s.len() as u64);
    buf.extend_from_slice(s.as_bytes());
}

/// A nested message: written after its length, which is known once it is.
fn message(buf: &mut Vec<u8>, field: u64, body: impl FnOnce(&mut Vec<u8>)) {
    let mut inner = Vec::with_capacity(64);
    body(&mut inner);
    key(buf, field, LEN);
    varint(buf, inner.len() as u64);
    buf.extend_from_slice(&inner);
}

/// `google.protobuf.Timestamp`.
fn timestamp(buf: &mut Vec<u8>, field: u64, ns: u64) {
    message(buf, field, |b| {
        key(b, 1, VARINT);
        varint(b, ns / 1_000_000_000);
        key(b, 2, VARINT);
        varint(b, ns % 1_000_000_000);
    });
}

/// `foxglove.Vector3`.
fn vector3(buf: &mut Vec<u8>, field: u64, x: f32, y: f32, z: f32) {
    message(buf, field, |b| {
        double(b, 1, f64::from(x));
        double(b, 2, f64::from(y));
        double(b, 3, f64::from(z));
    });
}

/// `foxglove.Quaternion` of a rotation by `yaw` about z (REP 103).
fn yaw_quaternion(buf: &mut Vec<u8>, field: u64, yaw: f32) {
    let (s, c) = (f64::from(yaw) * 0.5).sin_cos();
    message(buf, field, |b| {
        double(b, 1, 0.0);
        double(b, 2, 0.0);
        double(b, 3, s);
        double(b, 4, c);
    });
}

/// The robot's transform `map` → `robotN`, as one `foxglove.FrameTransforms`.
pub fn frame_transforms(frame: &SensorFrame, ns: u64) -> Vec<u8> {
    let mut buf = Vec::with_capacity(128);
    let child = format!("robot{}", frame.robot);
    message(&mut buf, 1, |t| {
        timestamp(t, 1, ns);
        string(t, 2, crate::scene::MAP_FRAME);
        string(t, 3, &child);
        vector3(t, 4, frame.pose.x, frame.pose.y, frame.pose.z);
        yaw_quaternion(t, 5, frame.pose.yaw);
    });
    buf
}

/// The robot's pose in `map`, as a `foxglove.PoseInFrame`.
pub fn pose_in_frame(frame: &SensorFrame, ns: u64) -> Vec<u8> {
    let mut buf = Vec::with_capacity(128);
    timestamp(&mut buf, 1, ns);
    string(&mut buf, 2, crate::scene::MAP_FRAME);
    message(&mut buf, 3, |p| {
        vector3(p, 1, frame.pose.x, frame.pose.y, frame.pose.z);
        yaw_quaternion(p, 2, frame.pose.yaw);
    });
    buf
}

/// One decoded field: its number and its value (the bytes of a
/// length-delimited field, the bits of the others).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Field<'a> {
    /// Wire type 0.
    Varint(u64, u64),
    /// Wire type 1 (a double's bits).
    Fixed64(u64, u64),
    /// Wire type 2 (a string, bytes or a nested message).
    Bytes(u64, &'a [u8]),
    /// Wire type 5.
    Fixed32(u64, u32),
}

fn read_varint(b: &mut &[u8]) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let (&byte, rest) = b.split_first()?;
        *b = rest;
        v |= u64::from(byte & 0x7f) << shift;
        if byte < 0x80 {
            return Some(v);
        }
    }
    None
}

fn take<'a>(b: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
    let (head, rest) = (b.get(..n)?, b.get(n..)?);
    *b = rest;
    Some(head)
}

/// The top-level fields of a message, or `None` where the bytes are not
/// Protobuf's wire format (what `inspect` checks of these channels: the
/// schema itself is Foxglove's, checked against Foxglove's package in CI).
pub(crate) fn decode(mut b: &[u8]) -> Option<Vec<Field<'_>>> {
    let mut out = Vec::new();
    while !b.is_empty() {
        let k = read_varint(&mut b)?;
        let field = k >> 3;
        if field == 0 {
            return None;
        }
        out.push(match k & 7 {
            VARINT => Field::Varint(field, read_varint(&mut b)?),
            FIXED64 => Field::Fixed64(field, u64::from_le_bytes(take(&mut b, 8)?.try_into().ok()?)),
            LEN => {
                let n = usize::try_from(read_varint(&mut b)?).ok()?;
                Field::Bytes(field, take(&mut b, n)?)
            }
            5 => Field::Fixed32(field, u32::from_le_bytes(take(&mut b, 4)?.try_into().ok()?)),
            _ => return None,
        });
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields(b: &[u8]) -> Vec<Field<'_>> {
        decode(b).expect("well formed")
    }

    fn bytes<'a>(f: &Field<'a>) -> &'a [u8] {
        match f {
            Field::Bytes(_, b) => b,
            other => panic!("not length-delimited: {other:?}"),
        }
    }

    fn bits(f: &Field<'_>) -> u64 {
        match *f {
            Field::Varint(_, v) | Field::Fixed64(_, v) => v,
            ref other => panic!("not a number: {other:?}"),
        }
    }

    #[test]
    fn what_is_not_the_wire_format_does_not_decode() {
        assert_eq!(decode(&[]), Some(Vec::new()));
        assert_eq!(decode(b"{\"x\": 1}"), None, "JSON");
        assert_eq!(decode(&[0x0a, 0x05, b'a']), None, "a length past the end");
        assert_eq!(decode(&[0x08, 0x80]), None, "a varint cut off");
        assert_eq!(decode(&[0x00, 0x01]), None, "field 0");
    }

    #[test]
    fn varints_are_little_endian_base_128() {
        let mut b = Vec::new();
        varint(&mut b, 300);
        assert_eq!(b, [0xac, 0x02]);
        b.clear();
        varint(&mut b, u64::MAX);
        assert_eq!(b.len(), 10);
    }

    #[test]
    fn a_pose_in_frame_holds_its_stamp_frame_and_pose() {
        let f = SensorFrame {
            robot: 1,
            pose: shared_types::Pose {
                x: 2.5,
                yaw: std::f32::consts::FRAC_PI_2,
                ..Default::default()
            },
            ..Default::default()
        };
        let msg = pose_in_frame(&f, 3_000_000_007);
        let top = fields(&msg);
        assert_eq!(top.len(), 3);
        let ts = fields(bytes(&top[0]));
        assert_eq!((bits(&ts[0]), bits(&ts[1])), (3, 7));
        assert_eq!(bytes(&top[1]), b"map");
        let pose = fields(bytes(&top[2]));
        let pos = fields(bytes(&pose[0]));
        assert_eq!(f64::from_bits(bits(&pos[0])), 2.5);
        let rot = fields(bytes(&pose[1]));
        assert!((f64::from_bits(bits(&rot[2])) - 0.5f64.sqrt()).abs() < 1e-6);
        assert!((f64::from_bits(bits(&rot[3])) - 0.5f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn frame_transforms_name_the_robot_as_the_child_of_map() {
        let f = SensorFrame {
            robot: 3,
            ..Default::default()
        };
        let msg = frame_transforms(&f, 1);
        let top = fields(&msg);
        assert_eq!(top.len(), 1, "one transform");
        let t = fields(bytes(&top[0]));
        assert_eq!(bytes(&t[1]), b"map");
        assert_eq!(bytes(&t[2]), b"robot3");
    }

    #[test]
    fn the_schemas_are_descriptor_sets_naming_their_message() {
        for (fds, name) in [
            (FRAME_TRANSFORMS_FDS, "FrameTransforms"),
            (POSE_IN_FRAME_FDS, "PoseInFrame"),
        ] {
            let files = fields(fds);
            assert!(files.iter().all(|f| matches!(f, Field::Bytes(1, _))));
            let text = String::from_utf8_lossy(fds);
            assert!(text.contains(&format!("foxglove/{name}.proto")), "{name}");
            assert!(text.contains("google/protobuf/timestamp.proto"));
        }
    }
}
