//! The per-control-step flight log: what the autopilot saw and computed.
//!
//! Columns: first exactly the flight columns of `sil`'s per-step logs (`docs/telemetry.md`
//! § Per-step logs: `t_s`, the state as received, references and derivatives, ΔF̂, commanded
//! and demanded forces, saturation flags, S1, S2), so the report joins this file with
//! plant-sim's truth log on `t_s`; then the sim time of the state sample used (equal to `t_s`
//! in lockstep), the normalised controls sent, and the mode. Numbers in Rust's shortest
//! round-trip form; flags 0/1.

use crate::flight_computer::ControlStep;
use std::io::{BufWriter, Write};

/// Every column, in file order (declared in `ulog::schema::csv`).
pub use ulog::schema::csv::FLIGHT_LOG_COLUMNS;

/// The mode columns of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModeColumns {
    /// DOBC_EN: 1 composite law, 0 plain backstepping.
    pub dobc_en: bool,
    /// PX4 main mode reported in the heartbeat.
    pub px4_main_mode: u8,
    /// PX4 sub mode.
    pub px4_sub_mode: u8,
}

/// A CSV writer of flight-log rows (buffered; no allocation per row).
#[derive(Debug)]
pub struct FlightLog<W: Write> {
    out: BufWriter<W>,
}

impl<W: Write> FlightLog<W> {
    /// Writes the header.
    pub fn new(out: W) -> std::io::Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 16, out);
        writeln!(out, "{}", FLIGHT_LOG_COLUMNS.join(","))?;
        Ok(Self { out })
    }

    /// Appends the row of `step`, which used the state sample of sim time `state_t_s`.
    pub fn write(
        &mut self,
        step: &ControlStep,
        state_t_s: f64,
        mode: ModeColumns,
    ) -> std::io::Result<()> {
        let o = &mut self.out;
        let st = &step.status;
        let r = &step.reference;
        write!(o, "{}", step.t_s)?;
        let values = step
            .state
            .xi1
            .iter()
            .chain(step.state.xi2.iter())
            .chain(r.pos.iter())
            .chain(r.vel.iter())
            .chain(r.acc.iter())
            .chain(st.df_hat.iter())
            .chain(st.force_n.iter())
            .chain(st.force_demand_n.iter());
        for v in values {
            write!(o, ",{v}")?;
        }
        for s in st.saturated {
            write!(o, ",{}", u8::from(s))?;
        }
        for v in st.s1.iter().chain(st.s2.iter()) {
            write!(o, ",{v}")?;
        }
        write!(o, ",{state_t_s}")?;
        for c in step.controls {
            write!(o, ",{c}")?;
        }
        writeln!(
            o,
            ",{},{},{},{},{}",
            u8::from(step.armed),
            u8::from(mode.dobc_en),
            mode.px4_main_mode,
            mode.px4_sub_mode,
            u8::from(st.input_rejected)
        )
    }

    /// Flushes the buffer.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}
