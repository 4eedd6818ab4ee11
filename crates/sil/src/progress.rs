//! Progress bars on stderr (`indicatif`) for `sil run`, `sil batch` and `sil sweep`: drawn only
//! when stderr is a terminal, and for flights only once they have taken
//! [`SHOW_AFTER`] of wall time (a short run prints nothing extra).
//!
//! A flight's bar shows sim time done / total, the speed in times real time and the ETA. Where
//! the sim time comes from is the caller's: `sil run` reads the growth of plant-sim's truth log
//! ([`TruthLogTail`]: the log is flushed ten times a sim second, so the bar moves in 0.1 s
//! steps); `sil batch` flies in this process without a per-step hook and advances per flight.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A flight's bar appears once the flight has run this long (wall time).
pub const SHOW_AFTER: Duration = Duration::from_secs(2);

/// Whether progress is drawn: only on a terminal, and not on a `TERM=dumb` one (Emacs shells,
/// some CI runners that allocate a pty).
pub fn draws(stderr_is_terminal: bool, term: Option<&str>) -> bool {
    stderr_is_terminal && term != Some("dumb")
}

/// [`draws`] for this process's stderr and `TERM`.
pub fn stderr_draws() -> bool {
    draws(
        std::io::stderr().is_terminal(),
        std::env::var("TERM").ok().as_deref(),
    )
}

fn target(visible: bool) -> ProgressDrawTarget {
    if visible {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    }
}

/// A bar counting `total` items of `unit` (the sweep's samples): position, rate, ETA.
pub fn count_bar(total: u64, unit: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total), target(stderr_draws()));
    if let Ok(style) = ProgressStyle::with_template(&format!(
        "{{bar:40}} {{pos}}/{{len}} {unit}  {{per_sec}}  ETA {{eta}}  ({{elapsed}})"
    )) {
        bar.set_style(style);
    }
    bar
}

/// The text beside a flight's bar: sim time done / total and the speed.
pub fn sim_message(done_s: f64, total_s: f64, wall_s: f64) -> String {
    let speed = if wall_s > 0.0 { done_s / wall_s } else { 0.0 };
    format!("{done_s:.1}/{total_s:.1} s sim  {speed:.1}x real time")
}

/// Progress of flights in sim time: hidden until [`SHOW_AFTER`], then a bar with
/// [`sim_message`] and the ETA.
#[derive(Debug)]
pub struct SimProgress {
    bar: ProgressBar,
    started: Instant,
    total_s: f64,
    done_s: f64,
    drawable: bool,
    shown: bool,
}

impl SimProgress {
    /// A bar for `total_s` seconds of sim time, labelled `label`.
    pub fn new(label: &str, total_s: f64) -> Self {
        Self::with_drawable(label, total_s, stderr_draws())
    }

    fn with_drawable(label: &str, total_s: f64, drawable: bool) -> Self {
        let total_ms = (total_s * 1e3).round().max(1.0) as u64;
        let bar = ProgressBar::with_draw_target(Some(total_ms), ProgressDrawTarget::hidden());
        if let Ok(style) =
            ProgressStyle::with_template("{prefix:>12} {bar:30} {msg}  ETA {eta}  ({elapsed})")
        {
            bar.set_style(style);
        }
        bar.set_prefix(label.to_string());
        Self {
            bar,
            started: Instant::now(),
            total_s,
            done_s: 0.0,
            drawable,
            shown: false,
        }
    }

    /// Sim time done so far [s].
    pub fn set(&mut self, done_s: f64) {
        self.done_s = done_s.clamp(0.0, self.total_s);
        let wall = self.started.elapsed();
        if self.drawable && !self.shown && wall >= SHOW_AFTER {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.bar.enable_steady_tick(Duration::from_millis(200));
            self.shown = true;
        }
        self.bar.set_position((self.done_s * 1e3).round() as u64);
        self.bar
            .set_message(sim_message(self.done_s, self.total_s, wall.as_secs_f64()));
    }

    /// Whether the bar can ever be drawn (stderr is a terminal): callers skip the work of
    /// measuring progress when not.
    pub fn drawable(&self) -> bool {
        self.drawable
    }

    /// Whether the bar has been drawn.
    pub fn shown(&self) -> bool {
        self.shown
    }

    /// Removes the bar (the caller logs its own summary line).
    pub fn finish(self) {
        self.bar.finish_and_clear();
    }
}

/// The newest sim time in a log another process is writing: plant-sim's truth ULog (records
/// only, whole ones, flushed at 10 Hz) or its truth CSV (first column `t_s`). Each
/// [`TruthLogTail::poll`] reads only the bytes written since the last one.
#[derive(Debug)]
pub struct TruthLogTail {
    path: PathBuf,
    ulog: bool,
    offset: u64,
    pending: Vec<u8>,
    latest_s: f64,
}

/// Bytes before the first ULog record: magic (7), version (1), start timestamp (8).
const ULOG_HEADER_LEN: u64 = 16;

impl TruthLogTail {
    /// Follows the ULog at `path` (`ulog`) or the CSV log.
    pub fn new(path: &Path, ulog: bool) -> Self {
        Self {
            path: path.to_path_buf(),
            ulog,
            offset: if ulog { ULOG_HEADER_LEN } else { 0 },
            pending: Vec::new(),
            latest_s: 0.0,
        }
    }

    /// Reads what was appended and returns the newest sim time seen [s] (0 before the file
    /// exists). A read error leaves the last value: progress is a display, not a check.
    pub fn poll(&mut self) -> f64 {
        let Ok(mut file) = std::fs::File::open(&self.path) else {
            return self.latest_s;
        };
        let len = file.metadata().map_or(0, |m| m.len());
        if len <= self.offset || file.seek(SeekFrom::Start(self.offset)).is_err() {
            return self.latest_s;
        }
        let mut fresh = Vec::with_capacity((len - self.offset) as usize);
        if file.read_to_end(&mut fresh).is_err() {
            return self.latest_s;
        }
        self.offset += fresh.len() as u64;
        self.pending.extend_from_slice(&fresh);
        let used = if self.ulog {
            self.scan_ulog()
        } else {
            self.scan_csv()
        };
        self.pending.drain(..used);
        self.latest_s
    }

    /// Walks whole records; a data record's payload is msg_id (2) then its timestamp [µs].
    fn scan_ulog(&mut self) -> usize {
        let b = &self.pending;
        let mut at = 0;
        while at + 3 <= b.len() {
            let size = usize::from(u16::from_le_bytes([b[at], b[at + 1]]));
            let end = at + 3 + size;
            if end > b.len() {
                break;
            }
            if b[at + 2] == b'D' && size >= 10 {
                let mut ts = [0u8; 8];
                ts.copy_from_slice(&b[at + 5..at + 13]);
                self.latest_s = self.latest_s.max(u64::from_le_bytes(ts) as f64 * 1e-6);
            }
            at = end;
        }
        at
    }

    /// The first field of the last whole line.
    fn scan_csv(&mut self) -> usize {
        let Some(last_nl) = self.pending.iter().rposition(|&c| c == b'\n') else {
            return 0;
        };
        let lines = &self.pending[..last_nl];
        let line = lines
            .iter()
            .rposition(|&c| c == b'\n')
            .map_or(lines, |i| &lines[i + 1..]);
        let first = line.split(|&c| c == b',').next().unwrap_or_default();
        if let Some(t) = std::str::from_utf8(first)
            .ok()
            .and_then(|s| s.trim().parse::<f64>().ok())
        {
            self.latest_s = self.latest_s.max(t);
        }
        last_nl + 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn progress_is_drawn_only_on_a_terminal_that_is_not_dumb() {
        assert!(draws(true, Some("xterm-256color")));
        assert!(draws(true, None));
        assert!(!draws(true, Some("dumb")));
        assert!(!draws(false, Some("xterm-256color")));
        assert!(!draws(false, None));
    }

    #[test]
    fn a_flight_bar_stays_hidden_when_not_drawable_and_shows_nothing_early() {
        let mut p = SimProgress::with_drawable("dobc", 25.0, false);
        p.set(5.0);
        assert!(!p.shown());
        // Drawable but younger than SHOW_AFTER: still hidden.
        let mut p = SimProgress::with_drawable("dobc", 25.0, true);
        p.set(5.0);
        assert!(!p.shown());
        p.finish();
    }

    #[test]
    fn the_message_rounds_to_what_it_means() {
        assert_eq!(
            sim_message(12.34, 25.0, 0.5),
            "12.3/25.0 s sim  24.7x real time"
        );
        assert_eq!(
            sim_message(0.0, 25.0, 0.0),
            "0.0/25.0 s sim  0.0x real time"
        );
    }

    #[test]
    fn the_tail_of_a_growing_ulog_gives_its_newest_record_time() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("truth.ulg");
        let file = std::fs::File::create(&path).unwrap();
        let mut w = ulog::Writer::with_buffer(file, 0, 64).unwrap();
        const FIELDS: [ulog::Field; 2] = [
            ulog::Field::scalar("timestamp", ulog::Type::U64, "us"),
            ulog::Field::scalar("x", ulog::Type::F64, ""),
        ];
        let format = ulog::Format {
            name: "t",
            fields: &FIELDS,
        };
        w.format(&format).unwrap();
        w.log(
            ulog::Level::Error,
            3,
            "a logged string is not a data record",
        )
        .unwrap();
        let id = w.subscribe("t", 0).unwrap();
        let mut tail = TruthLogTail::new(&path, true);
        assert_eq!(tail.poll(), 0.0);
        for k in 0..=1500u64 {
            w.data(id, |e| {
                e.u64(k * 1000).f64(1.0);
            })
            .unwrap();
            if k == 700 {
                w.flush().unwrap();
                assert_eq!(tail.poll(), 0.7);
            }
        }
        w.flush().unwrap();
        assert_eq!(tail.poll(), 1.5);
    }

    #[test]
    fn the_tail_of_a_csv_log_reads_the_last_whole_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("truth.csv");
        let mut f = std::fs::File::create(&path).unwrap();
        write!(f, "t_s,h_m\n0,1\n0.001,1\n0.0").unwrap();
        f.flush().unwrap();
        let mut tail = TruthLogTail::new(&path, false);
        assert_eq!(tail.poll(), 0.001);
        writeln!(f, "02,1").unwrap();
        f.flush().unwrap();
        assert_eq!(tail.poll(), 0.002);
    }
}
