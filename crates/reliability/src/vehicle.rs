//! The vehicle most process-level tests fly: `plant-sim` serving a scenario until stopped, and
//! an `autopilot` on the ground (`--ground`) with a GCS link to the test's [`GroundStation`]
//! and a parameter file. Each test adds only the arguments it is about.

use crate::gcs::GroundStation;
use crate::procs::{Proc, start_autopilot, start_plant};
use link::mavlink::dialects::common::MavMessage;
use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;

/// How the serving plant keeps time.
#[derive(Debug, Clone, Copy)]
pub enum Pace {
    /// Lockstep, paced at this many times real time (`--speed`).
    Lockstep(f64),
    /// Real time (`--realtime`).
    RealTime,
}

/// `plant-sim` serving `scenario` until stopped (`--serve`), on a free loopback port, taking
/// the newest autopilot at once (`--peer-timeout 0`), with `extra` arguments. Its log is
/// `dir/plant.log`.
pub fn serving_plant(
    dir: &Path,
    scenario: &Path,
    pace: Pace,
    extra: &[String],
) -> (Proc, SocketAddr) {
    let mut args = vec![
        "--sim".to_string(),
        "udpin:127.0.0.1:0".to_string(),
        "--scenario".to_string(),
        scenario.display().to_string(),
        "--serve".to_string(),
        "--peer-timeout".to_string(),
        "0".to_string(),
    ];
    match pace {
        Pace::Lockstep(speed) => args.extend(["--speed".to_string(), speed.to_string()]),
        Pace::RealTime => args.push("--realtime".to_string()),
    }
    args.extend_from_slice(extra);
    start_plant(dir, "plant", &args).expect("starting plant-sim")
}

/// An `autopilot` named `name` (log `dir/NAME.log`) on the ground flying `scenario` with the
/// plant at `plant`, its GCS link sending to `gcs`, parameters persisted in `params`, with
/// `extra` arguments.
pub fn ground_autopilot(
    dir: &Path,
    name: &str,
    plant: SocketAddr,
    scenario: &Path,
    gcs: &GroundStation,
    params: &Path,
    extra: &[String],
) -> Proc {
    let mut args = vec![
        "--sim".to_string(),
        format!("udpout:{plant}"),
        "--scenario".to_string(),
        scenario.display().to_string(),
        "--ground".to_string(),
        "--gcs".to_string(),
        gcs.url(),
        "--params".to_string(),
        params.display().to_string(),
    ];
    args.extend_from_slice(extra);
    start_autopilot(dir, name, &args).expect("starting the autopilot")
}

/// Waits until `gcs` hears the vehicle and its state flows (`SYS_STATUS`: sensors healthy),
/// 20 s each; panics with the autopilot's log otherwise.
pub fn wait_up(gcs: &mut GroundStation, ap: &Proc) {
    assert!(
        gcs.wait_vehicle(Duration::from_secs(20)),
        "no telemetry:\n{}",
        ap.log_text()
    );
    let up = gcs.wait_for(Duration::from_secs(20), |m| {
        matches!(m, MavMessage::SYS_STATUS(s) if s.onboard_control_sensors_health.bits() & 1 == 1)
    });
    assert!(up.is_some(), "vehicle not up:\n{}", ap.log_text());
}
