//! Reading a ULog file back: formats of basic types (no nested formats), every topic as a
//! table of numbers, parameters, info strings and logged strings. A file that ends inside a
//! record (a writer killed mid-write) reads up to the last complete record and says so.

use crate::{MAGIC, Type};
use std::collections::HashMap;

/// Why a file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    /// Not a ULog file.
    #[error("not a ULog file (bad magic)")]
    BadMagic,
    /// A record that contradicts the format (offset of the record).
    #[error("ULog record at byte {offset}: {reason}")]
    Bad {
        /// Byte offset of the record header.
        offset: usize,
        /// What is wrong.
        reason: String,
    },
}

/// One topic instance's data: a column per scalar (arrays as `name[i]`, as pyulog names them).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TopicData {
    /// Topic (format) name.
    pub name: String,
    /// Instance.
    pub multi_id: u8,
    /// Column names: `timestamp`, then the fields with arrays expanded.
    pub columns: Vec<String>,
    /// One row per data record, one value per column.
    pub rows: Vec<Vec<f64>>,
}

impl TopicData {
    /// Index of `column`.
    pub fn column(&self, column: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == column)
    }

    /// The values of `column`, or `None` if there is no such column.
    pub fn values(&self, column: &str) -> Option<Vec<f64>> {
        let i = self.column(column)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }
}

/// A parameter from the definitions.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Name.
    pub name: String,
    /// Value (an `int32_t` one converted).
    pub value: f64,
    /// Declared as `int32_t`.
    pub integer: bool,
}

/// A logged string.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedMessage {
    /// Level byte ('0' … '7').
    pub level: u8,
    /// Timestamp [µs].
    pub timestamp_us: u64,
    /// Text.
    pub text: String,
}

/// A parsed file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ULog {
    /// Start timestamp from the header [µs].
    pub start_timestamp_us: u64,
    /// Info records whose value is a string (`char[N] name`).
    pub info: HashMap<String, String>,
    /// Parameters in file order.
    pub parameters: Vec<Parameter>,
    /// One entry per subscription (msg_id order).
    pub topics: Vec<TopicData>,
    /// Logged strings in file order.
    pub messages: Vec<LoggedMessage>,
    /// Sync records seen.
    pub syncs: usize,
    /// The file ended inside a record (those bytes were ignored).
    pub truncated: bool,
}

impl ULog {
    /// The topic `name` (instance 0).
    pub fn topic(&self, name: &str) -> Option<&TopicData> {
        self.topics
            .iter()
            .find(|t| t.name == name && t.multi_id == 0)
    }

    /// The parameter `name`.
    pub fn parameter(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.value)
    }
}

/// A field of a parsed format.
#[derive(Debug, Clone)]
struct ParsedField {
    ty: Type,
    count: usize,
    array: bool,
}

fn parse_format(text: &str) -> Result<(String, Vec<(String, ParsedField)>), String> {
    let (name, rest) = text
        .split_once(':')
        .ok_or_else(|| format!("format `{text}` has no `:`"))?;
    let mut fields = Vec::new();
    for f in rest.split(';').filter(|f| !f.is_empty()) {
        let (ty, fname) = f
            .split_once(' ')
            .ok_or_else(|| format!("field `{f}` of `{name}` has no name"))?;
        let (base, count, array) = match ty.split_once('[') {
            Some((base, n)) => {
                let n: usize = n
                    .trim_end_matches(']')
                    .parse()
                    .map_err(|_| format!("field `{f}`: bad array length"))?;
                (base, n, true)
            }
            None => (ty, 1, false),
        };
        let ty = Type::from_c_name(base)
            .ok_or_else(|| format!("field `{f}` of `{name}`: nested or unknown type `{base}`"))?;
        fields.push((fname.to_string(), ParsedField { ty, count, array }));
    }
    Ok((name.to_string(), fields))
}

fn value(ty: Type, b: &[u8]) -> f64 {
    let a = |n: usize| -> [u8; 8] {
        let mut x = [0; 8];
        x[..n].copy_from_slice(&b[..n]);
        x
    };
    match ty {
        Type::I8 => f64::from(b[0] as i8),
        Type::U8 | Type::Bool | Type::Char => f64::from(b[0]),
        Type::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
        Type::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
        Type::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        Type::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        Type::I64 => i64::from_le_bytes(a(8)) as f64,
        Type::U64 => u64::from_le_bytes(a(8)) as f64,
        Type::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        Type::F64 => f64::from_le_bytes(a(8)),
    }
}

/// Parses a whole ULog file.
pub fn read(bytes: &[u8]) -> Result<ULog, ReadError> {
    if bytes.len() < 16 || bytes[..7] != MAGIC {
        return Err(ReadError::BadMagic);
    }
    let mut log = ULog {
        start_timestamp_us: u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes")),
        ..ULog::default()
    };
    let mut formats: HashMap<String, Vec<(String, ParsedField)>> = HashMap::new();
    let mut by_id: HashMap<u16, (usize, Vec<(String, ParsedField)>)> = HashMap::new();
    let mut at = 16;
    while at < bytes.len() {
        if at + 3 > bytes.len() {
            log.truncated = true;
            break;
        }
        let size = usize::from(u16::from_le_bytes([bytes[at], bytes[at + 1]]));
        let kind = bytes[at + 2];
        let start = at + 3;
        if start + size > bytes.len() {
            log.truncated = true;
            break;
        }
        let p = &bytes[start..start + size];
        let bad = |reason: String| ReadError::Bad { offset: at, reason };
        match kind {
            b'F' => {
                let text = String::from_utf8_lossy(p);
                let (name, fields) = parse_format(&text).map_err(bad)?;
                formats.insert(name, fields);
            }
            b'I' | b'P' => {
                let key_len = usize::from(*p.first().ok_or_else(|| bad("empty key".into()))?);
                let key = p
                    .get(1..1 + key_len)
                    .ok_or_else(|| bad("key past the record".into()))?;
                let key = String::from_utf8_lossy(key);
                let v = &p[1 + key_len..];
                let (ty, name) = key
                    .split_once(' ')
                    .ok_or_else(|| bad(format!("key `{key}` has no name")))?;
                if kind == b'I' {
                    if ty.starts_with("char[") {
                        log.info
                            .insert(name.to_string(), String::from_utf8_lossy(v).into_owned());
                    }
                } else {
                    let t = Type::from_c_name(ty)
                        .filter(|t| matches!(t, Type::I32 | Type::F32) && v.len() == 4)
                        .ok_or_else(|| bad(format!("parameter `{key}`: type or size")))?;
                    log.parameters.push(Parameter {
                        name: name.to_string(),
                        value: value(t, v),
                        integer: t == Type::I32,
                    });
                }
            }
            b'A' => {
                if p.len() < 3 {
                    return Err(bad("short subscription".into()));
                }
                let id = u16::from_le_bytes([p[1], p[2]]);
                let name = String::from_utf8_lossy(&p[3..]).into_owned();
                let fields = formats
                    .get(&name)
                    .ok_or_else(|| bad(format!("subscription to undefined `{name}`")))?
                    .clone();
                let mut columns = Vec::new();
                for (n, f) in &fields {
                    if f.array {
                        columns.extend((0..f.count).map(|i| format!("{n}[{i}]")));
                    } else {
                        columns.push(n.clone());
                    }
                }
                log.topics.push(TopicData {
                    name,
                    multi_id: p[0],
                    columns,
                    rows: Vec::new(),
                });
                by_id.insert(id, (log.topics.len() - 1, fields));
            }
            b'D' => {
                if p.len() < 2 {
                    return Err(bad("short data record".into()));
                }
                let id = u16::from_le_bytes([p[0], p[1]]);
                let (topic, fields) = by_id
                    .get(&id)
                    .ok_or_else(|| bad(format!("data for unknown msg_id {id}")))?;
                let mut row = Vec::with_capacity(log.topics[*topic].columns.len());
                let mut o = 2;
                for (name, f) in fields {
                    for _ in 0..f.count {
                        let s = f.ty.size();
                        let b = p
                            .get(o..o + s)
                            .ok_or_else(|| bad(format!("data ends inside `{name}`")))?;
                        row.push(value(f.ty, b));
                        o += s;
                    }
                }
                log.topics[*topic].rows.push(row);
            }
            b'L' => {
                if p.len() < 9 {
                    return Err(bad("short logged string".into()));
                }
                log.messages.push(LoggedMessage {
                    level: p[0],
                    timestamp_us: u64::from_le_bytes(p[1..9].try_into().expect("8 bytes")),
                    text: String::from_utf8_lossy(&p[9..]).into_owned(),
                });
            }
            b'S' => log.syncs += 1,
            _ => {} // flag bits, dropouts, remove-subscription, tagged strings: not needed
        }
        at = start + size;
    }
    Ok(log)
}
