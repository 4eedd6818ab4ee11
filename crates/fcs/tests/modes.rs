//! The flight-mode state machine: encodings, each transition and each refusal, on a
//! closed loop (rigid body with ground contact, or the paper plant) where it matters.

mod common;

use common::{DT, Sim, paper_reference};
use dobc::{Reference, State, Vec4, Vehicle};
use fcs::modes::{
    Command, Failsafe, FlightControl, FlightMode, Inputs, LandedState, Refusal, Setpoint,
};
use fcs::params::{Param, ParamStore};
use fcs::shaper::SetpointError;
use plant::FaultSchedule;

#[test]
fn custom_modes_use_px4_encoding_and_round_trip() {
    let expected = [
        (FlightMode::AltCtl, 0x0002_0000u32),
        (FlightMode::PosCtl, 0x0003_0000),
        (FlightMode::Offboard, 0x0006_0000),
        (FlightMode::Takeoff, 0x0204_0000),
        (FlightMode::Loiter, 0x0304_0000),
        (FlightMode::Mission, 0x0404_0000),
        (FlightMode::Rtl, 0x0504_0000),
        (FlightMode::Land, 0x0604_0000),
    ];
    for (mode, cm) in expected {
        assert_eq!(mode.custom_mode(), cm, "{mode}");
        assert_eq!(FlightMode::from_custom_mode(cm), Some(mode));
    }
    assert_eq!(
        FlightMode::from_custom_mode(0x0001_0000),
        None,
        "MANUAL is not a mode of ours"
    );
    assert_eq!(
        FlightMode::from_custom_mode(0x0704_0000),
        None,
        "AUTO.RTGS is not a mode of ours"
    );
}

fn level(h: f64) -> State {
    State::new(Vec4::new(0.0, 0.0, 0.0, h), Vec4::zeros())
}

#[test]
fn prearm_checks_refuse_and_say_why() {
    let v = Vehicle::paper();
    let p = ParamStore::new();
    let mut fc = FlightControl::new(&v, &level(0.0));
    let cases: Vec<(State, bool, Refusal, &str)> = vec![
        (
            level(0.0),
            false,
            Refusal::SimLinkLost,
            "prearm: sim link lost",
        ),
        (
            State::new(Vec4::new(f64::NAN, 0.0, 0.0, 0.0), Vec4::zeros()),
            true,
            Refusal::StateNotFinite,
            "prearm: state not finite",
        ),
        (
            State::new(Vec4::zeros(), Vec4::new(0.0, 0.0, 0.0, -1.0)),
            true,
            Refusal::NotLanded {
                climb_rate_m_s: -1.0,
            },
            "prearm: not landed (-1.00 m/s)",
        ),
        (
            State::new(Vec4::new(0.5, 0.0, 0.0, 0.0), Vec4::zeros()),
            true,
            Refusal::TiltTooLarge {
                tilt_rad: 0.5,
                max_rad: f64::from(0.35f32),
            },
            "prearm: tilt 29 deg > 20 deg",
        ),
    ];
    for (state, sim, want, text) in cases {
        let r = fc.command(Command::Arm, 0.0, &state, sim, &p).unwrap_err();
        match (r, want) {
            (Refusal::TiltTooLarge { tilt_rad, .. }, Refusal::TiltTooLarge { .. }) => {
                assert!((tilt_rad - 0.5).abs() < 1e-12)
            }
            _ => assert_eq!(r, want),
        }
        assert_eq!(r.text().as_str(), text);
        assert!(!fc.armed());
    }
    let mut bad = ParamStore::new();
    bad.set("MIS_TAKEOFF_ALT", 60.0).unwrap();
    let r = fc
        .command(Command::Arm, 0.0, &level(0.0), true, &bad)
        .unwrap_err();
    assert_eq!(
        r.text().as_str(),
        "prearm: MIS_TAKEOFF_ALT must be < SHP_ALT_MAX"
    );
    fc.command(
        Command::SetMode(FlightMode::Offboard),
        0.0,
        &level(0.0),
        true,
        &p,
    )
    .unwrap_err();
    assert_eq!(
        fc.mode(),
        FlightMode::AltCtl,
        "offboard entered without a stream"
    );
    assert_eq!(
        fc.command(
            Command::Takeoff {
                alt_above_home_m: Some(3.0)
            },
            0.0,
            &level(0.0),
            true,
            &p
        ),
        Err(Refusal::NotArmed)
    );
    assert_eq!(
        fc.command(Command::Land, 0.0, &level(0.0), true, &p),
        Err(Refusal::NotArmed)
    );
    assert_eq!(
        fc.command(
            Command::Takeoff {
                alt_above_home_m: Some(f64::NAN)
            },
            0.0,
            &level(0.0),
            true,
            &p
        ),
        Err(Refusal::BadArgument("takeoff altitude"))
    );
    assert_eq!(
        fc.command(
            Command::SetMode(FlightMode::Mission),
            0.0,
            &level(0.0),
            true,
            &p
        ),
        Err(Refusal::NoMission)
    );
    fc.command(Command::Arm, 0.0, &level(0.0), true, &p)
        .unwrap();
    assert!(fc.armed());
}

/// Arm on the ground, take off to 2.5 m, hold, land, touch down, disarm: the whole cycle on
/// the rigid body with ground contact.
#[test]
fn takeoff_hold_land_and_disarm_on_touchdown() {
    let mut sim = Sim::rigid_on_ground(FaultSchedule::default());
    let out = sim.run_for(0.5);
    assert!(!out.armed && out.landed == LandedState::OnGround);
    let s = sim.state();
    sim.fc
        .command(Command::Arm, sim.time_s(), &s, true, &sim.params)
        .unwrap();
    sim.run_for(0.2);
    assert!(sim.plant.truth().on_ground, "lifted off without a takeoff");
    sim.fc
        .command(
            Command::Takeoff {
                alt_above_home_m: Some(2.5),
            },
            sim.time_s(),
            &s,
            true,
            &sim.params,
        )
        .unwrap();
    let out = sim.step();
    assert_eq!(
        (out.mode, out.landed),
        (FlightMode::Takeoff, LandedState::Takeoff)
    );
    let mut seen_in_air = false;
    let mut prev_acc = out.reference.acc[3];
    let mut t_done = None;
    for _ in 0..12_000 {
        let out = sim.step();
        let jerk = (out.reference.acc[3] - prev_acc).abs() / DT;
        assert!(
            jerk <= f64::from(4.0f32) * (1.0 + 1e-9),
            "reference jerk {jerk}"
        );
        prev_acc = out.reference.acc[3];
        seen_in_air |= out.landed == LandedState::Takeoff && sim.state().xi1[3] > 0.3;
        if out.mode == FlightMode::AltCtl && t_done.is_none() {
            t_done = Some(sim.time_s());
            assert_eq!(out.landed, LandedState::InAir);
        }
    }
    assert!(seen_in_air && sim.has_notice("takeoff complete"));
    // Climb of 2.5 m at 1 m/s, 2 and 1.5 m/s² ramps: about 3.4 s; the altitude follows the
    // reference within a centimetre (measured 2 mm: the DOBC cancels the model mismatch).
    let h = sim.state().xi1[3];
    assert!((h - 2.5).abs() < 0.01, "holding at {h}");
    sim.fc
        .command(Command::Land, sim.time_s(), &sim.state(), true, &sim.params)
        .unwrap();
    let out = sim.step();
    assert_eq!(
        (out.mode, out.landed),
        (FlightMode::Land, LandedState::Landing)
    );
    let mut min_climb: f64 = 0.0;
    let mut disarmed_at = None;
    for _ in 0..20_000 {
        let out = sim.step();
        min_climb = min_climb.min(sim.state().xi2[3]);
        if !out.armed {
            disarmed_at = Some(sim.time_s());
            break;
        }
    }
    let t = disarmed_at.expect("never disarmed after landing");
    assert!(sim.has_notice("touchdown") && sim.has_notice("landed, disarmed"));
    assert!(
        min_climb >= -f64::from(0.5f32) - 0.02,
        "descended at {min_climb} m/s, faster than MPC_LAND_SPEED"
    );
    let out = sim.step();
    assert_eq!(
        (out.armed, out.landed, out.mode),
        (false, LandedState::OnGround, FlightMode::AltCtl)
    );
    assert!(sim.plant.truth().on_ground);
    assert!(t > 0.0);
}

#[test]
fn disarm_in_air_needs_force() {
    let mut sim = Sim::paper_hover(5.0, FaultSchedule::default());
    sim.run_for(0.1);
    let s = sim.state();
    // Paper plant in the air at 5 m above... home is 5 m (armed there); climb to count as in air.
    sim.fc
        .command(
            Command::Takeoff {
                alt_above_home_m: Some(1.0),
            },
            sim.time_s(),
            &s,
            true,
            &sim.params,
        )
        .unwrap();
    sim.run_for(3.0);
    assert_eq!(sim.fc.landed(), LandedState::InAir);
    let s = sim.state();
    assert_eq!(
        sim.fc.command(
            Command::Disarm { force: false },
            sim.time_s(),
            &s,
            true,
            &sim.params
        ),
        Err(Refusal::InAir)
    );
    assert!(sim.fc.armed());
    sim.fc
        .command(
            Command::Disarm { force: true },
            sim.time_s(),
            &s,
            true,
            &sim.params,
        )
        .unwrap();
    assert!(!sim.fc.armed());
}

#[test]
fn armed_on_the_ground_without_takeoff_disarms_after_com_disarm_prflt() {
    let mut sim = Sim::rigid_on_ground(FaultSchedule::default());
    sim.step();
    sim.fc
        .command(Command::Arm, sim.time_s(), &sim.state(), true, &sim.params)
        .unwrap();
    sim.run_for(9.9);
    assert!(sim.fc.armed());
    sim.run_for(0.2);
    assert!(!sim.fc.armed() && sim.has_notice("disarmed: no takeoff"));
}

fn stream(sim: &mut Sim, sp: Setpoint) {
    let t = sim.time_s();
    let p = sim.params.clone();
    sim.fc.setpoint(&sp, t, &p).unwrap();
}

/// OFFBOARD: refused without a stream, accepted with one, setpoints flown through the
/// shaper, stream stops → hold within COM_OF_LOSS_T (0.3 s) of the last setpoint.
#[test]
fn offboard_follows_setpoints_and_falls_back_to_hold_when_the_stream_stops() {
    let mut sim = Sim::paper_hover(0.0, FaultSchedule::default());
    sim.run_for(0.1);
    let (t, s) = (sim.time_s(), sim.state());
    assert_eq!(
        sim.fc.command(
            Command::SetMode(FlightMode::Offboard),
            t,
            &s,
            true,
            &sim.params
        ),
        Err(Refusal::NoOffboardStream)
    );
    let sp_alt = Setpoint::Altitude {
        alt_m: Some(3.0),
        climb_rate_m_s: None,
        yaw_rad: Some(0.2),
        yaw_rate_rad_s: None,
    };
    let sp_att = Setpoint::Attitude {
        roll_rad: 0.1,
        pitch_rad: -0.05,
        yaw_rad: None,
    };
    stream(&mut sim, sp_alt);
    stream(&mut sim, sp_att);
    sim.fc
        .command(
            Command::SetMode(FlightMode::Offboard),
            sim.time_s(),
            &s,
            true,
            &sim.params,
        )
        .unwrap();
    let mut last_sp = 0.0;
    for k in 0..10_000 {
        if k % 20 == 0 {
            stream(&mut sim, sp_alt);
            stream(&mut sim, sp_att);
            last_sp = sim.time_s();
        }
        let out = sim.step();
        assert_eq!(out.mode, FlightMode::Offboard);
    }
    let r = *sim.fc.reference();
    assert!(
        (r.pos - Vec4::new(0.1, -0.05, 0.2, 3.0)).amax() < 1e-9,
        "{:?}",
        r.pos
    );
    assert!((sim.state().xi1 - r.pos).amax() < 0.01);
    // Stop streaming.
    let mut hold_at = None;
    for _ in 0..1000 {
        let out = sim.step();
        if out.mode == FlightMode::AltCtl {
            hold_at = Some(sim.time_s());
            assert_eq!(out.failsafe, Some(Failsafe::OffboardLoss));
            break;
        }
    }
    let delay = hold_at.expect("no fallback") - last_sp;
    assert!(
        delay <= f64::from(0.3f32) + 2.0 * DT && delay > 0.29,
        "fell back after {delay} s"
    );
    assert!(sim.has_notice("failsafe: offboard lost, holding"));
    sim.run_for(8.0);
    let r = *sim.fc.reference();
    assert_eq!((r.pos[0], r.pos[1]), (0.0, 0.0), "hold is level");
    assert!((r.pos[3] - 3.0).abs() < 1e-9);
}

#[test]
fn offboard_loss_action_land_and_non_finite_setpoints_refused() {
    let mut sim = Sim::paper_hover(0.0, FaultSchedule::default());
    sim.params.set("COM_OBL_ACT", 0.0).unwrap();
    let p = sim.params.clone();
    let t = sim.time_s();
    assert_eq!(
        sim.fc.setpoint(
            &Setpoint::Altitude {
                alt_m: Some(f64::NAN),
                climb_rate_m_s: None,
                yaw_rad: None,
                yaw_rate_rad_s: None,
            },
            t,
            &p
        ),
        Err(SetpointError::NonFinite("altitude"))
    );
    assert_eq!(
        sim.fc.setpoint(
            &Setpoint::Attitude {
                roll_rad: 0.0,
                pitch_rad: f64::INFINITY,
                yaw_rad: None
            },
            t,
            &p
        ),
        Err(SetpointError::NonFinite("pitch"))
    );
    // Refused setpoints do not count as a stream.
    assert_eq!(
        sim.fc.command(
            Command::SetMode(FlightMode::Offboard),
            t,
            &sim.state(),
            true,
            &p
        ),
        Err(Refusal::NoOffboardStream)
    );
    let out = sim
        .fc
        .setpoint(
            &Setpoint::Altitude {
                alt_m: Some(500.0),
                climb_rate_m_s: None,
                yaw_rad: None,
                yaw_rate_rad_s: None,
            },
            t,
            &p,
        )
        .unwrap();
    assert!(!out.applied && out.clamped.altitude);
    sim.fc
        .command(
            Command::SetMode(FlightMode::Offboard),
            t,
            &sim.state(),
            true,
            &p,
        )
        .unwrap();
    assert_eq!(sim.fc.targets()[3], 50.0, "clamped to home + SHP_ALT_MAX");
    let out = sim.run_for(0.5);
    assert_eq!(
        (out.mode, out.failsafe),
        (FlightMode::Land, Some(Failsafe::OffboardLoss))
    );
    assert!(sim.has_notice("setpoint clamped: altitude outside envelope"));
}

#[test]
fn gcs_loss_triggers_the_configured_action_after_com_dl_loss_t() {
    let mut sim = Sim::paper_hover(0.0, FaultSchedule::default());
    sim.take_off(2.0);
    sim.run_for(5.0);
    assert_eq!(
        (sim.fc.mode(), sim.fc.landed()),
        (FlightMode::AltCtl, LandedState::InAir)
    );
    sim.params.set("NAV_DLL_ACT", 3.0).unwrap();
    sim.gcs_silence_s = Some(9.9);
    sim.run_for(0.1);
    assert_eq!(sim.fc.mode(), FlightMode::AltCtl);
    sim.gcs_silence_s = Some(10.1);
    let out = sim.step();
    assert_eq!(
        (out.mode, out.failsafe),
        (FlightMode::Land, Some(Failsafe::GcsLoss))
    );
    assert!(sim.has_notice("failsafe: GCS link lost, landing"));
    sim.gcs_silence_s = Some(0.0);
    sim.step();
    assert!(sim.has_notice("GCS link back"));
}

#[test]
fn tilt_and_altitude_envelopes_trigger_recovery_or_landing() {
    let mut sim = Sim::paper_hover(0.0, FaultSchedule::default());
    sim.take_off(2.0);
    sim.run_for(5.0);
    // A measured tilt beyond FS_TILT_MAX (60°), e.g. a gust: recover (hold level).
    sim.fc
        .command(
            Command::SetMode(FlightMode::Loiter),
            sim.time_s(),
            &sim.state(),
            true,
            &sim.params,
        )
        .unwrap();
    let mut s = sim.state();
    s.xi1[0] = 1.2;
    let out = sim.step_with(s, None);
    assert_eq!(
        (out.mode, out.failsafe),
        (FlightMode::AltCtl, Some(Failsafe::Tilt))
    );
    assert!(
        sim.has_notice("failsafe: tilt 69 deg > 60 deg recovering"),
        "{:?}",
        sim.notices
    );
    // Latched: no repeat while still outside.
    let n = sim.notices.len();
    sim.step_with(s, None);
    assert_eq!(sim.notices.len(), n);
    sim.run_for(1.0);
    // Altitude beyond FS_ALT_MAX with FS_ENV_ACT = 2: land.
    sim.params.set("FS_ENV_ACT", 2.0).unwrap();
    let mut s = sim.state();
    s.xi1[3] = 150.0;
    let out = sim.step_with(s, None);
    assert_eq!(
        (out.mode, out.failsafe),
        (FlightMode::Land, Some(Failsafe::Altitude))
    );
    assert!(
        sim.has_notice("failsafe: altitude 150.0 m > 100.0 m landing"),
        "{:?}",
        sim.notices
    );
}

#[test]
fn sim_link_loss_is_reported_and_blocks_arming() {
    let mut sim = Sim::rigid_on_ground(FaultSchedule::default());
    sim.sim_link_alive = false;
    sim.step();
    assert!(sim.has_notice("sim link lost"));
    assert_eq!(
        sim.fc
            .command(Command::Arm, sim.time_s(), &sim.state(), false, &sim.params),
        Err(Refusal::SimLinkLost)
    );
    sim.sim_link_alive = true;
    sim.step();
    assert!(sim.has_notice("sim link back"));
    sim.fc
        .command(Command::Arm, sim.time_s(), &sim.state(), true, &sim.params)
        .unwrap();
}

#[test]
fn mission_started_armed_passes_the_trajectory_through_exactly() {
    let v = Vehicle::paper();
    let p = ParamStore::new();
    let s0 = level(0.0);
    let mut fc = FlightControl::new_mission_armed(&v, &s0, 0.0);
    for k in 0..3000 {
        let t = k as f64 * DT;
        let traj = paper_reference(fc.mission_time_s(t).unwrap());
        let inputs = Inputs {
            time_s: t,
            state: State::new(traj.pos, traj.vel),
            force_cmd_n: Vec4::repeat(4.9),
            sim_link_alive: true,
            gcs_silence_s: None,
            mission_reference: Some(traj),
            horizontal: None,
        };
        let out = fc.step(&inputs, &p);
        assert!(out.armed && out.mode == FlightMode::Mission);
        assert_eq!(out.reference, traj, "at {t}");
        assert_eq!(k == 0, out.just_armed);
    }
    // The trajectory ends: hold from where it left off, C².
    let last = paper_reference(3.0);
    let inputs = Inputs {
        time_s: 3.0,
        state: State::new(last.pos, last.vel),
        force_cmd_n: Vec4::repeat(4.9),
        sim_link_alive: true,
        gcs_silence_s: None,
        mission_reference: None,
        horizontal: None,
    };
    let out = fc.step(&inputs, &p);
    assert_eq!(out.mode, FlightMode::AltCtl);
    // The hold starts from the last reference the mission gave (t = 2.999 s), derivatives
    // included, so the reference stays C² across the change.
    let prev = paper_reference(3.0 - DT);
    assert!(
        (out.reference.pos - prev.pos).amax() < 1e-12
            && (out.reference.vel - prev.vel).amax() < 1e-12
    );
    assert!((out.reference.acc - prev.acc).amax() < 1e-12);
}

/// Entering AUTO.MISSION in flight blends from the held reference into the trajectory over
/// MIS_BLEND_S, C², then follows it exactly.
#[test]
fn mission_entered_in_flight_blends_in_continuously() {
    let mut sim = Sim::paper_hover(0.0, FaultSchedule::default());
    sim.take_off(2.0);
    let traj: &dyn Fn(f64) -> Reference = &paper_reference;
    for _ in 0..6000 {
        sim.step_with(sim.state(), Some(traj));
    }
    sim.fc
        .command(
            Command::SetMode(FlightMode::Mission),
            sim.time_s(),
            &sim.state(),
            true,
            &sim.params,
        )
        .unwrap();
    let start = sim.time_s();
    let mut prev = *sim.fc.reference();
    for _ in 0..8000 {
        let out = sim.step_with(sim.state(), Some(traj));
        let r = out.reference;
        // Continuity: each component moves by at most what its derivative allows in a step
        // (measured max jerk of the blend of hold → paper reference ≈ 0.3 /s³; bound 5).
        assert!(
            ((r.pos - prev.pos) - prev.vel * DT).amax() < 5e-6,
            "pos jump"
        );
        assert!(
            ((r.vel - prev.vel) - prev.acc * DT).amax() < 5e-5,
            "vel jump"
        );
        assert!((r.acc - prev.acc).amax() < 5.0 * DT, "acc jump");
        prev = r;
    }
    let t_m = sim.time_s() - start;
    let want = paper_reference(t_m - DT);
    assert!(
        (prev.pos - want.pos).amax() < 1e-12,
        "not on the trajectory after the blend"
    );
    let tracking = (sim.state().xi1 - prev.pos).amax();
    assert!(tracking < 0.01, "tracking error {tracking}");
}

#[test]
fn control_state_yaw_is_aligned_with_the_reference() {
    let v = Vehicle::paper();
    let p = ParamStore::new();
    let near_pi = State::new(Vec4::new(0.0, 0.0, 3.1, 0.0), Vec4::zeros());
    let mut fc = FlightControl::new(&v, &near_pi);
    fc.command(Command::Arm, 0.0, &near_pi, true, &p).unwrap();
    let mut s = near_pi;
    s.xi1[2] = -3.1; // wrapped across ±π by the estimator
    let out = fc.step(
        &Inputs {
            time_s: 0.001,
            state: s,
            force_cmd_n: Vec4::zeros(),
            sim_link_alive: true,
            gcs_silence_s: None,
            mission_reference: None,
            horizontal: None,
        },
        &p,
    );
    assert!((out.control_state.xi1[2] - (std::f64::consts::TAU - 3.1)).abs() < 1e-12);
    let _ = Param::ALL;
}
