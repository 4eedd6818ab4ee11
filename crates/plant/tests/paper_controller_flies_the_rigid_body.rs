//! The paper's controller, designed on model (7), flies the 6-DoF rigid body: the reference
//! scenario of `docs/paper-scenario.md` (references, faults, gains, 1 kHz ZOH), but with
//! the rigid body as the plant, starting on the ground. This is the check that the two plants
//! share every convention the controller relies on (frames, signs, allocation, paper state).

mod common;

use common::{paper_faults, reference};
use dobc::kinematics::paper_state;
use dobc::{Dobc, Gains, Law, Model, Vec4};
use plant::{PaperPlant, Plant, RigidBody, RigidBodyOptions};

const DT_S: f64 = 1e-3;
const STEPS: usize = 25_000;

/// Post-fault (t ≥ 8 s) RMS tracking error of (φ, θ, ψ) [rad] and h [m], and whether the
/// vehicle left the ground.
fn fly(law: Law, rigid: bool) -> (Vec4, bool) {
    let model = Model::paper();
    let mut plant: Box<dyn Plant + Send> = if rigid {
        Box::new(RigidBody::new(
            *model.vehicle(),
            Default::default(),
            paper_faults(),
            RigidBodyOptions::default(),
        ))
    } else {
        Box::new(PaperPlant::new(model, Default::default(), paper_faults()))
    };
    assert_eq!(
        plant.truth().on_ground,
        rigid,
        "the rigid body starts resting on the ground"
    );
    let mut ctl = Dobc::new(
        model,
        Gains::paper(),
        law,
        DT_S,
        &paper_state(&plant.truth().state),
    );
    let (mut sum_sq, mut n, mut flew) = (Vec4::zeros(), 0.0, false);
    for k in 0..=STEPS {
        let t = k as f64 * DT_S;
        let state = paper_state(&plant.truth().state);
        let r = reference(t);
        if t >= 8.0 {
            sum_sq += (state.xi1 - r.pos).map(|e| e * e);
            n += 1.0;
        }
        flew |= !plant.truth().on_ground;
        let status = ctl.step(&state, &r);
        plant.step(DT_S, &status.force_n);
    }
    ((sum_sq / n).map(f64::sqrt), flew)
}

#[test]
fn dobc_tracks_the_paper_references_on_the_rigid_body_through_the_faults() {
    let (dobc, flew) = fly(Law::Dobc, true);
    let (bs, _) = fly(Law::Backstepping, true);
    let (dobc_paper, _) = fly(Law::Dobc, false);
    let (bs_paper, _) = fly(Law::Backstepping, false);
    let show = |v: &Vec4| format!("[{:.3e} {:.3e} {:.3e} {:.3e}]", v[0], v[1], v[2], v[3]);
    eprintln!("post-fault RMS (φ, θ, ψ rad; h m)");
    eprintln!(
        "  rigid body: DOBC {}  backstepping {}",
        show(&dobc),
        show(&bs)
    );
    eprintln!(
        "  paper plant: DOBC {}  backstepping {}",
        show(&dobc_paper),
        show(&bs_paper)
    );
    assert!(flew, "never left the ground");
    // The faults were felt: plain backstepping loses altitude, measured 0.322 m RMS on both
    // plants. Bound 0.2 m.
    assert!(bs[3] > 0.2, "backstepping h error {}", bs[3]);
    // DOBC keeps tracking on the rigid body: measured RMS 8.5e-4, 1.94e-3, 1.95e-3 rad and
    // 5.73e-3 m, 15–56 times better than backstepping. Bounds: twice the measurement, and at
    // least 5 times better than backstepping on every axis.
    let bound = Vec4::new(2e-3, 4e-3, 4e-3, 1.2e-2);
    for i in 0..4 {
        assert!(
            dobc[i] < bound[i],
            "DOBC axis {i}: {} ≥ {}",
            dobc[i],
            bound[i]
        );
        assert!(
            dobc[i] < bs[i] / 5.0,
            "axis {i}: DOBC {} vs backstepping {}",
            dobc[i],
            bs[i]
        );
    }
    // And the rigid body behaves as the paper's plant: measured RMS ratios rigid / paper are
    // 1.000 ± 0.002 for φ, θ, h and 0.88 (DOBC), 0.95 (backstepping) for ψ, the slow, lightly
    // damped yaw loop that feels the second-order differences most. Bound: within ±25 %.
    for i in 0..4 {
        for (r, p) in [(dobc[i], dobc_paper[i]), (bs[i], bs_paper[i])] {
            assert!(
                (0.75..1.25).contains(&(r / p)),
                "axis {i}: rigid {r} vs paper {p}"
            );
        }
    }
}
