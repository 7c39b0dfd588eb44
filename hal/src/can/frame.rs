//! CAN identifiers and frames: classic CAN 2.0 (data and remote) and CAN FD.
//!
//! [`CanFrame`] is a fixed-size `Copy` value (no heap) that can only be built through checked
//! constructors, so every frame in the program is valid: the identifier fits its format, the
//! payload length is legal for the frame kind, and FD-only flags never appear on classic frames.
//! Its [`Display`](fmt::Display) output matches `candump`'s compact form (`123#0096`,
//! `18FF50E5#AABB`, `123#R`, `123##1AABB`), so logs can be compared with the Linux tools.

use std::fmt;

/// Largest standard (11-bit) identifier, `0x7FF`.
pub const STANDARD_ID_MAX: u16 = 0x7FF;
/// Largest extended (29-bit) identifier, `0x1FFF_FFFF`.
pub const EXTENDED_ID_MAX: u32 = 0x1FFF_FFFF;
/// Largest payload of a classic CAN 2.0 frame, in bytes.
pub const CLASSIC_MAX_LEN: usize = 8;
/// Largest payload of a CAN FD frame, in bytes.
pub const FD_MAX_LEN: usize = 64;
/// The payload lengths a CAN FD frame may have, in bytes (DLC 0–15 map to these).
pub const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// A CAN identifier: 11-bit standard or 29-bit extended.
///
/// The variants are public for pattern matching. Build values with [`CanId::standard`] /
/// [`CanId::extended`], which check the range; [`CanFrame`]'s constructors check it again, so an
/// out-of-range identifier can never end up inside a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CanId {
    /// Standard frame format (SFF), `0..=0x7FF`.
    Standard(u16),
    /// Extended frame format (EFF), `0..=0x1FFF_FFFF`.
    Extended(u32),
}

impl CanId {
    /// A standard identifier, or [`FrameError::StandardIdOutOfRange`] if `raw > 0x7FF`.
    pub const fn standard(raw: u16) -> Result<Self, FrameError> {
        if raw > STANDARD_ID_MAX {
            return Err(FrameError::StandardIdOutOfRange(raw));
        }
        Ok(Self::Standard(raw))
    }

    /// An extended identifier, or [`FrameError::ExtendedIdOutOfRange`] if `raw > 0x1FFF_FFFF`.
    pub const fn extended(raw: u32) -> Result<Self, FrameError> {
        if raw > EXTENDED_ID_MAX {
            return Err(FrameError::ExtendedIdOutOfRange(raw));
        }
        Ok(Self::Extended(raw))
    }

    /// The numeric identifier without any format flag.
    pub const fn raw(self) -> u32 {
        match self {
            Self::Standard(raw) => raw as u32,
            Self::Extended(raw) => raw,
        }
    }

    /// True for a 29-bit extended identifier.
    pub const fn is_extended(self) -> bool {
        matches!(self, Self::Extended(_))
    }

    /// `Ok(self)` when the value is within its format's range (the variants are public, so a
    /// hand-built `CanId::Standard(0xFFFF)` is possible and must be rejected before use).
    pub const fn validated(self) -> Result<Self, FrameError> {
        match self {
            Self::Standard(raw) => Self::standard(raw),
            Self::Extended(raw) => Self::extended(raw),
        }
    }
}

impl fmt::Display for CanId {
    /// candump style: 3 hex digits for standard, 8 for extended identifiers (upper case).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Standard(raw) => write!(f, "{raw:03X}"),
            Self::Extended(raw) => write!(f, "{raw:08X}"),
        }
    }
}

/// Why a frame could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// A standard identifier above `0x7FF`.
    StandardIdOutOfRange(u16),
    /// An extended identifier above `0x1FFF_FFFF`.
    ExtendedIdOutOfRange(u32),
    /// More payload than the frame kind allows (`max` is 8 for classic, 64 for FD).
    DataTooLong {
        /// Payload length given, in bytes.
        len: usize,
        /// Largest allowed length for this frame kind, in bytes.
        max: usize,
    },
    /// A CAN FD payload length that no DLC encodes (valid: 0–8, 12, 16, 20, 24, 32, 48, 64).
    InvalidFdLength(usize),
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::StandardIdOutOfRange(raw) => {
                write!(
                    f,
                    "standard CAN id {raw:#X} exceeds 0x7FF (use an extended id)"
                )
            }
            Self::ExtendedIdOutOfRange(raw) => {
                write!(f, "extended CAN id {raw:#X} exceeds 0x1FFFFFFF")
            }
            Self::DataTooLong { len, max } => {
                write!(f, "CAN payload of {len} bytes exceeds the {max}-byte limit")
            }
            Self::InvalidFdLength(len) => write!(
                f,
                "{len} bytes is not a CAN FD length (0-8, 12, 16, 20, 24, 32, 48 or 64)"
            ),
        }
    }
}

impl std::error::Error for FrameError {}

/// What kind of frame a [`CanFrame`] is, with the kind-specific flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// Classic CAN 2.0 data frame, 0–8 payload bytes.
    Classic,
    /// Classic CAN 2.0 remote transmission request: no payload, a requested length (DLC) 0–8.
    Remote {
        /// Requested data length code, 0–8.
        dlc: u8,
    },
    /// CAN FD data frame (FD has no remote frames).
    Fd {
        /// Bit rate switch: the data phase was sent at the higher data bit rate.
        brs: bool,
        /// Error state indicator: the transmitter was error-passive.
        esi: bool,
    },
}

/// One CAN frame: identifier, kind/flags and up to 64 payload bytes, stored inline.
///
/// Bytes past [`len`](Self::len) are always zero, so the derived equality and hashing compare
/// exactly the visible content.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: CanId,
    kind: FrameKind,
    len: u8,
    data: [u8; FD_MAX_LEN],
}

impl CanFrame {
    /// A classic CAN 2.0 data frame with 0–8 payload bytes.
    pub fn new(id: CanId, data: &[u8]) -> Result<Self, FrameError> {
        if data.len() > CLASSIC_MAX_LEN {
            return Err(FrameError::DataTooLong {
                len: data.len(),
                max: CLASSIC_MAX_LEN,
            });
        }
        Self::build(id, FrameKind::Classic, data)
    }

    /// A classic remote transmission request asking for `dlc` (0–8) bytes; it carries no data.
    pub fn new_remote(id: CanId, dlc: u8) -> Result<Self, FrameError> {
        if usize::from(dlc) > CLASSIC_MAX_LEN {
            return Err(FrameError::DataTooLong {
                len: usize::from(dlc),
                max: CLASSIC_MAX_LEN,
            });
        }
        Self::build(id, FrameKind::Remote { dlc }, &[])
    }

    /// A CAN FD data frame; `data.len()` must be one of [`FD_LENGTHS`].
    pub fn new_fd(id: CanId, data: &[u8], brs: bool, esi: bool) -> Result<Self, FrameError> {
        if data.len() > FD_MAX_LEN {
            return Err(FrameError::DataTooLong {
                len: data.len(),
                max: FD_MAX_LEN,
            });
        }
        if !is_valid_fd_len(data.len()) {
            return Err(FrameError::InvalidFdLength(data.len()));
        }
        Self::build(id, FrameKind::Fd { brs, esi }, data)
    }

    /// Common constructor; the caller has checked `data.len()` for the kind.
    fn build(id: CanId, kind: FrameKind, data: &[u8]) -> Result<Self, FrameError> {
        let id = id.validated()?;
        let mut storage = [0u8; FD_MAX_LEN];
        storage[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            kind,
            // Callers bound `data.len()` by 64, so this never truncates.
            len: data.len() as u8,
            data: storage,
        })
    }

    /// The frame's identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// The frame's kind and kind-specific flags.
    pub fn kind(&self) -> FrameKind {
        self.kind
    }

    /// The payload (empty for remote frames).
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// Payload length in bytes (0 for remote frames; see [`dlc`](Self::dlc)).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// True when the frame carries no payload bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The length field as sent on the bus: the payload length, or a remote frame's requested
    /// length.
    pub fn dlc(&self) -> u8 {
        match self.kind {
            FrameKind::Remote { dlc } => dlc,
            _ => self.len,
        }
    }

    /// True for a CAN FD frame.
    pub fn is_fd(&self) -> bool {
        matches!(self.kind, FrameKind::Fd { .. })
    }

    /// True for a classic remote transmission request.
    pub fn is_remote(&self) -> bool {
        matches!(self.kind, FrameKind::Remote { .. })
    }

    /// Bit rate switch flag (always false for classic frames).
    pub fn is_brs(&self) -> bool {
        matches!(self.kind, FrameKind::Fd { brs: true, .. })
    }

    /// Error state indicator flag (always false for classic frames).
    pub fn is_esi(&self) -> bool {
        matches!(self.kind, FrameKind::Fd { esi: true, .. })
    }
}

/// True when `len` bytes is a legal CAN FD payload length.
pub fn is_valid_fd_len(len: usize) -> bool {
    FD_LENGTHS.contains(&len)
}

impl fmt::Display for CanFrame {
    /// candump's compact format: `ID#DATA`, `ID#R[dlc]`, `ID##<flags hex>DATA`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}#", self.id)?;
        match self.kind {
            FrameKind::Classic => {}
            FrameKind::Remote { dlc } => {
                f.write_str("R")?;
                if dlc > 0 {
                    write!(f, "{dlc}")?;
                }
            }
            FrameKind::Fd { brs, esi } => {
                let flags = u8::from(brs) | (u8::from(esi) << 1);
                write!(f, "#{flags:X}")?;
            }
        }
        self.data().iter().try_for_each(|b| write!(f, "{b:02X}"))
    }
}

impl fmt::Debug for CanFrame {
    /// Same text as `Display`, so assertion failures read like candump lines.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "CanFrame({self})")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn std_id(raw: u16) -> CanId {
        CanId::standard(raw).unwrap()
    }

    #[test]
    fn id_constructors_check_range() {
        assert_eq!(CanId::standard(0x7FF), Ok(CanId::Standard(0x7FF)));
        assert_eq!(
            CanId::standard(0x800),
            Err(FrameError::StandardIdOutOfRange(0x800))
        );
        assert_eq!(
            CanId::extended(0x1FFF_FFFF),
            Ok(CanId::Extended(0x1FFF_FFFF))
        );
        assert_eq!(
            CanId::extended(0x2000_0000),
            Err(FrameError::ExtendedIdOutOfRange(0x2000_0000))
        );
    }

    #[test]
    fn hand_built_out_of_range_id_is_rejected_by_frame() {
        let err = CanFrame::new(CanId::Standard(0x800), &[]).unwrap_err();
        assert_eq!(err, FrameError::StandardIdOutOfRange(0x800));
        let err = CanFrame::new_fd(CanId::Extended(u32::MAX), &[], false, false).unwrap_err();
        assert_eq!(err, FrameError::ExtendedIdOutOfRange(u32::MAX));
    }

    #[test]
    fn classic_frame_keeps_data_and_rejects_nine_bytes() {
        let f = CanFrame::new(std_id(0x111), &[0, 0x96]).unwrap();
        assert_eq!(f.data(), &[0, 0x96]);
        assert_eq!(
            (f.len(), f.dlc(), f.is_fd(), f.is_remote()),
            (2, 2, false, false)
        );
        let err = CanFrame::new(std_id(0x111), &[0; 9]).unwrap_err();
        assert_eq!(err, FrameError::DataTooLong { len: 9, max: 8 });
    }

    #[test]
    fn fd_frame_accepts_only_dlc_lengths() {
        for len in 0..=70 {
            let res = CanFrame::new_fd(std_id(1), &vec![0xAB; len], true, false);
            let expect_ok = FD_LENGTHS.contains(&len);
            assert_eq!(res.is_ok(), expect_ok, "len {len}");
        }
        let f = CanFrame::new_fd(std_id(1), &[1; 12], true, true).unwrap();
        assert!(f.is_fd() && f.is_brs() && f.is_esi());
        assert_eq!(
            CanFrame::new_fd(std_id(1), &[0; 9], false, false),
            Err(FrameError::InvalidFdLength(9))
        );
        assert_eq!(
            CanFrame::new_fd(std_id(1), &[0; 65], false, false),
            Err(FrameError::DataTooLong { len: 65, max: 64 })
        );
    }

    #[test]
    fn remote_frame_has_dlc_but_no_data() {
        let f = CanFrame::new_remote(std_id(0x7FF), 3).unwrap();
        assert!(f.is_remote() && f.is_empty());
        assert_eq!(f.dlc(), 3);
        assert!(CanFrame::new_remote(std_id(1), 9).is_err());
    }

    #[test]
    fn display_matches_candump() {
        let motion = CanFrame::new(std_id(0x123), &[0, 0x96, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(motion.to_string(), "123#0096000000000000");
        let ext = CanFrame::new(CanId::extended(0x18FF_50E5).unwrap(), &[0xAA, 0xBB]).unwrap();
        assert_eq!(ext.to_string(), "18FF50E5#AABB");
        let fd = CanFrame::new_fd(std_id(0x123), &[0x11, 0x22], true, false).unwrap();
        assert_eq!(fd.to_string(), "123##11122");
        let fd_esi = CanFrame::new_fd(std_id(0x5), &[], false, true).unwrap();
        assert_eq!(fd_esi.to_string(), "005##2");
        assert_eq!(
            CanFrame::new_remote(std_id(0x42), 0).unwrap().to_string(),
            "042#R"
        );
        assert_eq!(
            CanFrame::new_remote(std_id(0x42), 4).unwrap().to_string(),
            "042#R4"
        );
        assert_eq!(CanFrame::new(std_id(0x1), &[]).unwrap().to_string(), "001#");
    }

    #[test]
    fn equality_distinguishes_kind_and_flags() {
        let a = CanFrame::new(std_id(1), &[1, 2]).unwrap();
        let b = CanFrame::new_fd(std_id(1), &[1, 2], false, false).unwrap();
        let c = CanFrame::new(CanId::extended(1).unwrap(), &[1, 2]).unwrap();
        assert_ne!(a, b);
        assert_ne!(a, c);
        assert_eq!(a, CanFrame::new(std_id(1), &[1, 2]).unwrap());
    }
}
