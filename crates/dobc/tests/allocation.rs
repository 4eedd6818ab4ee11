//! Priority-aware allocation (`dobc::allocation`) against an independent brute-force oracle.
//!
//! The feasible set of the yaw and thrust shifts (y, t) is a convex polygon bounded by the
//! eight lines F_i + y a_i + t c_i ∈ {0, F_max}. The oracle enumerates the points where two of
//! those lines cross, and where one crosses t = 0, and keeps the ones inside all eight limits:
//! the polygon is empty exactly when none is kept, and the smallest |t| (and, on t = 0, the
//! smallest |y|) over it is reached at one of them. It shares no code with the allocator.

use dobc::{Allocation, AllocationStage, Model, Vec4, Vehicle, saturate};
use proptest::prelude::*;

/// Slack for "inside the limits" and for comparing optimal shifts: the allocator's own
/// rounding is ~1e-15 relative; 1e-9 N is far below anything that matters to a rotor.
const TOL: f64 = 1e-9;

fn vehicle(x_frame: bool, force_max_n: f64) -> Vehicle {
    let mut v = Vehicle::paper();
    v.force_max_n = force_max_n;
    if x_frame {
        v.rotors = Vehicle::x_rotors(v.arm_m);
    }
    v
}

/// The yaw and thrust columns of B⁻¹, recomputed here from `B` by solving B x = e_k.
fn directions(model: &Model) -> (Vec4, Vec4) {
    let lu = model.b().lu();
    let yaw = lu.solve(&Vec4::new(0.0, 0.0, 1.0, 0.0)).unwrap();
    let thrust = lu.solve(&Vec4::new(0.0, 0.0, 0.0, 1.0)).unwrap();
    (yaw, thrust)
}

fn fits(f: &Vec4, a: &Vec4, c: &Vec4, y: f64, t: f64, fmax: f64) -> bool {
    (0..4).all(|i| {
        let v = f[i] + y * a[i] + t * c[i];
        v >= -TOL && v <= fmax + TOL
    })
}

/// Candidate vertices of the feasible (y, t) polygon that are feasible, and the feasible
/// points on t = 0 where a limit line crosses it.
fn oracle(f: &Vec4, a: &Vec4, c: &Vec4, fmax: f64) -> (Vec<(f64, f64)>, Vec<f64>) {
    // Line k: a_i y + c_i t = bound − F_i.
    let mut lines = Vec::new();
    for i in 0..4 {
        for bound in [0.0, fmax] {
            lines.push((a[i], c[i], bound - f[i]));
        }
    }
    let mut vertices = Vec::new();
    for p in 0..lines.len() {
        for q in p + 1..lines.len() {
            let (a1, c1, r1) = lines[p];
            let (a2, c2, r2) = lines[q];
            let det = a1 * c2 - a2 * c1;
            if det.abs() < 1e-12 {
                continue;
            }
            let y = (r1 * c2 - r2 * c1) / det;
            let t = (a1 * r2 - a2 * r1) / det;
            if fits(f, a, c, y, t, fmax) {
                vertices.push((y, t));
            }
        }
    }
    let mut on_axis = Vec::new();
    for &(ai, _, r) in &lines {
        if ai != 0.0 {
            let y = r / ai;
            if fits(f, a, c, y, 0.0, fmax) {
                on_axis.push(y);
            }
        }
    }
    if fits(f, a, c, 0.0, 0.0, fmax) {
        on_axis.push(0.0);
    }
    (vertices, on_axis)
}

fn demand_strategy() -> impl Strategy<Value = (bool, f64, Vec4)> {
    // F_max from 1.1 to 3 times the paper's hover force (thrust-to-weight 1.1 to 3); demands
    // from well below 0 to twice F_max, as a law with a large fault estimate can ask.
    (
        any::<bool>(),
        1.1f64..3.0,
        prop::array::uniform4(-1.0f64..2.0),
    )
        .prop_map(|(x, tw, u)| {
            let fmax = tw * 4.905;
            (x, fmax, Vec4::from(u) * fmax)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    /// Never outside the limits, whatever the demand and the frame; the saturated flags are
    /// those of the demand.
    #[test]
    fn never_outside_the_limits((x, fmax, demand) in demand_strategy()) {
        for mode in [Allocation::Prioritized, Allocation::Clip] {
            let model = Model::new(vehicle(x, fmax)).unwrap().with_allocation(mode);
            let out = model.allocate(&demand);
            prop_assert!(out.force_n.iter().all(|f| (0.0..=fmax).contains(f)), "{out:?}");
            prop_assert_eq!(out.saturated, saturate(&demand, fmax).1);
        }
    }

    /// Inside the limits the demand is returned bit for bit (what keeps the paper scenario's
    /// output unchanged).
    #[test]
    fn exact_when_inside(x in any::<bool>(), tw in 1.1f64..3.0, u in prop::array::uniform4(0.0f64..=1.0)) {
        let fmax = tw * 4.905;
        let demand = Vec4::from(u) * fmax;
        let model = Model::new(vehicle(x, fmax)).unwrap();
        let out = model.allocate(&demand);
        prop_assert_eq!(out.force_n, demand);
        prop_assert_eq!(out.stage, AllocationStage::Exact);
        prop_assert_eq!((out.yaw_shift_n_m, out.thrust_shift_n), (0.0, 0.0));
    }

    /// The priorities, checked against the brute-force oracle: roll and pitch are always kept
    /// unless no yaw and thrust can fit them; thrust is changed only when yaw alone cannot
    /// fit, and then by the smallest amount that can; yaw by the smallest amount at that thrust.
    #[test]
    fn yaw_first_then_least_thrust_keeping_roll_and_pitch((x, fmax, demand) in demand_strategy()) {
        let model = Model::new(vehicle(x, fmax)).unwrap();
        let (a, c) = directions(&model);
        let out = model.allocate(&demand);
        let (vertices, on_axis) = oracle(&demand, &a, &c, fmax);
        let w_d = model.b() * demand;
        let w = model.b() * out.force_n;
        let scale = fmax;
        match out.stage {
            AllocationStage::Exact => prop_assert!(demand.iter().all(|f| (0.0..=fmax).contains(f))),
            AllocationStage::YawGivenUp => {
                // Roll, pitch and thrust as demanded; the yaw change is the smallest that fits.
                prop_assert!((w[0] - w_d[0]).abs() < TOL * scale && (w[1] - w_d[1]).abs() < TOL * scale);
                prop_assert!((w[3] - w_d[3]).abs() < TOL * scale);
                prop_assert!((w[2] - w_d[2] - out.yaw_shift_n_m).abs() < TOL * scale);
                let best = on_axis.iter().map(|y| y.abs()).fold(f64::INFINITY, f64::min);
                prop_assert!((out.yaw_shift_n_m.abs() - best).abs() < 1e-7 * scale, "{} vs {best}", out.yaw_shift_n_m);
            }
            AllocationStage::ThrustShifted => {
                prop_assert!((w[0] - w_d[0]).abs() < TOL * scale && (w[1] - w_d[1]).abs() < TOL * scale);
                // Yaw alone could not fit it.
                prop_assert!(on_axis.is_empty(), "a yaw-only solution existed: {on_axis:?}");
                prop_assert!((w[3] - w_d[3] - out.thrust_shift_n).abs() < TOL * scale);
                let best = vertices.iter().map(|v| v.1.abs()).fold(f64::INFINITY, f64::min);
                prop_assert!((out.thrust_shift_n.abs() - best).abs() < 1e-7 * scale, "{} vs {best}", out.thrust_shift_n);
            }
            AllocationStage::Clipped => {
                // Only when roll and pitch cannot be produced at any yaw and thrust.
                prop_assert!(vertices.is_empty() && on_axis.is_empty(), "{vertices:?}");
                prop_assert_eq!(out.force_n, saturate(&demand, fmax).0);
            }
        }
    }
}

/// The case the allocation is for: hover on the paper's "+" frame at thrust-to-weight 1.4
/// with motor 1 (rear) losing 48 % of its command. At the equilibrium the observer reads the
/// loss as ΔF̂1 = −0.48 F_max and the law demands F_d = −ΔF̂ + B⁻¹(0, 0, 0, m g) =
/// (F_H + 0.48 F_max, F_H, F_H, F_H), motor 1 above F_max. Pitch balance needs the front rotor
/// to match what the rear one produces, 0.52 F_max = 3.57 N, so the side rotors carry the rest
/// of the weight, m g / 2 − 3.57 = 6.24 N each (inside F_max = 6.87 N): the yaw torque
/// 2 k (6.24 − 3.57) = 0.128 N m is the price, and yaw alone pays it.
#[test]
fn a_48_percent_loss_at_thrust_to_weight_1_4_is_held_by_giving_up_yaw() {
    let fh = 4.905;
    let fmax = 1.4 * fh;
    let model = Model::new(vehicle(false, fmax)).unwrap();
    let k = model.vehicle().yaw_moment_per_force_m();
    let df_hat = Vec4::new(-0.48 * fmax, 0.0, 0.0, 0.0);
    let demand = Vec4::new(fh + 0.48 * fmax, fh, fh, fh);
    let out = model.allocate(&demand);
    assert_eq!(out.stage, AllocationStage::YawGivenUp);
    assert_eq!(out.thrust_shift_n, 0.0);
    // The closed form above, to rounding.
    assert!((out.force_n[0] - fmax).abs() < 1e-12, "{out:?}");
    assert!((out.force_n[2] - 0.52 * fmax).abs() < 1e-9, "{out:?}");
    assert!(
        (out.force_n[1] - (2.0 * fh - 0.52 * fmax)).abs() < 1e-9,
        "{out:?}"
    );
    assert!((out.force_n[1] - out.force_n[3]).abs() < 1e-12);
    let w = model.b() * (out.force_n + df_hat);
    assert!(
        w[0].abs() < 1e-9 && w[1].abs() < 1e-9,
        "roll/pitch kept: {w}"
    );
    assert!(
        (w[3] - 4.0 * fh).abs() < 1e-9,
        "thrust kept at the weight: {w}"
    );
    assert!((w[2] - 2.0 * k * (out.force_n[1] - 0.52 * fmax)).abs() < 1e-12);
    // Clipping instead leaves the rear rotor short: a pitch moment of 1.33 N per l, and
    // 1.33 N of thrust missing.
    let w_clip = model.b() * (saturate(&demand, fmax).0 + df_hat);
    assert!((w_clip[1] - (fh - 0.52 * fmax)).abs() < 1e-9, "{w_clip}");
    assert!(
        (4.0 * fh - w_clip[3] - (fh - 0.52 * fmax)).abs() < 1e-9,
        "{w_clip}"
    );
}

/// The property tests above are not vacuous: demands drawn as they draw them reach every rule
/// (counted over a fixed grid; each rule takes at least 2 % of the 4⁴ · 2 · 3 demands).
#[test]
fn the_demands_tested_reach_every_rule() {
    let mut counts = [0usize; 4];
    let levels = [-0.2, 0.3, 0.7, 1.2];
    for x in [false, true] {
        for tw in [1.2, 1.6, 2.5] {
            let fmax = tw * 4.905;
            let model = Model::new(vehicle(x, fmax)).unwrap();
            for code in 0..256usize {
                let u: [f64; 4] = std::array::from_fn(|i| levels[(code >> (2 * i)) & 3]);
                let out = model.allocate(&(Vec4::from(u) * fmax));
                counts[out.stage as usize] += 1;
            }
        }
    }
    let total: usize = counts.iter().sum();
    assert!(counts.iter().all(|c| *c * 50 >= total), "{counts:?}");
}
