//! `sil params`: the parameter file `sil up` flies with, to and from QGroundControl's `.params`
//! format (what its Parameters page saves and loads; Mission Planner reads it too).
//!
//! What `sil up` starts from is the scenario's values ([`scenario::initial_params`]) with the
//! parameter file (`out/up/params.txt` by default) on top, exactly as the autopilot loads them.

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use fcs::params::ParamStore;
use scenario::Scenario;
use std::path::{Path, PathBuf};

/// `sil params` arguments.
#[derive(Debug, Args)]
pub struct ParamsArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: ParamsAction,
}

/// `sil params` actions.
#[derive(Debug, Subcommand)]
pub enum ParamsAction {
    /// Write the parameters `sil up` would start with (the scenario's values, then the
    /// parameter file's) as a QGroundControl .params file.
    Export {
        /// Where to write (`-`: standard output).
        #[arg(long, default_value = "-", value_name = "FILE")]
        out: PathBuf,
        #[command(flatten)]
        source: Source,
    },
    /// Apply a QGroundControl .params file to the parameter file `sil up` starts from: every
    /// value checked as a PARAM_SET of it would be; unknown names, refused values and
    /// malformed lines reported with their line and skipped; the file written atomically.
    Import {
        /// The .params file (as QGroundControl's "Save to file" writes it).
        file: PathBuf,
        #[command(flatten)]
        source: Source,
    },
}

/// Which scenario and parameter file.
#[derive(Debug, Args)]
pub struct Source {
    /// Scenario file (default: the built-in interactive scenario `sil up` flies).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Parameter file `sil up` reads and writes (its --params; default out/up/params.txt).
    #[arg(long, default_value = "out/up/params.txt", value_name = "FILE")]
    pub params: PathBuf,
}

/// Runs `sil params`.
pub fn main(args: &ParamsArgs) -> anyhow::Result<std::process::ExitCode> {
    match &args.action {
        ParamsAction::Export { out, source } => {
            let store = starting_store(source)?;
            let text = store.to_qgc_params(link::sim::SYSTEM_ID, link::sim::AUTOPILOT_COMPONENT_ID);
            if out.as_os_str() == "-" {
                print!("{text}");
            } else {
                std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
                eprintln!(
                    "wrote {} parameters to {}",
                    fcs::params::count(),
                    out.display()
                );
            }
        }
        ParamsAction::Import { file, source } => import(file, source)?,
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// The store `sil up` would start from.
fn starting_store(source: &Source) -> anyhow::Result<ParamStore> {
    let scenario = match &source.scenario {
        Some(p) => Scenario::load(p).context("refused scenario")?,
        None => Scenario::from_toml_str(crate::up::INTERACTIVE_SCENARIO, "interactive.toml")
            .context("the built-in interactive scenario")?,
    };
    // `sil up` starts the autopilot with DOBC_EN 1 (its default), the file may change it.
    let (mut store, problems) = scenario::initial_params(&scenario, dobc::Law::Dobc);
    for p in problems {
        eprintln!("warning: {p}");
    }
    match std::fs::read_to_string(&source.params) {
        Ok(text) => {
            let report = store
                .load_text(&text)
                .map_err(|e| anyhow::anyhow!("{e}"))
                .with_context(|| format!("parameter file {}", source.params.display()))?;
            for p in &report.problems {
                eprintln!("{}: {p}", source.params.display());
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("reading {}", source.params.display())),
    }
    Ok(store)
}

fn import(file: &Path, source: &Source) -> anyhow::Result<()> {
    let before = starting_store(source)?;
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let mut after = before.clone();
    let report = after.load_qgc_params(&text);
    for p in &report.problems {
        eprintln!("{}: {p}", file.display());
    }
    if let Err(e) = after.check() {
        bail!(
            "{}: refused, nothing written: the values it sets are inconsistent ({e})",
            file.display()
        );
    }
    let mut changed = 0;
    for ((_, d, old), (_, _, new)) in before.iter().zip(after.iter()) {
        if old.to_bits() != new.to_bits() {
            println!("{} {old} -> {new}", d.name);
            changed += 1;
        }
    }
    if let Some(dir) = source.params.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    link::gcs::write_atomically(&source.params, after.to_text().as_bytes())
        .with_context(|| format!("writing {}", source.params.display()))?;
    eprintln!(
        "{}: {} values read, {changed} changed, {} skipped; wrote {}",
        file.display(),
        report.applied,
        report.problems.len(),
        source.params.display()
    );
    Ok(())
}
