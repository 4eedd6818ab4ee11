//! A second fault on a vehicle already flying on three rotors (`scenarios/lost-rotor.toml`'s
//! relaxed-hover recovery after motor 1 stopped at 10 s):
//!
//! - `scenarios/lost-rotor-second-partial.toml`: a partial loss on a second motor at 14 s,
//!   once the spin has built up. First that it was felt (the rotor gives its fraction less than
//!   commanded, the altitude dips more than without it), then that the recovery held and landed.
//! - `scenarios/lost-rotor-opposite-pair.toml`: motor 1 and the rotor opposite it (motor 2 of
//!   the X frame) both stop at 10 s: what the code as it is does (docs/math.md, "A second
//!   fault"), so that the documented limit case cannot go stale silently.

use dobc::Law;
use plant::FaultKind;
use scenario::Scenario;
use sil::ClosedLoop;
use std::path::Path;

/// The first loss (motor 1, `[[fault]]` 1 of both files).
const ONSET_S: f64 = 10.0;
/// The scenarios' land command (`[recovery] land_at_s`).
const LAND_S: f64 = 22.0;

fn load(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    Scenario::load(&path).expect("scenario loads")
}

/// What one flight measured (DOBC law, recovery armed as the file says).
#[derive(Debug)]
struct Flight {
    status: fcs::recovery_switch::RecoveryStatus,
    /// Largest |h − 5 m| in [from, LAND_S) [m].
    alt_dev_m: f64,
    /// Lowest altitude in [from, LAND_S) [m].
    h_min_m: f64,
    /// Largest horizontal distance from the origin in [from, LAND_S) [m].
    drift_m: f64,
    /// Smallest applied / commanded force on `motor` after `from` (commands above 0.5 N).
    applied_share_min: f64,
    /// Yaw rate at the land command [rad/s].
    yaw_rate_at_land: f64,
    /// Time, descent speed and distance from the point below the failure at the first contact.
    touchdown: Option<(f64, f64, f64)>,
}

/// Flies `s` to its end with the DOBC law; the figures are taken from `from` on, and
/// `applied_share_min` on `motor` (0-based).
fn fly(s: &Scenario, from: f64, motor: usize) -> Flight {
    let mut cl = ClosedLoop::for_scenario(s, Law::Dobc);
    let (mut alt_dev_m, mut h_min_m, mut drift_m) = (0.0f64, f64::INFINITY, 0.0f64);
    let mut applied_share_min = f64::INFINITY;
    let mut yaw_rate_at_land = 0.0;
    let mut touchdown = None;
    let mut last_descent_m_s = 0.0;
    for k in 0..=s.steps {
        let truth = cl.plant().truth();
        let t = cl.time_s();
        let p = truth.state.position_ned_m;
        let r = s.reference.eval(t);
        let smp = cl.control(&r);
        if t >= from && t < LAND_S {
            alt_dev_m = alt_dev_m.max((-p.z - 5.0).abs());
            h_min_m = h_min_m.min(-p.z);
            drift_m = drift_m.max(p.x.hypot(p.y));
        }
        if t >= from + 0.001 && smp.force_n[motor] > 0.5 {
            let applied = smp.force_n[motor] + smp.df_true_n[motor];
            applied_share_min = applied_share_min.min(applied / smp.force_n[motor]);
        }
        if (t - LAND_S).abs() < 0.5 * s.dt_s {
            yaw_rate_at_land = truth.state.rates_frd_rad_s.z;
        }
        if t >= ONSET_S + 0.001 && touchdown.is_none() && -p.z <= 1e-3 {
            touchdown = Some((t, last_descent_m_s, p.x.hypot(p.y)));
        }
        last_descent_m_s = truth.state.velocity_ned_m_s.z;
        if k < s.steps {
            cl.advance();
        }
    }
    Flight {
        status: cl.recovery_status().expect("recovery armed"),
        alt_dev_m,
        h_min_m,
        drift_m,
        applied_share_min,
        yaw_rate_at_land,
        touchdown,
    }
}

#[test]
fn second_partial_loss_is_felt_then_survived_and_landed() {
    let s = load("lost-rotor-second-partial");
    let events = s.faults.events();
    assert_eq!(events.len(), 2, "motor 1 total, then a second partial loss");
    let second = events[1];
    let FaultKind::Partial { fraction } = second.kind else {
        panic!("the second fault is a partial loss")
    };
    let onset2 = second.start_s;
    assert!(
        onset2 > ONSET_S + 2.0 && onset2 < LAND_S,
        "after the switch settled, before the land command"
    );
    let f = fly(&s, onset2, second.motor);
    // The same flight without the second fault, for the comparison.
    let mut base = s.clone();
    base.faults = plant::FaultSchedule::new(vec![events[0]]);
    let b = fly(&base, onset2, second.motor);
    eprintln!("second fault {f:?}\nwithout it {b:?}");

    // Felt: the rotor delivers its fraction less than asked (exactly, the plant's model), and
    // the altitude drops far more than on the same flight without it (measured 3.04 m against
    // 0.008 m from 14 s to the land command; the bound asks for 10 times the baseline).
    assert!(
        (f.applied_share_min - (1.0 - fraction)).abs() < 1e-9,
        "applied share {}",
        f.applied_share_min
    );
    assert!((b.applied_share_min - 1.0).abs() < 1e-9);
    assert!(
        f.alt_dev_m > 10.0 * b.alt_dev_m,
        "dip {} m against {} m without the second fault",
        f.alt_dev_m,
        b.alt_dev_m
    );

    // Handled: the switch on motor 1 is the first loss's (the second fault comes after it and
    // does not move it), the spinning hover holds, the landing happens on command.
    let st = f.status;
    assert_eq!(st.lost_motor, Some(0));
    let switch_s = st.switched_s.expect("switched") - ONSET_S;
    assert!((0.0..0.15).contains(&switch_s), "switch {switch_s} s");
    assert_eq!(st.land_commanded_s, Some(LAND_S));
    // Measured (45 % on motor 3 at 14 s, the largest loss flown that still lands: 50 % falls):
    // from 14 s to the land command the vehicle sinks 3.04 m (lowest 1.96 m) and comes back;
    // the horizontal error stays at the first transient's tail, 0.206 m (the second fault
    // adds none); spin at the land command −20.1 rad/s. Bounds: the sink within ~10 %
    // (2.7–3.4 m: on both sides, it is the documented figure), drift ≤ 0.25 m, spin beyond
    // 18 rad/s.
    assert!(
        (2.7..3.4).contains(&f.alt_dev_m),
        "sink {} m (lowest {} m)",
        f.alt_dev_m,
        f.h_min_m
    );
    assert!(f.drift_m <= 0.25, "drift {} m", f.drift_m);
    assert!(f.yaw_rate_at_land < -18.0, "spin {}", f.yaw_rate_at_land);
    // Landed: measured touchdown at 31.59 s, 0.29 m/s, 7 mm from the point below the first
    // failure; bounds the goals (1 m/s, 1 m), airborne at least 20 s after the first loss.
    let (t_down, speed, place) = f.touchdown.expect("reached the ground");
    assert!(t_down - ONSET_S >= 20.0, "touched down at {t_down} s");
    assert!((0.0..=1.0).contains(&speed), "touchdown speed {speed} m/s");
    assert!(place <= 1.0, "touchdown {place} m from the point below");
    let landed = st.landed_s.expect("rotors stopped");
    assert!(
        (t_down..t_down + 3.0).contains(&landed),
        "landed at {landed} s"
    );
}

#[test]
fn opposite_pair_at_once_never_switches_and_hovers_spinning_on_two_rotors() {
    let s = load("lost-rotor-opposite-pair");
    let ev = s.faults.events();
    assert_eq!(
        ev.iter()
            .map(|e| (e.motor, e.start_s, e.kind))
            .collect::<Vec<_>>(),
        [
            (0, ONSET_S, FaultKind::Total),
            (1, ONSET_S, FaultKind::Total)
        ],
        "motors 1 and 2 (opposite in the X frame) stop together"
    );
    // Motor 2 is the rotor the recovery would call opposite motor 1 (farthest hub).
    let roles = dobc::recovery::RotorRoles::new(&s.vehicle, 0).expect("roles");
    assert_eq!(roles.opposite, 1);
    let f = fly(&s, ONSET_S, 1);
    eprintln!("{f:?}");
    // Felt: motor 2 gives nothing, and the body spins up on the CW pair.
    assert_eq!(f.applied_share_min, 0.0);
    // The documented limit, as measured: no flag and no switch (the estimate path wants one
    // motor lost and the others quiet), so no land command either; the law alone holds 5 m
    // within 0.046 m (bound 0.06) spinning at −25.1 rad/s at 22 s (the two-rotor relaxed hover,
    // 25.6 rad/s at ρ = 0; bounds ±1 rad/s), with no drift at all in this noiseless, exactly
    // symmetric run (measured 0.0 m; bound 1 cm), and stays in the air to the end.
    assert_eq!(f.status.detected_s, None);
    assert_eq!(f.status.switched_s, None);
    assert_eq!(f.status.land_commanded_s, None);
    assert!(f.alt_dev_m <= 0.06, "altitude deviation {} m", f.alt_dev_m);
    assert!(
        (-26.1..-24.1).contains(&f.yaw_rate_at_land),
        "spin {}",
        f.yaw_rate_at_land
    );
    assert!(f.drift_m < 0.01, "drift {} m", f.drift_m);
    assert_eq!(f.touchdown, None, "never lands");
}

#[test]
fn opposite_rotor_two_seconds_later_switches_on_motor_1_sinks_and_lands() {
    // The file's pair with motor 2 stopping at 12 s instead: the switch has already picked
    // motor 1, then its designed opposite rotor (ρ = 0.3, 1.29 N) gives nothing.
    let mut s = load("lost-rotor-opposite-pair");
    let mut ev = s.faults.events().to_vec();
    ev[1].start_s = ONSET_S + 2.0;
    s.faults = plant::FaultSchedule::new(ev);
    let f = fly(&s, ONSET_S + 2.0, 1);
    eprintln!("{f:?}");
    assert_eq!(f.applied_share_min, 0.0);
    assert_eq!(f.status.lost_motor, Some(0));
    let switch_s = f.status.switched_s.expect("switched") - ONSET_S;
    // Measured 0.086 s, as with motor 1 alone.
    assert!((0.0..0.15).contains(&switch_s), "switch {switch_s} s");
    // Measured: from 12 s to the land command it sinks 2.63 m (to 2.37 m) and drifts 0.70 m,
    // spinning at −25.0 rad/s; touchdown at 31.40 s, 0.09 m/s, 8 mm from the point below the
    // first failure. Bounds: the sink within ±0.3 m (it is the finding: more than 2 m lost),
    // drift ≤ 0.8 m, touchdown the goals (1 m/s, 1 m).
    assert!(
        (2.3..2.9).contains(&f.alt_dev_m),
        "sink {} m (lowest {} m)",
        f.alt_dev_m,
        f.h_min_m
    );
    assert!(f.drift_m <= 0.8, "drift {} m", f.drift_m);
    assert_eq!(f.status.land_commanded_s, Some(LAND_S));
    let (_, speed, place) = f.touchdown.expect("reached the ground");
    assert!((0.0..=1.0).contains(&speed), "touchdown speed {speed} m/s");
    assert!(place <= 1.0, "touchdown {place} m from the point below");
    assert!(f.status.landed_s.is_some(), "rotors stopped");
}
