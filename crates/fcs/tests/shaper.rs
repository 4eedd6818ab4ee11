//! Behaviour of the reference shaper: C², limits, convergence without overshoot, exact
//! derivative consistency, yaw wrap, envelope clamping and refusals.

use dobc::Vec4;
use fcs::params::ParamStore;
use fcs::shaper::{Axis, AxisLimits, SetpointError, Shaper, ShaperLimits, wrap_pi};
use proptest::prelude::*;

const DT: f64 = 1e-3;

/// Relative slack on limits for floating-point rounding only.
const ROUND: f64 = 1e-9;

struct Trace {
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    j: Vec<f64>,
}

fn trace(ax: &mut Axis, lim: &AxisLimits, steps: usize) -> Trace {
    let mut t = Trace {
        x: vec![ax.x],
        v: vec![ax.v],
        a: vec![ax.a],
        j: vec![],
    };
    for _ in 0..steps {
        t.j.push(ax.step(DT, lim));
        t.x.push(ax.x);
        t.v.push(ax.v);
        t.a.push(ax.a);
    }
    t
}

fn assert_within_limits(t: &Trace, lim: &AxisLimits) {
    for k in 0..t.x.len() {
        assert!(
            t.v[k] <= lim.vel_pos_max * (1.0 + ROUND) && t.v[k] >= -lim.vel_neg_max * (1.0 + ROUND),
            "v[{k}] = {}",
            t.v[k]
        );
        assert!(
            t.a[k] <= lim.acc_pos_max * (1.0 + ROUND) && t.a[k] >= -lim.acc_neg_max * (1.0 + ROUND),
            "a[{k}] = {}",
            t.a[k]
        );
    }
    for (k, j) in t.j.iter().enumerate() {
        assert!(j.abs() <= lim.jerk_max * (1.0 + ROUND), "jerk[{k}] = {j}");
        // C²: the acceleration moves by at most J dt per sample (it is continuous and
        // piecewise linear in between).
        assert!((t.a[k + 1] - t.a[k]).abs() <= lim.jerk_max * DT * (1.0 + ROUND) + 1e-15);
    }
}

/// Time-optimal rest-to-rest duration of a distance `d` under symmetric V, A, J (7 segments).
fn s_curve_time(d: f64, v: f64, a: f64, j: f64) -> f64 {
    // Assumes the limits are all reached (true for the cases used here).
    let ta = a / j + v / a; // time to reach v from rest
    ta + d / v
}

#[test]
fn step_from_rest_is_time_optimal_without_overshoot_and_settles_exactly() {
    let lim = AxisLimits::symmetric(0.5, 0.5, 2.0);
    for &d in &[1.0, -2.5, 0.8] {
        let mut ax = Axis::at_rest(0.3);
        ax.set_target(0.3 + d);
        let t = trace(&mut ax, &lim, 10_000);
        assert_within_limits(&t, &lim);
        let target = 0.3 + d;
        // No overshoot: never beyond the target by more than J dt³ (the dead-beat finish's
        // allowance, 2e-9 here), and no reversal beyond J dt² (rounding of the last steps).
        for k in 0..t.x.len() {
            assert!(
                (t.x[k] - target) * d.signum() <= 2.0 * DT * DT * DT,
                "overshoot at {k}: {}",
                t.x[k]
            );
            assert!(
                t.v[k] * d.signum() >= -2.0 * DT * DT,
                "reversal at {k}: {}",
                t.v[k]
            );
        }
        let settle =
            t.x.iter()
                .zip(&t.v)
                .zip(&t.a)
                .position(|((x, v), a)| *x == target && *v == 0.0 && *a == 0.0)
                .expect("settles exactly");
        let optimal = s_curve_time(d.abs(), 0.5, 0.5, 2.0);
        // Measured: within 2 samples of the continuous-time optimum (the S-curve's switching
        // instants fall between samples).
        assert!(
            (settle as f64 * DT - optimal).abs() <= 3.0 * DT,
            "settled at {} s, optimum {optimal} s",
            settle as f64 * DT
        );
        // Then it holds with zero jerk.
        assert!(t.j[settle..].iter().all(|j| *j == 0.0));
    }
}

#[test]
fn derivatives_are_consistent_with_finite_differences() {
    let lim = AxisLimits {
        vel_pos_max: 1.0,
        vel_neg_max: 0.7,
        acc_pos_max: 2.0,
        acc_neg_max: 1.5,
        jerk_max: 4.0,
    };
    let mut ax = Axis::at_rest(0.0);
    ax.set_target(3.0);
    let mut t = trace(&mut ax, &lim, 1500);
    ax.set_target(-1.0);
    let t2 = trace(&mut ax, &lim, 8000);
    t.x.extend_from_slice(&t2.x[1..]);
    t.v.extend_from_slice(&t2.v[1..]);
    t.a.extend_from_slice(&t2.a[1..]);
    t.j.extend_from_slice(&t2.j);
    assert_within_limits(&t, &lim);
    for k in 1..t.x.len() - 1 {
        let dv = (t.x[k + 1] - t.x[k - 1]) / (2.0 * DT);
        let da = (t.v[k + 1] - t.v[k - 1]) / (2.0 * DT);
        // Central differences of a piecewise cubic with |jerk| ≤ J are exact up to J dt²/6
        // (plus rounding).
        assert!(
            (dv - t.v[k]).abs() <= lim.jerk_max * DT * DT / 6.0 + 1e-9,
            "vel at {k}: {dv} vs {}",
            t.v[k]
        );
        assert!(
            (da - t.a[k]).abs() <= lim.jerk_max * DT / 2.0 + 1e-9,
            "acc at {k}: {da} vs {}",
            t.a[k]
        );
        // Exact one-step integration: x_{k+1} from (x, v, a, j) of step k.
        let j = t.j[k];
        let x_next = t.x[k] + t.v[k] * DT + t.a[k] * DT * DT / 2.0 + j * DT * DT * DT / 6.0;
        assert!((x_next - t.x[k + 1]).abs() < 1e-12);
    }
    assert_eq!(*t.x.last().unwrap(), -1.0);
}

#[test]
fn asymmetric_climb_and_descent_limits_hold() {
    let p = ParamStore::new();
    let lim = ShaperLimits::from_params(&p, 0.0);
    let h = lim.axes[3];
    assert_eq!((h.vel_pos_max, h.vel_neg_max), (1.0, f64::from(0.7f32)));
    let mut ax = Axis::at_rest(0.0);
    ax.set_target(10.0);
    let up = trace(&mut ax, &h, 15_000);
    assert_within_limits(&up, &h);
    assert!(
        up.v.iter().cloned().fold(0.0, f64::max) > 0.999 * h.vel_pos_max,
        "climb limit not reached"
    );
    ax.set_target(0.0);
    let down = trace(&mut ax, &h, 20_000);
    assert_within_limits(&down, &h);
    assert!(
        down.v.iter().cloned().fold(0.0, f64::min) < -0.999 * h.vel_neg_max,
        "descent limit not reached"
    );
    assert_eq!(ax.x, 0.0);
}

#[test]
fn lowered_limits_are_rejoined_with_bounded_jerk() {
    let fast = AxisLimits::symmetric(2.0, 1.0, 3.0);
    let mut ax = Axis::at_rest(0.0);
    ax.set_target(100.0);
    trace(&mut ax, &fast, 3000);
    assert!((ax.v - 2.0).abs() < 1e-9);
    // A ground station lowers the rate limit in flight.
    let slow = AxisLimits::symmetric(0.5, 1.0, 3.0);
    let t = trace(&mut ax, &slow, 4000);
    for (k, j) in t.j.iter().enumerate() {
        assert!(j.abs() <= 3.0 * (1.0 + ROUND));
        assert!((t.a[k + 1] - t.a[k]).abs() <= 3.0 * DT * (1.0 + ROUND));
        assert!(t.a[k].abs() <= 1.0 * (1.0 + ROUND));
    }
    // Braking at A between two jerk ramps: from 2.0 to 0.5 m/s takes 1/3 + 7/6 + 1/3 s.
    let k_in = t.v.iter().position(|v| *v <= 0.5 * (1.0 + ROUND)).unwrap();
    assert!(
        (k_in as f64 * DT - (1.5 + 1.0 / 3.0)).abs() < 0.01,
        "rejoined after {} s",
        k_in as f64 * DT
    );
    assert!(t.v[k_in..].iter().all(|v| *v <= 0.5 * (1.0 + ROUND)));
}

#[test]
fn yaw_goes_the_short_way_round_and_stays_wrapped() {
    let p = ParamStore::new();
    let lim = ShaperLimits::from_params(&p, 0.0);
    let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 3.0, 0.0));
    s.set_yaw(-3.0).unwrap();
    let mut prev = s.reference();
    let mut unwrapped = 3.0;
    for _ in 0..20_000 {
        let r = s.step(DT, &lim);
        assert!(r.pos[2] > -std::f64::consts::PI && r.pos[2] <= std::f64::consts::PI);
        assert!(
            r.vel[2] >= -lim.axes[2].jerk_max * DT * DT,
            "turned the long way: {}",
            r.vel[2]
        );
        unwrapped += wrap_pi(r.pos[2] - prev.pos[2]);
        prev = r;
    }
    assert!(
        (unwrapped - (3.0 + (std::f64::consts::TAU - 6.0))).abs() < 1e-9,
        "unwrapped yaw {unwrapped}"
    );
    assert!((prev.pos[2] + 3.0).abs() < 1e-12 && prev.vel[2] == 0.0);
}

#[test]
fn setpoints_outside_the_envelope_are_clamped_and_non_finite_ones_refused() {
    let p = ParamStore::new();
    let lim = ShaperLimits::from_params(&p, 1.0);
    let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 0.0, 1.0));
    let c = s.set_attitude(1.2, 0.0, None, &lim).unwrap();
    assert!(c.tilt && !c.altitude);
    assert!((s.targets()[0] - lim.tilt_max_rad).abs() < 1e-12);
    let c = s.set_attitude(0.1, -0.2, Some(1.0), &lim).unwrap();
    assert!(!c.any());
    let c = s.set_altitude(1000.0, &lim).unwrap();
    assert!(c.altitude && s.targets()[3] == lim.alt_max_m && lim.alt_max_m == 51.0);
    assert!(s.set_altitude(-5.0, &lim).unwrap().altitude && s.targets()[3] == 1.0);
    let before = s.targets();
    assert_eq!(
        s.set_attitude(f64::NAN, 0.0, None, &lim),
        Err(SetpointError::NonFinite("roll"))
    );
    assert_eq!(
        s.set_attitude(0.0, 0.0, Some(f64::INFINITY), &lim),
        Err(SetpointError::NonFinite("yaw"))
    );
    assert_eq!(
        s.set_altitude(f64::NEG_INFINITY, &lim),
        Err(SetpointError::NonFinite("altitude"))
    );
    assert_eq!(s.targets(), before, "a refused setpoint changed a target");
}

#[test]
fn combined_tilt_of_a_diagonal_setpoint_stays_in_the_envelope() {
    let p = ParamStore::new();
    let lim = ShaperLimits::from_params(&p, 0.0);
    let mut s = Shaper::at_rest(&Vec4::zeros());
    assert!(s.set_attitude(0.6, 0.6, None, &lim).unwrap().tilt);
    for _ in 0..10_000 {
        let r = s.step(DT, &lim);
        let tilt = (r.pos[0].cos() * r.pos[1].cos()).acos();
        // Both axes move alike, so the combined tilt never exceeds the clamped target's, up to
        // the dead-beat allowance J dt³ on each of the two axes.
        assert!(
            tilt <= lim.tilt_max_rad + 2.0 * lim.axes[0].jerk_max * DT * DT * DT,
            "tilt {tilt}"
        );
    }
}

#[test]
fn hold_stops_a_moving_reference_without_reversing() {
    let p = ParamStore::new();
    let lim = ShaperLimits::from_params(&p, 0.0);
    let mut s = Shaper::at_rest(&Vec4::zeros());
    s.set_attitude(0.3, -0.3, Some(1.0), &lim).unwrap();
    s.set_altitude(20.0, &lim).unwrap();
    for _ in 0..1500 {
        s.step(DT, &lim);
    }
    let moving = s.reference();
    assert!(moving.vel[3] > 0.5 && moving.vel[2] > 0.05);
    s.hold(&lim);
    let mut last = moving;
    for _ in 0..30_000 {
        let r = s.step(DT, &lim);
        let tol = |i: usize| lim.axes[i].jerk_max * DT * DT;
        assert!(
            r.vel[3] >= -tol(3) && r.vel[2] >= -tol(2),
            "altitude or yaw reversed: {:?}",
            r.vel
        );
        last = r;
    }
    assert!(s.is_settled(0.0));
    assert_eq!((last.pos[0], last.pos[1]), (0.0, 0.0));
    assert!(last.pos[3] > moving.pos[3] && last.pos[3] < 20.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Targets that jump around mid-motion, arbitrary limits: every sample inside the limits,
    /// the acceleration continuous, and after the last target the axis settles on it exactly.
    #[test]
    fn random_target_changes_respect_limits_and_converge(
        targets in prop::collection::vec((-5.0f64..5.0, 10usize..1500), 1..6),
        v in 0.1f64..3.0, vn in 0.1f64..3.0, a in 0.1f64..3.0, an in 0.1f64..3.0, j in 0.5f64..20.0,
    ) {
        let lim = AxisLimits { vel_pos_max: v, vel_neg_max: vn, acc_pos_max: a, acc_neg_max: an, jerk_max: j };
        let mut ax = Axis::at_rest(0.0);
        for (target, steps) in &targets {
            ax.set_target(*target);
            let t = trace(&mut ax, &lim, *steps);
            assert_within_limits(&t, &lim);
        }
        let last = targets.last().unwrap().0;
        // Generous horizon: 10 m at 0.1 m/s is 100 s, plus braking from any state.
        let t = trace(&mut ax, &lim, 200_000);
        assert_within_limits(&t, &lim);
        prop_assert_eq!(ax.x, last);
        prop_assert_eq!((ax.v, ax.a), (0.0, 0.0));
    }
}
