//! MAVLink FTP (`FILE_TRANSFER_PROTOCOL`, message 110) without a file service: every request is
//! answered at once, almost always with a NAK, so that a ground tool that tries FTP first
//! (MAVProxy's `@PARAM/param.pck` on connect, QGroundControl's `mftp://` metadata) falls back to
//! the message protocols straight away instead of waiting for its FTP timeout.
//!
//! Payload layout (<https://mavlink.io/en/services/ftp.html>, as PX4's `MavlinkFTP` and
//! MAVProxy's `mavproxy_ftp.py` pack it, little-endian): `seq_number` u16, `session` u8,
//! `opcode` u8, `size` u8, `req_opcode` u8, `burst_complete` u8, padding u8, `offset` u32, then
//! `data[239]`. A reply carries the request's `seq_number` + 1, its session and offset, opcode
//! ACK (128) or NAK (129), `req_opcode` = the request's opcode; a NAK has `size` 1 and the
//! error code in `data[0]`.

use mavlink::dialects::common::{FILE_TRANSFER_PROTOCOL_DATA, MavFtpErr, MavFtpOpcode};

/// Bytes of the FTP header before `data`.
pub const HEADER_LEN: usize = 12;
/// Largest `size` a request can declare: the 251-byte payload less the header.
pub const MAX_DATA_LEN: usize = 251 - HEADER_LEN;

const OP_NONE: u8 = MavFtpOpcode::MAV_FTP_OPCODE_NONE as u8;
const OP_TERMINATE_SESSION: u8 = MavFtpOpcode::MAV_FTP_OPCODE_TERMINATESESSION as u8;
const OP_RESET_SESSIONS: u8 = MavFtpOpcode::MAV_FTP_OPCODE_RESETSESSION as u8;
const OP_LIST_DIRECTORY: u8 = MavFtpOpcode::MAV_FTP_OPCODE_LISTDIRECTORY as u8;
const OP_OPEN_FILE_RO: u8 = MavFtpOpcode::MAV_FTP_OPCODE_OPENFILERO as u8;
const OP_READ_FILE: u8 = MavFtpOpcode::MAV_FTP_OPCODE_READFILE as u8;
const OP_WRITE_FILE: u8 = MavFtpOpcode::MAV_FTP_OPCODE_WRITEFILE as u8;
const OP_REMOVE_FILE: u8 = MavFtpOpcode::MAV_FTP_OPCODE_REMOVEFILE as u8;
const OP_REMOVE_DIRECTORY: u8 = MavFtpOpcode::MAV_FTP_OPCODE_REMOVEDIRECTORY as u8;
const OP_TRUNCATE_FILE: u8 = MavFtpOpcode::MAV_FTP_OPCODE_TRUNCATEFILE as u8;
const OP_RENAME: u8 = MavFtpOpcode::MAV_FTP_OPCODE_RENAME as u8;
const OP_CALC_FILE_CRC: u8 = MavFtpOpcode::MAV_FTP_OPCODE_CALCFILECRC as u8;
const OP_BURST_READ_FILE: u8 = MavFtpOpcode::MAV_FTP_OPCODE_BURSTREADFILE as u8;
/// ACK (128).
pub const OP_ACK: u8 = MavFtpOpcode::MAV_FTP_OPCODE_ACK as u8;
/// NAK (129).
pub const OP_NAK: u8 = MavFtpOpcode::MAV_FTP_OPCODE_NAK as u8;

/// The FTP header fields of a request that its answer depends on (`req_opcode`,
/// `burst_complete` and the padding byte are not read).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Sequence number.
    pub seq_number: u16,
    /// Session id.
    pub session: u8,
    /// Opcode.
    pub opcode: u8,
    /// Bytes of `data` used.
    pub size: u8,
    /// File offset.
    pub offset: u32,
}

impl Header {
    /// Reads the header from the first [`HEADER_LEN`] bytes.
    pub fn parse(payload: &[u8; 251]) -> Self {
        let p = payload;
        Self {
            seq_number: u16::from_le_bytes([p[0], p[1]]),
            session: p[2],
            opcode: p[3],
            size: p[4],
            offset: u32::from_le_bytes([p[8], p[9], p[10], p[11]]),
        }
    }
}

/// What the request gets: ACK with no data, or NAK with an error code.
fn verdict(h: &Header) -> Result<(), MavFtpErr> {
    // PX4 checks the declared size before the opcode.
    if usize::from(h.size) > MAX_DATA_LEN {
        return Err(MavFtpErr::MAV_FTP_ERR_INVALIDDATASIZE);
    }
    match h.opcode {
        // "None: ignored, always ACKed" (the spec; PX4 does so).
        OP_NONE => Ok(()),
        // No session can be open, so resetting them all succeeds: PX4 ACKs ResetSessions
        // unconditionally, and a tool that resets before a transfer would take a NAK for a
        // server fault rather than for "no file".
        OP_RESET_SESSIONS => Ok(()),
        // Requests inside a session: PX4 answers InvalidSession when no session is open, which
        // here is always (MAVProxy ignores the answer to its closing TerminateSession).
        OP_TERMINATE_SESSION | OP_READ_FILE | OP_WRITE_FILE | OP_BURST_READ_FILE => {
            Err(MavFtpErr::MAV_FTP_ERR_INVALIDSESSION)
        }
        // A directory with nothing (more) in it: PX4 answers a listing past its last entry,
        // and a directory it cannot open, with EOF.
        OP_LIST_DIRECTORY => Err(MavFtpErr::MAV_FTP_ERR_EOF),
        // A file or directory it does not have (OpenFileRO of `@PARAM/param.pck` among them):
        // PX4 answers stat/open failing with ENOENT as FileNotFound (10, size 1; older PX4 sent
        // FailErrno 2 + errno 2 in data[1]; MAVProxy gives up at once on either).
        OP_OPEN_FILE_RO | OP_REMOVE_FILE | OP_REMOVE_DIRECTORY | OP_TRUNCATE_FILE | OP_RENAME
        | OP_CALC_FILE_CRC => Err(MavFtpErr::MAV_FTP_ERR_FILENOTFOUND),
        // Everything else (CreateFile, CreateDirectory, OpenFileWO: there is no writable
        // storage; ListDirectoryWithTime, which PX4 does not implement either, so MAVProxy
        // falls back to ListDirectory; undefined opcodes): PX4's default, UnknownCommand.
        _ => Err(MavFtpErr::MAV_FTP_ERR_UNKNOWNCOMMAND),
    }
}

/// The answer to an FTP message from `to_system`/`to_component`, and whether the request was
/// served (ACK) rather than refused (NAK). `None` for a message that is itself a reply (ACK or
/// NAK from another server: answering it could start a loop between two servers). Never
/// panics: any 251 bytes are read as a header, a `size` above 239 gets InvalidDataSize.
pub fn answer(
    request: &FILE_TRANSFER_PROTOCOL_DATA,
    to_system: u8,
    to_component: u8,
) -> Option<(FILE_TRANSFER_PROTOCOL_DATA, bool)> {
    let h = Header::parse(&request.payload);
    if h.opcode == OP_ACK || h.opcode == OP_NAK {
        return None;
    }
    let v = verdict(&h);
    let mut payload = [0u8; 251];
    payload[0..2].copy_from_slice(&h.seq_number.wrapping_add(1).to_le_bytes());
    payload[2] = h.session;
    payload[3] = if v.is_ok() { OP_ACK } else { OP_NAK };
    payload[5] = h.opcode;
    payload[8..12].copy_from_slice(&h.offset.to_le_bytes());
    if let Err(e) = v {
        payload[4] = 1;
        payload[HEADER_LEN] = e as u8;
    }
    Some((
        FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: to_system,
            target_component: to_component,
            payload,
        },
        v.is_ok(),
    ))
}
