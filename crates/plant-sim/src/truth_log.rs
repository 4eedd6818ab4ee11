//! The per-step truth log: what really happened at each sample, for the report only (the
//! autopilot never sees it).
//!
//! Columns: first exactly the truth columns of `sil`'s per-step logs (`docs/telemetry.md`
//! § Per-step logs: `t_s`, `df_true1_n`…, `true_phi_rad`…), so that the report joins this file
//! with the autopilot's flight log on `t_s`; then the rest of the rigid-body truth, the
//! commanded and applied forces. Numbers in Rust's shortest round-trip form; flags 0/1.

use dobc::Vec4;
use dobc::kinematics::paper_state;
use plant::Truth;
use std::io::{BufWriter, Write};

/// Every column, in file order.
pub const TRUTH_LOG_COLUMNS: &[&str] = &[
    "t_s",
    "df_true1_n",
    "df_true2_n",
    "df_true3_n",
    "df_true4_n",
    "true_phi_rad",
    "true_theta_rad",
    "true_psi_rad",
    "true_h_m",
    "true_phi_rate_rad_s",
    "true_theta_rate_rad_s",
    "true_psi_rate_rad_s",
    "true_h_rate_m_s",
    "north_m",
    "east_m",
    "down_m",
    "v_north_m_s",
    "v_east_m_s",
    "v_down_m_s",
    "q_w",
    "q_x",
    "q_y",
    "q_z",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "f_cmd1_n",
    "f_cmd2_n",
    "f_cmd3_n",
    "f_cmd4_n",
    "f_applied1_n",
    "f_applied2_n",
    "f_applied3_n",
    "f_applied4_n",
    "armed",
    "on_ground",
];

/// One row of the truth log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Sample time t_k [s].
    pub t_s: f64,
    /// The plant's truth at t_k.
    pub truth: Truth,
    /// The force commanded for [t_k, t_k + dt] (the answer to sample k) [N].
    pub force_cmd_n: Vec4,
    /// The force the rotors produce at t_k with that command, after faults [N].
    pub force_applied_n: Vec4,
    /// True ΔF at t_k for that command (applied − commanded) [N].
    pub delta_f_n: Vec4,
    /// The command was armed.
    pub armed: bool,
}

/// A CSV writer of [`TruthRow`]s (buffered; no allocation per row).
#[derive(Debug)]
pub struct TruthLog<W: Write> {
    out: BufWriter<W>,
}

impl<W: Write> TruthLog<W> {
    /// Writes the header.
    pub fn new(out: W) -> std::io::Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 16, out);
        writeln!(out, "{}", TRUTH_LOG_COLUMNS.join(","))?;
        Ok(Self { out })
    }

    /// Appends one row.
    pub fn write(&mut self, row: &TruthRow) -> std::io::Result<()> {
        let s = &row.truth.state;
        let xi = paper_state(s);
        let q = [s.attitude.w, s.attitude.i, s.attitude.j, s.attitude.k];
        let o = &mut self.out;
        write!(o, "{}", row.t_s)?;
        let values = row
            .delta_f_n
            .iter()
            .chain(xi.xi1.iter())
            .chain(xi.xi2.iter())
            .chain(s.position_ned_m.iter())
            .chain(s.velocity_ned_m_s.iter())
            .chain(q.iter())
            .chain(s.rates_frd_rad_s.iter())
            .chain(row.force_cmd_n.iter())
            .chain(row.force_applied_n.iter());
        for v in values {
            write!(o, ",{v}")?;
        }
        writeln!(
            o,
            ",{},{}",
            u8::from(row.armed),
            u8::from(row.truth.on_ground)
        )
    }

    /// Flushes the buffer.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}
