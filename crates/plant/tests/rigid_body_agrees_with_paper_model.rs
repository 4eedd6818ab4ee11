//! Near hover and at small angles the 6-DoF rigid body and the paper's model (1)/(7) are the
//! same system: their differences (Euler-angle rates in place of body rates in the kinematics
//! and in the gyroscopic terms) are second order in angles and rates.

use dobc::kinematics::{paper_state, rigid_state};
use dobc::{Model, State, Vec4, Vehicle};
use plant::{FaultEvent, FaultKind, FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};

const DT_S: f64 = 1e-3;
const STEPS: usize = 2000; // 2 s

/// Hover plus small differential inputs, open loop: cosine-shaped roll and pitch torques (so
/// the angles oscillate instead of drifting), a constant small yaw torque and a small
/// collective wiggle. With Table I (I = 1.2416 kg m², l = 0.2 m) this keeps |φ|, |θ| ≤ 0.05 rad.
/// `scale` multiplies every deviation from hover.
fn forces(vehicle: &Vehicle, t: f64, scale: f64) -> Vec4 {
    let fh = vehicle.hover_force_n();
    let pi = std::f64::consts::PI;
    let roll = scale * 0.75 * (pi * t).cos(); // F4 − F2 = 2·roll
    let pitch = -scale * 0.5 * (1.3 * pi * t).cos(); // F3 − F1 = 2·pitch
    let yaw = scale * 0.4; // CCW (2, 4) up, CW (1, 3) down
    let coll = scale * 0.2 * (2.0 * t).sin();
    Vec4::new(
        fh - pitch - yaw + coll,
        fh - roll + yaw + coll,
        fh + pitch - yaw + coll,
        fh + roll + yaw + coll,
    )
}

struct Run {
    max_abs_angle_rad: f64,
    max_err_xi1: Vec4,
    max_err_xi2: Vec4,
}

fn run(vehicle: Vehicle, initial: State, faults: FaultSchedule, scale: f64) -> Run {
    let model = Model::new(vehicle).unwrap();
    let mut paper = PaperPlant::new(model, initial, faults.clone());
    let options = RigidBodyOptions {
        ground_contact: false,
        ..RigidBodyOptions::default()
    };
    let mut rigid = RigidBody::new(
        vehicle,
        rigid_state(&initial, [0.0, 0.0], [0.0, 0.0]),
        faults,
        options,
    );
    let mut out = Run {
        max_abs_angle_rad: 0.0,
        max_err_xi1: Vec4::zeros(),
        max_err_xi2: Vec4::zeros(),
    };
    for k in 0..STEPS {
        let f = forces(&vehicle, k as f64 * DT_S, scale);
        paper.step(DT_S, &f);
        rigid.step(DT_S, &f);
        let p = paper.state();
        let r = paper_state(&rigid.truth().state);
        out.max_abs_angle_rad = out
            .max_abs_angle_rad
            .max(p.xi1[0].abs())
            .max(p.xi1[1].abs());
        out.max_err_xi1 = out
            .max_err_xi1
            .zip_map(&(r.xi1 - p.xi1), |m, e| m.max(e.abs()));
        out.max_err_xi2 = out
            .max_err_xi2
            .zip_map(&(r.xi2 - p.xi2), |m, e| m.max(e.abs()));
    }
    eprintln!(
        "max |angle| {:.4} rad; max |Δξ1| {:.3e} {:.3e} {:.3e} {:.3e}; max |Δξ2| {:.3e} {:.3e} {:.3e} {:.3e}",
        out.max_abs_angle_rad,
        out.max_err_xi1[0],
        out.max_err_xi1[1],
        out.max_err_xi1[2],
        out.max_err_xi1[3],
        out.max_err_xi2[0],
        out.max_err_xi2[1],
        out.max_err_xi2[2],
        out.max_err_xi2[3]
    );
    out
}

fn hover_at_5m() -> State {
    State::new(Vec4::new(0.0, 0.0, 0.0, 5.0), Vec4::zeros())
}

#[test]
fn rigid_body_matches_paper_model_near_hover_with_table_one_vehicle() {
    let r = run(
        Vehicle::paper(),
        hover_at_5m(),
        FaultSchedule::default(),
        1.0,
    );
    // The run must exercise the small-angle regime, not sit at hover.
    assert!(
        r.max_abs_angle_rad > 0.03 && r.max_abs_angle_rad < 0.06,
        "{}",
        r.max_abs_angle_rad
    );
    // Measured (2 s, dt = 1 ms, max |φ|, |θ| = 0.049 rad, ψ̇ up to 0.08 rad/s):
    // |Δφ, Δθ, Δψ| = 5.5e-4, 1.5e-3, 4.8e-4 rad, |Δh| = 3.3e-5 m;
    // |Δφ̇, Δθ̇, Δψ̇| = 8.8e-4, 1.7e-3, 1.8e-3 rad/s, |Δḣ| = 5.1e-5 m/s — the size of
    // angle × rate terms such as φ ψ̇ ≈ 0.05 × 0.08 = 4e-3. Bounds: about 3× the measurement.
    assert_small(
        &r,
        [1.5e-3, 4.5e-3, 1.5e-3, 1.0e-4],
        [2.5e-3, 5.0e-3, 5.0e-3, 1.5e-4],
    );
}

fn assert_small(r: &Run, xi1: [f64; 4], xi2: [f64; 4]) {
    for i in 0..4 {
        assert!(
            r.max_err_xi1[i] <= xi1[i],
            "ξ1[{i}]: {:.3e} > {:.1e}",
            r.max_err_xi1[i],
            xi1[i]
        );
        assert!(
            r.max_err_xi2[i] <= xi2[i],
            "ξ2[{i}]: {:.3e} > {:.1e}",
            r.max_err_xi2[i],
            xi2[i]
        );
    }
}

#[test]
fn rigid_body_matches_paper_model_near_hover_with_asymmetric_inertia_and_a_fault() {
    // Unequal inertias make the gyroscopic terms of eq. (4) non-zero; a ramped fault on motor 2
    // (as in the paper scenario, scaled into the 2 s window) checks that both plants apply the
    // schedule at the same stage times.
    let vehicle = Vehicle {
        inertia_kg_m2: [0.9, 1.2416, 1.8],
        ..Vehicle::paper()
    };
    let faults = FaultSchedule::new(vec![FaultEvent {
        motor: 1,
        start_s: 0.5,
        ramp_s: 0.5,
        end_s: None,
        kind: FaultKind::Offset {
            bias_n: 0.3,
            amp_n: 0.1,
            omega_rad_s: 6.0,
            phase_rad: 0.0,
        },
    }]);
    let r = run(vehicle, hover_at_5m(), faults, 1.0);
    assert!(
        r.max_abs_angle_rad > 0.03 && r.max_abs_angle_rad < 0.1,
        "{}",
        r.max_abs_angle_rad
    );
    // Measured (max |φ|, |θ| = 0.072 rad): |Δξ1| = 3.5e-4, 2.1e-3, 8.3e-4 rad, 4.8e-5 m;
    // |Δξ2| = 5.2e-4, 2.0e-3, 2.8e-3 rad/s, 7.9e-5 m/s. Bounds: about 3× the measurement.
    assert_small(
        &r,
        [1.0e-3, 6.0e-3, 2.5e-3, 1.5e-4],
        [1.5e-3, 6.0e-3, 8.0e-3, 2.5e-4],
    );
}

#[test]
fn rigid_body_and_paper_model_differ_at_second_order_in_the_inputs() {
    // Halving every deviation from hover halves angles and rates; a difference that is second
    // order in them must drop by about 4 (a first-order modelling error would drop by 2).
    let vehicle = Vehicle {
        inertia_kg_m2: [0.9, 1.2416, 1.8],
        ..Vehicle::paper()
    };
    let full = run(vehicle, hover_at_5m(), FaultSchedule::default(), 1.0);
    let half = run(vehicle, hover_at_5m(), FaultSchedule::default(), 0.5);
    for i in 0..3 {
        for (a, b) in [
            (full.max_err_xi1[i], half.max_err_xi1[i]),
            (full.max_err_xi2[i], half.max_err_xi2[i]),
        ] {
            let ratio = a / b;
            eprintln!("axis {i}: ratio {ratio:.3}");
            // Measured ratios 3.95–4.25 (φ, θ, ψ; angles and rates). Bound: between 3.5 and
            // 4.5 — pure second order is 4, higher-order terms and maxima reached at slightly
            // different times move it by a few per cent; first order would give 2.
            assert!((3.5..4.5).contains(&ratio), "axis {i}: error ratio {ratio}");
        }
    }
}
