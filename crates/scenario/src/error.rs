//! Why a scenario file was refused: the file, the key (a dotted path such as
//! `fault[2].ramp_s`), the kind of problem and a sentence saying what was expected.

use std::fmt;
use toml::de::{DeTable, DeValue};

/// A 1-based line and column in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// Line, from 1.
    pub line: usize,
    /// Column (in characters), from 1.
    pub column: usize,
}

impl Location {
    /// The line and column of byte offset `offset` in `text`.
    pub fn of_offset(text: &str, offset: usize) -> Self {
        let offset = offset.min(text.len());
        let before = &text.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |p| p + 1);
        let column = text
            .get(line_start..offset)
            .map_or(offset - line_start, |s| s.chars().count())
            + 1;
        Self { line, column }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, column {}", self.line, self.column)
    }
}

/// The kind of problem with a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Problem {
    /// A required key or table is absent.
    Missing,
    /// The value has the wrong TOML type or the wrong number of elements.
    WrongType,
    /// The key is not part of the scenario format (or not valid in its context).
    UnknownKey,
    /// A string value is not one of the allowed choices.
    UnknownValue,
    /// A number is NaN or infinite.
    NonFinite,
    /// A number is outside its valid range.
    OutOfRange,
    /// The value is well-formed but physically or logically inconsistent.
    Invalid,
}

impl Problem {
    /// Short label used at the start of the reason text.
    pub fn label(self) -> &'static str {
        match self {
            Problem::Missing => "missing",
            Problem::WrongType => "wrong type",
            Problem::UnknownKey => "unknown key",
            Problem::UnknownValue => "unknown value",
            Problem::NonFinite => "non-finite",
            Problem::OutOfRange => "out of range",
            Problem::Invalid => "invalid",
        }
    }
}

/// Why a scenario could not be loaded. `Display` names the file, the key and the reason, e.g.
/// ``scenarios/x.toml: key `controller.k1`: wrong type: expected 4 numbers, got 3 (line 12, column 6)``.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{origin}: cannot read the scenario file: {source}")]
    Read {
        /// The path that was read.
        origin: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{origin}: not valid TOML: {reason}{}", at(location))]
    Syntax {
        /// The file (or `<embedded …>`).
        origin: String,
        /// toml's description of the syntax error.
        reason: String,
        /// Where, when toml reports it.
        location: Option<Location>,
    },
    /// A key is missing, unknown, of the wrong type, out of range or inconsistent.
    #[error("{origin}: key `{key}`: {}: {reason}{}", problem.label(), at(location))]
    Key {
        /// The file (or `<embedded …>`).
        origin: String,
        /// Dotted path of the key, arrays indexed from 0: `fault[2].ramp_s`.
        key: String,
        /// The kind of problem.
        problem: Problem,
        /// What was expected and what was found.
        reason: String,
        /// Where the key (or, if it is missing, its table) is in the file.
        location: Option<Location>,
    },
}

fn at(location: &Option<Location>) -> String {
    location.map(|l| format!(" ({l})")).unwrap_or_default()
}

impl ScenarioError {
    /// The file (or origin string) the error is about.
    pub fn origin(&self) -> &str {
        match self {
            ScenarioError::Read { origin, .. }
            | ScenarioError::Syntax { origin, .. }
            | ScenarioError::Key { origin, .. } => origin,
        }
    }

    /// The dotted key path, for key errors.
    pub fn key(&self) -> Option<&str> {
        match self {
            ScenarioError::Key { key, .. } => Some(key),
            _ => None,
        }
    }

    /// The kind of problem, for key errors.
    pub fn problem(&self) -> Option<Problem> {
        match self {
            ScenarioError::Key { problem, .. } => Some(*problem),
            _ => None,
        }
    }

    /// Line and column, when known.
    pub fn location(&self) -> Option<Location> {
        match self {
            ScenarioError::Key { location, .. } | ScenarioError::Syntax { location, .. } => {
                *location
            }
            ScenarioError::Read { .. } => None,
        }
    }
}

/// One segment of a dotted key path.
enum Segment<'a> {
    Key(&'a str),
    Index(usize),
}

/// Splits `fault[2].ramp_s` into `Key("fault"), Index(2), Key("ramp_s")`.
fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !name.is_empty() {
            out.push(Segment::Key(name));
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let Some(end) = stripped.find(']') else { break };
            if let Ok(i) = stripped[..end].parse() {
                out.push(Segment::Index(i));
            }
            rest = &stripped[end + 1..];
        }
    }
    out
}

/// Byte span of the deepest item of `path` present in `root`: the key itself when it is
/// there, else the nearest enclosing table or array element (for a missing key).
pub(crate) fn span_of(root: &DeTable<'_>, path: &str) -> Option<std::ops::Range<usize>> {
    let mut span = None;
    let mut table = Some(root);
    let mut array: Option<&toml::de::DeArray<'_>> = None;
    for seg in segments(path) {
        let value = match seg {
            Segment::Key(k) => {
                let t = table?;
                let (key, value) = t.get_key_value(k)?;
                // Point at the key: for `[[fault]]` tables and inline values alike it is where
                // the author wrote the name.
                span = Some(key.span());
                value
            }
            Segment::Index(i) => {
                let v = array?.get(i)?;
                span = Some(v.span());
                v
            }
        };
        table = None;
        array = None;
        match value.get_ref() {
            DeValue::Table(t) => table = Some(t),
            DeValue::Array(a) => array = Some(a),
            _ => {}
        }
    }
    span
}
