//! The outer position loop and the waypoint legs: tilt limit, finiteness, zero tilt at rest,
//! the exact inverse of the thrust direction, derivative consistency, the linearised loop
//! against its closed-form solution, and the legs' C⁴ profile and sequencing.

use fcs::position::{
    HorizontalReference, HorizontalState, Jet, OtherAxes, PositionConfig, PositionLoop,
};
use fcs::waypoints::{Leg, Waypoint, WaypointFollower};
use nalgebra::{Matrix4, UnitQuaternion, Vector3, Vector4};
use proptest::prelude::*;

const DT: f64 = 1e-3;

fn hover_axes() -> OtherAxes {
    OtherAxes::default()
}

fn tilt_of(roll: f64, pitch: f64) -> f64 {
    (roll.cos() * pitch.cos()).clamp(-1.0, 1.0).acos()
}

fn arb_pair(m: f64) -> impl Strategy<Value = [f64; 2]> {
    prop_oneof![
        [-m..m, -m..m],
        [-1e12..1e12f64, -1e12..1e12f64],
        Just([f64::MAX, -f64::MAX]),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// For any finite input, however large, every output is finite and the tilt stays within
    /// the limit (rounding slack only), over several steps so the filter state is not at rest.
    #[test]
    fn tilt_never_exceeds_the_limit_and_output_is_finite(
        pos in arb_pair(100.0), vel in arb_pair(20.0), acc in arb_pair(30.0),
        jerk in arb_pair(100.0), snap in arb_pair(1000.0), p in arb_pair(100.0),
        v in arb_pair(20.0), yaw in -10.0..10.0f64, yaw_rate in -5.0..5.0f64,
        h_acc in -20.0..20.0f64, h_jerk in -50.0..50.0f64, steps in 1usize..40,
        tilt_deg in 5.0..59.0f64,
    ) {
        let config = PositionConfig { tilt_max_rad: tilt_deg.to_radians(), ..PositionConfig::default() };
        let mut pl = PositionLoop::new(config, DT).unwrap();
        let r = HorizontalReference {
            pos_ne_m: pos, vel_ne_m_s: vel, acc_ne_m_s2: acc, jerk_ne_m_s3: jerk, snap_ne_m_s4: snap,
        };
        let s = HorizontalState { pos_ne_m: p, vel_ne_m_s: v };
        let other = OtherAxes {
            yaw_rad: Jet::new(yaw, yaw_rate, 0.3),
            h_acc_m_s2: Jet::new(h_acc, h_jerk, 1.0),
        };
        for _ in 0..steps {
            let out = pl.step(&r, &s, &other);
            prop_assert!(!out.input_rejected);
            for j in [out.roll_rad, out.pitch_rad] {
                prop_assert!(j.v.is_finite() && j.d.is_finite() && j.dd.is_finite(), "{out:?}");
            }
            let tilt = tilt_of(out.roll_rad.v, out.pitch_rad.v);
            prop_assert!(tilt <= config.tilt_max_rad + 1e-12, "tilt {tilt} > {}", config.tilt_max_rad);
            prop_assert!((tilt - out.tilt_rad).abs() < 1e-9);
        }
    }
}

#[test]
fn zero_error_at_hover_gives_exactly_zero_tilt_and_derivatives() {
    let mut pl = PositionLoop::new(PositionConfig::default(), DT).unwrap();
    let r = HorizontalReference::hold([3.0, -4.0]);
    let s = HorizontalState {
        pos_ne_m: [3.0, -4.0],
        vel_ne_m_s: [0.0, 0.0],
    };
    for _ in 0..1000 {
        let out = pl.step(&r, &s, &hover_axes());
        assert_eq!(out.roll_rad, Jet::default());
        assert_eq!(out.pitch_rad.v, 0.0);
        assert_eq!(out.pitch_rad.d, 0.0);
        assert_eq!(out.pitch_rad.dd, 0.0);
        assert_eq!(out.tilt_rad, 0.0);
    }
}

#[test]
fn a_non_finite_input_is_refused_and_the_last_output_held() {
    let mut pl = PositionLoop::new(PositionConfig::default(), DT).unwrap();
    let r = HorizontalReference::hold([1.0, 0.0]);
    let s = HorizontalState::default();
    let good = pl.step(&r, &s, &hover_axes());
    let bad_state = HorizontalState {
        pos_ne_m: [f64::NAN, 0.0],
        vel_ne_m_s: [0.0, 0.0],
    };
    let out = pl.step(&r, &bad_state, &hover_axes());
    assert!(out.input_rejected);
    assert_eq!(out.roll_rad, good.roll_rad);
    assert_eq!(out.pitch_rad, good.pitch_rad);
}

/// The tilt map is the exact inverse of the rigid body's thrust direction: at (φd, θd, ψd) a
/// thrust T with T cos φ cos θ / m = g + ḧd gives NED acceleration −(T/m) R e3 + g e3 whose
/// horizontal part is the one asked for, and whose vertical part is −ḧd.
#[test]
fn the_tilt_map_inverts_the_thrust_direction_exactly() {
    let g = 9.81;
    let config = PositionConfig::default();
    for &(an, ae, yaw, h_acc) in &[
        (1.5, 0.0, 0.0, 0.0),
        (0.0, 1.5, 0.0, 0.0),
        (-2.0, 1.0, 0.7, 0.5),
        (0.3, -3.1, -2.5, -1.0),
        (4.0, 2.0, 3.0, 1.2),
    ] {
        let mut pl = PositionLoop::new(config, DT).unwrap();
        let r = HorizontalReference {
            acc_ne_m_s2: [an, ae],
            ..HorizontalReference::default()
        };
        let other = OtherAxes {
            yaw_rad: Jet::constant(yaw),
            h_acc_m_s2: Jet::constant(h_acc),
        };
        let out = pl.step(&r, &HorizontalState::default(), &other);
        assert!(!out.tilt_limited);
        let (phi, theta) = (out.roll_rad.v, out.pitch_rad.v);
        let rot = UnitQuaternion::from_euler_angles(phi, theta, yaw);
        let thrust_per_mass = (g + h_acc) / (phi.cos() * theta.cos());
        let a = -(rot * Vector3::z()) * thrust_per_mass + Vector3::z() * g;
        assert!((a.x - an).abs() < 1e-12, "north {} vs {an}", a.x);
        assert!((a.y - ae).abs() < 1e-12, "east {} vs {ae}", a.y);
        assert!((-a.z - h_acc).abs() < 1e-12);
    }
    // Signs: a northward push at ψ = 0 pitches the nose down; an eastward one rolls right.
    let mut pl = PositionLoop::new(config, DT).unwrap();
    let north = HorizontalReference {
        acc_ne_m_s2: [1.0, 0.0],
        ..HorizontalReference::default()
    };
    let out = pl.step(&north, &HorizontalState::default(), &hover_axes());
    assert!(out.pitch_rad.v < 0.0 && out.roll_rad.v == 0.0);
}

/// ξ̇1d and ξ̈1d are the derivatives of the ξ1d the loop outputs: central differences of the
/// sampled φd, θd along a moving reference and a vehicle lagging it agree with the reported
/// derivatives. Tolerance: the command filter is stepped with its input held over each period,
/// so its second derivative jumps by ω² Δu per sample; the largest disagreement measured here
/// was 6.3e-6 rad/s and 9.2e-3 rad/s² (bounds 5e-5 and 2e-2).
#[test]
fn reported_derivatives_are_those_of_the_sampled_references() {
    let leg = Leg::new([0.0, 0.0], [12.0, 9.0], 4.0, 2.0);
    let mut pl = PositionLoop::new(PositionConfig::default(), DT).unwrap();
    let n = (leg.duration_s() / DT) as usize + 2000;
    let mut outs = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * DT;
        let r = leg.eval(t);
        // A vehicle 0.3 s behind the reference, with a wobble: smooth, not on the reference.
        let lag = leg.eval(t - 0.3);
        let s = HorizontalState {
            pos_ne_m: [lag.pos_ne_m[0] + 0.05 * (2.0 * t).sin(), lag.pos_ne_m[1]],
            vel_ne_m_s: [lag.vel_ne_m_s[0] + 0.1 * (2.0 * t).cos(), lag.vel_ne_m_s[1]],
        };
        let other = OtherAxes {
            yaw_rad: Jet::new(0.2 * t.sin(), 0.2 * t.cos(), -0.2 * t.sin()),
            h_acc_m_s2: Jet::default(),
        };
        outs.push(pl.step(&r, &s, &other));
    }
    let (mut worst_d, mut worst_dd) = (0.0f64, 0.0f64);
    for k in 1..n - 1 {
        for f in [
            |o: &fcs::position::PositionOutput| o.roll_rad,
            |o: &fcs::position::PositionOutput| o.pitch_rad,
        ] {
            let (m, z, p) = (f(&outs[k - 1]), f(&outs[k]), f(&outs[k + 1]));
            worst_d = worst_d.max(((p.v - m.v) / (2.0 * DT) - z.d).abs());
            worst_dd = worst_dd.max(((p.d - m.d) / (2.0 * DT) - z.dd).abs());
        }
    }
    assert!(worst_d < 5e-5, "first derivative off by {worst_d}");
    assert!(worst_dd < 2e-2, "second derivative off by {worst_dd}");
}

/// The linearised closed loop per axis with a perfect inner loop — the vehicle's acceleration
/// is the filter output — is the 4-state linear system
/// ṗ = v, v̇ = x, ẋ = y, ẏ = ω² (k_v (−k_p p − v) − x) − 2ω y,
/// whose solution is e^{Mt} x0. The sampled loop (ZOH on the acceleration, 1 kHz) follows it
/// from a 1 m offset to within 2 mm (measured 0.78 mm: the one-sample delay of the filter
/// input and the ZOH) and its characteristic polynomial is that of M.
#[test]
fn linearised_loop_follows_its_closed_form_solution() {
    let c = PositionConfig::default();
    let (w, kp, kv) = (c.filter_omega_rad_s, c.k_pos_1_s, c.k_vel_1_s);
    #[rustfmt::skip]
    let m = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
        -w * w * kv * kp, -w * w * kv, -w * w, -2.0 * w,
    );
    // Characteristic polynomial of the companion matrix: s⁴ + 2ω s³ + ω² s² + ω² k_v s + ω² k_v k_p.
    let poly = c.characteristic_polynomial();
    for root in m.complex_eigenvalues().iter() {
        let mut acc = nalgebra::Complex::new(0.0, 0.0);
        for coeff in poly {
            acc = acc * root + coeff;
        }
        assert!(acc.norm() < 1e-9, "root {root} leaves {acc}");
        assert!(root.re < 0.0, "unstable root {root}");
    }
    // The defaults' slowest pair (docs/math.md): −1.289 ± 1.499j.
    let slowest = m
        .complex_eigenvalues()
        .iter()
        .copied()
        .max_by(|a, b| a.re.total_cmp(&b.re))
        .unwrap();
    assert!((slowest.re + 1.2886).abs() < 1e-3 && (slowest.im.abs() - 1.4988).abs() < 1e-3);
    let x0 = Vector4::new(1.0, 0.0, 0.0, 0.0);
    let mut pl = PositionLoop::new(c, DT).unwrap();
    let (mut p, mut v) = (1.0, 0.0);
    let r = HorizontalReference::hold([0.0, 0.0]);
    let mut worst = 0.0f64;
    for k in 0..10_000 {
        let t = k as f64 * DT;
        let exact = (m * t).exp() * x0;
        worst = worst.max((p - exact[0]).abs());
        let out = pl.step(
            &r,
            &HorizontalState {
                pos_ne_m: [p, 0.0],
                vel_ne_m_s: [v, 0.0],
            },
            &hover_axes(),
        );
        assert!(!out.tilt_limited);
        let a = out.accel_ne_m_s2[0];
        p += v * DT + 0.5 * a * DT * DT;
        v += a * DT;
    }
    assert!(
        worst < 2e-3,
        "sampled loop departs from e^(Mt) by {worst} m"
    );
    // Settled: within 1 mm after 10 s.
    assert!(p.abs() < 1e-3, "p(10 s) = {p}");
}

#[test]
fn a_leg_is_c4_within_its_limits_and_ends_at_rest_on_the_target() {
    let (speed, accel) = (5.0, 3.0);
    let leg = Leg::new([0.0, 0.0], [20.0, 0.0], speed, accel);
    assert_eq!(leg.speed_m_s(), speed);
    let n = (leg.duration_s() / DT).ceil() as usize + 10;
    let ramp_s = 35.0 / 16.0 * speed / accel;
    let snap_rate_bound = 840.0 * speed / ramp_s.powi(4);
    let mut prev = leg.eval(0.0);
    let (mut max_v, mut max_a) = (0.0f64, 0.0f64);
    for k in 1..=n {
        let r = leg.eval(k as f64 * DT);
        max_v = max_v.max(r.vel_ne_m_s[0].abs());
        max_a = max_a.max(r.acc_ne_m_s2[0].abs());
        // Continuity of every derivative up to snap: the sample-to-sample change is at most
        // dt times the next derivative's bound (|σ''''| ≤ 840, so |snap'| ≤ 840 V / T⁴ with
        // T = (35/16) V / A: 23.8 m/s⁵ here).
        assert!((r.pos_ne_m[0] - prev.pos_ne_m[0]).abs() <= speed * DT + 1e-12);
        assert!((r.vel_ne_m_s[0] - prev.vel_ne_m_s[0]).abs() <= accel * DT + 1e-12);
        assert!((r.snap_ne_m_s4[0] - prev.snap_ne_m_s4[0]).abs() <= snap_rate_bound * DT);
        assert_eq!(r.pos_ne_m[1], 0.0);
        prev = r;
    }
    assert!(max_v <= speed + 1e-12 && max_v > speed - 1e-9);
    assert!(max_a <= accel + 1e-12 && max_a > accel - 1e-4);
    let end = leg.eval(leg.duration_s());
    assert!((end.pos_ne_m[0] - 20.0).abs() < 1e-12 && end.vel_ne_m_s[0].abs() < 1e-12);
    let after = leg.eval(leg.duration_s() + DT);
    assert_eq!(after.pos_ne_m, [20.0, 0.0]);
    assert_eq!(after.vel_ne_m_s, [0.0, 0.0]);
    // A leg too short for the cruise speed flies at √(16 A L / 35) and still respects A.
    let short = Leg::new([0.0, 0.0], [0.0, 20.0], 5.0, 2.0);
    assert!((short.speed_m_s() - (16.0 * 2.0 * 20.0 / 35.0f64).sqrt()).abs() < 1e-12);
    assert!(short.speed_m_s() < 5.0);
    assert!((short.eval(short.duration_s()).pos_ne_m[1] - 20.0).abs() < 1e-12);
}

#[test]
fn leg_derivatives_match_finite_differences() {
    let leg = Leg::new([1.0, 2.0], [-7.0, 8.0], 3.0, 1.5);
    let h = 1e-5;
    for &t in &[0.3, 1.0, 2.2, 3.5, leg.duration_s() - 0.7] {
        let (m, z, p) = (leg.eval(t - h), leg.eval(t), leg.eval(t + h));
        for i in 0..2 {
            let d = |a: f64, b: f64| (b - a) / (2.0 * h);
            assert!((d(m.pos_ne_m[i], p.pos_ne_m[i]) - z.vel_ne_m_s[i]).abs() < 1e-7);
            assert!((d(m.vel_ne_m_s[i], p.vel_ne_m_s[i]) - z.acc_ne_m_s2[i]).abs() < 1e-7);
            assert!((d(m.acc_ne_m_s2[i], p.acc_ne_m_s2[i]) - z.jerk_ne_m_s3[i]).abs() < 1e-6);
            assert!((d(m.jerk_ne_m_s3[i], p.jerk_ne_m_s3[i]) - z.snap_ne_m_s4[i]).abs() < 1e-5);
        }
    }
}

#[test]
fn follower_waits_for_the_vehicle_then_holds_then_flies_the_next_leg() {
    let wp = |n: f64, e: f64| Waypoint {
        pos_ne_m: [n, e],
        acceptance_radius_m: 0.5,
        hold_s: 1.0,
        speed_m_s: 2.0,
    };
    let mut f = WaypointFollower::new(vec![wp(10.0, 0.0), wp(10.0, 10.0)], [0.0, 0.0], 0.0, 1.0);
    let d0 = f.leg().duration_s();
    // The vehicle stays at the start: the reference arrives and holds, the waypoint is not
    // reached.
    let mut t = 0.0;
    while t < d0 + 5.0 {
        let s = f.step(t, [0.0, 0.0]);
        assert_eq!(s.reached, None);
        assert_eq!(s.target, 0);
        t += 0.01;
    }
    assert_eq!(f.step(t, [0.0, 0.0]).reference.pos_ne_m, [10.0, 0.0]);
    // Now it arrives (0.4 m off): reached at once, held for 1 s, then leg 2 starts there.
    assert!(
        f.step(t, [0.0, 0.0]).on_leg,
        "waiting for the vehicle is still the leg"
    );
    let s = f.step(t, [10.0, 0.4]);
    assert_eq!(s.reached, Some(0));
    assert!(!s.on_leg);
    let t_reached = t;
    while t < t_reached + 0.99 {
        t += 0.01;
        let s = f.step(t, [10.0, 0.4]);
        assert_eq!((s.target, s.reached), (0, None));
    }
    t += 0.02;
    let s = f.step(t, [10.0, 0.4]);
    assert_eq!(s.target, 1);
    assert!(s.on_leg);
    assert!((s.reference.pos_ne_m[0] - 10.0).abs() < 1e-12 && s.reference.pos_ne_m[1] < 1e-3);
    let d1 = f.leg().duration_s();
    let s = f.step(t + d1 + 0.01, [10.0, 10.0]);
    assert_eq!(s.reached, Some(1));
    assert!(!s.complete);
    let s = f.step(t + d1 + 1.02, [10.0, 10.0]);
    assert!(s.complete);
    assert_eq!(s.reference.pos_ne_m, [10.0, 10.0]);
}
