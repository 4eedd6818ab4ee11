//! MAVLink framing for the blocking sim-link transport: find frames in a byte buffer, check the
//! CRC, decode the payload, and say why bytes were dropped (so the caller can count them —
//! the `mavlink` crate's readers skip bad bytes silently). Encoding goes through the crate's
//! `MAVLinkV2MessageRaw`; sequence numbers are ours.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, calculate_crc};

/// MAVLink 1 start-of-frame marker.
const STX_V1: u8 = 0xFE;
/// MAVLink 2 start-of-frame marker.
const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame carries a 13-byte signature.
const IFLAG_SIGNED: u8 = 0x01;
/// Bytes from the marker to the payload, MAVLink 2 (STX, len, incompat, compat, seq, sys,
/// comp, msgid×3).
const V2_PAYLOAD_OFFSET: usize = 10;
/// Same for MAVLink 1 (STX, len, seq, sys, comp, msgid).
const V1_PAYLOAD_OFFSET: usize = 6;
/// Signature length of a signed MAVLink 2 frame.
const SIGNATURE_LEN: usize = 13;

/// One decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Sender and sequence.
    pub header: MavHeader,
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// The message.
    pub message: MavMessage,
}

/// Why bytes were dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropReason {
    /// Bytes before any start-of-frame marker.
    Garbage,
    /// A marker whose frame has a bad checksum (or a message id this dialect does not know):
    /// one byte is skipped to resynchronise.
    BadCrc,
    /// A MAVLink 2 frame with incompatibility flags this link does not implement.
    UnsupportedFlags,
    /// The checksum is right but the payload does not decode (e.g. an invalid enum value).
    Decode,
}

/// What [`parse_frame`] found at the start of a buffer.
// Frames stay unboxed: the lockstep path parses two per step and must not allocate.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Parsed {
    /// A frame.
    Frame(Frame),
    /// Bytes to drop, and why.
    Dropped(DropReason),
    /// The buffer holds the start of a frame (or nothing); more bytes are needed.
    Incomplete,
}

/// Parses the first item of `bytes`: returns how many bytes it used and what it was.
/// `Incomplete` always uses 0 bytes.
pub fn parse_frame(bytes: &[u8]) -> (usize, Parsed) {
    let Some(&first) = bytes.first() else {
        return (0, Parsed::Incomplete);
    };
    if first != STX_V1 && first != STX_V2 {
        let skip = bytes
            .iter()
            .position(|&b| b == STX_V1 || b == STX_V2)
            .unwrap_or(bytes.len());
        return (skip, Parsed::Dropped(DropReason::Garbage));
    }
    let (version, payload_offset) = if first == STX_V2 {
        (MavlinkVersion::V2, V2_PAYLOAD_OFFSET)
    } else {
        (MavlinkVersion::V1, V1_PAYLOAD_OFFSET)
    };
    if bytes.len() < payload_offset {
        return (0, Parsed::Incomplete);
    }
    let payload_len = usize::from(bytes[1]);
    let mut signature_len = 0;
    if version == MavlinkVersion::V2 {
        let incompat = bytes[2];
        if incompat & !IFLAG_SIGNED != 0 {
            return (1, Parsed::Dropped(DropReason::UnsupportedFlags));
        }
        if incompat & IFLAG_SIGNED != 0 {
            signature_len = SIGNATURE_LEN;
        }
    }
    let crc_at = payload_offset + payload_len;
    let frame_len = crc_at + 2 + signature_len;
    if bytes.len() < frame_len {
        return (0, Parsed::Incomplete);
    }
    let (sequence, system_id, component_id, message_id) = match version {
        MavlinkVersion::V2 => (
            bytes[4],
            bytes[5],
            bytes[6],
            u32::from_le_bytes([bytes[7], bytes[8], bytes[9], 0]),
        ),
        MavlinkVersion::V1 => (bytes[2], bytes[3], bytes[4], u32::from(bytes[5])),
    };
    let expected = u16::from_le_bytes([bytes[crc_at], bytes[crc_at + 1]]);
    let actual = calculate_crc(&bytes[1..crc_at], MavMessage::extra_crc(message_id));
    if actual != expected {
        return (1, Parsed::Dropped(DropReason::BadCrc));
    }
    match MavMessage::parse(version, message_id, &bytes[payload_offset..crc_at]) {
        Ok(message) => (
            frame_len,
            Parsed::Frame(Frame {
                header: MavHeader {
                    system_id: u32::from(system_id),
                    component_id,
                    sequence,
                },
                version,
                message,
            }),
        ),
        Err(_) => (frame_len, Parsed::Dropped(DropReason::Decode)),
    }
}

/// Encodes messages as MAVLink 2 frames from one system/component, numbering them.
#[derive(Debug, Clone)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl Encoder {
    /// An encoder for frames from `system_id`/`component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    /// Takes the next sequence number (for a frame built by other means, e.g. a
    /// `COMMAND_ACK` for a command id the dialect cannot name: `gcs::core::RawAck`).
    pub fn next_sequence(&mut self) -> u8 {
        let s = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        s
    }

    /// Appends one MAVLink 2 frame of `message` to `out` (no allocation once `out` has room).
    pub fn encode(&mut self, message: &MavMessage, out: &mut Vec<u8>) {
        let mut raw = MAVLinkV2MessageRaw::new();
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        raw.serialize_message(header, message);
        out.extend_from_slice(raw.raw_bytes());
        self.sequence = self.sequence.wrapping_add(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;

    fn heartbeat_bytes() -> Vec<u8> {
        let mut out = Vec::new();
        Encoder::new(1, 1).encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()), &mut out);
        out
    }

    #[test]
    fn round_trips_a_frame_and_reports_its_sender() {
        let bytes = heartbeat_bytes();
        let (used, parsed) = parse_frame(&bytes);
        assert_eq!(used, bytes.len());
        let Parsed::Frame(f) = parsed else {
            panic!("{parsed:?}")
        };
        assert_eq!((f.header.system_id, f.header.component_id), (1, 1));
        assert!(matches!(f.message, MavMessage::HEARTBEAT(_)));
    }

    #[test]
    fn garbage_then_frame_is_split_and_a_corrupt_frame_is_skipped_by_one_byte() {
        let mut bytes = b"hello".to_vec();
        bytes.extend(heartbeat_bytes());
        let (used, parsed) = parse_frame(&bytes);
        assert_eq!(
            (used, matches!(parsed, Parsed::Dropped(DropReason::Garbage))),
            (5, true)
        );
        let (_, parsed) = parse_frame(&bytes[5..]);
        assert!(matches!(parsed, Parsed::Frame(_)));

        let mut corrupt = heartbeat_bytes();
        corrupt[12] ^= 0xFF;
        let (used, parsed) = parse_frame(&corrupt);
        assert_eq!(
            (used, matches!(parsed, Parsed::Dropped(DropReason::BadCrc))),
            (1, true)
        );
    }

    #[test]
    fn a_truncated_frame_is_incomplete() {
        let bytes = heartbeat_bytes();
        for cut in [1, 5, bytes.len() - 1] {
            assert!(matches!(
                parse_frame(&bytes[..cut]),
                (0, Parsed::Incomplete)
            ));
        }
    }
}
