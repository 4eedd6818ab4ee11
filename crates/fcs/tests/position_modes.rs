//! The position-holding modes, go-to (`DO_REPOSITION`), return home and the position failsafes,
//! flown closed loop: `fcs` with its position loop around `dobc::Dobc` on the 6-DoF rigid body
//! (ground contact, 1 kHz), horizontal state from the plant's truth.

mod common;

use common::{DT, Sim};
use fcs::modes::{Command, Failsafe, FlightMode, Refusal, Setpoint};
use fcs::params::Param;
use fcs::shaper::SetpointError;
use plant::{FaultEvent, FaultKind, FaultSchedule};

fn command(sim: &mut Sim, c: Command) -> Result<(), Refusal> {
    let (t, s) = (sim.time_s(), sim.state());
    let r = sim.fc.command(c, t, &s, true, &sim.params);
    while let Some(n) = sim.fc.pop_notice() {
        sim.notices.push(n);
    }
    r
}

fn goto(pos_ne_m: [f64; 2], alt_m: f64) -> Command {
    Command::Reposition {
        pos_ne_m: Some(pos_ne_m),
        alt_m: Some(alt_m),
        yaw_rad: None,
        speed_m_s: None,
        change_mode: true,
    }
}

/// On the ground with position control, armed, taken off to `alt_m` and settled (ALTCTL).
fn airborne(alt_m: f64, faults: FaultSchedule) -> Sim {
    let mut sim = Sim::rigid_on_ground(faults).with_position();
    sim.run_for(0.1);
    command(&mut sim, Command::Arm).unwrap();
    sim.take_off(alt_m);
    for _ in 0..(20.0 / DT) as usize {
        if sim.step().mode == FlightMode::AltCtl {
            break;
        }
    }
    assert_eq!(
        sim.fc.mode(),
        FlightMode::AltCtl,
        "takeoff did not complete"
    );
    sim.run_for(1.0);
    sim
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn posctl_holds_its_entry_point_through_a_30_percent_motor_loss() {
    // 30 % abrupt loss on motor 1 at t = 12 s (takeoff and the switch to POSCTL are done by
    // then: the takeoff to 3 m takes about 5 s).
    let faults = FaultSchedule::new(vec![FaultEvent {
        motor: 0,
        start_s: 12.0,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Partial { fraction: 0.3 },
    }]);
    let mut sim = airborne(3.0, faults);
    assert!(sim.time_s() < 11.0, "airborne at {:.1} s", sim.time_s());
    command(&mut sim, Command::SetMode(FlightMode::PosCtl)).unwrap();
    let entry = sim.horizontal().pos_ne_m;
    let (mut max_drift, mut min_df, mut max_alt_err) = (0.0f64, 0.0f64, 0.0f64);
    while sim.time_s() < 20.0 {
        let out = sim.step();
        assert_eq!(out.mode, FlightMode::PosCtl);
        assert!(out.horizontal.is_some(), "the position loop flies POSCTL");
        max_drift = max_drift.max(dist(sim.horizontal().pos_ne_m, entry));
        if sim.time_s() > 12.0 {
            min_df = min_df.min(sim.status.df_hat[0]);
            max_alt_err = max_alt_err.max((sim.state().xi1[3] - 3.0).abs());
        }
    }
    // Felt: the observer's estimate on motor 1 reaches the loss (30 % of motor 1's force;
    // measured −2.21 N at its most negative).
    assert!(min_df < -1.2, "ΔF̂1 only reached {min_df:.2} N");
    // Handled: measured drift 2.0 cm (DOBC) from the entry point over the 8 s after the
    // fault, altitude within 1.9 cm; bounds 5 cm and 0.3 m.
    assert!(
        max_drift < 0.05,
        "drifted {max_drift:.3} m from the entry point"
    );
    assert!(max_alt_err < 0.3, "altitude error {max_alt_err:.3} m");
    eprintln!(
        "POSCTL: drift {max_drift:.4} m, ΔF̂1 {min_df:.3} N, altitude error {max_alt_err:.3} m"
    );
}

#[test]
fn reposition_flies_there_then_rtl_climbs_returns_lands_near_home_and_disarms() {
    let mut sim = airborne(3.0, FaultSchedule::default());
    let home = sim.fc.home_ne_m();
    let target = [12.0, -6.0];
    command(&mut sim, goto(target, 4.0)).unwrap();
    assert_eq!(sim.fc.mode(), FlightMode::Loiter);
    sim.run_for(15.0);
    let at = sim.horizontal().pos_ne_m;
    // Measured: 0.1 mm from the point, altitude 4.000 m after 15 s (the 13.4 m leg at 5 m/s
    // takes ≈ 6 s); bound 5 cm.
    assert!(dist(at, target) < 0.05, "at {at:?}, asked {target:?}");
    eprintln!("reposition: {:.5} m from the point", dist(at, target));
    assert!((sim.state().xi1[3] - 4.0).abs() < 0.05);

    sim.params.set("RTL_RETURN_ALT", 6.0).unwrap();
    command(&mut sim, Command::ReturnToLaunch).unwrap();
    assert_eq!(sim.fc.mode(), FlightMode::Rtl);
    let (mut max_h, mut left_at_h) = (0.0f64, None);
    let mut disarmed = false;
    while sim.time_s() < 120.0 {
        let out = sim.step();
        let h = sim.state().xi1[3];
        max_h = max_h.max(h);
        if left_at_h.is_none() && dist(sim.horizontal().pos_ne_m, target) > 0.5 {
            left_at_h = Some(h);
        }
        if out.just_disarmed {
            disarmed = true;
            break;
        }
    }
    assert!(disarmed, "not disarmed after RTL");
    let d = dist(sim.horizontal().pos_ne_m, home);
    // It climbed before it left: home altitude 0 + RTL_RETURN_ALT 6 m.
    assert!(left_at_h.unwrap() > 5.9, "left at {:?} m", left_at_h);
    assert!((max_h - 6.0).abs() < 0.1, "highest {max_h:.2} m");
    // The goal: within 0.5 m of home. Measured: < 0.1 mm on this plant (no wind, no noise).
    assert!(d < 0.5, "landed {d:.3} m from home");
    assert!(sim.has_notice("RTL: returning") && sim.has_notice("RTL: landing"));
    assert_eq!(sim.fc.mode(), FlightMode::AltCtl);
    eprintln!("RTL: landed {d:.4} m from home, highest {max_h:.3} m");
}

#[test]
fn rtl_above_the_return_altitude_keeps_its_altitude() {
    let mut sim = airborne(5.0, FaultSchedule::default());
    sim.params.set("RTL_RETURN_ALT", 2.0).unwrap();
    command(&mut sim, goto([6.0, 0.0], 5.0)).unwrap();
    sim.run_for(8.0);
    command(&mut sim, Command::ReturnToLaunch).unwrap();
    let mut min_h_away = f64::INFINITY;
    while sim.time_s() < 60.0 && sim.fc.armed() {
        sim.step();
        if sim.horizontal().pos_ne_m[0] > 1.0 {
            min_h_away = min_h_away.min(sim.state().xi1[3]);
        }
    }
    assert!(!sim.fc.armed());
    // It flew home at 5 m, not down to 2 m first (measured lowest 4.99 m while away).
    assert!(
        min_h_away > 4.9,
        "lowest {min_h_away:.2} m while away from home"
    );
}

#[test]
fn refused_repositions_name_the_reason_and_change_nothing() {
    // Disarmed on the ground.
    let mut sim = Sim::rigid_on_ground(FaultSchedule::default()).with_position();
    sim.run_for(0.1);
    assert_eq!(
        command(&mut sim, goto([5.0, 0.0], 3.0)),
        Err(Refusal::NotArmed)
    );
    assert_eq!(
        command(&mut sim, Command::ReturnToLaunch),
        Err(Refusal::NotArmed)
    );
    // Armed on the ground.
    command(&mut sim, Command::Arm).unwrap();
    assert_eq!(
        command(&mut sim, goto([5.0, 0.0], 3.0)),
        Err(Refusal::Landed)
    );
    assert_eq!(
        command(&mut sim, Command::ReturnToLaunch),
        Err(Refusal::Landed)
    );
    sim.take_off(3.0);
    while sim.fc.mode() != FlightMode::AltCtl {
        sim.step();
    }
    sim.params.set("GF_MAX_HOR_DIST", 50.0).unwrap();
    let before = sim.fc.mode();
    let cases = [
        (
            Command::Reposition {
                pos_ne_m: Some([f64::NAN, 1.0]),
                alt_m: None,
                yaw_rad: None,
                speed_m_s: None,
                change_mode: true,
            },
            Refusal::BadArgument("position"),
        ),
        (
            goto([40.0, 40.0], 3.0),
            Refusal::OutsideGeofence {
                dist_m: 40f64.hypot(40.0),
                max_m: 50.0,
            },
        ),
        (
            goto([5.0, 0.0], -1.0),
            Refusal::BelowHome {
                below_m: 1.0 + sim.fc.home_h_m(),
            },
        ),
        (
            Command::Reposition {
                pos_ne_m: Some([5.0, 0.0]),
                alt_m: None,
                yaw_rad: None,
                speed_m_s: None,
                change_mode: false,
            },
            Refusal::NotInLoiter,
        ),
    ];
    for (c, want) in cases {
        let got = command(&mut sim, c).unwrap_err();
        match (got, want) {
            (
                Refusal::OutsideGeofence { dist_m, max_m },
                Refusal::OutsideGeofence {
                    dist_m: d,
                    max_m: m,
                },
            ) => assert!((dist_m - d).abs() < 0.1 && max_m == m, "{got:?}"),
            (Refusal::BelowHome { below_m }, Refusal::BelowHome { below_m: b }) => {
                assert!((below_m - b).abs() < 1e-6, "{got:?}")
            }
            _ => assert_eq!(got, want),
        }
        assert!(!got.text().as_str().is_empty());
        assert_eq!(sim.fc.mode(), before, "{got}: the mode changed");
    }
    assert_eq!(
        Refusal::OutsideGeofence {
            dist_m: 56.6,
            max_m: 50.0
        }
        .text()
        .as_str(),
        "refused: 57 m from home > GF_MAX_HOR_DIST 50 m"
    );
    // A position setpoint beyond the limit is refused too, and does not feed the stream.
    let t = sim.time_s();
    assert_eq!(
        sim.fc.setpoint(
            &Setpoint::Horizontal {
                pos_ne_m: Some([60.0, 0.0]),
                vel_ne_m_s: None
            },
            t,
            &sim.params
        ),
        Err(SetpointError::OutsideGeofence {
            dist_m: 60.0 - sim.fc.home_ne_m()[0],
            max_m: 50.0
        })
    );
    assert_eq!(
        command(&mut sim, Command::SetMode(FlightMode::Offboard)),
        Err(Refusal::NoOffboardStream)
    );
}

#[test]
fn without_a_position_loop_posctl_and_rtl_are_refused_and_loiter_holds_attitude() {
    let mut sim = Sim::rigid_on_ground(FaultSchedule::default());
    sim.run_for(0.1);
    command(&mut sim, Command::Arm).unwrap();
    sim.take_off(2.0);
    while sim.fc.mode() != FlightMode::AltCtl {
        sim.step();
    }
    assert_eq!(
        command(&mut sim, Command::SetMode(FlightMode::PosCtl)),
        Err(Refusal::NoPosition)
    );
    assert_eq!(
        command(&mut sim, Command::ReturnToLaunch),
        Err(Refusal::NoPosition)
    );
    command(&mut sim, Command::SetMode(FlightMode::Loiter)).unwrap();
    let out = sim.run_for(0.5);
    assert_eq!(out.mode, FlightMode::Loiter);
    assert!(out.horizontal.is_none());
    // GCS loss with the default NAV_DLL_ACT (return) cannot return: it holds instead.
    sim.gcs_silence_s = Some(1e3);
    let out = sim.run_for(0.1);
    assert_eq!(out.failsafe, Some(Failsafe::GcsLoss));
    assert_eq!(out.mode, FlightMode::AltCtl);
    assert!(sim.has_notice("failsafe: GCS link lost, holding"));
}

#[test]
fn gcs_link_loss_returns_home_by_default() {
    let mut sim = airborne(3.0, FaultSchedule::default());
    assert_eq!(sim.params.value(Param::NAV_DLL_ACT), 2.0, "default: return");
    command(&mut sim, goto([8.0, 3.0], 3.0)).unwrap();
    sim.run_for(8.0);
    sim.gcs_silence_s = Some(sim.params.f64(Param::COM_DL_LOSS_T) + 0.1);
    let out = sim.run_for(0.1);
    assert_eq!(
        (out.mode, out.failsafe),
        (FlightMode::Rtl, Some(Failsafe::GcsLoss))
    );
    assert!(sim.has_notice("failsafe: GCS link lost, returning"));
    while sim.fc.armed() && sim.time_s() < 100.0 {
        sim.step();
    }
    assert!(!sim.fc.armed(), "landed and disarmed");
    let d = dist(sim.horizontal().pos_ne_m, sim.fc.home_ne_m());
    assert!(d < 0.5, "{d:.3} m from home");
}

#[test]
fn flying_beyond_the_home_distance_limit_returns() {
    let mut sim = airborne(3.0, FaultSchedule::default());
    // A velocity setpoint stream flies north at 3 m/s in OFFBOARD, through a 10 m limit.
    sim.params.set("GF_MAX_HOR_DIST", 10.0).unwrap();
    let north = Setpoint::Horizontal {
        pos_ne_m: None,
        vel_ne_m_s: Some([3.0, 0.0]),
    };
    let t = sim.time_s();
    sim.fc.setpoint(&north, t, &sim.params).unwrap();
    command(&mut sim, Command::SetMode(FlightMode::Offboard)).unwrap();
    let mut fence_at = None;
    while sim.time_s() < t + 20.0 {
        let out = sim.step();
        if out.mode == FlightMode::Offboard {
            let t = sim.time_s();
            sim.fc.setpoint(&north, t, &sim.params).unwrap();
        } else if fence_at.is_none() {
            fence_at = Some(sim.horizontal().pos_ne_m[0]);
            assert_eq!(
                (out.mode, out.failsafe),
                (FlightMode::Rtl, Some(Failsafe::Geofence))
            );
        }
    }
    let x = fence_at.expect("the limit tripped");
    assert!((10.0..10.2).contains(&x), "tripped at {x:.2} m");
    assert!(sim.has_notice("m from home > 10 m returning"));
}

#[test]
fn offboard_velocity_flies_at_the_speed_then_holds_when_the_stream_stops() {
    let mut sim = airborne(3.0, FaultSchedule::default());
    let sp = Setpoint::Horizontal {
        pos_ne_m: None,
        vel_ne_m_s: Some([0.0, 1.5]),
    };
    let t0 = sim.time_s();
    sim.fc.setpoint(&sp, t0, &sim.params).unwrap();
    command(&mut sim, Command::SetMode(FlightMode::Offboard)).unwrap();
    let mut v_e = Vec::new();
    while sim.time_s() < t0 + 8.0 {
        let t = sim.time_s();
        sim.fc.setpoint(&sp, t, &sim.params).unwrap();
        sim.step();
        if sim.time_s() > t0 + 4.0 {
            v_e.push(sim.horizontal().vel_ne_m_s[1]);
        }
    }
    let mean = v_e.iter().sum::<f64>() / v_e.len() as f64;
    // Measured: 1.500 m/s east, within 1 mm/s after 4 s.
    assert!((mean - 1.5).abs() < 0.02, "mean east speed {mean:.3} m/s");
    // Stream stops: OFFBOARD loss → hold position (AUTO.LOITER), where the reference was.
    let out = sim.run_for(1.0);
    assert_eq!(
        (out.mode, out.failsafe),
        (FlightMode::Loiter, Some(Failsafe::OffboardLoss))
    );
    // The reference stops where it was; the vehicle, at 1.5 m/s, brakes and comes back to it
    // (measured: still 4 cm of motion between 5 s and 8 s after the stop, < 1 mm between 10 s
    // and 12 s).
    sim.run_for(9.0);
    let p1 = sim.horizontal().pos_ne_m;
    sim.run_for(2.0);
    let p2 = sim.horizontal();
    assert!(
        dist(p1, p2.pos_ne_m) < 0.005,
        "still moving: {p1:?} → {p2:?}"
    );
    assert!(p2.vel_ne_m_s[1].abs() < 0.005);
}

#[test]
fn offboard_position_setpoint_is_flown_to_and_held() {
    let mut sim = airborne(3.0, FaultSchedule::default());
    let sp = Setpoint::Horizontal {
        pos_ne_m: Some([-4.0, 2.0]),
        vel_ne_m_s: None,
    };
    let t0 = sim.time_s();
    sim.fc.setpoint(&sp, t0, &sim.params).unwrap();
    command(&mut sim, Command::SetMode(FlightMode::Offboard)).unwrap();
    let mut max_tilt = 0.0f64;
    while sim.time_s() < t0 + 12.0 {
        let t = sim.time_s();
        sim.fc.setpoint(&sp, t, &sim.params).unwrap();
        sim.step();
        max_tilt = max_tilt.max(fcs::modes::tilt_rad(&sim.state()));
    }
    let d = dist(sim.horizontal().pos_ne_m, [-4.0, 2.0]);
    // Measured: 1 mm after 12 s; the step is flown at the loop's 2 m/s correction limit,
    // tilt at most 17° (the 35° limit of the loop is not reached).
    assert!(d < 0.02, "{d:.3} m from the setpoint");
    assert!(max_tilt < 35f64.to_radians());
}
