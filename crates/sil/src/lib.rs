//! # ftquad-sil — scenario runs and their reports
//!
//! - [`closed_loop`]: the loop in one process (plant + sensors + [`dobc::Dobc`]), as
//!   `docs/paper-scenario.md` defines it; [`run_in_process`] gives a [`RunRecord`].
//! - [`record`]: [`Sample`] and [`RunRecord`], from which the whole report is computed.
//! - [`metrics`]: the RUN object of `metrics.json` and the pass criteria.
//! - [`steps_csv`]: per-step logs (write, read, column names shared with the autopilot's
//!   flight log and the plant's truth log).
//! - [`flight_logs`]: `--logs` (which per-step logs a run keeps) and the report's samples
//!   read back from the processes' ULogs.
//! - [`plots`]: Figs. 2–4 as PNG.
//! - [`report`]: [`write_report`], [`print_table`].
//! - [`batch`]: the `sil batch` subcommand.
//! - [`run`]: the `sil run` subcommand (plant-sim + autopilot as two processes).
//! - [`up`]: the `sil up` subcommand (the vehicle for ground stations, until Ctrl-C).
//! - [`sweep`]: the `sil sweep` subcommand (fault-tolerance campaigns, sharded or not).

pub mod batch;
pub mod closed_loop;
pub mod flight_logs;
pub mod metrics;
pub mod params_cmd;
pub mod plots;
pub mod progress;
pub mod record;
pub mod recovery_metrics;
pub mod report;
pub mod run;
pub mod steps_csv;
pub mod sweep;
pub mod up;

pub use closed_loop::{ClosedLoop, run_in_process, run_in_process_with_progress, simulate};
pub use record::{RunRecord, Sample};
pub use report::{Report, compute_report, format_table, print_table, write_report};
