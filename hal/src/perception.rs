//! The perception feed: what the robot's sensors tell the daemon each scan — the pose, the
//! obstacle points in the robot frame and the objects in view — as one UDP datagram.
//!
//! Wire format (version 1), all numbers big-endian:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `SRPF` |
//! | 4 | 1 | version = 1 |
//! | 5 | 1 | flags: bit 0 = pose valid; other bits must be 0 |
//! | 6 | 4 | sequence number u32 (wraps) |
//! | 10 | 8 | stamp u64 [µs] on the sender's clock |
//! | 18 | 24 | pose x, y [m], θ [rad] as f64 (world frame) |
//! | 42 | 2 | point count P ≤ [`MAX_POINTS`] |
//! | 44 | 2 | object count O ≤ [`MAX_OBJECTS`] |
//! | 46 | 8·P | points: x, y [m] as f32, robot frame (x forward, y left) |
//! | … | … | objects: id length u8, id UTF-8, tag length u8, tag UTF-8 (each ≤ [`MAX_NAME`] bytes), x, y [m] as f32 (robot frame) |
//!
//! The datagram must end exactly after the last object. Decoding never panics: every
//! malformed input is a [`FeedError`] naming the byte offset. Decoding into an existing
//! [`Perception`] reuses its buffers (no allocation once they have grown).

use heapless::String as Name;
use serp_core::kinematics::Pose;
use std::fmt;

/// Datagram magic.
pub const MAGIC: [u8; 4] = *b"SRPF";
/// Format version this module reads and writes.
pub const VERSION: u8 = 1;
/// Most obstacle points per datagram.
pub const MAX_POINTS: usize = 1024;
/// Most objects per datagram.
pub const MAX_OBJECTS: usize = 64;
/// Longest object id or tag [bytes].
pub const MAX_NAME: usize = 32;
const HEADER: usize = 46;

/// An object in view: its identity, its class tag and where it is relative to the robot.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Object {
    /// Identity of the object instance (e.g. `ball1`).
    pub id: Name<MAX_NAME>,
    /// Class tag (e.g. `basketball`).
    pub tag: Name<MAX_NAME>,
    /// Position in the robot frame [m].
    pub at: [f32; 2],
}

/// One scan's worth of perception.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Perception {
    /// Sequence number (wraps).
    pub seq: u32,
    /// Sender time [µs].
    pub stamp_us: u64,
    /// Robot pose in the world frame, when localisation has one.
    pub pose: Option<Pose>,
    /// Obstacle points in the robot frame [m].
    pub points: Vec<[f32; 2]>,
    /// Objects in view.
    pub objects: Vec<Object>,
}

/// A datagram that is not a valid perception frame.
#[derive(Clone, Debug, PartialEq)]
pub enum FeedError {
    /// Fewer bytes than the field at `at` needs.
    Truncated { at: usize, need: usize, have: usize },
    /// The first four bytes are not `SRPF`.
    BadMagic,
    /// A version this decoder does not know.
    Version(u8),
    /// Reserved flag bits set.
    Flags(u8),
    /// More points or objects than allowed.
    TooMany {
        what: &'static str,
        count: usize,
        max: usize,
    },
    /// A NaN or infinite number at `at`.
    NonFinite { at: usize },
    /// An id or tag that is too long or not UTF-8, at `at`.
    BadName { at: usize },
    /// Bytes left after the last object.
    Trailing { at: usize, extra: usize },
}

impl fmt::Display for FeedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FeedError::Truncated { at, need, have } => {
                write!(f, "truncated at byte {at}: need {need} bytes, {have} left")
            }
            FeedError::BadMagic => write!(f, "not a perception frame (magic is not SRPF)"),
            FeedError::Version(v) => write!(f, "unsupported perception format version {v}"),
            FeedError::Flags(b) => write!(f, "reserved flag bits set: {b:#04x}"),
            FeedError::TooMany { what, count, max } => {
                write!(f, "{count} {what}, at most {max} allowed")
            }
            FeedError::NonFinite { at } => write!(f, "non-finite number at byte {at}"),
            FeedError::BadName { at } => write!(f, "bad id or tag at byte {at}"),
            FeedError::Trailing { at, extra } => {
                write!(
                    f,
                    "{extra} unexpected bytes after the frame end at byte {at}"
                )
            }
        }
    }
}

impl std::error::Error for FeedError {}

impl Perception {
    /// Appends the wire form to `out` (cleared first). Fails only if the frame holds more
    /// points or objects than the format allows, or non-finite numbers.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), FeedError> {
        self.check_encodable()?;
        out.clear();
        out.extend_from_slice(&MAGIC);
        out.push(VERSION);
        out.push(self.pose.is_some() as u8);
        out.extend_from_slice(&self.seq.to_be_bytes());
        out.extend_from_slice(&self.stamp_us.to_be_bytes());
        let pose = self.pose.unwrap_or_default();
        for v in [pose.x, pose.y, pose.theta] {
            out.extend_from_slice(&v.to_be_bytes());
        }
        out.extend_from_slice(&(self.points.len() as u16).to_be_bytes());
        out.extend_from_slice(&(self.objects.len() as u16).to_be_bytes());
        for p in &self.points {
            out.extend_from_slice(&p[0].to_be_bytes());
            out.extend_from_slice(&p[1].to_be_bytes());
        }
        for o in &self.objects {
            for name in [&o.id, &o.tag] {
                out.push(name.len() as u8);
                out.extend_from_slice(name.as_bytes());
            }
            out.extend_from_slice(&o.at[0].to_be_bytes());
            out.extend_from_slice(&o.at[1].to_be_bytes());
        }
        Ok(())
    }

    fn check_encodable(&self) -> Result<(), FeedError> {
        check_count("points", self.points.len(), MAX_POINTS)?;
        check_count("objects", self.objects.len(), MAX_OBJECTS)?;
        let pose_ok = self
            .pose
            .is_none_or(|p| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite());
        let points_ok = self.points.iter().flatten().all(|v| v.is_finite());
        let objects_ok = self.objects.iter().flat_map(|o| o.at).all(f32::is_finite);
        if pose_ok && points_ok && objects_ok {
            Ok(())
        } else {
            Err(FeedError::NonFinite { at: 0 })
        }
    }

    /// Decodes `bytes` into `self`, reusing its buffers. On error `self` is left cleared of
    /// points and objects (never half-filled with a frame that did not decode).
    pub fn decode_into(&mut self, bytes: &[u8]) -> Result<(), FeedError> {
        let result = self.decode_fields(&mut Reader { bytes, at: 0 });
        if result.is_err() {
            self.points.clear();
            self.objects.clear();
        }
        result
    }

    /// Decodes a new frame.
    pub fn decode(bytes: &[u8]) -> Result<Perception, FeedError> {
        let mut p = Perception::default();
        p.decode_into(bytes)?;
        Ok(p)
    }

    fn decode_fields(&mut self, r: &mut Reader) -> Result<(), FeedError> {
        if r.take(4)? != MAGIC {
            return Err(FeedError::BadMagic);
        }
        let version = r.u8()?;
        if version != VERSION {
            return Err(FeedError::Version(version));
        }
        let flags = r.u8()?;
        if flags & !1 != 0 {
            return Err(FeedError::Flags(flags));
        }
        self.seq = u32::from_be_bytes(r.array()?);
        self.stamp_us = u64::from_be_bytes(r.array()?);
        let pose = Pose::new(r.f64()?, r.f64()?, r.f64()?);
        self.pose = (flags & 1 == 1).then_some(pose);
        let points = usize::from(u16::from_be_bytes(r.array()?));
        let objects = usize::from(u16::from_be_bytes(r.array()?));
        check_count("points", points, MAX_POINTS)?;
        check_count("objects", objects, MAX_OBJECTS)?;
        debug_assert_eq!(r.at, HEADER);
        self.points.clear();
        for _ in 0..points {
            self.points.push([r.f32()?, r.f32()?]);
        }
        self.objects.clear();
        for _ in 0..objects {
            let object = Object {
                id: r.name()?,
                tag: r.name()?,
                at: [r.f32()?, r.f32()?],
            };
            self.objects.push(object);
        }
        r.finish()
    }
}

fn check_count(what: &'static str, count: usize, max: usize) -> Result<(), FeedError> {
    if count > max {
        Err(FeedError::TooMany { what, count, max })
    } else {
        Ok(())
    }
}

/// Bounds-checked big-endian reader over a datagram.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], FeedError> {
        let have = self.bytes.len() - self.at;
        if have < n {
            return Err(FeedError::Truncated {
                at: self.at,
                need: n,
                have,
            });
        }
        let slice = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], FeedError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, FeedError> {
        Ok(self.take(1)?[0])
    }

    fn f64(&mut self) -> Result<f64, FeedError> {
        let at = self.at;
        let v = f64::from_be_bytes(self.array()?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(FeedError::NonFinite { at })
        }
    }

    fn f32(&mut self) -> Result<f32, FeedError> {
        let at = self.at;
        let v = f32::from_be_bytes(self.array()?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(FeedError::NonFinite { at })
        }
    }

    fn name(&mut self) -> Result<Name<MAX_NAME>, FeedError> {
        let at = self.at;
        let len = usize::from(self.u8()?);
        let text = std::str::from_utf8(self.take(len)?).map_err(|_| FeedError::BadName { at })?;
        Name::try_from(text).map_err(|_| FeedError::BadName { at })
    }

    fn finish(&self) -> Result<(), FeedError> {
        match self.bytes.len() - self.at {
            0 => Ok(()),
            extra => Err(FeedError::Trailing { at: self.at, extra }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Perception {
        let name = |s: &str| Name::try_from(s).unwrap();
        Perception {
            seq: 7,
            stamp_us: 1_234_567,
            pose: Some(Pose::new(1.5, -2.0, 0.25)),
            points: vec![[1.0, 0.5], [-0.25, 3.0]],
            objects: vec![Object {
                id: name("ball1"),
                tag: name("basketball"),
                at: [2.0, -0.5],
            }],
        }
    }

    #[test]
    fn round_trips_and_lays_out_the_header_as_documented() {
        let p = sample();
        let mut bytes = Vec::new();
        p.encode(&mut bytes).unwrap();
        assert_eq!(&bytes[..6], b"SRPF\x01\x01");
        assert_eq!(&bytes[6..10], &[0, 0, 0, 7]);
        assert_eq!(&bytes[42..46], &[0, 2, 0, 1]);
        assert_eq!(bytes.len(), HEADER + 2 * 8 + (1 + 5 + 1 + 10 + 8));
        assert_eq!(Perception::decode(&bytes).unwrap(), p);
        let mut none = p.clone();
        none.pose = None;
        none.encode(&mut bytes).unwrap();
        assert_eq!(Perception::decode(&bytes).unwrap().pose, None);
    }

    #[test]
    fn malformed_datagrams_are_errors_naming_the_place() {
        let mut bytes = Vec::new();
        sample().encode(&mut bytes).unwrap();
        for cut in 0..bytes.len() {
            let e = Perception::decode(&bytes[..cut]).unwrap_err();
            assert!(matches!(e, FeedError::Truncated { .. }), "cut {cut}: {e:?}");
        }
        let mut long = bytes.clone();
        long.push(0);
        assert_eq!(
            Perception::decode(&long).unwrap_err(),
            FeedError::Trailing {
                at: bytes.len(),
                extra: 1
            }
        );
        let mut bad = bytes.clone();
        bad[4] = 9;
        assert_eq!(Perception::decode(&bad).unwrap_err(), FeedError::Version(9));
        let mut bad = bytes.clone();
        bad[46..50].copy_from_slice(&f32::NAN.to_be_bytes());
        assert_eq!(
            Perception::decode(&bad).unwrap_err(),
            FeedError::NonFinite { at: 46 }
        );
        let mut bad = bytes.clone();
        bad[42..44].copy_from_slice(&2000u16.to_be_bytes());
        assert!(matches!(
            Perception::decode(&bad),
            Err(FeedError::TooMany { .. })
        ));
        let mut bad = bytes;
        bad[HEADER + 16 + 1] = 0xFF;
        assert_eq!(
            Perception::decode(&bad).unwrap_err(),
            FeedError::BadName { at: HEADER + 16 }
        );
    }

    #[test]
    fn a_failed_decode_leaves_no_partial_frame() {
        let mut p = sample();
        let mut bytes = Vec::new();
        p.encode(&mut bytes).unwrap();
        bytes.truncate(bytes.len() - 3);
        assert!(p.decode_into(&bytes).is_err());
        assert!(p.points.is_empty() && p.objects.is_empty());
    }
}
