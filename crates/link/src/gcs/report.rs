//! What the GCS links refused, reported to the log and to the ground
//! (`docs/reliability.md`).
//!
//! The counters live in [`super::GcsCounters`] (per link). Once a second the GCS thread calls
//! [`DropReport::second`]:
//! - telemetry: when any of them moved in the last second, `NAMED_VALUE_INT` totals over all
//!   links — `RX_DROP` (dropped at framing: garbage, bad checksum, undecodable, unsupported
//!   flags, truncated), `RX_REFUSED` (well-formed, content refused), `RX_NOTUS` (for another
//!   system or component), `RX_SIGFAIL` (unsigned, badly signed or replayed on a signed link);
//!   a quiet link sends none of them;
//! - a `STATUSTEXT` (warning) and a log line on stderr, at most every [`TEXT_PERIOD`], when
//!   anything was rejected since the last one, e.g. "gcs rx: 1234 dropped, 56 refused, 0 sig".
//!
//! [`summary_line`] is the full picture for the autopilot's exit log.

use super::core::{Dest, Output};
use super::hub::GcsCounters;
use mavlink::dialects::common::{MavMessage, NAMED_VALUE_INT_DATA};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Shortest interval between two `STATUSTEXT` / log reports.
pub const TEXT_PERIOD: Duration = Duration::from_secs(10);

/// Totals over every link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputTotals {
    /// Datagrams received.
    pub datagrams: u64,
    /// Valid frames.
    pub frames: u64,
    /// Dropped at framing.
    pub dropped: u64,
    /// Well-formed, content refused.
    pub refused: u64,
    /// For another system or component.
    pub not_for_us: u64,
    /// Unsigned frames on a signed link.
    pub unsigned: u64,
    /// Bad signatures.
    pub bad_signature: u64,
    /// Replayed (old timestamps).
    pub replayed: u64,
    /// Requests refused because the control loop's queue was full.
    pub requests_dropped: u64,
}

impl InputTotals {
    /// Sums the links' counters.
    pub fn of(c: &GcsCounters) -> Self {
        let mut t = InputTotals {
            requests_dropped: c.requests_dropped.load(Ordering::Relaxed),
            ..Default::default()
        };
        for l in &c.links {
            let g = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
            t.datagrams += g(&l.datagrams_in);
            t.frames += g(&l.frames_in);
            t.dropped += g(&l.garbage)
                + g(&l.bad_crc)
                + g(&l.decode_errors)
                + g(&l.unsupported_flags)
                + g(&l.truncated);
            t.refused += g(&l.refused);
            t.not_for_us += g(&l.not_for_us);
            t.unsigned += g(&l.unsigned);
            t.bad_signature += g(&l.bad_signature);
            t.replayed += g(&l.replayed);
        }
        t
    }

    /// Failed signature checks of any kind.
    pub fn signature_failures(&self) -> u64 {
        self.unsigned + self.bad_signature + self.replayed
    }

    /// Everything rejected.
    pub fn rejected(&self) -> u64 {
        self.dropped
            + self.refused
            + self.not_for_us
            + self.signature_failures()
            + self.requests_dropped
    }
}

/// The exit-log line: every counter.
pub fn summary_line(c: &GcsCounters) -> String {
    let t = InputTotals::of(c);
    format!(
        "GCS links rx: {} datagrams, {} frames; {} dropped at framing, {} refused, {} for other systems, \
         {} unsigned, {} bad signature, {} replayed, {} requests dropped (control loop busy)",
        t.datagrams,
        t.frames,
        t.dropped,
        t.refused,
        t.not_for_us,
        t.unsigned,
        t.bad_signature,
        t.replayed,
        t.requests_dropped
    )
}

fn named_value_int(name: &str, value: u64, time_boot_ms: u32) -> MavMessage {
    MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
        time_boot_ms,
        value: i32::try_from(value).unwrap_or(i32::MAX),
        name: name.into(),
    })
}

/// The GCS thread's reporting state.
#[derive(Debug, Default)]
pub struct DropReport {
    last: InputTotals,
    last_sim: (u64, u64),
    texted: InputTotals,
    last_text: Option<Instant>,
}

impl DropReport {
    /// Once a second: telemetry when a counter moved, a text and a log line at most every
    /// [`TEXT_PERIOD`] when something was rejected. `sim` is the sim link's (dropped,
    /// refused) from the latest snapshot (its texts come from the control loop);
    /// `time_boot_ms` is the autopilot clock.
    pub fn second(
        &mut self,
        c: &GcsCounters,
        sim: (u64, u64),
        time_boot_ms: u32,
        out: &mut Vec<Output>,
    ) {
        let t = InputTotals::of(c);
        let moved = (t.dropped, t.refused, t.not_for_us, t.signature_failures())
            != (
                self.last.dropped,
                self.last.refused,
                self.last.not_for_us,
                self.last.signature_failures(),
            );
        if moved {
            for (name, v) in [
                ("RX_DROP", t.dropped),
                ("RX_REFUSED", t.refused),
                ("RX_NOTUS", t.not_for_us),
                ("RX_SIGFAIL", t.signature_failures()),
            ] {
                out.push(Output::Send(
                    Dest::All,
                    named_value_int(name, v, time_boot_ms),
                ));
            }
        }
        if sim != self.last_sim {
            for (name, v) in [("SIM_DROP", sim.0), ("SIM_INVAL", sim.1)] {
                out.push(Output::Send(
                    Dest::All,
                    named_value_int(name, v, time_boot_ms),
                ));
            }
            self.last_sim = sim;
        }
        self.last = t;
        let due = self.last_text.is_none_or(|at| at.elapsed() >= TEXT_PERIOD);
        if due && t.rejected() > self.texted.rejected() {
            let text = format!(
                "gcs rx: {} dropped, {} refused, {} sig",
                t.dropped,
                t.refused + t.not_for_us,
                t.signature_failures()
            );
            out.push(Output::Send(
                Dest::All,
                super::encode::statustext(super::types::Severity::Warning, &text),
            ));
            eprintln!("autopilot: {}", summary_line(c));
            self.texted = t;
            self.last_text = Some(Instant::now());
        }
    }
}
