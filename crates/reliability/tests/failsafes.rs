//! Failsafes at process level (plant-sim + autopilot, a ground station over UDP), lockstep
//! paced at real time: OFFBOARD setpoint stream lost → hold within 0.5 s; all GCS links lost →
//! the configured action (land) after the configured time; tilt or altitude envelope exceeded
//! → recover (hold level) or land, each with a `STATUSTEXT` saying why. The same logic is
//! tested in closed loop without processes in `crates/fcs/tests/modes.rs`.

use fcs::params::ParamStore;
use link::mavlink::dialects::common::*;
use reliability::gcs::{ARM, GroundStation, is_text, status_text};
use reliability::procs::Proc;
use reliability::scenarios;
use reliability::vehicle::{Pace, ground_autopilot, serving_plant, wait_up};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A parameter file with `values` over the defaults.
fn params_file(dir: &Path, values: &[(&str, f32)]) -> PathBuf {
    let mut p = ParamStore::new();
    for (name, v) in values {
        p.set(name, *v)
            .unwrap_or_else(|e| panic!("{name} = {v}: {e}"));
    }
    p.check().expect("consistent parameters");
    let path = dir.join("params.txt");
    std::fs::write(&path, p.to_text()).unwrap();
    path
}

/// plant-sim (lockstep at `speed` times real time) and an autopilot on the ground flying
/// `scenario`, talking to `gcs`, with the parameter file `params`.
fn vehicle(
    dir: &Path,
    scenario: &Path,
    params: &Path,
    gcs: &GroundStation,
    speed: f64,
) -> (Proc, Proc) {
    let (plant, addr) = serving_plant(dir, scenario, Pace::Lockstep(speed), &[]);
    let extra = ["--sim-timeout", "60"].map(String::from);
    let ap = ground_autopilot(dir, "autopilot", addr, scenario, gcs, params, &extra);
    (plant, ap)
}

fn ready(gcs: &mut GroundStation, ap: &Proc) {
    wait_up(gcs, ap);
    gcs.send_heartbeat();
}

/// Waits for a message satisfying `f`, sending a heartbeat every half second meanwhile (the
/// ground station stays alive for the GCS-loss failsafe).
fn wait_alive(
    gcs: &mut GroundStation,
    timeout: Duration,
    mut f: impl FnMut(&MavMessage) -> bool,
) -> Option<reliability::gcs::Received> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        gcs.send_heartbeat();
        if let Some(r) = gcs.wait_for(Duration::from_millis(500), &mut f) {
            return Some(r);
        }
    }
    None
}

fn takeoff(gcs: &mut GroundStation, ap: &Proc, alt_m: f32) {
    gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    gcs.accept(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, alt_m],
    );
    let done = wait_alive(gcs, Duration::from_secs(40), |m| {
        is_text(m, "takeoff complete")
    });
    assert!(
        done.is_some(),
        "{:?}\n{}",
        gcs.status_texts(),
        ap.log_text()
    );
}

/// The autopilot clock [ms] of the last `ATTITUDE` received at or before `at`, and of the
/// first received at or after it.
fn clock_around(gcs: &GroundStation, at: Instant) -> (Option<u32>, Option<u32>) {
    let t = |r: &reliability::gcs::Received| match &r.message {
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        _ => None,
    };
    let before = gcs.received.iter().rev().filter(|r| r.at <= at).find_map(t);
    let after = gcs.received.iter().filter(|r| r.at >= at).find_map(t);
    (before, after)
}

/// (main mode, sub mode, armed) of a heartbeat.
fn mode(m: &MavMessage) -> Option<(u32, u32, bool)> {
    match m {
        MavMessage::HEARTBEAT(h) => Some((
            (h.custom_mode >> 16) & 0xFF,
            (h.custom_mode >> 24) & 0xFF,
            h.base_mode.bits() & 0x80 != 0,
        )),
        _ => None,
    }
}

fn altitude_m(m: &MavMessage) -> Option<f64> {
    match m {
        MavMessage::LOCAL_POSITION_NED(p) => Some(-f64::from(p.z)),
        _ => None,
    }
}

fn altitude_setpoint(alt_m: f32) -> MavMessage {
    use PositionTargetTypemask as T;
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: 0.0,
        y: 0.0,
        z: -alt_m,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 0.0,
        yaw_rate: 0.0,
        type_mask: T::POSITION_TARGET_TYPEMASK_X_IGNORE
            | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// Streams the altitude setpoint at 20 Hz for `d`, pumping telemetry; returns the time of the
/// last one sent.
fn stream(gcs: &mut GroundStation, alt_m: f32, d: Duration) -> Instant {
    let end = Instant::now() + d;
    let mut last = Instant::now();
    let mut beat = Instant::now();
    while Instant::now() < end {
        gcs.send(&altitude_setpoint(alt_m));
        last = Instant::now();
        if beat.elapsed() > Duration::from_millis(500) {
            gcs.send_heartbeat();
            beat = Instant::now();
        }
        let next = last + Duration::from_millis(50);
        while Instant::now() < next {
            gcs.pump();
        }
    }
    last
}

#[test]
fn offboard_stream_lost_falls_back_to_hold_within_half_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let params = params_file(dir.path(), &[]);
    let mut gcs = GroundStation::bind();
    let (_plant, ap) = vehicle(dir.path(), &scenarios::interactive(), &params, &gcs, 1.0);
    ready(&mut gcs, &ap);
    takeoff(&mut gcs, &ap, 2.5);
    stream(&mut gcs, 3.0, Duration::from_millis(500));
    gcs.accept(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let last = stream(&mut gcs, 3.0, Duration::from_secs(4));
    let in_offboard = gcs.received.iter().rev().find_map(|r| mode(&r.message));
    assert_eq!(in_offboard.map(|m| m.0), Some(6), "not in OFFBOARD");
    let from = gcs.received.len();
    let text = gcs
        .wait_for(Duration::from_secs(3), |m| {
            is_text(m, "failsafe: offboard lost")
        })
        .expect("no offboard-loss failsafe");
    let delay = text.at.saturating_duration_since(last);
    // COM_OBL_ACT 1: hold position, AUTO.LOITER (4/3).
    let hold = gcs.wait_for(Duration::from_secs(2), |m| {
        mode(m).is_some_and(|m| (m.0, m.1) == (4, 3))
    });
    assert!(hold.is_some(), "not holding position in AUTO.LOITER");
    // It holds where the setpoints took it.
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end {
        gcs.pump();
    }
    // The timeout runs on the autopilot clock (a flight timer, sim time in lockstep): measure
    // it there, from the telemetry's time stamps around the two events (50 Hz ATTITUDE: the
    // measure is an upper bound, 20-40 ms coarse). Taken after the 2 s above, so the ATTITUDE
    // that follows the failsafe's text has arrived (the mode's heartbeat can come first).
    let (sent_ms, _) = clock_around(&gcs, last);
    let (_, fired_ms) = clock_around(&gcs, text.at);
    let delay_sim_ms = f64::from(fired_ms.unwrap() - sent_ms.unwrap());
    let alts: Vec<f64> = gcs.received[from..]
        .iter()
        .filter_map(|r| altitude_m(&r.message))
        .collect();
    let worst = alts.iter().map(|h| (h - 3.0).abs()).fold(0.0, f64::max);
    let MavMessage::STATUSTEXT(t) = &text.message else {
        unreachable!()
    };
    eprintln!(
        "offboard stream lost: \"{}\" {delay_sim_ms:.0} ms of autopilot time ({:.0} ms wall) after the last \
         setpoint (COM_OF_LOSS_T = 0.3 s); then AUTO.LOITER, altitude within {:.1} mm of the 3 m setpoint over 2 s",
        status_text(t),
        delay.as_secs_f64() * 1e3,
        worst * 1e3
    );
    assert!(delay_sim_ms <= 500.0, "{delay_sim_ms} ms");
    assert!(
        delay_sim_ms >= 280.0,
        "fell back before COM_OF_LOSS_T: {delay_sim_ms} ms"
    );
    assert!(
        alts.len() > 20 && worst < 0.1,
        "{worst} m over {} samples",
        alts.len()
    );
}

#[test]
fn all_gcs_links_silent_for_com_dl_loss_t_lands_as_nav_dll_act_says() {
    let dir = tempfile::tempdir().unwrap();
    let params = params_file(dir.path(), &[("COM_DL_LOSS_T", 2.0), ("NAV_DLL_ACT", 3.0)]);
    let mut gcs = GroundStation::bind();
    let (_plant, ap) = vehicle(dir.path(), &scenarios::interactive(), &params, &gcs, 1.0);
    ready(&mut gcs, &ap);
    takeoff(&mut gcs, &ap, 2.5);
    gcs.send_heartbeat();
    let last = Instant::now();
    // From now on the ground station only listens.
    let text = gcs
        .wait_for(Duration::from_secs(6), |m| {
            is_text(m, "failsafe: GCS link lost")
        })
        .unwrap_or_else(|| panic!("no GCS-loss failsafe: {:?}", gcs.status_texts()));
    let delay = text.at.saturating_duration_since(last);
    let land = gcs.wait_for(Duration::from_secs(2), |m| {
        mode(m).is_some_and(|m| (m.0, m.1) == (4, 6))
    });
    assert!(land.is_some(), "not in AUTO.LAND");
    let disarmed = gcs.wait_for(Duration::from_secs(30), |m| mode(m).is_some_and(|m| !m.2));
    let log = ap.log_text();
    let landed_after = disarmed
        .as_ref()
        .map(|d| d.at.saturating_duration_since(text.at));
    let MavMessage::STATUSTEXT(t) = &text.message else {
        unreachable!()
    };
    eprintln!(
        "GCS silent: \"{}\" {:.0} ms after the last frame (COM_DL_LOSS_T = 2 s, NAV_DLL_ACT = 3 land); \
         landed and disarmed {:.1} s later",
        status_text(t),
        delay.as_secs_f64() * 1e3,
        landed_after.map_or(f64::NAN, |d| d.as_secs_f64())
    );
    assert!(
        disarmed.is_some(),
        "never disarmed: {:?}\n{log}",
        gcs.status_texts()
    );
    // COM_DL_LOSS_T is measured on the wall clock by the autopilot: 2 s, plus at most a
    // control step and the GCS thread's hop (measured 2.00-2.05 s).
    assert!(
        delay >= Duration::from_millis(1950) && delay <= Duration::from_millis(2300),
        "{delay:?}"
    );
}

/// `sil up`'s vehicle with a mission: climb to `h_m` over 4 s, then roll to `roll_rad` at 6 s.
fn mission_scenario(dir: &Path, h_m: f64, roll_rad: f64) -> PathBuf {
    let base = std::fs::read_to_string(scenarios::interactive()).unwrap();
    let cut = base.find("[reference.phi_rad]").expect("reference section");
    let text = format!(
        "{}[reference.phi_rad]\nterms = [{{ amp = {roll_rad}, smoothstep = {{ start_s = 6.0, duration_s = 1.0 }} }}]\n\
         [reference.theta_rad]\nterms = []\n[reference.psi_rad]\nterms = []\n\
         [reference.h_m]\nterms = [{{ amp = {h_m}, smoothstep = {{ start_s = 0.0, duration_s = 4.0 }} }}]\n",
        &base[..cut]
    );
    let p = dir.join("mission.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Arms, flies AUTO.MISSION, and waits for the envelope failsafe's text.
fn envelope(dir: &Path, scenario: &Path, params: &Path) -> (GroundStation, Proc, Proc, String) {
    let mut gcs = GroundStation::bind();
    let (plant, ap) = vehicle(dir, scenario, params, &gcs, 2.0);
    ready(&mut gcs, &ap);
    gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    gcs.accept(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 4.0, 0.0, 0.0, 0.0, 0.0],
    );
    let text = wait_alive(&mut gcs, Duration::from_secs(20), |m| {
        is_text(m, "failsafe:")
    });
    let text = text.unwrap_or_else(|| {
        panic!(
            "no envelope failsafe: {:?}\n{}",
            gcs.status_texts(),
            ap.log_text()
        )
    });
    let MavMessage::STATUSTEXT(t) = &text.message else {
        unreachable!()
    };
    let t = status_text(t);
    (gcs, plant, ap, t)
}

#[test]
fn tilt_beyond_fs_tilt_max_is_recovered_by_holding_level() {
    let dir = tempfile::tempdir().unwrap();
    // The mission rolls to 0.8 rad; FS_TILT_MAX 0.65 rad (above MPC_TILTMAX_AIR 0.6).
    let scenario = mission_scenario(dir.path(), 2.0, 0.8);
    let params = params_file(
        dir.path(),
        &[
            ("MPC_TILTMAX_AIR", 0.6),
            ("FS_TILT_MAX", 0.65),
            ("FS_ENV_ACT", 1.0),
        ],
    );
    let (mut gcs, _plant, _ap, text) = envelope(dir.path(), &scenario, &params);
    assert!(
        text.starts_with("failsafe: tilt") && text.ends_with("recovering"),
        "{text}"
    );
    let hold = gcs.wait_for(Duration::from_secs(2), |m| {
        mode(m).is_some_and(|m| m.0 == 2 && m.2)
    });
    assert!(hold.is_some(), "not holding (ALTCTL, armed)");
    // Level again within 2 s of sim time (1 s wall at 2x), and it stays in the air.
    let from = gcs.received.len();
    let end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < end {
        gcs.pump();
        gcs.send_heartbeat();
    }
    let tilts: Vec<f64> = gcs.received[from..]
        .iter()
        .filter_map(|r| match &r.message {
            MavMessage::ATTITUDE(a) => {
                Some(f64::from(a.roll.abs().max(a.pitch.abs())).to_degrees())
            }
            _ => None,
        })
        .collect();
    let alts: Vec<f64> = gcs.received[from..]
        .iter()
        .filter_map(|r| altitude_m(&r.message))
        .collect();
    let last_tilt = tilts.iter().rev().take(20).copied().fold(0.0, f64::max);
    let min_alt = alts.iter().copied().fold(f64::INFINITY, f64::min);
    eprintln!(
        "tilt envelope: \"{text}\"; ALTCTL, tilt {last_tilt:.2} deg at the end, lowest altitude {min_alt:.2} m"
    );
    assert!(last_tilt < 2.0, "still tilted {last_tilt} deg");
    assert!(min_alt > 0.5, "it came down to {min_alt} m");
}

#[test]
fn altitude_beyond_fs_alt_max_lands_when_fs_env_act_says_land() {
    let dir = tempfile::tempdir().unwrap();
    // The mission climbs to 3 m; FS_ALT_MAX 2.5 m (setpoints were clamped below it).
    let scenario = mission_scenario(dir.path(), 3.0, 0.0);
    let params = params_file(
        dir.path(),
        &[
            ("MIS_TAKEOFF_ALT", 2.0),
            ("SHP_ALT_MAX", 2.4),
            ("FS_ALT_MAX", 2.5),
            ("FS_ENV_ACT", 2.0),
        ],
    );
    let (mut gcs, _plant, _ap, text) = envelope(dir.path(), &scenario, &params);
    assert!(
        text.starts_with("failsafe: altitude") && text.ends_with("landing"),
        "{text}"
    );
    let land = gcs.wait_for(Duration::from_secs(2), |m| {
        mode(m).is_some_and(|m| (m.0, m.1) == (4, 6))
    });
    assert!(land.is_some(), "not in AUTO.LAND");
    let disarmed = wait_alive(&mut gcs, Duration::from_secs(30), |m| {
        mode(m).is_some_and(|m| !m.2)
    });
    eprintln!("altitude envelope: \"{text}\"; AUTO.LAND, landed and disarmed");
    assert!(
        disarmed.is_some(),
        "never disarmed: {:?}",
        gcs.status_texts()
    );
}
