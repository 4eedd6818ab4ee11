//! `scenarios/lost-rotor.toml`: motor 1 stops in a 5 m position hold; the relaxed-hover
//! controller takes over on the other three rotors, holds the spinning hover and lands on the
//! scenario's command. First that the loss was felt (motor 1's thrust 0, the yaw rate grows,
//! the fault detector isolates motor 1, delay measured), then that it was handled (altitude and
//! drift, the spinning hover held until the land command, touchdown speed and place).

use dobc::Law;
use fcs::detector::{DetectorParams, FaultDetector};
use fcs::params::ParamStore;
use scenario::Scenario;
use sil::ClosedLoop;
use std::path::Path;

const ONSET_S: f64 = 10.0;
/// The scenario's land command (`[recovery] land_at_s`).
const LAND_S: f64 = 22.0;

fn load() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/lost-rotor.toml");
    Scenario::load(&path).expect("scenario loads")
}

#[test]
fn the_detector_isolates_motor_1() {
    // The law alone (no switch), its estimate through the fault detector at default FD_*.
    let mut s = load();
    s.recovery = None;
    let p = DetectorParams::from_params(&ParamStore::new(), s.vehicle.hover_force_n());
    let mut det = FaultDetector::new();
    let mut cl = ClosedLoop::for_scenario(&s, Law::Dobc);
    let mut first = None;
    while cl.time_s() < ONSET_S + 0.5 {
        let r = s.reference.eval(cl.time_s());
        let smp = cl.control(&r);
        det.update(smp.t_s, &smp.df_hat_n, &smp.force_n, &p);
        if first.is_none() && !det.healthy() {
            first = Some((smp.t_s, det.flagged()));
        }
        cl.advance();
    }
    let (t, flagged) = first.expect("a motor is flagged within 0.5 s");
    assert_eq!(flagged, [true, false, false, false], "motor 1 and only it");
    let delay_s = t - ONSET_S;
    // Measured 0.112 s (observer a = 50, FD_LPF_HZ 5, FD_TRIG_S 0.1; 0.118 s at a = 30): the
    // persistence time is most of it; 0.15 s bounds it with margin and stays under the 0.18 s
    // some methods tolerate.
    eprintln!("detector delay {delay_s:.3} s");
    assert!((0.0..0.15).contains(&delay_s), "delay {delay_s} s");
}

#[test]
fn lost_rotor_is_felt_then_survived_spinning() {
    let s = load();
    let mut cl = ClosedLoop::for_scenario(&s, Law::Dobc);
    let (mut alt_dev_m, mut drift_m, mut f1_max_n) = (0.0f64, 0.0f64, 0.0f64);
    let mut final_drift_m = 0.0f64;
    let mut yaw_rate_end = 0.0;
    let mut spin_min_hold = f64::INFINITY;
    let mut touchdown: Option<(f64, f64, f64)> = None;
    let mut last_descent_m_s = 0.0;
    for k in 0..=s.steps {
        let truth = cl.plant().truth();
        let t = cl.time_s();
        let p = truth.state.position_ned_m;
        let r = s.reference.eval(t);
        cl.control(&r);
        if t >= ONSET_S + 0.001 {
            if t < LAND_S {
                alt_dev_m = alt_dev_m.max((-p.z - 5.0).abs());
            }
            drift_m = drift_m.max(p.x.hypot(p.y));
            f1_max_n = f1_max_n.max(truth.force_applied_n[0]);
            if touchdown.is_none() && -p.z <= 1e-3 {
                touchdown = Some((t, last_descent_m_s, p.x.hypot(p.y)));
            }
        }
        last_descent_m_s = truth.state.velocity_ned_m_s.z;
        if (LAND_S - 10.0..LAND_S).contains(&t) {
            spin_min_hold = spin_min_hold.min(-truth.state.rates_frd_rad_s.z);
            final_drift_m = final_drift_m.max(p.x.hypot(p.y));
            yaw_rate_end = truth.state.rates_frd_rad_s.z;
        }
        if k < s.steps {
            cl.advance();
        }
    }
    let st = cl.recovery_status().expect("recovery armed");
    eprintln!(
        "{st:?} alt dev {alt_dev_m:.3} m, drift {drift_m:.3} m, hold drift {final_drift_m:.3} m, spin ≥ {spin_min_hold:.2} rad/s, touchdown {touchdown:?}"
    );
    // Felt: motor 1 gives nothing, and the yaw rate grows (the CW pair spins the body to
    // negative yaw, docs/math.md).
    assert_eq!(f1_max_n, 0.0);
    assert!(yaw_rate_end < -15.0, "yaw rate {yaw_rate_end}");
    // Switched on motor 1; measured 0.085 s after onset (estimate path: observer 20 ms lag,
    // 20 ms persistence).
    assert_eq!(st.lost_motor, Some(0));
    let switch_s = st.switched_s.expect("switched") - ONSET_S;
    assert!((0.0..0.15).contains(&switch_s), "switch {switch_s} s");
    // Handled, against the goals. Measured: largest altitude deviation before the land command
    // 0.41 m (a climb while the spin builds), bound 0.5 m; largest horizontal error 0.93 m (the
    // lost corner drops while the spin builds), bound 1 m. From 12 s to the land command at
    // 22 s the spin stays ≥ 10.2 rad/s on its way to 20.3 (bound 9) and the drift ≤ 0.70 m
    // (the transient's tail; bound 0.8).
    assert!(alt_dev_m <= 0.5, "altitude deviation {alt_dev_m} m");
    assert!(drift_m <= 1.0, "drift {drift_m} m");
    assert!(spin_min_hold > 9.0, "spin {spin_min_hold}");
    assert!(final_drift_m < 0.8, "drift while holding {final_drift_m} m");
    // Landed on command: measured touchdown at 33.29 s, 0.30 m/s, 4 mm from the point below
    // the failure; rotors stopped at 35.55 s (the landed check, ≤ 5 cm and |v_z| < 0.1 m/s for
    // 0.2 s, is met 2.3 s after the first contact). Bounds: the goals (1 m/s, 1 m).
    assert_eq!(st.land_commanded_s, Some(LAND_S));
    let (t_down, speed, place) = touchdown.expect("reached the ground");
    assert!(
        t_down - ONSET_S >= 10.0 + 10.0,
        "touched down at {t_down} s"
    );
    assert!((0.0..=1.0).contains(&speed), "touchdown speed {speed} m/s");
    assert!(
        place <= 1.0,
        "touchdown {place} m from the point below the failure"
    );
    let landed = st.landed_s.expect("rotors stopped");
    assert!(
        (t_down..t_down + 3.0).contains(&landed),
        "landed at {landed} s"
    );
}
