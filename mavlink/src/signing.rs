//! MAVLink 2 message signing: a shared 32-byte secret key authenticates frames.
//!
//! A signed frame ends with 13 bytes: the sender's link id (1), a 48-bit timestamp in units of
//! 10 µs since 2015-01-01 00:00:00 UTC (6, little-endian) and the first 6 bytes of
//! SHA-256(key ‖ frame from the magic through the CRC ‖ link id ‖ timestamp). Incompatibility
//! flag bit 0 marks the frame as signed; the CRC covers that flag, not the signature.
//!
//! Accepting a signed frame ([`Verifier::check`]), as the specification lays down:
//! - its signature must match the key;
//! - within one *stream* — (system id, component id, link id) — timestamps must strictly
//!   increase, so a recorded frame replayed later is refused;
//! - a stream not seen before must not be older than one minute behind the newest timestamp
//!   this side knows (its own clock, or the newest it accepted), so old recordings of a
//!   forgotten stream are refused too.
//!
//! Signing ([`Signer::sign`]) stamps each frame with a timestamp at least the wall clock and
//! strictly above the previous one.

use sha2::{Digest, Sha256};
use std::fmt;
use std::time::{SystemTime, UNIX_EPOCH};

use crate::frame::{FrameRef, SIGNATURE_LEN};

/// 2015-01-01 00:00:00 UTC as Unix seconds: the epoch of signing timestamps.
const SIGNING_EPOCH: u64 = 1_420_070_400;
/// One minute in timestamp units (10 µs).
const ONE_MINUTE: u64 = 60 * 100_000;
/// Streams a [`Verifier`] remembers; beyond this the one heard from least recently is
/// forgotten (it then counts as new again, and must pass the one-minute rule).
pub const MAX_STREAMS: usize = 64;

/// A 32-byte MAVLink signing key. Its `Debug` shows only a fingerprint.
#[derive(Clone, PartialEq, Eq)]
pub struct SecretKey([u8; 32]);

impl SecretKey {
    /// A key from its 32 bytes.
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        SecretKey(bytes)
    }

    /// The key MAVProxy (`signing setup PASSPHRASE`) and Mission Planner derive from a
    /// passphrase: SHA-256 of its bytes.
    pub fn from_passphrase(passphrase: &str) -> Self {
        SecretKey(Sha256::digest(passphrase.as_bytes()).into())
    }

    /// The key's bytes (for writing its file).
    pub fn as_bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// The key as 64 lower-case hex digits (pymavlink's `setup_signing` takes these bytes).
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// A short public name of the key: the first 8 hex digits of SHA-256(key). It tells two
    /// keys apart without revealing either.
    pub fn fingerprint(&self) -> String {
        Sha256::digest(self.0)[..4]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The 6 signature bytes over `signed` (a frame through its timestamp).
    fn signature(&self, signed: &[u8]) -> [u8; 6] {
        let digest = Sha256::new()
            .chain_update(self.0)
            .chain_update(signed)
            .finalize();
        let mut value = [0u8; 6];
        value.copy_from_slice(&digest[..6]);
        value
    }
}

impl fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "SecretKey({})", self.fingerprint())
    }
}

/// The signing clock now: 10 µs units since 2015-01-01 UTC; 0 if the wall clock is earlier
/// (a computer without a real-time clock that has not synchronised yet).
pub fn timestamp_now() -> u64 {
    let since_unix = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    let micros = since_unix
        .as_micros()
        .saturating_sub(u128::from(SIGNING_EPOCH) * 1_000_000);
    u64::try_from(micros / 10).unwrap_or(u64::MAX) & 0xFFFF_FFFF_FFFF
}

/// Signs the frames one side sends.
#[derive(Debug)]
pub struct Signer {
    key: SecretKey,
    link_id: u8,
    last: u64,
}

impl Signer {
    /// A signer with `key` that names its link `link_id`.
    pub fn new(key: SecretKey, link_id: u8) -> Self {
        Signer {
            key,
            link_id,
            last: 0,
        }
    }

    /// Fills the signature trailer of `frame`, a complete MAVLink 2 frame whose last
    /// [`SIGNATURE_LEN`] bytes are reserved for it (and whose signed flag is set).
    pub fn sign(&mut self, frame: &mut [u8]) {
        let stamp = timestamp_now().max(self.last + 1);
        self.last = stamp;
        let trailer = frame.len() - SIGNATURE_LEN;
        frame[trailer] = self.link_id;
        frame[trailer + 1..trailer + 7].copy_from_slice(&stamp.to_le_bytes()[..6]);
        let value = self.key.signature(&frame[..trailer + 7]);
        frame[trailer + 7..].copy_from_slice(&value);
    }
}

/// How a received frame stands with respect to the key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    /// Signed with the key, and new.
    Valid,
    /// Not signed (or MAVLink 1, which cannot be).
    Unsigned,
    /// Signed, but not with this key (or altered on the way).
    BadSignature,
    /// Signed with the key, but not newer than what its stream already sent: a replay.
    Replayed,
    /// Signed with the key, a stream not seen before, but more than a minute older than the
    /// newest timestamp known here: an old recording.
    Stale,
}

/// One stream's newest accepted timestamp.
#[derive(Clone, Copy, Debug)]
struct Stream {
    system_id: u8,
    component_id: u8,
    link_id: u8,
    last: u64,
}

/// Checks received frames against a key, per stream, refusing replays.
#[derive(Debug)]
pub struct Verifier {
    key: SecretKey,
    streams: Vec<Stream>,
    newest: u64,
}

impl Verifier {
    /// A verifier for `key` that has seen nothing yet. `newest` is the newest timestamp known
    /// from an earlier run (0 if none): with it, frames recorded before a restart stay refused
    /// even on a computer whose clock is behind.
    pub fn new(key: SecretKey, newest: u64) -> Self {
        Verifier {
            key,
            streams: Vec::with_capacity(MAX_STREAMS),
            newest,
        }
    }

    /// The key frames are checked against.
    pub fn key(&self) -> &SecretKey {
        &self.key
    }

    /// The newest timestamp known here (worth keeping across restarts).
    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// Checks `frame`; a [`Check::Valid`] frame advances its stream.
    pub fn check(&mut self, frame: &FrameRef<'_>) -> Check {
        let Some(signature) = frame.signature() else {
            return Check::Unsigned;
        };
        if self.key.signature(frame.signed_part()) != signature.value {
            return Check::BadSignature;
        }
        self.newest = self.newest.max(timestamp_now());
        let key = (frame.system_id(), frame.component_id(), signature.link_id);
        let stamp = signature.timestamp;
        match self.stream(key) {
            Some(i) if stamp <= self.streams[i].last => return Check::Replayed,
            Some(i) => self.streams[i].last = stamp,
            None if stamp + ONE_MINUTE < self.newest => return Check::Stale,
            None => self.remember(key, stamp),
        }
        self.newest = self.newest.max(stamp);
        Check::Valid
    }

    fn stream(&self, (system_id, component_id, link_id): (u8, u8, u8)) -> Option<usize> {
        self.streams.iter().position(|s| {
            (s.system_id, s.component_id, s.link_id) == (system_id, component_id, link_id)
        })
    }

    fn remember(&mut self, (system_id, component_id, link_id): (u8, u8, u8), last: u64) {
        let stream = Stream {
            system_id,
            component_id,
            link_id,
            last,
        };
        if self.streams.len() < MAX_STREAMS {
            self.streams.push(stream);
        } else if let Some(oldest) = self.streams.iter_mut().min_by_key(|s| s.last) {
            *oldest = stream;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::{Encoder, Sender};
    use crate::frame::{Candidate, candidate};
    use mavlink::dialects::ardupilotmega::{HEARTBEAT_DATA, MavMessage};

    const GCS: Sender = Sender {
        system_id: 255,
        component_id: 190,
    };

    fn key() -> SecretKey {
        SecretKey::from_passphrase("correct horse")
    }

    fn beat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn check(verifier: &mut Verifier, bytes: &[u8]) -> Check {
        match candidate(bytes) {
            Candidate::Frame(frame) => verifier.check(&frame),
            other => panic!("not a frame: {other:?}"),
        }
    }

    #[test]
    fn the_passphrase_key_is_sha256_of_the_passphrase() {
        // SHA-256("abc"), the FIPS 180-2 example.
        assert_eq!(
            SecretKey::from_passphrase("abc").to_hex(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(format!("{:?}", key()).len(), "SecretKey(12345678)".len());
    }

    #[test]
    fn a_signed_frame_verifies_once_and_a_replay_is_refused() {
        let mut encoder = Encoder::signing(GCS, Signer::new(key(), 3));
        let mut verifier = Verifier::new(key(), 0);
        let first = encoder.encode(&beat());
        let second = encoder.encode(&beat());
        assert_eq!(check(&mut verifier, first.as_slice()), Check::Valid);
        assert_eq!(check(&mut verifier, second.as_slice()), Check::Valid);
        assert_eq!(check(&mut verifier, first.as_slice()), Check::Replayed);
        assert_eq!(check(&mut verifier, second.as_slice()), Check::Replayed);
    }

    #[test]
    fn another_key_or_a_changed_byte_is_a_bad_signature() {
        let mut encoder = Encoder::signing(GCS, Signer::new(key(), 0));
        let mut verifier = Verifier::new(SecretKey::from_passphrase("other"), 0);
        assert_eq!(
            check(&mut verifier, encoder.encode(&beat()).as_slice()),
            Check::BadSignature
        );
        let mut verifier = Verifier::new(key(), 0);
        let mut bytes = encoder.encode(&beat()).to_vec();
        let stamp = bytes.len() - 12;
        bytes[stamp] ^= 1; // the timestamp is covered by the signature
        assert_eq!(check(&mut verifier, &bytes), Check::BadSignature);
        let unsigned = Encoder::new(GCS).encode(&beat());
        assert_eq!(check(&mut verifier, unsigned.as_slice()), Check::Unsigned);
    }

    #[test]
    fn a_new_stream_older_than_a_minute_is_stale_and_streams_are_separate() {
        let mut old = Encoder::signing(GCS, Signer::new(key(), 1));
        let recorded = old.encode(&beat());
        let mut verifier = Verifier::new(key(), timestamp_now() + 2 * ONE_MINUTE);
        assert_eq!(check(&mut verifier, recorded.as_slice()), Check::Stale);
        // Another link id is another stream; so is another component.
        let mut verifier = Verifier::new(key(), 0);
        let mut a = Encoder::signing(GCS, Signer::new(key(), 1));
        let mut b = Encoder::signing(GCS, Signer::new(key(), 2));
        let late_b = b.encode(&beat());
        let early_a = a.encode(&beat());
        assert_eq!(check(&mut verifier, late_b.as_slice()), Check::Valid);
        assert_eq!(check(&mut verifier, early_a.as_slice()), Check::Valid);
    }

    #[test]
    fn the_stream_table_is_bounded() {
        let mut verifier = Verifier::new(key(), 0);
        for component in 0..=255u8 {
            let sender = Sender {
                system_id: 9,
                component_id: component,
            };
            let mut encoder = Encoder::signing(sender, Signer::new(key(), 0));
            assert_eq!(
                check(&mut verifier, encoder.encode(&beat()).as_slice()),
                Check::Valid
            );
        }
        assert_eq!(verifier.streams.len(), MAX_STREAMS);
    }
}
