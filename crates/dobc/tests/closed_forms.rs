//! The paper's math checked against closed forms (docs/math.md, "Derived forms").
//!
//! These tests integrate eq. (7) with their own small RK4 (independent of the `plant` crate) so
//! that a bug in the plant cannot hide a bug here, and vice versa.

use dobc::bounds::{backstepping_steady_state, remark2_bound};
use dobc::{
    Dobc, FaultObserver, Gains, Law, Mat4, Model, Reference, State, Vec4, Vehicle, control_law,
    saturate,
};

/// RK4 step of eq. (7) with the applied force held over the step.
fn rk4(model: &Model, s: &State, applied: impl Fn(f64) -> Vec4, t: f64, h: f64) -> State {
    let d = |t: f64, s: &State| model.state_dot(s, &applied(t));
    let add = |s: &State, k: &State, c: f64| State::new(s.xi1 + k.xi1 * c, s.xi2 + k.xi2 * c);
    let k1 = d(t, s);
    let k2 = d(t + h / 2.0, &add(s, &k1, h / 2.0));
    let k3 = d(t + h / 2.0, &add(s, &k2, h / 2.0));
    let k4 = d(t + h, &add(s, &k3, h));
    State::new(
        s.xi1 + (k1.xi1 + 2.0 * k2.xi1 + 2.0 * k3.xi1 + k4.xi1) * (h / 6.0),
        s.xi2 + (k1.xi2 + 2.0 * k2.xi2 + 2.0 * k3.xi2 + k4.xi2) * (h / 6.0),
    )
}

/// Closed loop: Dobc at dt, plant eq. (7) with ΔF(t) added to the limited command.
/// Returns per-sample (t, state, ΔF(t), status).
fn fly(
    law: Law,
    dt: f64,
    t_end: f64,
    initial: State,
    reference: impl Fn(f64) -> Reference,
    fault: impl Fn(f64) -> Vec4,
) -> Vec<(f64, State, Vec4, dobc::StepStatus)> {
    let model = Model::paper();
    let mut ctl = Dobc::new(model, Gains::paper(), law, dt, &initial);
    let mut s = initial;
    let n = (t_end / dt).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * dt;
        let st = ctl.step(&s, &reference(t));
        out.push((t, s, fault(t), st));
        let f = st.force_n;
        s = rk4(&model, &s, |tt| f + fault(tt), t, dt);
    }
    out
}

fn hover_at(h: f64) -> State {
    State::new(Vec4::new(0.0, 0.0, 0.0, h), Vec4::zeros())
}

fn paperish_reference(t: f64) -> Reference {
    let w = 0.5;
    Reference {
        pos: Vec4::new(
            0.1 * (w * t).sin(),
            0.05 * (1.0 - (w * t).cos()),
            0.0,
            5.0 + 0.5 * (w * t).sin(),
        ),
        vel: Vec4::new(
            0.1 * w * (w * t).cos(),
            0.05 * w * (w * t).sin(),
            0.0,
            0.5 * w * (w * t).cos(),
        ),
        acc: Vec4::new(
            -0.1 * w * w * (w * t).sin(),
            0.05 * w * w * (w * t).cos(),
            0.0,
            -0.5 * w * w * (w * t).sin(),
        ),
    }
}

#[test]
fn allocation_matrix_of_plus_frame_is_eq6() {
    let model = Model::paper();
    let k = 7.5e-7 / 3.13e-5;
    #[rustfmt::skip]
    let eq6 = Mat4::new(
        0.0, -1.0, 0.0, 1.0,
        -1.0, 0.0, 1.0, 0.0,
        -k, k, -k, k,
        1.0, 1.0, 1.0, 1.0,
    );
    assert!((model.b() - eq6).amax() < 1e-15, "B = {}", model.b());
    // docs/math.md: B Bᵀ = diag(2, 2, 4k², 4), so B⁻¹ = Bᵀ diag(1/2, 1/2, 1/(4k²), 1/4).
    let bbt = model.b() * model.b().transpose();
    assert!((bbt - Mat4::from_diagonal(&Vec4::new(2.0, 2.0, 4.0 * k * k, 4.0))).amax() < 1e-15);
    let b_inv = model.b().transpose()
        * Mat4::from_diagonal(&Vec4::new(0.5, 0.5, 1.0 / (4.0 * k * k), 0.25));
    assert!((model.b_inv() - b_inv).amax() < 1e-9 * b_inv.amax());
    assert!((k - 0.023962).abs() < 1e-6, "k = d/c = {k}");
}

#[test]
fn x_frame_allocation_is_invertible_and_symmetric() {
    let v = Vehicle {
        rotors: Vehicle::x_rotors(0.25),
        ..Vehicle::paper()
    };
    let model = Model::new(v).unwrap();
    // Equal forces give pure thrust, no torque.
    let w = model.wrench(&Vec4::repeat(2.0));
    assert!(w.xyz().norm() < 1e-12 && (w[3] - 8.0).abs() < 1e-12);
    // Motor 1 (front right) pushes: roll left (negative τx) and pitch up (positive τy).
    let w1 = model.wrench(&Vec4::new(1.0, 0.0, 0.0, 0.0));
    assert!(w1[0] < 0.0 && w1[1] > 0.0 && w1[2] > 0.0);
    assert!((model.b() * model.b_inv() - Mat4::identity()).amax() < 1e-12);
}

#[test]
fn singular_rotor_layout_is_refused() {
    let mut v = Vehicle::paper();
    // All rotors on the x axis: no roll authority.
    for r in &mut v.rotors {
        r.y_m = 0.0;
    }
    assert_eq!(Model::new(v), Err(dobc::VehicleError::SingularAllocation));
    let v = Vehicle {
        force_max_n: 4.0,
        ..Vehicle::paper()
    };
    assert!(matches!(
        Model::new(v),
        Err(dobc::VehicleError::CannotHover { .. })
    ));
}

#[test]
fn dp_dxi1_matches_finite_difference_directional_derivative() {
    let model = Model::paper();
    let a = Gains::paper().a;
    let s = State::new(
        Vec4::new(0.2, -0.15, 0.3, 4.0),
        Vec4::new(0.3, -0.2, 0.1, 1.2),
    );
    let h = 1e-6;
    let plus = State::new(s.xi1 + s.xi2 * h, s.xi2);
    let minus = State::new(s.xi1 - s.xi2 * h, s.xi2);
    let fd =
        (FaultObserver::p(&model, &a, &plus) - FaultObserver::p(&model, &a, &minus)) / (2.0 * h);
    let analytic = FaultObserver::dp_dxi1_xi2(&model, &a, &s);
    assert!(
        (fd - analytic).amax() < 1e-6,
        "fd {fd} vs analytic {analytic}"
    );
}

#[test]
fn observer_is_a_filter_of_the_force_mismatch() {
    // docs/math.md: dΔF̂/dt = A [B⁻¹ G⁻¹ (ξ̇2 − f) − F − ΔF̂]. Check at one state by differentiating
    // ΔF̂ = ẑ + P along the true motion: d/dt ΔF̂ = dẑ/dt + (∂P/∂ξ1) ξ2 + (∂P/∂ξ2) ξ̇2.
    let model = Model::paper();
    let a = Vec4::new(10.0, 20.0, 5.0, 8.0);
    let s = State::new(
        Vec4::new(0.1, 0.05, -0.2, 3.0),
        Vec4::new(0.2, -0.1, 0.05, 0.5),
    );
    let obs = FaultObserver::from_z(Vec4::new(0.3, -1.0, 0.2, 0.7));
    let f_cmd = Vec4::new(4.0, 5.0, 4.5, 5.2);
    let df_true = Vec4::new(-0.5, 0.0, -1.0, 0.0);
    let xi2_dot = model.xi2_dot(&s, &(f_cmd + df_true));
    let dpdxi2_xi2dot =
        a.component_mul(&(model.b_inv() * model.g_inv_diag(&s.xi1).component_mul(&xi2_dot)));
    let d_est = obs.z_dot(&model, &a, &s, &f_cmd)
        + FaultObserver::dp_dxi1_xi2(&model, &a, &s)
        + dpdxi2_xi2dot;
    let est = obs.estimate(&model, &a, &s);
    let mismatch = model.b_inv()
        * model
            .g_inv_diag(&s.xi1)
            .component_mul(&(xi2_dot - model.f(&s.xi2)))
        - f_cmd;
    let expected = a.component_mul(&(mismatch - est));
    assert!((d_est - expected).amax() < 1e-9, "{d_est} vs {expected}");
    // And the mismatch is exactly the true fault: the observer is driven by ΔF − ΔF̂.
    assert!((mismatch - df_true).amax() < 1e-9);
}

#[test]
fn observer_error_decays_as_exp_minus_a_t_under_a_constant_fault() {
    // ė = −A e + dΔF/dt (eq. 18); with a constant fault present from t = 0 and ΔF̂(0) = 0,
    // e(t) = ΔF e^{−a t}. The forward-Euler observer's discrete twin is e_k = ΔF (1 − a dt)^k
    // (observer.rs), up to the O(dt²) quadrature term: measured within 1e-9 N of it, bound 1e-6.
    // Against the continuous closed form the gap is max_k |(1−x)^k − e^{−xk}| ≈ x/(2e) with
    // x = a dt = 0.01, i.e. 1.8e-3 × 1.5 N = 2.8e-3 N: bound 3e-3 N.
    let df = Vec4::new(0.0, -1.5, 0.0, 0.0);
    let dt = 1e-3;
    let log = fly(
        Law::Dobc,
        dt,
        1.0,
        hover_at(5.0),
        |_| Reference::hold(Vec4::new(0.0, 0.0, 0.0, 5.0)),
        |_| df,
    );
    let (mut worst_discrete, mut worst_continuous): (f64, f64) = (0.0, 0.0);
    for (k, (t, _, df_t, st)) in log.iter().enumerate() {
        let e = df_t - st.df_hat;
        worst_discrete = worst_discrete.max((e - df * (1.0 - 10.0 * dt).powi(k as i32)).amax());
        worst_continuous = worst_continuous.max((e - df * (-10.0 * t).exp()).amax());
    }
    assert!(
        worst_discrete < 1e-6,
        "max deviation from e(0)(1 - a dt)^k: {worst_discrete} N"
    );
    assert!(
        worst_continuous < 3e-3,
        "max deviation from e(0) e^(-a t): {worst_continuous} N"
    );
}

#[test]
fn observer_error_obeys_eq18_along_a_tracking_trajectory() {
    // Time-varying fault on two motors, aggressive tracking: check the discrete derivative of
    // e = ΔF − ΔF̂ against −A e + dΔF/dt at every sample. Residual is O(dt) (sample-and-hold of
    // the observer drive); measured max ≈ 0.03 N/s against terms of size ~10 N/s, bound 0.1 N/s.
    let fault = |t: f64| {
        Vec4::new(
            -(1.0 + 0.5 * (2.0 * t).sin()),
            0.0,
            -0.8 * (1.0 - (-t).exp()),
            0.0,
        )
    };
    let fault_rate = |t: f64| Vec4::new(-(1.0 * (2.0 * t).cos()), 0.0, -0.8 * (-t).exp(), 0.0);
    let dt = 1e-3;
    let log = fly(
        Law::Dobc,
        dt,
        10.0,
        hover_at(5.0),
        paperish_reference,
        fault,
    );
    let a = Gains::paper().a;
    let mut worst: f64 = 0.0;
    for w in log.windows(2).skip(100) {
        let (t0, _, df0, st0) = &w[0];
        let (_, _, df1, st1) = &w[1];
        let e0 = df0 - st0.df_hat;
        let e1 = df1 - st1.df_hat;
        let lhs = (e1 - e0) / dt;
        let rhs =
            -a.component_mul(&((e0 + e1) * 0.5)) + (fault_rate(*t0) + fault_rate(t0 + dt)) * 0.5;
        worst = worst.max((lhs - rhs).amax());
    }
    assert!(worst < 0.1, "eq. (18) residual {worst} N/s");
}

#[test]
fn estimation_error_does_not_depend_on_the_controller() {
    // Eq. (18) has no control term: flying DOBC or plain backstepping, under the same fault,
    // gives the same ΔF − ΔF̂ up to discretisation. The trajectories differ by metres
    // (backstepping drifts); measured difference of the errors ≈ 2e-4 N, bound 1e-3 N.
    let fault = |t: f64| {
        Vec4::new(
            -(1.0 + 0.5 * (2.0 * t).sin()) * (t / 2.0).min(1.0),
            -1.2 * (t > 3.0) as u8 as f64 * ((t - 3.0) / 2.0).min(1.0),
            0.0,
            0.0,
        )
    };
    let a = fly(
        Law::Dobc,
        1e-3,
        10.0,
        hover_at(5.0),
        paperish_reference,
        fault,
    );
    let b = fly(
        Law::Backstepping,
        1e-3,
        10.0,
        hover_at(5.0),
        paperish_reference,
        fault,
    );
    let mut worst: f64 = 0.0;
    let mut h_gap: f64 = 0.0;
    for ((_, sa, dfa, sta), (_, sb, dfb, stb)) in a.iter().zip(&b) {
        worst = worst.max(((dfa - sta.df_hat) - (dfb - stb.df_hat)).amax());
        h_gap = h_gap.max((sa.xi1[3] - sb.xi1[3]).abs());
    }
    assert!(
        h_gap > 0.05,
        "the two controllers must fly differently for this test to mean anything (gap {h_gap} m)"
    );
    assert!(worst < 1e-3, "estimation errors differ by {worst} N");
}

#[test]
fn backstepping_settles_at_the_closed_form_offset_and_dobc_at_zero() {
    // docs/math.md: S1_ss = (I + K1 K2)⁻¹ G(ξ1) B ΔF for plain backstepping under a constant fault.
    // The yaw loop has poles −0.1 ± j (time constant 10 s): fly 150 s so it settles to < 1e-6.
    let df = Vec4::new(-0.4, -1.2, 0.0, -0.3);
    let r = Reference::hold(Vec4::new(0.0, 0.0, 0.0, 5.0));
    let bs = fly(Law::Backstepping, 2e-3, 150.0, hover_at(5.0), |_| r, |_| df);
    let (_, s_end, _, st_end) = bs.last().unwrap();
    let model = Model::paper();
    let predicted = backstepping_steady_state(&model, &Gains::paper(), &s_end.xi1, &df);
    // Measured agreement ≈ 1e-9 rad/m; bound 1e-6 relative to an offset of ~0.1.
    assert!(
        predicted.amax() > 0.01,
        "the fault must produce a visible offset: {predicted}"
    );
    assert!(
        (st_end.s1 - predicted).amax() < 1e-6,
        "S1 {} vs closed form {}",
        st_end.s1,
        predicted
    );

    let dobc = fly(Law::Dobc, 2e-3, 150.0, hover_at(5.0), |_| r, |_| df);
    let (_, _, _, st) = dobc.last().unwrap();
    assert!(st.s1.amax() < 1e-6, "DOBC leaves {}", st.s1);
}

#[test]
fn remark2_bound_holds_after_the_transient() {
    // A fault with |dΔF/dt| bounded: ΔF1 = −1 − 0.5 sin(2t) ⇒ ρ_ΔF = 1 N/s; ΔF3 = −0.3 sin(t)
    // ⇒ 0.3 N/s. ρ_ΔF = 1.3, ρ_A = 10: ‖e‖ ≤ 0.13 N once e^{−10 t} has died (t > 1 s).
    let fault = |t: f64| Vec4::new(-1.0 - 0.5 * (2.0 * t).sin(), 0.0, -0.3 * t.sin(), 0.0);
    let log = fly(
        Law::Dobc,
        1e-3,
        20.0,
        hover_at(5.0),
        paperish_reference,
        fault,
    );
    let bound = remark2_bound(1.3, 10.0);
    let worst = log
        .iter()
        .filter(|(t, ..)| *t > 1.0)
        .map(|(_, _, df, st)| (df - st.df_hat).norm())
        .fold(0.0, f64::max);
    assert!(worst <= bound, "max ‖e‖ {worst} > ρΔF/ρA = {bound}");
    // Not vacuous: the error reaches a sizeable part of the bound (the bound is within ~2x).
    assert!(
        worst > 0.3 * bound,
        "max ‖e‖ {worst} is far below the bound {bound}"
    );
}

#[test]
fn without_fault_both_laws_give_identical_control() {
    let log_a = fly(
        Law::Dobc,
        1e-3,
        5.0,
        hover_at(0.0),
        paperish_reference,
        |_| Vec4::zeros(),
    );
    let log_b = fly(
        Law::Backstepping,
        1e-3,
        5.0,
        hover_at(0.0),
        paperish_reference,
        |_| Vec4::zeros(),
    );
    // The model is exact, so ΔF̂ only carries the observer's O(dt²)-per-step quadrature term
    // (observer.rs, `q_k`): measured max |ΔF̂| 1.0e-5 N and max force gap 3.8e-6 N at dt = 1 ms
    // on this trajectory; bounds 5e-5 N and 2e-5 N.
    let (mut df_max, mut f_gap): (f64, f64) = (0.0, 0.0);
    for ((_, _, _, a), (_, _, _, b)) in log_a.iter().zip(&log_b) {
        f_gap = f_gap.max((a.force_n - b.force_n).amax());
        df_max = df_max.max(a.df_hat.amax());
    }
    assert!(
        df_max < 5e-5 && f_gap < 2e-5,
        "max |ΔF̂| {df_max:e} N, max force gap {f_gap:e} N"
    );
}

#[test]
fn control_law_imposes_the_backstepping_error_dynamics() {
    // With F from eq. (25) (no fault, ΔF̂ = 0): Ṡ2 = −S1 − K2 S2 (proof of Prop. 2).
    let model = Model::paper();
    let g = Gains::paper();
    let s = State::new(
        Vec4::new(0.1, -0.05, 0.2, 2.0),
        Vec4::new(0.05, 0.1, -0.02, 0.3),
    );
    let r = paperish_reference(1.3);
    let out = control_law(&model, &g, &s, &r, &Vec4::zeros());
    let xi2_dot = model.xi2_dot(&s, &out.force_n);
    // Ṡ2 = ξ̇2 − ξ̈1d + K1 Ṡ1, Ṡ1 = S2 − K1 S1.
    let s1_dot = out.s2 - g.k1.component_mul(&out.s1);
    let s2_dot = xi2_dot - r.acc + g.k1.component_mul(&s1_dot);
    let expected = -out.s1 - g.k2.component_mul(&out.s2);
    assert!((s2_dot - expected).amax() < 1e-12);
}

#[test]
fn forces_are_limited_and_the_limit_reported() {
    let (f, sat) = saturate(&Vec4::new(-1.0, 3.0, 12.0, 9.81), 9.81);
    assert_eq!(f, Vec4::new(0.0, 3.0, 9.81, 9.81));
    assert_eq!(sat, [true, false, true, false]);
    // A huge altitude error saturates in a step of Dobc, and the observer is fed the limited
    // force, so the estimate stays at zero (no fault) instead of seeing the limit as a fault.
    let model = Model::paper();
    let s = hover_at(0.0);
    let mut ctl = Dobc::new(model, Gains::paper(), Law::Dobc, 1e-3, &s);
    let mut state = s;
    let mut t = 0.0;
    for _ in 0..500 {
        let st = ctl.step(&state, &Reference::hold(Vec4::new(0.0, 0.0, 0.0, 50.0)));
        assert!(st.any_saturated() && st.force_n.max() <= 9.81 && st.force_demand_n.max() > 9.81);
        let f = st.force_n;
        state = rk4(&model, &state, |_| f, t, 1e-3);
        t += 1e-3;
    }
    assert!(
        ctl.last().df_hat.amax() < 1e-6,
        "limit mistaken for a fault: {}",
        ctl.last().df_hat
    );
}

#[test]
fn non_finite_input_is_refused_and_the_last_command_held() {
    let model = Model::paper();
    let s = hover_at(1.0);
    let mut ctl = Dobc::new(model, Gains::paper(), Law::Dobc, 1e-3, &s);
    let good = ctl.step(&s, &Reference::hold(s.xi1));
    let z_before = *ctl.observer().z_hat();
    let bad = State::new(Vec4::new(f64::NAN, 0.0, 0.0, 1.0), Vec4::zeros());
    let st = ctl.step(&bad, &Reference::hold(s.xi1));
    assert!(st.input_rejected);
    assert_eq!(st.force_n, good.force_n);
    assert_eq!(*ctl.observer().z_hat(), z_before);
    let st = ctl.step(
        &s,
        &Reference {
            acc: Vec4::repeat(f64::INFINITY),
            ..Reference::hold(s.xi1)
        },
    );
    assert!(st.input_rejected);
    let st = ctl.step(&s, &Reference::hold(s.xi1));
    assert!(!st.input_rejected && st.force_n.iter().all(|f| f.is_finite()));
}

#[test]
fn changing_observer_gain_keeps_the_estimate_continuous() {
    let model = Model::paper();
    let s0 = hover_at(3.0);
    let mut ctl = Dobc::new(model, Gains::paper(), Law::Dobc, 1e-3, &s0);
    // Fly 0.3 s with a fault so that the observer holds a non-zero estimate.
    let df = Vec4::new(-0.5, 0.0, -0.2, 0.0);
    let mut s = s0;
    for k in 0..300 {
        let f = ctl.step(&s, &paperish_reference(k as f64 * 1e-3)).force_n;
        s = rk4(&model, &s, |_| f + df, k as f64 * 1e-3, 1e-3);
    }
    let before = ctl.observer().estimate(&model, &Gains::paper().a, &s);
    assert!(before.amax() > 0.1, "estimate should be non-zero: {before}");
    let new = Gains {
        a: Vec4::new(30.0, 5.0, 10.0, 50.0),
        ..Gains::paper()
    };
    assert!(ctl.set_gains(new, &s));
    let after = ctl.observer().estimate(&model, &new.a, &s);
    assert!((before - after).amax() < 1e-12, "{before} -> {after}");
    assert!(!ctl.set_gains(
        Gains {
            a: Vec4::new(0.0, 1.0, 1.0, 1.0),
            ..Gains::paper()
        },
        &s
    ));
    assert!(!ctl.set_gains(
        Gains {
            k1: Vec4::repeat(f64::NAN),
            ..Gains::paper()
        },
        &s
    ));
    assert_eq!(ctl.gains(), &new);
}

#[test]
fn gains_up_to_the_bound_converge_and_beyond_are_refused() {
    // a dt = 0.5 (dobc::MAX_GAIN_DT): the estimate error halves every step.
    let df = Vec4::new(0.0, -1.0, 0.0, 0.0);
    let model = Model::paper();
    let g = Gains {
        a: Vec4::repeat(500.0),
        ..Gains::paper()
    };
    assert!(g.is_valid_for(1e-3));
    let s0 = hover_at(5.0);
    let mut ctl = Dobc::new(model, g, Law::Dobc, 1e-3, &s0);
    let mut s = s0;
    for k in 0..3000 {
        let st = ctl.step(&s, &Reference::hold(s0.xi1));
        let f = st.force_n;
        s = rk4(&model, &s, |_| f + df, k as f64 * 1e-3, 1e-3);
    }
    assert!(
        (ctl.last().df_hat - df).amax() < 1e-3,
        "{}",
        ctl.last().df_hat
    );
    assert!((s.xi1 - s0.xi1).amax() < 1e-3);
    // Beyond 0.5 on any gain, observer or law: refused, old gains kept.
    for too_fast in [
        Gains {
            a: Vec4::new(500.0, 500.0, 500.0, 501.0),
            ..Gains::paper()
        },
        Gains {
            k1: Vec4::new(2.0, 501.0, 0.1, 2.0),
            ..Gains::paper()
        },
        Gains {
            k2: Vec4::new(2.0, 2.0, 0.1, 501.0),
            ..Gains::paper()
        },
    ] {
        assert!(!too_fast.is_valid_for(1e-3), "{too_fast:?}");
        assert!(!ctl.set_gains(too_fast, &s));
        assert_eq!(ctl.gains(), &g);
    }
    assert!(!ctl.set_dt(2e-3), "doubling dt would make a dt = 1");
}

#[test]
fn dobc_step_equals_the_public_pieces_composed() {
    // Dobc::step shares G⁻¹, f and P between observer and law for speed; it must compute
    // exactly what estimate → control_law → allocate → advance compute (to rounding: 1e-12).
    let model = Model::paper();
    let g = Gains::paper();
    let s0 = State::new(
        Vec4::new(0.1, -0.05, 0.2, 2.0),
        Vec4::new(0.05, 0.1, -0.02, 0.3),
    );
    let mut ctl = Dobc::new(model, g, Law::Dobc, 1e-3, &s0);
    let mut obs = FaultObserver::new(&model, &g.a, &s0);
    let mut s = s0;
    for k in 0..200 {
        let r = paperish_reference(k as f64 * 1e-3);
        let st = ctl.step(&s, &r);
        let df_hat = obs.estimate(&model, &g.a, &s);
        let out = control_law(&model, &g, &s, &r, &df_hat);
        let f = model.allocate(&out.force_n).force_n;
        obs.advance(&model, &g.a, 1e-3, &s, &f);
        assert!((st.df_hat - df_hat).amax() < 1e-12 && (st.force_n - f).amax() < 1e-12);
        s = rk4(
            &model,
            &s,
            |_| f + Vec4::new(-0.3, 0.0, 0.0, 0.0),
            k as f64 * 1e-3,
            1e-3,
        );
    }
}
