//! `scenarios/paper.toml` is exactly `docs/paper-scenario.md`.

mod common;

use dobc::{Law, Vec4};
use scenario::{EMBEDDED_PAPER_ORIGIN, OutputMapping, PlantKind, Scenario};

/// The quintic smoothstep written out independently of `dobc::kinematics::smoothstep5`.
fn s5(x: f64) -> (f64, f64, f64) {
    if x <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if x >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        (
            10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5),
            30.0 * x.powi(2) - 60.0 * x.powi(3) + 30.0 * x.powi(4),
            60.0 * x - 180.0 * x.powi(2) + 120.0 * x.powi(3),
        )
    }
}

/// The spec's references as closed forms: (value, first, second derivative) per axis.
fn spec_reference(t: f64) -> [(f64, f64, f64); 4] {
    let phi = (
        0.1 * (0.5 * t).sin(),
        0.05 * (0.5 * t).cos(),
        -0.025 * (0.5 * t).sin(),
    );
    let theta = (
        0.05 * (1.0 - (0.5 * t).cos()),
        0.025 * (0.5 * t).sin(),
        0.0125 * (0.5 * t).cos(),
    );
    let psi = (
        0.05 * (1.0 - (0.25 * t).cos()),
        0.0125 * (0.25 * t).sin(),
        0.003125 * (0.25 * t).cos(),
    );
    let (a, da, dda) = s5(t / 5.0);
    let (b, db, ddb) = s5((t - 5.0) / 2.0);
    let (sn, cs) = (0.5 * (t - 5.0)).sin_cos();
    let h = (
        5.0 * a + 0.5 * sn * b,
        da + 0.25 * cs * b + 0.25 * sn * db,
        dda / 5.0 - 0.125 * sn * b + 0.25 * cs * db + 0.125 * sn * ddb,
    );
    [phi, theta, psi, h]
}

/// The spec's faults (N) at time t, for any command large enough that no clamping applies.
fn spec_faults(t: f64) -> Vec4 {
    let f1 = if t >= 8.0 {
        -(1.0 + 0.5 * (2.0 * (t - 8.0)).sin()) * s5(t - 8.0).0
    } else {
        0.0
    };
    let f2 = if t >= 12.0 {
        -0.3 * 4.905 * s5(t - 12.0).0
    } else {
        0.0
    };
    let f3 = if t >= 16.0 {
        -0.4 * 4.905 * s5(t - 16.0).0
    } else {
        0.0
    };
    Vec4::new(f1, f2, f3, 0.0)
}

fn sample_times(s: &Scenario) -> impl Iterator<Item = f64> + '_ {
    // Every 37th logged sample (37 is coprime with the 1000-sample second, so the samples
    // visit every phase of the ramps and sinusoids), plus the last one.
    (0..=s.steps)
        .step_by(37)
        .chain(std::iter::once(s.steps))
        .map(|k| s.time_of_step(k))
}

#[test]
fn vehicle_is_table_one_with_force_max_9_81_on_the_plus_frame() {
    let s = Scenario::paper();
    let v = &s.vehicle;
    assert_eq!(v.mass_kg, 2.0);
    assert_eq!(v.arm_m, 0.2);
    assert_eq!(v.inertia_kg_m2, [1.2416; 3]);
    assert_eq!(v.drag_coeff_n_m_s2, 7.5e-7);
    assert_eq!(v.thrust_coeff_n_s2, 3.13e-5);
    assert_eq!(v.gravity_m_s2, 9.81);
    assert_eq!(v.force_max_n, 9.81);
    assert_eq!(v.rotors, dobc::Vehicle::plus_rotors(0.2));
    assert_eq!(*v, dobc::Vehicle::paper());
    assert_eq!(s.model, dobc::Model::paper());
    assert!((v.hover_force_n() - 4.905).abs() < 1e-15);
    assert_eq!(s.plant, PlantKind::Paper);
    assert_eq!(s.output, OutputMapping::NormalizedForce);
}

#[test]
fn gains_rate_and_horizon_are_the_papers() {
    let s = Scenario::paper();
    assert_eq!(s.gains, dobc::Gains::paper());
    assert_eq!(s.gains.k1, Vec4::new(2.0, 2.0, 0.1, 2.0));
    assert_eq!(s.gains.k2, Vec4::new(2.0, 2.0, 0.1, 2.0));
    assert_eq!(s.gains.a, Vec4::repeat(10.0));
    assert_eq!(s.rate_hz, 1000.0);
    assert_eq!(s.dt_s, 1e-3);
    assert_eq!(s.duration_s, 25.0);
    assert_eq!(s.steps, 25_000);
    assert_eq!(s.time_of_step(s.steps), 25.0);
    assert_eq!(s.initial, dobc::State::default());
    assert_eq!(s.fault_onset_s(), Some(8.0));
    assert_eq!(s.noise, plant::sensors::SensorNoise::default());
    assert_eq!(s.name, "paper");
}

#[test]
fn faults_at_sampled_times_equal_the_closed_forms() {
    let s = Scenario::paper();
    assert_eq!(s.faults.events().len(), 3);
    let cmd = Vec4::repeat(4.905);
    let mut felt = 0;
    for t in sample_times(&s) {
        let got = s.faults.delta_f(t, &cmd);
        let want = spec_faults(t);
        // Same formula evaluated two ways: agreement to rounding (values ≤ 2 N).
        assert!(
            (got - want).amax() < 1e-12,
            "t = {t}: got {got:?}, want {want:?}"
        );
        if got.amax() > 0.0 || got.amin() < 0.0 {
            felt += 1;
        }
    }
    // The faults are present over most of the horizon (from 8 s on): the check is not vacuous.
    assert!(felt > 400, "faults felt at only {felt} samples");
    // Full strength once the ramps are over.
    let late = s.faults.delta_f(20.0, &cmd);
    assert!((late[1] + 1.4715).abs() < 1e-12 && (late[2] + 1.962).abs() < 1e-12 && late[3] == 0.0);
    // Motor 1 fluctuates between 0.5 and 1.5 N once ramped in.
    let m1: Vec<f64> = (9000..25000)
        .map(|k| s.faults.delta_f(k as f64 * 1e-3, &cmd)[0])
        .collect();
    let (lo, hi) = m1
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    assert!(
        (lo + 1.5).abs() < 1e-6 && (hi + 0.5).abs() < 1e-6,
        "motor 1 range {lo} .. {hi}"
    );
}

#[test]
fn references_equal_the_closed_forms_with_exact_derivatives() {
    let s = Scenario::paper();
    for t in sample_times(&s) {
        let r = s.reference.eval(t);
        for (i, (v, d, dd)) in spec_reference(t).into_iter().enumerate() {
            // Values ≤ 5.5 m: agreement to a few ulps of the largest term.
            assert!(
                (r.pos[i] - v).abs() < 1e-12,
                "axis {i} t = {t}: {} vs {v}",
                r.pos[i]
            );
            assert!(
                (r.vel[i] - d).abs() < 1e-12,
                "axis {i} t = {t}: d {} vs {d}",
                r.vel[i]
            );
            assert!(
                (r.acc[i] - dd).abs() < 1e-12,
                "axis {i} t = {t}: dd {} vs {dd}",
                r.acc[i]
            );
        }
    }
    // Landmarks: h climbs to 5 m by 5 s and the sinusoid is fully in by 7 s.
    assert_eq!(s.reference.eval(0.0).pos, Vec4::zeros());
    assert!((s.reference.eval(5.0).pos[3] - 5.0).abs() < 1e-15);
    assert!((s.reference.eval(5.0 + std::f64::consts::PI).pos[3] - 5.5).abs() < 1e-12);
}

#[test]
fn reference_derivatives_match_finite_differences() {
    let s = Scenario::paper();
    let h = 1e-5;
    for k in 0..500 {
        let t = 0.05 * k as f64 + 0.013;
        let (r, rp, rm) = (
            s.reference.eval(t),
            s.reference.eval(t + h),
            s.reference.eval(t - h),
        );
        let d_fd = (rp.pos - rm.pos) / (2.0 * h);
        let dd_fd = (rp.vel - rm.vel) / (2.0 * h);
        // Central differences: truncation h² |f'''| / 6 < 1e-10 · 8 (the h axis has the largest
        // third derivative, about 3.6 m/s³ from s5 over 2 s), round-off ~ 5e-16 · 5 / h = 2.5e-10.
        assert!((d_fd - r.vel).amax() < 1e-8, "t = {t}: {:?}", d_fd - r.vel);
        assert!(
            (dd_fd - r.acc).amax() < 1e-8,
            "t = {t}: {:?}",
            dd_fd - r.acc
        );
    }
}

#[test]
fn embedded_paper_equals_loading_the_file() {
    let embedded = Scenario::paper();
    let loaded =
        Scenario::load(&common::scenarios_dir().join("paper.toml")).expect("paper.toml loads");
    assert_eq!(embedded.origin, EMBEDDED_PAPER_ORIGIN);
    assert!(loaded.origin.ends_with("paper.toml"), "{}", loaded.origin);
    assert_eq!(
        Scenario {
            origin: loaded.origin.clone(),
            ..embedded
        },
        loaded
    );
}

#[test]
fn paper_criteria_judge_both_controllers_on_known_metrics() {
    let s = Scenario::paper();
    assert!(
        s.criteria
            .iter()
            .any(|c| c.controller == Law::Dobc && c.metric == "tracking.post_fault.h_m.rms")
    );
    assert!(s.criteria.iter().any(|c| c.controller == Law::Backstepping));
    for c in &s.criteria {
        assert!(scenario::METRIC_PATHS.contains(&c.metric.as_str()));
    }
}

#[test]
fn build_plant_gives_the_papers_model_at_rest_with_the_faults() {
    let s = Scenario::paper();
    let mut p = s.build_plant();
    assert_eq!(p.time_s(), 0.0);
    assert_eq!(p.faults(), &s.faults);
    let truth = p.truth();
    assert_eq!(dobc::kinematics::paper_state(&truth.state), s.initial);
    // At hover force the paper's model stays put (no fault before 8 s).
    let hover = Vec4::repeat(s.vehicle.hover_force_n());
    for _ in 0..100 {
        p.step(s.dt_s, &hover);
    }
    let st = dobc::kinematics::paper_state(&p.truth().state);
    assert!(st.xi1.amax() < 1e-12 && st.xi2.amax() < 1e-12, "{st:?}");
    assert!((p.time_s() - 0.1).abs() < 1e-12);
}
