//! Per-step logs as CSV: one header row, one row per sample, SI units in the column names
//! (`docs/telemetry.md` § "Per-step logs" is the reference for the names).
//!
//! The column names are declared once, in `ulog::schema::csv` (re-exported here), with the
//! autopilot's and the plant's own columns. `steps.csv` has every column of [`STEPS_COLUMNS`].
//! The autopilot's flight log uses the names of [`FLIGHT_COLUMNS`] (what the controller saw and computed) and the plant's truth log
//! those of [`TRUTH_COLUMNS`] (what really happened), so that joining the two on `t_s` gives
//! the columns of `steps.csv`, which [`samples_from_table`] reads. Columns are found by name, in
//! any order; unknown columns are ignored. Numbers are written in Rust's shortest round-trip
//! form (scientific below 1e-3), so a log read back gives bit-identical samples; booleans as 0/1.

use crate::record::Sample;
use anyhow::{Context, bail};
use dobc::{Reference, State, Vec4};
use std::io::Write;
use std::path::Path;

pub use ulog::schema::csv::{
    DF_HAT_COLUMNS, DF_TRUE_COLUMNS, FLIGHT_COLUMNS, FORCE_COLUMNS, FORCE_DEMAND_COLUMNS,
    REF_ACC_COLUMNS, REF_POS_COLUMNS, REF_VEL_COLUMNS, S1_COLUMNS, S2_COLUMNS, SAT_COLUMNS,
    STATE_COLUMNS, STEPS_COLUMNS, TIME_COLUMN, TRUE_STATE_COLUMNS, TRUTH_COLUMNS,
};

fn push_values(row: &mut Vec<f64>, s: &Sample) {
    row.clear();
    row.push(s.t_s);
    row.extend(s.state.xi1.iter().chain(s.state.xi2.iter()));
    row.extend(
        s.reference
            .pos
            .iter()
            .chain(s.reference.vel.iter())
            .chain(s.reference.acc.iter()),
    );
    row.extend(
        s.df_hat_n
            .iter()
            .chain(s.force_n.iter())
            .chain(s.force_demand_n.iter()),
    );
    row.extend(s.saturated.iter().map(|b| f64::from(u8::from(*b))));
    row.extend(s.s1.iter().chain(s.s2.iter()));
    row.extend(s.df_true_n.iter());
    row.extend(s.true_state.xi1.iter().chain(s.true_state.xi2.iter()));
}

/// Shortest round-trip decimal form: plain for 1e-3 ≤ |v| < 1e7 (and 0), scientific otherwise
/// (Rust's `{}` would write 1e-20 with twenty zeros).
fn write_number<W: Write>(out: &mut W, v: f64) -> std::io::Result<()> {
    if v == 0.0 || (1e-3..1e7).contains(&v.abs()) {
        write!(out, "{v}")
    } else {
        write!(out, "{v:e}")
    }
}

/// Writes `samples` as CSV with the columns of [`STEPS_COLUMNS`] to `out`.
pub fn write_steps<W: Write>(out: W, samples: &[Sample]) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(out);
    writeln!(out, "{}", STEPS_COLUMNS.join(","))?;
    let mut row = Vec::with_capacity(STEPS_COLUMNS.len());
    for s in samples {
        push_values(&mut row, s);
        debug_assert_eq!(row.len(), STEPS_COLUMNS.len());
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                out.write_all(b",")?;
            }
            write_number(&mut out, *v)?;
        }
        out.write_all(b"\n")?;
    }
    out.flush()
}

/// Writes `samples` to the file `path` (see [`write_steps`]).
pub fn write_steps_file(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    write_steps(file, samples).with_context(|| format!("writing {}", path.display()))
}

/// A numeric CSV table: a header row of names and rows of numbers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CsvTable {
    /// Column names, in file order.
    pub names: Vec<String>,
    /// Rows, each with one value per name.
    pub rows: Vec<Vec<f64>>,
}

impl CsvTable {
    /// Parses `text`; `origin` (a file name) is used in error messages, which name the line and
    /// the column of a bad value.
    pub fn parse(text: &str, origin: &str) -> anyhow::Result<Self> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, header)) = lines.next() else {
            bail!("{origin}: empty file, expected a header row")
        };
        let names: Vec<String> = header.split(',').map(|n| n.trim().to_string()).collect();
        let mut rows = Vec::new();
        for (index, line) in lines {
            let line_no = index + 1;
            let row = line
                .split(',')
                .enumerate()
                .map(|(c, field)| {
                    let name = names.get(c).map_or("?", String::as_str);
                    field.trim().parse::<f64>().with_context(|| {
                        format!(
                            "{origin}: line {line_no}, column `{name}`: `{field}` is not a number"
                        )
                    })
                })
                .collect::<anyhow::Result<Vec<f64>>>()?;
            if row.len() != names.len() {
                bail!(
                    "{origin}: line {line_no}: {} fields, the header has {}",
                    row.len(),
                    names.len()
                );
            }
            rows.push(row);
        }
        Ok(Self { names, rows })
    }

    /// Reads and parses the file at `path`.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Index of the column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    fn columns<const N: usize>(&self, names: [&str; N]) -> anyhow::Result<[usize; N]> {
        let mut out = [0; N];
        for (o, name) in out.iter_mut().zip(names) {
            *o = self
                .column(name)
                .with_context(|| format!("missing column `{name}`"))?;
        }
        Ok(out)
    }
}

/// Joins a flight log and a truth log row by row on `t_s`: each flight row is matched with the
/// truth row whose `t_s` is within `tolerance_s` of its own (both files in time order), and the
/// result has the flight columns followed by the truth columns that the flight log does not
/// have. A flight row without a truth row is an error naming its time (in lockstep every control
/// step answers one physics sample); truth rows without a flight row are skipped.
pub fn join_on_time(
    flight: &CsvTable,
    truth: &CsvTable,
    tolerance_s: f64,
) -> anyhow::Result<CsvTable> {
    join_on(flight, TIME_COLUMN, truth, tolerance_s)
}

/// [`join_on_time`] with the flight log's time taken from column `flight_key` (e.g.
/// `state_t_s`, the sim time of the state a real-time step used; several flight rows may then
/// match the same truth row).
pub fn join_on(
    flight: &CsvTable,
    flight_key: &str,
    truth: &CsvTable,
    tolerance_s: f64,
) -> anyhow::Result<CsvTable> {
    let tf = flight
        .column(flight_key)
        .with_context(|| format!("flight log: missing column `{flight_key}`"))?;
    let [tt] = truth.columns([TIME_COLUMN]).context("truth log")?;
    let extra: Vec<usize> = (0..truth.names.len())
        .filter(|&c| flight.column(&truth.names[c]).is_none())
        .collect();
    let mut names = flight.names.clone();
    names.extend(extra.iter().map(|&c| truth.names[c].clone()));
    let mut rows = Vec::with_capacity(flight.rows.len());
    let mut j = 0;
    for (line, row) in flight.rows.iter().enumerate() {
        let t = row[tf];
        while j < truth.rows.len() && truth.rows[j][tt] < t - tolerance_s {
            j += 1;
        }
        let Some(other) = truth
            .rows
            .get(j)
            .filter(|r| (r[tt] - t).abs() <= tolerance_s)
        else {
            bail!(
                "flight row {} ({flight_key} = {t}): no truth row within {tolerance_s} s",
                line + 1
            );
        };
        let mut joined = row.clone();
        joined.extend(extra.iter().map(|&c| other[c]));
        rows.push(joined);
    }
    Ok(CsvTable { names, rows })
}

/// Samples from a table with (at least) the columns of [`STEPS_COLUMNS`], e.g. a `steps.csv`
/// or a flight log joined with a truth log on `t_s`.
pub fn samples_from_table(table: &CsvTable) -> anyhow::Result<Vec<Sample>> {
    let [t] = table.columns([TIME_COLUMN])?;
    let state = table.columns(STATE_COLUMNS)?;
    let true_state = table.columns(TRUE_STATE_COLUMNS)?;
    let (rp, rv, ra) = (
        table.columns(REF_POS_COLUMNS)?,
        table.columns(REF_VEL_COLUMNS)?,
        table.columns(REF_ACC_COLUMNS)?,
    );
    let (df_hat, df_true) = (
        table.columns(DF_HAT_COLUMNS)?,
        table.columns(DF_TRUE_COLUMNS)?,
    );
    let (f, fd, sat) = (
        table.columns(FORCE_COLUMNS)?,
        table.columns(FORCE_DEMAND_COLUMNS)?,
        table.columns(SAT_COLUMNS)?,
    );
    let (s1, s2) = (table.columns(S1_COLUMNS)?, table.columns(S2_COLUMNS)?);
    let v4 = |row: &[f64], c: [usize; 4]| Vec4::new(row[c[0]], row[c[1]], row[c[2]], row[c[3]]);
    let st = |row: &[f64], c: [usize; 8]| {
        State::new(
            Vec4::new(row[c[0]], row[c[1]], row[c[2]], row[c[3]]),
            Vec4::new(row[c[4]], row[c[5]], row[c[6]], row[c[7]]),
        )
    };
    Ok(table
        .rows
        .iter()
        .map(|row| Sample {
            t_s: row[t],
            state: st(row, state),
            true_state: st(row, true_state),
            reference: Reference {
                pos: v4(row, rp),
                vel: v4(row, rv),
                acc: v4(row, ra),
            },
            df_hat_n: v4(row, df_hat),
            df_true_n: v4(row, df_true),
            force_n: v4(row, f),
            force_demand_n: v4(row, fd),
            saturated: sat.map(|c| row[c] != 0.0),
            s1: v4(row, s1),
            s2: v4(row, s2),
        })
        .collect())
}

/// Reads a `steps.csv` written by [`write_steps`] (or any file with its columns).
pub fn read_steps_file(path: &Path) -> anyhow::Result<Vec<Sample>> {
    samples_from_table(&CsvTable::read(path)?)
        .with_context(|| format!("reading samples from {}", path.display()))
}
