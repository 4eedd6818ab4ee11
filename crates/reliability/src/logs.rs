//! The flight and truth logs (CSV with a header row; `docs/telemetry.md`).

use std::path::Path;

/// A CSV log: its header and its rows as text and as numbers.
#[derive(Debug, Clone)]
pub struct Log {
    /// Column names.
    pub header: Vec<String>,
    /// Each data row as written.
    pub lines: Vec<String>,
    /// Each data row parsed (non-numbers are NaN).
    pub rows: Vec<Vec<f64>>,
}

impl Log {
    /// Reads `path`; a last line without its newline (a process killed mid-write) is left out
    /// and counted in [`Log::torn_tail`].
    pub fn read(path: &Path) -> Log {
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
        Self::parse(&text)
    }

    /// Parses CSV text (see [`Log::read`]).
    pub fn parse(text: &str) -> Log {
        let complete = match text.rfind('\n') {
            Some(i) => &text[..=i],
            None => "",
        };
        let mut lines = complete.lines();
        let header: Vec<String> = lines
            .next()
            .unwrap_or("")
            .split(',')
            .map(str::to_string)
            .collect();
        let lines: Vec<String> = lines.map(str::to_string).collect();
        let rows = lines
            .iter()
            .map(|l| {
                l.split(',')
                    .map(|c| c.parse::<f64>().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Log {
            header,
            lines,
            rows,
        }
    }

    /// Index of column `name`.
    pub fn index(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column `{name}` in {:?}", self.header))
    }

    /// Column `name`.
    pub fn col(&self, name: &str) -> Vec<f64> {
        let i = self.index(name);
        self.rows
            .iter()
            .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
            .collect()
    }

    /// Sim times in µs (`t_s` rounded to the microsecond, as on the wire).
    pub fn times_usec(&self) -> Vec<u64> {
        self.col("t_s")
            .iter()
            .map(|t| (t * 1e6).round() as u64)
            .collect()
    }
}

/// Bytes after the last newline of `path` (a torn last record), 0 when it ends cleanly.
pub fn torn_tail(path: &Path) -> usize {
    let bytes = std::fs::read(path).unwrap_or_default();
    match bytes.iter().rposition(|&b| b == b'\n') {
        Some(i) => bytes.len() - i - 1,
        None => bytes.len(),
    }
}

/// Checks that `times` are exactly k·dt for k = first, first+1, …: returns the first index
/// where they are not.
pub fn first_not_k_dt(times_usec: &[u64], dt_usec: u64) -> Option<usize> {
    let first = *times_usec.first()?;
    times_usec
        .iter()
        .enumerate()
        .find(|(k, t)| **t != first + *k as u64 * dt_usec)
        .map(|(k, _)| k)
}
