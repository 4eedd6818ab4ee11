//! Under constant faults, plain backstepping settles at the closed form of docs/math.md,
//! `S1_ss = (I + K1 K2)⁻¹ G(ξ1) B ΔF` (`dobc::bounds::backstepping_steady_state`), and DOBC at
//! zero: a hover scenario with three constant losses from t = 0, flown in the closed loop.

mod hover;

use dobc::{Law, Vec4};
use scenario::Scenario;
use sil::run_in_process;

/// Hover at 5 m from 5 m, on the paper's model; motors 1, 2, 3 lose 0.4, 0.2, 0.3 N from t = 0
/// (abrupt, constant). Every axis gets an offset: roll from F4 − F2, pitch from F3 − F1, yaw
/// from the unbalanced drag torques, altitude from the 0.9 N of lost thrust. 150 s so that the
/// slow yaw loop (poles −0.1 ± j, envelope e^{−0.1 t}) has settled to e^{−15} = 3e-7.
fn constant_fault_hover() -> String {
    hover::hover_toml(
        "constant-fault-hover",
        250.0,
        150.0,
        5.0,
        r#"
[[fault]]
motor = 1
kind = "offset"
start_s = 0.0
ramp_s = 0.0
bias_n = 0.4

[[fault]]
motor = 2
kind = "offset"
start_s = 0.0
ramp_s = 0.0
bias_n = 0.2

[[fault]]
motor = 3
kind = "offset"
start_s = 0.0
ramp_s = 0.0
bias_n = 0.3
"#,
    )
}

#[test]
fn backstepping_settles_at_the_closed_form_offset_and_dobc_at_zero() {
    let scenario = Scenario::from_toml_str(&constant_fault_hover(), "constant-fault-hover")
        .expect("valid scenario");
    let df = Vec4::new(-0.4, -0.2, -0.3, 0.0);

    let bs = run_in_process(&scenario, Law::Backstepping);
    let last = bs.samples.last().unwrap();
    assert!(
        (last.df_true_n - df).amax() < 1e-12,
        "the plant applies the constant faults: {:?}",
        last.df_true_n
    );
    // G(ξ1) at the settled attitude (it depends on it only through cos φ cos θ).
    let expected = dobc::bounds::backstepping_steady_state(
        &scenario.model,
        &scenario.gains,
        &last.state.xi1,
        &df,
    );
    // The fault was felt: about (6.4e-3, 3.2e-3, 9.6e-3) rad and −0.09 m.
    assert!(
        expected[3] < -0.08 && expected.iter().all(|e| e.abs() > 1e-3),
        "{expected:?}"
    );
    // Measured |S1 − S1_ss| = 2.2e-9 (yaw; the other axes ≤ 3e-14): the yaw loop's e^{−0.1 t}
    // tail after 150 s; at a fixed point the discrete loop's equilibrium is the continuous one
    // exactly (ξ2 = 0, force held), so no discretisation term is left. 1e-7 absolute on
    // offsets of 1e-3…1e-1 checks the closed form to better than 1e-4 relative.
    let err = (last.s1 - expected).amax();
    assert!(
        err < 1e-7,
        "backstepping S1 {:?} vs (I + K1 K2)⁻¹ G B ΔF {:?}: off by {err}",
        last.s1,
        expected
    );
    assert!(
        last.state.xi2.amax() < 1e-7,
        "not settled: ξ2 = {:?}",
        last.state.xi2
    );

    let dobc = run_in_process(&scenario, Law::Dobc);
    let last = dobc.samples.last().unwrap();
    // The observer converges to the constant ΔF exactly (ė = −A e), so DOBC's S1 goes to 0.
    // Measured max |S1| = 2.6e-10 (the yaw tail again), max |ΔF − ΔF̂| = 2.8e-16 N.
    assert!(last.s1.amax() < 1e-7, "DOBC steady S1 {:?}", last.s1);
    assert!(
        last.estimate_error_n().amax() < 1e-9,
        "DOBC estimate error {:?}",
        last.estimate_error_n()
    );
}
