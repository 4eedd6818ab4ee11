//! MAVLink 2 message signing on the GCS links (`docs/reliability.md`,
//! <https://mavlink.io/en/guide/message_signing.html>).
//!
//! With a key (`autopilot --signing-key FILE`, `sil up --signing-key FILE`), every frame the
//! autopilot sends on a GCS link is signed (link id = the link's index), and every frame it
//! receives must carry a valid signature from the same key, with a timestamp newer than the
//! last one accepted from that (link id, system, component) stream. Anything else is refused
//! before the protocol sees it — it does not move the peer table, keep the GCS link alive,
//! or get an answer — and counted by reason in [`super::LinkCounters`]: unsigned, bad
//! signature, replayed (an old or repeated timestamp).
//!
//! The rules are MAVLink's (and the `mavlink` crate's and pymavlink's): the signature is the
//! first 48 bits of SHA-256(key ‖ frame up to the checksum ‖ link id ‖ timestamp); the
//! timestamp counts 10 µs since 2015-01-01 00:00 UTC; a stream never seen before is accepted
//! only if its timestamp is within one minute of ours; ours never goes back and grows by at
//! least one per frame sent.
//!
//! The key file holds the 32-byte secret as 64 hexadecimal digits (surrounding whitespace and
//! a `0x` prefix are allowed), e.g. made with `openssl rand -hex 32 > key.hex`; pymavlink's
//! `setup_signing(bytes.fromhex(...))` takes the same bytes.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, Message};
use std::collections::HashMap;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

/// The signing timestamp's epoch, 2015-01-01 00:00 UTC, in Unix seconds.
const EPOCH_2015_UNIX_S: u64 = 1_420_070_400;
/// A new stream's timestamp may lag ours by at most one minute [10 µs].
const NEW_STREAM_WINDOW: u64 = 60 * 100_000;
/// `MAVLINK_IFLAG_SIGNED`.
const IFLAG_SIGNED: u8 = 0x01;
/// Bytes from the marker to the payload in a MAVLink 2 frame.
const V2_HEADER: usize = 10;
/// Signature block: link id, 48-bit timestamp, 48-bit signature.
const SIGNATURE_LEN: usize = 13;

/// The 32-byte secret key of a signed link. Its `Debug` form does not show the key.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

/// Why a key file was refused.
#[derive(Debug, thiserror::Error)]
pub enum SigningKeyError {
    /// The file cannot be read.
    #[error("signing key {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not 64 hexadecimal digits.
    #[error("signing key{where_}: expected 64 hexadecimal digits (32 bytes), {what}")]
    Format {
        /// " FILE" when it came from a file.
        where_: String,
        /// What was found.
        what: String,
    },
}

impl SigningKey {
    /// A key from its 32 bytes.
    pub fn new(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    /// The key's bytes.
    pub fn bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// Parses 64 hexadecimal digits (whitespace around them and a `0x` prefix are allowed).
    pub fn from_hex(text: &str) -> Result<Self, SigningKeyError> {
        Self::parse(text, "")
    }

    fn parse(text: &str, where_: &str) -> Result<Self, SigningKeyError> {
        let t = text.trim();
        let t = t
            .strip_prefix("0x")
            .or_else(|| t.strip_prefix("0X"))
            .unwrap_or(t);
        let err = |what: String| SigningKeyError::Format {
            where_: where_.to_string(),
            what,
        };
        if t.len() != 64 {
            return Err(err(format!("got {} characters", t.len())));
        }
        let mut key = [0u8; 32];
        for (i, b) in key.iter_mut().enumerate() {
            let pair = &t[2 * i..2 * i + 2];
            *b = u8::from_str_radix(pair, 16)
                .map_err(|_| err(format!("`{pair}` at position {} is not hexadecimal", 2 * i)))?;
        }
        Ok(Self(key))
    }

    /// Reads a key file (see the module docs for the format).
    pub fn load(path: &Path) -> Result<Self, SigningKeyError> {
        let text = std::fs::read_to_string(path).map_err(|source| SigningKeyError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &format!(" {}", path.display()))
    }
}

/// What [`LinkSigning::verify`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Verdict {
    /// Signed with our key, newer than the stream's last frame: accept.
    Accept,
    /// Not signed.
    Unsigned,
    /// Signed, but not with our key (or altered).
    BadSignature,
    /// Signed with our key, but not newer than what this stream already sent (a replay), or
    /// a new stream more than a minute behind.
    Replay,
}

/// Now as a signing timestamp [10 µs since 2015].
pub fn timestamp_now() -> u64 {
    let us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    us.saturating_sub(EPOCH_2015_UNIX_S * 1_000_000) / 10
}

/// The signing state of one GCS link.
#[derive(Debug, Clone)]
pub struct LinkSigning {
    key: SigningKey,
    link_id: u8,
    /// Our timestamp: the latest of the clock, frames sent, and frames accepted.
    timestamp: u64,
    /// Last accepted timestamp per (link id, system, component).
    streams: HashMap<(u8, u8, u8), u64>,
}

/// At most this many streams are remembered per link (a flood of signed frames from made-up
/// senders cannot grow the table without end; beyond it new streams are refused).
pub const MAX_STREAMS: usize = 256;

impl LinkSigning {
    /// Signing with `key` as link `link_id`.
    pub fn new(key: SigningKey, link_id: u8) -> Self {
        Self {
            key,
            link_id,
            timestamp: timestamp_now(),
            streams: HashMap::new(),
        }
    }

    fn raw(frame: &[u8]) -> Option<MAVLinkV2MessageRaw> {
        let mut raw = MAVLinkV2MessageRaw::new();
        let buf = raw.as_mut_slice();
        if frame.len() > buf.len() || frame.first() != Some(&0xFD) {
            return None;
        }
        buf[..frame.len()].copy_from_slice(frame);
        Some(raw)
    }

    /// Checks one received frame (whole, as framed by `frame::parse_frame`).
    pub fn verify(&mut self, frame: &[u8]) -> Verdict {
        if frame.len() < V2_HEADER + 2 + SIGNATURE_LEN
            || frame[0] != 0xFD
            || frame[2] & IFLAG_SIGNED == 0
        {
            return Verdict::Unsigned;
        }
        let Some(raw) = Self::raw(frame) else {
            return Verdict::Unsigned;
        };
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key.0, &mut sig);
        if sig != raw.signature_value() {
            return Verdict::BadSignature;
        }
        self.timestamp = self.timestamp.max(timestamp_now());
        let ts = raw.signature_timestamp();
        let stream = (raw.signature_link_id(), frame[5], frame[6]);
        match self.streams.get(&stream) {
            Some(&last) if ts <= last => return Verdict::Replay,
            Some(_) => {}
            None => {
                if ts + NEW_STREAM_WINDOW < self.timestamp || self.streams.len() >= MAX_STREAMS {
                    return Verdict::Replay;
                }
            }
        }
        self.streams.insert(stream, ts);
        self.timestamp = self.timestamp.max(ts);
        Verdict::Accept
    }

    /// Signs `frame` (an unsigned MAVLink 2 frame, as `frame::Encoder` writes it) in place:
    /// sets the signed flag, recomputes the checksum, appends link id, timestamp, signature.
    /// A frame that is not an unsigned MAVLink 2 frame is left as it is.
    pub fn sign(&mut self, frame: &mut Vec<u8>) {
        if frame.len() < V2_HEADER + 2 || frame[0] != 0xFD || frame[2] & IFLAG_SIGNED != 0 {
            return;
        }
        let len = usize::from(frame[1]);
        let crc_at = V2_HEADER + len;
        if frame.len() != crc_at + 2 {
            return;
        }
        frame[2] |= IFLAG_SIGNED;
        let msgid = u32::from_le_bytes([frame[7], frame[8], frame[9], 0]);
        let crc = mavlink::calculate_crc(&frame[1..crc_at], MavMessage::extra_crc(msgid));
        frame[crc_at..crc_at + 2].copy_from_slice(&crc.to_le_bytes());
        self.timestamp = (self.timestamp + 1).max(timestamp_now());
        frame.push(self.link_id);
        frame.extend_from_slice(&self.timestamp.to_le_bytes()[..6]);
        frame.extend_from_slice(&[0u8; 6]);
        let Some(raw) = Self::raw(frame) else { return };
        let mut sig = [0u8; 6];
        raw.calculate_signature(&self.key.0, &mut sig);
        let at = frame.len() - 6;
        frame[at..].copy_from_slice(&sig);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{Encoder, Parsed, parse_frame};
    use mavlink::dialects::common::HEARTBEAT_DATA;

    fn frame(sys: u8) -> Vec<u8> {
        let mut out = Vec::new();
        Encoder::new(sys, 190).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()), &mut out);
        out
    }

    fn key(b: u8) -> SigningKey {
        SigningKey::new([b; 32])
    }

    #[test]
    fn a_signed_frame_parses_verifies_once_and_its_replay_and_other_keys_are_refused() {
        let mut tx = LinkSigning::new(key(7), 3);
        let mut rx = LinkSigning::new(key(7), 0);
        let mut f = frame(255);
        tx.sign(&mut f);
        assert_eq!(f.len(), frame(255).len() + SIGNATURE_LEN);
        let (used, parsed) = parse_frame(&f);
        assert_eq!(used, f.len());
        assert!(matches!(parsed, Parsed::Frame(_)), "{parsed:?}");
        assert_eq!(rx.verify(&f), Verdict::Accept);
        assert_eq!(rx.verify(&f), Verdict::Replay, "the same frame again");
        let mut g = frame(255);
        tx.sign(&mut g);
        assert_eq!(rx.verify(&g), Verdict::Accept, "a newer one");
        assert_eq!(rx.verify(&frame(255)), Verdict::Unsigned);
        let mut other = frame(255);
        LinkSigning::new(key(8), 3).sign(&mut other);
        assert_eq!(rx.verify(&other), Verdict::BadSignature);
        let mut altered = frame(254);
        tx.sign(&mut altered);
        altered[12] ^= 1;
        assert_eq!(rx.verify(&altered), Verdict::BadSignature);
    }

    #[test]
    fn a_new_stream_more_than_a_minute_old_is_refused_and_the_table_is_bounded() {
        let mut rx = LinkSigning::new(key(1), 0);
        let mut f = frame(200);
        let mut tx = LinkSigning::new(key(1), 0);
        tx.sign(&mut f);
        // Rewrite the timestamp to two minutes ago and sign again by hand.
        let ts_at = f.len() - 12;
        let stale = timestamp_now() - 2 * NEW_STREAM_WINDOW;
        f[ts_at..ts_at + 6].copy_from_slice(&stale.to_le_bytes()[..6]);
        let mut raw = LinkSigning::raw(&f).unwrap();
        let mut sig = [0u8; 6];
        raw.calculate_signature(&key(1).0, &mut sig);
        raw.signature_value_mut().copy_from_slice(&sig);
        let n = f.len();
        f.copy_from_slice(&raw.as_slice()[..n]);
        assert_eq!(rx.verify(&f), Verdict::Replay);
        for sys in 0..=255u8 {
            let mut g = frame(sys);
            tx.sign(&mut g);
            let v = rx.verify(&g);
            assert_eq!(v, Verdict::Accept, "stream {sys}");
        }
        let mut g = Vec::new();
        Encoder::new(9, 9).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()), &mut g);
        tx.sign(&mut g);
        assert_eq!(
            rx.verify(&g),
            Verdict::Replay,
            "table full: {}",
            rx.streams.len()
        );
    }

    #[test]
    fn key_files_are_64_hex_digits() {
        let k = SigningKey::from_hex(&format!("0x{}\n", "ab".repeat(32))).unwrap();
        assert_eq!(k.bytes(), &[0xAB; 32]);
        let e = SigningKey::from_hex("abc").unwrap_err().to_string();
        assert_eq!(
            e,
            "signing key: expected 64 hexadecimal digits (32 bytes), got 3 characters"
        );
        let e = SigningKey::from_hex(&"zz".repeat(32))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`zz` at position 0"), "{e}");
        assert_eq!(format!("{k:?}"), "SigningKey(..)");
    }
}
