//! # ftquad-ulog — PX4's ULog file format, version 1
//!
//! [`Writer`] writes a ULog file into any [`std::io::Write`]: the 16-byte header, the flag
//! bits, then definitions (info, parameters, formats) and, once the first subscription is
//! added, data, logged strings and sync records. [`read`] parses a file back (what the tests
//! and `sil` use; Flight Review, PlotJuggler and pyulog read the same bytes).
//!
//! Layout (little endian throughout; every record is a 3-byte header `uint16 msg_size`,
//! `uint8 msg_type` followed by `msg_size` bytes):
//!
//! ```text
//! header  'U' 'L' 'o' 'g' 0x01 0x12 0x35 | version 0x01 | uint64 start timestamp [µs]
//! 'B'     uint8 compat[8], uint8 incompat[8], uint64 appended_offsets[3]   (first record)
//! 'I'     uint8 key_len, key "type name", value bytes
//! 'P'     the same, type int32_t or float
//! 'F'     "name:type field;type field;…"
//! 'A'     uint8 multi_id, uint16 msg_id, topic name
//! 'D'     uint16 msg_id, the topic's fields packed in format order
//! 'L'     uint8 level ('0' emergency … '7' debug), uint64 timestamp [µs], text
//! 'S'     0x2F 0x73 0x13 0x20 0x25 0x0C 0xBB 0x12
//! ```
//!
//! The writer buffers whole records and hands the buffer to the output only at record
//! boundaries ([`Writer::flush`], or when the next record would not fit), so a file cut off
//! by a crash (SIGKILL) ends on a complete record: everything up to the last flush reads back.
//! After setup nothing allocates: a data record is encoded straight into the buffer.
//!
//! Why a writer of our own: the ULog crates on crates.io parse ULog; none writes it.

use std::io::Write;

mod read;
pub mod schema;
pub use read::{LoggedMessage, Parameter, ReadError, TopicData, ULog, read};

/// The file magic: "ULog", then 0x01 0x12 0x35.
pub const MAGIC: [u8; 7] = [0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35];
/// The file format version written.
pub const VERSION: u8 = 1;
/// The payload of a sync record.
pub const SYNC_MAGIC: [u8; 8] = [0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12];
/// Bytes of a record header (`uint16 msg_size`, `uint8 msg_type`).
pub const RECORD_HEADER_LEN: usize = 3;
/// Default size of the record buffer.
pub const DEFAULT_BUFFER: usize = 1 << 16;

/// A field type of the format definitions (C names on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// `int8_t`
    I8,
    /// `uint8_t`
    U8,
    /// `int16_t`
    I16,
    /// `uint16_t`
    U16,
    /// `int32_t`
    I32,
    /// `uint32_t`
    U32,
    /// `int64_t`
    I64,
    /// `uint64_t`
    U64,
    /// `float`
    F32,
    /// `double`
    F64,
    /// `bool` (one byte, 0 or 1)
    Bool,
    /// `char`
    Char,
}

impl Type {
    /// The C name written in format definitions.
    pub const fn c_name(self) -> &'static str {
        match self {
            Type::I8 => "int8_t",
            Type::U8 => "uint8_t",
            Type::I16 => "int16_t",
            Type::U16 => "uint16_t",
            Type::I32 => "int32_t",
            Type::U32 => "uint32_t",
            Type::I64 => "int64_t",
            Type::U64 => "uint64_t",
            Type::F32 => "float",
            Type::F64 => "double",
            Type::Bool => "bool",
            Type::Char => "char",
        }
    }

    /// Size in bytes.
    pub const fn size(self) -> usize {
        match self {
            Type::I8 | Type::U8 | Type::Bool | Type::Char => 1,
            Type::I16 | Type::U16 => 2,
            Type::I32 | Type::U32 | Type::F32 => 4,
            Type::I64 | Type::U64 | Type::F64 => 8,
        }
    }

    /// The type of a C name, if it is a basic type.
    pub fn from_c_name(name: &str) -> Option<Self> {
        [
            Type::I8,
            Type::U8,
            Type::I16,
            Type::U16,
            Type::I32,
            Type::U32,
            Type::I64,
            Type::U64,
            Type::F32,
            Type::F64,
            Type::Bool,
            Type::Char,
        ]
        .into_iter()
        .find(|t| t.c_name() == name)
    }
}

/// One field of a format: a scalar (`len` 0) or a fixed-size array of `len` elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// Field name.
    pub name: &'static str,
    /// Element type.
    pub ty: Type,
    /// 0: a scalar; N > 0: `type[N] name`.
    pub len: usize,
    /// SI unit, for documentation only (not on the wire; ULog has no units).
    pub unit: &'static str,
}

impl Field {
    /// A scalar field.
    pub const fn scalar(name: &'static str, ty: Type, unit: &'static str) -> Self {
        Self {
            name,
            ty,
            len: 0,
            unit,
        }
    }

    /// An array field `type[len] name`.
    pub const fn array(name: &'static str, ty: Type, len: usize, unit: &'static str) -> Self {
        Self {
            name,
            ty,
            len,
            unit,
        }
    }

    /// Size in bytes.
    pub const fn size(&self) -> usize {
        self.ty.size() * if self.len == 0 { 1 } else { self.len }
    }
}

/// A message format (a topic's type): a name and its fields, the first of which is
/// `uint64_t timestamp` [µs] (checked by [`Writer::format`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Format {
    /// Format (topic) name.
    pub name: &'static str,
    /// Fields in wire order.
    pub fields: &'static [Field],
}

impl Format {
    /// Bytes of one data payload (without the 2-byte msg_id).
    pub const fn size(&self) -> usize {
        let mut n = 0;
        let mut i = 0;
        while i < self.fields.len() {
            n += self.fields[i].size();
            i += 1;
        }
        n
    }
}

/// Severity of a logged string ('0' emergency … '7' debug, as the Linux kernel's levels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Level {
    /// System is unusable.
    Emergency = b'0',
    /// Action must be taken immediately.
    Alert = b'1',
    /// Critical conditions.
    Critical = b'2',
    /// Error conditions.
    Error = b'3',
    /// Warning conditions.
    Warning = b'4',
    /// Normal but significant condition.
    Notice = b'5',
    /// Informational.
    Info = b'6',
    /// Debug-level messages.
    Debug = b'7',
}

/// What can go wrong writing (the output's errors, and misuse that would make a bad file).
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The output failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A record does not fit the 16-bit size field, or a key the 8-bit key length.
    #[error("ULog {what} is {len} bytes, at most {max}")]
    TooLong {
        /// Which record.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// A definition after the first subscription, or a data record for an unknown id.
    #[error("ULog misuse: {0}")]
    Misuse(String),
    /// A data record's encoder wrote a different number of bytes than the format has.
    #[error("ULog data for `{topic}`: {written} bytes encoded, the format has {expected}")]
    WrongSize {
        /// The topic.
        topic: &'static str,
        /// Bytes written by the encoder.
        written: usize,
        /// Bytes of the format.
        expected: usize,
    },
}

/// The id of a subscription, for [`Writer::data`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgId(u16);

impl MsgId {
    /// The wire value.
    pub fn get(self) -> u16 {
        self.0
    }
}

/// Encodes one data payload into the writer's buffer (little endian, in format order). The
/// payload's bytes are reserved before encoding; writing past them is counted, not done.
#[derive(Debug)]
pub struct Encoder<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Encoder<'_> {
    #[inline]
    fn put<const N: usize>(&mut self, b: [u8; N]) -> &mut Self {
        if let Some(d) = self.buf.get_mut(self.at..self.at + N) {
            d.copy_from_slice(&b);
        }
        self.at += N;
        self
    }
    /// Appends raw bytes.
    #[inline]
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        if let Some(d) = self.buf.get_mut(self.at..self.at + b.len()) {
            d.copy_from_slice(b);
        }
        self.at += b.len();
        self
    }
    /// `uint64_t`.
    #[inline]
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    /// `int32_t`.
    #[inline]
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    /// `uint32_t`.
    #[inline]
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    /// `uint16_t`.
    #[inline]
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    /// `uint8_t`.
    #[inline]
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.put([v])
    }
    /// `bool`.
    #[inline]
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }
    /// `float`.
    #[inline]
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    /// `double`.
    #[inline]
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    /// `float[N]` from f64 values (rounded to nearest f32).
    #[inline]
    pub fn f32s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f32(*x as f32);
        }
        self
    }
    /// `double[N]`.
    #[inline]
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }
    /// `bool[N]`.
    #[inline]
    pub fn bools(&mut self, v: &[bool]) -> &mut Self {
        for x in v {
            self.bool(*x);
        }
        self
    }
}

/// A ULog writer (see the crate docs for the layout and the flushing rule).
#[derive(Debug)]
pub struct Writer<W: Write> {
    out: W,
    buf: Vec<u8>,
    capacity: usize,
    formats: Vec<Format>,
    /// Per msg_id: the format's payload size and name.
    subscriptions: Vec<(usize, &'static str)>,
}

impl<W: Write> Writer<W> {
    /// Writes the header (start `timestamp_us` [µs]) and the flag bits into a buffer of
    /// [`DEFAULT_BUFFER`] bytes.
    pub fn new(out: W, timestamp_us: u64) -> Result<Self, WriteError> {
        Self::with_buffer(out, timestamp_us, DEFAULT_BUFFER)
    }

    /// As [`Writer::new`] with a buffer of `capacity` bytes.
    pub fn with_buffer(out: W, timestamp_us: u64, capacity: usize) -> Result<Self, WriteError> {
        let mut w = Self {
            out,
            buf: Vec::with_capacity(capacity.max(64)),
            capacity: capacity.max(64),
            formats: Vec::new(),
            subscriptions: Vec::new(),
        };
        w.buf.extend_from_slice(&MAGIC);
        w.buf.push(VERSION);
        w.buf.extend_from_slice(&timestamp_us.to_le_bytes());
        // No compat flags, no incompat flags (no appended data), no appended offsets.
        w.record(b'B', 40, |b| b.extend_from_slice(&[0; 40]))?;
        Ok(w)
    }

    fn definitions_open(&self, what: &str) -> Result<(), WriteError> {
        if self.subscriptions.is_empty() {
            Ok(())
        } else {
            Err(WriteError::Misuse(format!(
                "{what} after the first subscription (definitions come first)"
            )))
        }
    }

    /// Appends one record of type `kind` with a `len`-byte payload written by `fill`.
    #[inline]
    fn record(
        &mut self,
        kind: u8,
        len: usize,
        fill: impl FnOnce(&mut Vec<u8>),
    ) -> Result<(), WriteError> {
        if len > usize::from(u16::MAX) {
            return Err(WriteError::TooLong {
                what: "record",
                len,
                max: usize::from(u16::MAX),
            });
        }
        if self.buf.len() + RECORD_HEADER_LEN + len > self.capacity {
            self.flush_buffer()?;
        }
        self.buf.extend_from_slice(&(len as u16).to_le_bytes());
        self.buf.push(kind);
        let start = self.buf.len();
        fill(&mut self.buf);
        debug_assert_eq!(self.buf.len() - start, len);
        Ok(())
    }

    fn key_value(
        &mut self,
        kind: u8,
        key: &str,
        value: &[u8],
        what: &'static str,
    ) -> Result<(), WriteError> {
        if key.len() > usize::from(u8::MAX) {
            return Err(WriteError::TooLong {
                what,
                len: key.len(),
                max: usize::from(u8::MAX),
            });
        }
        self.record(kind, 1 + key.len() + value.len(), |b| {
            b.push(key.len() as u8);
            b.extend_from_slice(key.as_bytes());
            b.extend_from_slice(value);
        })
    }

    /// An information record `char[len] name` = `value` (e.g. `sys_name`, `ver_sw`).
    pub fn info(&mut self, name: &str, value: &str) -> Result<(), WriteError> {
        self.definitions_open("info")?;
        let key = format!("char[{}] {name}", value.len());
        self.key_value(b'I', &key, value.as_bytes(), "info key")
    }

    /// An information record `uint32_t name` = `value`.
    pub fn info_u32(&mut self, name: &str, value: u32) -> Result<(), WriteError> {
        self.definitions_open("info")?;
        let key = format!("uint32_t {name}");
        self.key_value(b'I', &key, &value.to_le_bytes(), "info key")
    }

    /// A parameter `float name` = `value`: its value at start among the definitions, a change
    /// in flight once the data has begun (readers list those as changed parameters).
    pub fn param_f32(&mut self, name: &str, value: f32) -> Result<(), WriteError> {
        let key = format!("float {name}");
        self.key_value(b'P', &key, &value.to_le_bytes(), "parameter name")
    }

    /// A parameter `int32_t name` = `value` (see [`Writer::param_f32`]).
    pub fn param_i32(&mut self, name: &str, value: i32) -> Result<(), WriteError> {
        let key = format!("int32_t {name}");
        self.key_value(b'P', &key, &value.to_le_bytes(), "parameter name")
    }

    /// The format definition of `format`. Its first field must be `uint64_t timestamp`.
    pub fn format(&mut self, format: &Format) -> Result<(), WriteError> {
        self.definitions_open("format")?;
        let first = format.fields.first();
        if first.is_none_or(|f| f.name != "timestamp" || f.ty != Type::U64 || f.len != 0) {
            return Err(WriteError::Misuse(format!(
                "format `{}` does not start with `uint64_t timestamp`",
                format.name
            )));
        }
        if self.formats.iter().any(|f| f.name == format.name) {
            return Err(WriteError::Misuse(format!(
                "format `{}` defined twice",
                format.name
            )));
        }
        let mut text = format!("{}:", format.name);
        for f in format.fields {
            if f.len == 0 {
                text += &format!("{} {};", f.ty.c_name(), f.name);
            } else {
                text += &format!("{}[{}] {};", f.ty.c_name(), f.len, f.name);
            }
        }
        self.record(b'F', text.len(), |b| b.extend_from_slice(text.as_bytes()))?;
        self.formats.push(*format);
        Ok(())
    }

    /// Subscribes to the format named `name` (instance `multi_id`); ends the definitions.
    pub fn subscribe(&mut self, name: &str, multi_id: u8) -> Result<MsgId, WriteError> {
        let format = *self
            .formats
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| WriteError::Misuse(format!("subscription to undefined `{name}`")))?;
        let id = u16::try_from(self.subscriptions.len())
            .map_err(|_| WriteError::Misuse("more than 65536 subscriptions".into()))?;
        self.record(b'A', 3 + name.len(), |b| {
            b.push(multi_id);
            b.extend_from_slice(&id.to_le_bytes());
            b.extend_from_slice(name.as_bytes());
        })?;
        self.subscriptions.push((format.size(), format.name));
        Ok(MsgId(id))
    }

    /// One data record of subscription `id`: `encode` writes the payload (every field, in
    /// format order, `timestamp` first). No allocation once the buffer has its capacity.
    #[inline]
    pub fn data(
        &mut self,
        id: MsgId,
        encode: impl FnOnce(&mut Encoder<'_>),
    ) -> Result<(), WriteError> {
        let &(size, topic) = self
            .subscriptions
            .get(usize::from(id.0))
            .ok_or_else(|| WriteError::Misuse(format!("data for unknown msg_id {}", id.0)))?;
        let mut written = 0;
        self.record(b'D', 2 + size, |b| {
            b.extend_from_slice(&id.0.to_le_bytes());
            let start = b.len();
            // Reserve the payload (zeros), then encode into it: a file stays well formed
            // whatever the encoder does; a wrong size is reported below.
            b.resize(start + size, 0);
            let mut e = Encoder {
                buf: &mut b[start..],
                at: 0,
            };
            encode(&mut e);
            written = e.at;
        })?;
        if written == size {
            Ok(())
        } else {
            Err(WriteError::WrongSize {
                topic,
                written,
                expected: size,
            })
        }
    }

    /// A logged string at `timestamp_us` [µs] (PX4: `PX4_INFO`, `PX4_WARN`…; QGC's
    /// STATUSTEXT).
    pub fn log(&mut self, level: Level, timestamp_us: u64, text: &str) -> Result<(), WriteError> {
        let text = &text.as_bytes()[..text.len().min(usize::from(u16::MAX) - 9)];
        self.record(b'L', 9 + text.len(), |b| {
            b.push(level as u8);
            b.extend_from_slice(&timestamp_us.to_le_bytes());
            b.extend_from_slice(text);
        })
    }

    /// A sync record (lets a reader resynchronise after a corrupted stretch).
    pub fn sync(&mut self) -> Result<(), WriteError> {
        self.record(b'S', SYNC_MAGIC.len(), |b| b.extend_from_slice(&SYNC_MAGIC))
    }

    fn flush_buffer(&mut self) -> Result<(), WriteError> {
        if !self.buf.is_empty() {
            self.out.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    /// Hands every complete record buffered so far to the output and flushes it.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.flush_buffer()?;
        self.out.flush()?;
        Ok(())
    }

    /// Bytes buffered, not yet handed to the output.
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Flushes and returns the output.
    pub fn into_inner(mut self) -> Result<W, WriteError> {
        self.flush()?;
        Ok(self.out)
    }
}
