//! The paper plant's RK4 step takes shortcuts for speed (docs/performance.md): `cos φ cos θ` at
//! the stages by angle addition from one `sincos` per step, the fluctuating fault's `sin` once
//! per step, one wrench per distinct stage force. These tests hold it to the textbook: classical
//! RK4 of eq. (7) written plainly with [`Model::state_dot`] (libm `cos` at every stage) and
//! [`FaultSchedule::apply`] at each stage time.

mod common;

use common::{paper_faults, reference};
use dobc::{Dobc, Gains, Law, Model, State, Vec4};
use plant::{FaultEvent, FaultSchedule, PaperPlant, Plant};
use proptest::prelude::*;

/// Classical RK4 of eq. (7) with the command held and the faults at t, t + h/2, t + h.
fn textbook_step(
    m: &Model,
    faults: &FaultSchedule,
    s: &State,
    t: f64,
    h: f64,
    cmd: &Vec4,
) -> State {
    let axpy = |k: &State, c: f64| State::new(s.xi1 + k.xi1 * c, s.xi2 + k.xi2 * c);
    let k1 = m.state_dot(s, &faults.apply(t, cmd));
    let k2 = m.state_dot(&axpy(&k1, h / 2.0), &faults.apply(t + h / 2.0, cmd));
    let k3 = m.state_dot(&axpy(&k2, h / 2.0), &faults.apply(t + h / 2.0, cmd));
    let k4 = m.state_dot(&axpy(&k3, h), &faults.apply(t + h, cmd));
    State::new(
        s.xi1 + (k1.xi1 + 2.0 * k2.xi1 + 2.0 * k3.xi1 + k4.xi1) * (h / 6.0),
        s.xi2 + (k1.xi2 + 2.0 * k2.xi2 + 2.0 * k3.xi2 + k4.xi2) * (h / 6.0),
    )
}

fn max_abs_diff(a: &State, b: &State) -> f64 {
    (a.xi1 - b.xi1).amax().max((a.xi2 - b.xi2).amax())
}

#[test]
fn the_paper_flight_is_the_textbook_rk4_flight_to_rounding() {
    // The whole 25 s paper flight under DOBC, with the plant and the textbook RK4 each fed
    // their own controller: any slip in the shortcuts (a wrong stage angle, the wrong force at
    // a stage, a fault sine at the wrong time) would grow into millimetres and milliradians.
    // Measured: max |Δξ| 1.25e-15 over the flight (rounding; the closed loop does not amplify
    // it); the bound leaves 80x. Evaluating stage 2 with the stage-1 force instead moves the
    // flight by 1.6e-5.
    let model = Model::paper();
    let (dt, faults) = (1e-3, paper_faults());
    let mut plant = PaperPlant::new(model, State::default(), faults.clone());
    let mut textbook = State::default();
    let gains = Gains::default();
    let mut ctl_plant = Dobc::new(model, gains, Law::Dobc, dt, &State::default());
    let mut ctl_textbook = ctl_plant;
    let mut worst: f64 = 0.0;
    for k in 0..25_000u32 {
        let t = f64::from(k) * dt;
        let r = reference(t);
        let f_plant = ctl_plant.step(plant.state(), &r).force_n;
        let f_textbook = ctl_textbook.step(&textbook, &r).force_n;
        plant.step(dt, &f_plant);
        textbook = textbook_step(&model, &faults, &textbook, t, dt, &f_textbook);
        worst = worst.max(max_abs_diff(plant.state(), &textbook));
    }
    // The faults were felt: the flight ends with 4.4 N of thrust lost.
    let lost = -faults.delta_f(25.0, &Vec4::repeat(4.9)).sum();
    assert!(lost > 4.0, "faults lost only {lost} N");
    assert!(
        worst < 1e-13,
        "paper plant left the textbook RK4 by {worst:e}"
    );
}

proptest! {
    /// One step from anywhere in (and beyond) the flight envelope, including rates for which
    /// the stage angles move by more than the series' range (libm fallback): within 1e-14 of
    /// the magnitude of the state (rounding of the same arithmetic in another order; measured
    /// worst over 20 000 cases 4.9e-17 of it, so the bound leaves 200x).
    #[test]
    fn one_step_matches_the_textbook_step(
        phi in -1.2f64..1.2, theta in -1.2f64..1.2, psi in -3.0f64..3.0, h in -5.0f64..50.0,
        dphi in -80.0f64..80.0, dtheta in -80.0f64..80.0, dpsi in -10.0f64..10.0, dh in -20.0f64..20.0,
        t in 0.0f64..25.0, dt in prop_oneof![Just(1e-3), 1e-4f64..2e-2],
        f in prop::array::uniform4(0.0f64..9.81),
    ) {
        let model = Model::paper();
        let s0 = State::new(Vec4::new(phi, theta, psi, h), Vec4::new(dphi, dtheta, dpsi, dh));
        // The step at time t of the paper's faults is the step at time 0 of the same faults
        // moved t earlier (a new plant starts at 0).
        let faults = FaultSchedule::new(
            paper_faults()
                .events()
                .iter()
                .map(|e| FaultEvent { start_s: e.start_s - t, ..*e })
                .collect(),
        );
        let cmd = Vec4::from(f);
        let mut plant = PaperPlant::new(model, s0, faults.clone());
        plant.step(dt, &cmd);
        let expected = textbook_step(&model, &faults, &s0, 0.0, dt, &cmd);
        let scale = 1.0 + s0.xi1.amax().max(s0.xi2.amax());
        prop_assert!(
            max_abs_diff(plant.state(), &expected) <= 1e-14 * scale,
            "{:?} vs {:?}", plant.state(), expected
        );
    }
}
