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

/// Every column, in file order (declared in `ulog::schema::csv`).
pub use ulog::schema::csv::TRUTH_LOG_COLUMNS;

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

/// The truth as a PX4 ULog (`truth.ulg`): `plant_truth` at every sample, PX4's
/// `vehicle_attitude_groundtruth` and `vehicle_local_position_groundtruth` at about
/// `ulog::schema::PX4_TOPIC_RATE_HZ` (topics: `ulog::schema::TRUTH_TOPICS`). Records are handed
/// to the file every 0.1 s of sim time, whole. No allocation per row.
#[derive(Debug)]
pub struct TruthUlog<W: Write> {
    w: ulog::Writer<W>,
    ids: [ulog::MsgId; 3],
    rows: u64,
    px4_every: u64,
    flush_every: u64,
}

impl<W: Write> TruthUlog<W> {
    /// Writes the header, for a scenario named `scenario` sampled at `rate_hz`.
    pub fn new(out: W, scenario: &str, rate_hz: f64) -> Result<Self, ulog::WriteError> {
        use ulog::schema;
        let mut w = ulog::Writer::new(out, 0)?;
        w.info("sys_name", "ftquad plant-sim")?;
        w.info("ver_sw", env!("CARGO_PKG_VERSION"))?;
        w.info("ftquad_scenario", scenario)?;
        for f in schema::TRUTH_TOPICS {
            w.format(f)?;
        }
        let ids = [
            w.subscribe(schema::PLANT_TRUTH.name, 0)?,
            w.subscribe(schema::VEHICLE_ATTITUDE_GROUNDTRUTH.name, 0)?,
            w.subscribe(schema::VEHICLE_LOCAL_POSITION_GROUNDTRUTH.name, 0)?,
        ];
        w.flush()?;
        Ok(Self {
            w,
            ids,
            rows: 0,
            px4_every: schema::decimation(rate_hz, schema::PX4_TOPIC_RATE_HZ),
            flush_every: schema::decimation(rate_hz, 10.0),
        })
    }

    /// Appends one row.
    pub fn write(&mut self, row: &TruthRow) -> Result<(), ulog::WriteError> {
        let s = &row.truth.state;
        let xi = paper_state(s);
        let t = (row.t_s * 1e6).round().max(0.0) as u64;
        self.w.data(self.ids[0], |e| {
            e.u64(t)
                .f64s(row.delta_f_n.as_slice())
                .f64s(xi.xi1.as_slice())
                .f64s(xi.xi2.as_slice())
                .f32s(row.force_applied_n.as_slice())
                .bool(row.armed)
                .bool(row.truth.on_ground);
        })?;
        if self.rows % self.px4_every == 0 {
            let q = s.attitude;
            let (p, v) = (s.position_ned_m, s.velocity_ned_m_s);
            self.w.data(self.ids[1], |e| {
                e.u64(t).u64(t).f32s(&[q.w, q.i, q.j, q.k]);
            })?;
            self.w.data(self.ids[2], |e| {
                e.u64(t)
                    .u64(t)
                    .bools(&[true; 4])
                    .f32s(&[p.x, p.y, p.z, v.x, v.y, v.z, xi.xi1[2]]);
            })?;
        }
        self.rows += 1;
        if self.rows % self.flush_every == 0 {
            self.w.flush()?;
        }
        Ok(())
    }

    /// Hands every record to the file and flushes it.
    pub fn flush(&mut self) -> Result<(), ulog::WriteError> {
        self.w.flush()
    }
}
