//! Force ↔ normalised actuator control, both mappings.

use scenario::OutputMapping;

const F_MAX: f64 = 9.81;

#[test]
fn normalized_force_is_force_over_f_max_and_back() {
    let m = OutputMapping::NormalizedForce;
    assert_eq!(m.to_control(4.905, F_MAX), 0.5);
    assert_eq!(m.to_force(0.5, F_MAX), 4.905);
    assert_eq!(m.to_control(F_MAX, F_MAX), 1.0);
}

#[test]
fn normalized_rotor_speed_is_the_square_root_since_thrust_goes_as_speed_squared() {
    let m = OutputMapping::NormalizedRotorSpeed;
    // Hover at half of F_max is at 1/sqrt(2) of the maximum rotor speed.
    assert!((m.to_control(4.905, F_MAX) - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-15);
    assert!((m.to_force(std::f64::consts::FRAC_1_SQRT_2, F_MAX) - 4.905).abs() < 1e-14);
}

#[test]
fn both_mappings_invert_exactly_on_the_actuator_range() {
    for m in [
        OutputMapping::NormalizedForce,
        OutputMapping::NormalizedRotorSpeed,
    ] {
        for k in 0..=1000 {
            let f = F_MAX * k as f64 / 1000.0;
            let back = m.to_force(m.to_control(f, F_MAX), F_MAX);
            // sqrt then square: a few ulps of F_max.
            assert!(
                (back - f).abs() < 4.0 * f64::EPSILON * F_MAX,
                "{m:?} F = {f}: {back}"
            );
            let u = k as f64 / 1000.0;
            assert!(
                (m.to_control(m.to_force(u, F_MAX), F_MAX) - u).abs() < 4.0 * f64::EPSILON,
                "{m:?} u = {u}"
            );
        }
    }
}

#[test]
fn out_of_range_and_non_finite_inputs_are_clamped_never_propagated() {
    for m in [
        OutputMapping::NormalizedForce,
        OutputMapping::NormalizedRotorSpeed,
    ] {
        assert_eq!(m.to_control(-1.0, F_MAX), 0.0);
        assert_eq!(m.to_control(20.0, F_MAX), 1.0);
        assert_eq!(m.to_control(f64::NAN, F_MAX), 0.0);
        assert_eq!(m.to_control(f64::INFINITY, F_MAX), 0.0);
        assert_eq!(m.to_force(1.5, F_MAX), F_MAX);
        assert_eq!(m.to_force(-0.2, F_MAX), 0.0);
        assert_eq!(m.to_force(f64::NAN, F_MAX), 0.0);
    }
    assert_eq!(OutputMapping::default(), OutputMapping::NormalizedForce);
    assert_eq!(
        OutputMapping::NormalizedRotorSpeed.name(),
        "normalized_rotor_speed"
    );
}
