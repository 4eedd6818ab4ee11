//! Which per-step logs a run keeps (`--logs`), and the report's samples read back from the
//! two processes' ULogs (`flight.ulg` ⋈ `truth.ulg` on sim time).
//!
//! The topics and fields read are those of `ulog::schema` (`dobc_*` from the autopilot,
//! `plant_truth` from plant-sim), all in `double` except the saturation flags, so the samples
//! are the same numbers the CSV logs carry.

use crate::record::{PositionSample, Sample};
use anyhow::{Context, bail};
use dobc::{Reference, State, Vec4};
use std::collections::HashMap;
use std::path::Path;
use ulog::{TopicData, ULog};

/// The autopilot's flight ULog in each run directory.
pub const FLIGHT_ULOG_FILE: &str = "flight.ulg";
/// plant-sim's truth ULog in each run directory.
pub const TRUTH_ULOG_FILE: &str = "truth.ulg";

/// Which per-step logs a run writes (`--logs`). The metrics, the table and the figures are
/// written in every case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LogChoice {
    /// No per-step log is kept (`sil run` reads the processes' ULogs and deletes them).
    None,
    /// CSV: `sil run` keeps `flight.csv` and `truth.csv`; `sil batch` writes `steps.csv`.
    Csv,
    /// ULog: `sil run` keeps `flight.ulg` and `truth.ulg`; `sil batch` keeps none (it runs no
    /// autopilot process).
    #[default]
    Ulog,
    /// Both: `sil run` keeps the ULogs and the CSV logs, `sil batch` writes `steps.csv`.
    All,
}

impl LogChoice {
    /// CSV logs are kept.
    pub fn csv(self) -> bool {
        matches!(self, LogChoice::Csv | LogChoice::All)
    }

    /// ULogs are kept.
    pub fn ulog(self) -> bool {
        matches!(self, LogChoice::Ulog | LogChoice::All)
    }
}

fn topic<'a>(log: &'a ULog, name: &str, origin: &str) -> anyhow::Result<&'a TopicData> {
    log.topic(name)
        .with_context(|| format!("{origin}: no topic `{name}`"))
}

/// Column indices of `names` in `t`.
fn columns<const N: usize>(t: &TopicData, names: [&str; N]) -> anyhow::Result<[usize; N]> {
    let mut out = [0; N];
    for (o, n) in out.iter_mut().zip(names) {
        *o = t
            .column(n)
            .with_context(|| format!("topic `{}`: no field `{n}`", t.name))?;
    }
    Ok(out)
}

fn array4(t: &TopicData, name: &str) -> anyhow::Result<[usize; 4]> {
    let n = |i: usize| format!("{name}[{i}]");
    let (a, b, c, d) = (n(0), n(1), n(2), n(3));
    columns(t, [a.as_str(), b.as_str(), c.as_str(), d.as_str()])
}

fn v4(row: &[f64], c: [usize; 4]) -> Vec4 {
    Vec4::new(row[c[0]], row[c[1]], row[c[2]], row[c[3]])
}

/// The report's samples from a flight ULog and a truth ULog: each control step (rows of the
/// `dobc_*` topics, one per step, in order) with the `plant_truth` row of the same sim time
/// (`timestamp`, or with `by_state_time` the state sample's `timestamp_sample`, for real-time
/// runs). Every step must find its truth row.
pub fn samples_from_ulogs(
    flight: &ULog,
    truth: &ULog,
    by_state_time: bool,
) -> anyhow::Result<Vec<Sample>> {
    let state = topic(flight, "dobc_state", "flight log")?;
    let reference = topic(flight, "dobc_reference", "flight log")?;
    let observer = topic(flight, "dobc_observer", "flight log")?;
    let control = topic(flight, "dobc_control", "flight log")?;
    let plant = topic(truth, "plant_truth", "truth log")?;
    let n = state.rows.len();
    for t in [reference, observer, control] {
        if t.rows.len() != n {
            bail!(
                "flight log: `{}` has {} rows, `dobc_state` {n} (one each per control step)",
                t.name,
                t.rows.len()
            );
        }
    }
    let [ts, ts_sample] = columns(state, ["timestamp", "timestamp_sample"])?;
    let (xi1, xi2) = (array4(state, "xi1")?, array4(state, "xi2")?);
    let (rp, rv, ra) = (
        array4(reference, "xi1d")?,
        array4(reference, "xi1d_rate")?,
        array4(reference, "xi1d_acc")?,
    );
    let (df_hat, s1, s2, sat) = (
        array4(observer, "df_hat")?,
        array4(observer, "s1")?,
        array4(observer, "s2")?,
        array4(observer, "saturated")?,
    );
    let (f, fd) = (array4(control, "force")?, array4(control, "force_demand")?);
    let [tt] = columns(plant, ["timestamp"])?;
    let (df_true, txi1, txi2) = (
        array4(plant, "df_true")?,
        array4(plant, "xi1")?,
        array4(plant, "xi2")?,
    );
    let index: HashMap<u64, usize> = plant
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| (r[tt] as u64, i))
        .collect();
    let mut samples = Vec::with_capacity(n);
    for k in 0..n {
        let s = &state.rows[k];
        let key = if by_state_time { s[ts_sample] } else { s[ts] } as u64;
        let Some(&j) = index.get(&key) else {
            bail!("flight log step {k}: no truth row at t = {key} µs");
        };
        let p = &plant.rows[j];
        let (r, o, c) = (&reference.rows[k], &observer.rows[k], &control.rows[k]);
        samples.push(Sample {
            t_s: s[ts] / 1e6,
            state: State::new(v4(s, xi1), v4(s, xi2)),
            true_state: State::new(v4(p, txi1), v4(p, txi2)),
            reference: Reference {
                pos: v4(r, rp),
                vel: v4(r, rv),
                acc: v4(r, ra),
            },
            df_hat_n: v4(o, df_hat),
            df_true_n: v4(p, df_true),
            force_n: v4(c, f),
            force_demand_n: v4(c, fd),
            saturated: sat.map(|i| o[i] != 0.0),
            s1: v4(o, s1),
            s2: v4(o, s2),
        });
    }
    Ok(samples)
}

/// The position loop's samples from a flight ULog: the rows of `dobc_position` (one per
/// control step where the position loop set φd, θd; none when the scenario flies attitude
/// references), timed by the autopilot's clock. Waypoint indices −1 and a NaN cross-track
/// distance read back as `None`.
pub fn position_from_ulog(flight: &ULog) -> anyhow::Result<Vec<PositionSample>> {
    let Some(t) = flight.topic("dobc_position") else {
        return Ok(Vec::new());
    };
    let two = |name: &str| -> anyhow::Result<[usize; 2]> {
        let (a, b) = (format!("{name}[0]"), format!("{name}[1]"));
        columns(t, [a.as_str(), b.as_str()])
    };
    let (pos, vel) = (two("pos_ne")?, two("vel_ne")?);
    let (rp, rv, ra) = (two("pos_ne_ref")?, two("vel_ne_ref")?, two("acc_ne_ref")?);
    let [ts, target, reached, complete, cross, tilt] = columns(
        t,
        [
            "timestamp",
            "waypoint_target",
            "waypoint_reached",
            "mission_complete",
            "cross_track",
            "tilt_limited",
        ],
    )?;
    let index = |v: f64| usize::try_from(v as i64).ok();
    let pair = |r: &[f64], c: [usize; 2]| [r[c[0]], r[c[1]]];
    Ok(t.rows
        .iter()
        .map(|r| PositionSample {
            t_s: r[ts] / 1e6,
            pos_ne_m: pair(r, pos),
            vel_ne_m_s: pair(r, vel),
            reference: fcs::position::HorizontalReference {
                pos_ne_m: pair(r, rp),
                vel_ne_m_s: pair(r, rv),
                acc_ne_m_s2: pair(r, ra),
                ..Default::default()
            },
            target: index(r[target]),
            reached: index(r[reached]),
            complete: r[complete] != 0.0,
            cross_track_m: Some(r[cross]).filter(|c| !c.is_nan()),
            tilt_limited: r[tilt] != 0.0,
        })
        .collect())
}

/// Reads and parses the ULog file at `path`.
pub fn read_ulog(path: &Path) -> anyhow::Result<ULog> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    ulog::read(&bytes).with_context(|| format!("parsing {}", path.display()))
}

/// [`samples_from_ulogs`] of the files `flight_path` and `truth_path`, with the flight's
/// [`position_from_ulog`].
pub fn join_ulogs(
    flight_path: &Path,
    truth_path: &Path,
    by_state_time: bool,
) -> anyhow::Result<(Vec<Sample>, Vec<PositionSample>)> {
    let (flight, truth) = (read_ulog(flight_path)?, read_ulog(truth_path)?);
    let samples = samples_from_ulogs(&flight, &truth, by_state_time).with_context(|| {
        format!(
            "joining {} and {}",
            flight_path.display(),
            truth_path.display()
        )
    })?;
    let position = position_from_ulog(&flight)
        .with_context(|| format!("reading the position loop from {}", flight_path.display()))?;
    Ok((samples, position))
}
