//! A bad scenario file is refused with an error that names the file, the key and the reason.

mod common;

use common::{MINIMAL, paper_text, paper_with, refuse};
use scenario::{Problem, Scenario, ScenarioError};

#[test]
fn unknown_key_is_refused_with_the_valid_keys_listed() {
    let text = paper_with("mass_kg = 2.0", "mass_kg = 2.0\nmass_lb = 4.4");
    let msg = refuse(
        &text,
        "vehicle.mass_lb",
        Problem::UnknownKey,
        &["expected one of", "`mass_kg`"],
    );
    // toml's span gives the position of the offending key.
    let line = paper_text()
        .lines()
        .position(|l| l.starts_with("mass_kg"))
        .unwrap()
        + 2;
    assert!(msg.contains(&format!("line {line}, column 1")), "{msg}");
}

#[test]
fn unknown_top_level_key_and_unknown_key_in_an_array_table_are_refused() {
    refuse(
        &format!("durations_s = 3\n{MINIMAL}"),
        "durations_s",
        Problem::UnknownKey,
        &["`sim`"],
    );
    let text = paper_with("bias_n = 1.962", "bias_n = 1.962\nramp_time_s = 1.0");
    refuse(
        &text,
        "fault[2].ramp_time_s",
        Problem::UnknownKey,
        &["`ramp_s`"],
    );
    let text = paper_with(
        "{ amp = 0.1, sin = { omega_rad_s = 0.5 } }",
        "{ amp = 0.1, sin = { omega_hz = 0.5 } }",
    );
    refuse(
        &text,
        "reference.phi_rad.terms[0].sin.omega_hz",
        Problem::UnknownKey,
        &["`omega_rad_s`"],
    );
}

#[test]
fn wrong_type_is_refused_naming_what_was_expected() {
    refuse(
        &paper_with("rate_hz = 1000.0", "rate_hz = \"1kHz\""),
        "controller.rate_hz",
        Problem::WrongType,
        &["string \"1kHz\"", "expected a number"],
    );
    refuse(
        &paper_with(
            "ramp_s = 1.0\nbias_n = 1.962",
            "ramp_s = [1.0]\nbias_n = 1.962",
        ),
        "fault[2].ramp_s",
        Problem::WrongType,
        &["sequence"],
    );
    refuse(
        &paper_with(
            "inertia_kg_m2 = [1.2416, 1.2416, 1.2416]",
            "inertia_kg_m2 = [1.2416, 1.2416]",
        ),
        "vehicle.inertia_kg_m2",
        Problem::WrongType,
        &["got 2 elements, expected an array of length 3"],
    );
}

#[test]
fn gain_vector_of_the_wrong_length_is_refused() {
    let text = paper_with("k1 = [2.0, 2.0, 0.1, 2.0]", "k1 = [2.0, 2.0, 0.1]");
    refuse(
        &text,
        "controller.k1",
        Problem::WrongType,
        &["expected 4 positive numbers", "got 3"],
    );
}

#[test]
fn missing_required_key_is_refused_with_its_full_path() {
    refuse(
        &paper_with("ramp_s = 1.0\nbias_n = 1.4715", "bias_n = 1.4715"),
        "fault[1].ramp_s",
        Problem::Missing,
        &["required"],
    );
    refuse(
        &paper_with("rate_hz = 1000.0", ""),
        "controller.rate_hz",
        Problem::Missing,
        &["required"],
    );
    refuse(
        &paper_with("name = \"paper\"", ""),
        "name",
        Problem::Missing,
        &["required"],
    );
    refuse(
        &MINIMAL.replace("[plant]\nmodel = \"paper\"", ""),
        "plant",
        Problem::Missing,
        &["[plant]"],
    );
    refuse(
        &MINIMAL.replace("[reference.psi_rad]\nterms = []", ""),
        "reference.psi_rad",
        Problem::Missing,
        &["required"],
    );
    // Offset faults need a bias; a fluctuation needs its frequency.
    refuse(
        &paper_with("bias_n = 1.962", ""),
        "fault[2].bias_n",
        Problem::Missing,
        &["offset"],
    );
    refuse(
        &paper_with("omega_rad_s = 2.0\n", ""),
        "fault[0].omega_rad_s",
        Problem::Missing,
        &["amp_n"],
    );
    // Without a preset every vehicle quantity is required.
    refuse(
        &paper_with("preset = \"paper\"\nmass_kg = 2.0", ""),
        "vehicle.mass_kg",
        Problem::Missing,
        &["preset"],
    );
}

#[test]
fn motor_five_is_refused() {
    let text = paper_with("motor = 3", "motor = 5");
    refuse(
        &text,
        "fault[2].motor",
        Problem::OutOfRange,
        &["1 ..= 4", "got 5"],
    );
    refuse(
        &paper_with("motor = 3", "motor = 0"),
        "fault[2].motor",
        Problem::OutOfRange,
        &["got 0"],
    );
}

#[test]
fn negative_ramp_is_refused() {
    let text = paper_with(
        "ramp_s = 1.0\nbias_n = 1.4715",
        "ramp_s = -1.0\nbias_n = 1.4715",
    );
    refuse(
        &text,
        "fault[1].ramp_s",
        Problem::OutOfRange,
        &["must be ≥ 0", "got -1"],
    );
}

#[test]
fn nan_and_infinity_are_refused_wherever_a_number_goes() {
    refuse(
        &paper_with("mass_kg = 2.0", "mass_kg = nan"),
        "vehicle.mass_kg",
        Problem::NonFinite,
        &["finite", "NaN"],
    );
    refuse(
        &paper_with("duration_s = 25.0", "duration_s = inf"),
        "sim.duration_s",
        Problem::NonFinite,
        &["inf"],
    );
    refuse(
        &paper_with("bias_n = 1.962", "bias_n = -inf"),
        "fault[2].bias_n",
        Problem::NonFinite,
        &["-inf"],
    );
    refuse(
        &paper_with(
            "a = [10.0, 10.0, 10.0, 10.0]",
            "a = [10.0, nan, 10.0, 10.0]",
        ),
        "controller.a[1]",
        Problem::NonFinite,
        &["NaN"],
    );
    refuse(
        &paper_with("h_rate_m_s = 0.0", "h_rate_m_s = nan"),
        "initial.h_rate_m_s",
        Problem::NonFinite,
        &["NaN"],
    );
    refuse(
        &paper_with(
            "{ amp = 0.05 },\n    { amp = -0.05, cos = { omega_rad_s = 0.25 } }",
            "{ amp = 0.05 },\n    { amp = -0.05, cos = { omega_rad_s = inf } }",
        ),
        "reference.psi_rad.terms[1].cos.omega_rad_s",
        Problem::NonFinite,
        &["inf"],
    );
    refuse(
        &paper_with("max = 0.05", "max = nan"),
        "criteria[0].max",
        Problem::NonFinite,
        &["NaN"],
    );
}

#[test]
fn rate_out_of_range_is_refused() {
    refuse(
        &paper_with("rate_hz = 1000.0", "rate_hz = 5.0"),
        "controller.rate_hz",
        Problem::OutOfRange,
        &["10 ..= 10000", "got 5"],
    );
    refuse(
        &paper_with("rate_hz = 1000.0", "rate_hz = 20000.0"),
        "controller.rate_hz",
        Problem::OutOfRange,
        &["got 20000"],
    );
}

#[test]
fn duration_that_is_not_a_whole_number_of_steps_is_refused() {
    let text = paper_with("duration_s = 25.0", "duration_s = 25.0005");
    refuse(
        &text,
        "sim.duration_s",
        Problem::Invalid,
        &["not a whole number of control steps"],
    );
    // 0.1 s at 30 Hz is 3 steps up to rounding of 0.1 × 30: accepted.
    let s = common::parse(
        &paper_with("duration_s = 25.0", "duration_s = 25.1")
            .replace("rate_hz = 1000.0", "rate_hz = 30.0"),
    );
    assert_eq!(s.steps, 753);
}

#[test]
fn gain_too_fast_for_the_loop_rate_is_refused() {
    // a dt = 10 × 1/10 = 1 > 0.5.
    let text = paper_with("rate_hz = 1000.0", "rate_hz = 10.0");
    refuse(
        &text,
        "controller.a[0]",
        Problem::OutOfRange,
        &["gain × dt", "raise rate_hz"],
    );
}

#[test]
fn bad_metric_path_is_refused() {
    let text = paper_with(
        "metric = \"tracking.post_fault.h_m.rms\"",
        "metric = \"tracking.post_fault.h.rms\"",
    );
    refuse(
        &text,
        "criteria[0].metric",
        Problem::UnknownValue,
        &["\"tracking.post_fault.h.rms\" is not a metric path"],
    );
    let text = paper_with(
        "metric = \"fault_estimate.post_fault.rms_n.0\"",
        "metric = \"fault_estimate.post_fault.rms_n.4\"",
    );
    refuse(
        &text,
        "criteria[4].metric",
        Problem::UnknownValue,
        &["rms_n.4"],
    );
    let text = paper_with(
        "metric = \"saturated_steps\"\nmax = 0",
        "metric = \"saturated_steps\"",
    );
    refuse(
        &text,
        "criteria[7].max",
        Problem::Missing,
        &["`min`, `max` or both"],
    );
    let text = paper_with("controller = \"backstepping\"", "controller = \"pid\"");
    refuse(
        &text,
        "criteria[8].controller",
        Problem::UnknownValue,
        &["`pid`", "`dobc`"],
    );
}

#[test]
fn tilt_reference_beyond_the_envelope_is_refused() {
    // 0.6 + |0.5| = 1.1 rad ≈ 63° ≥ 60°.
    let text = paper_with(
        "{ amp = 0.1, sin = { omega_rad_s = 0.5 } }",
        "{ amp = 0.6 },\n    { amp = 0.5, sin = { omega_rad_s = 0.5 } }",
    );
    refuse(
        &text,
        "reference.phi_rad",
        Problem::OutOfRange,
        &["63.03°", "60° tilt envelope", "Assumption 2"],
    );
    // A constant cancelling another is bounded exactly: 1.2 − 1.1 + 0.5 = 0.6 rad is accepted.
    let ok = paper_with(
        "{ amp = 0.1, sin = { omega_rad_s = 0.5 } }",
        "{ amp = 1.2 }, { amp = -1.1 },\n    { amp = 0.5, sin = { omega_rad_s = 0.5 } }",
    );
    assert!((common::parse(&ok).reference.abs_bound(0) - 0.6).abs() < 1e-12);
    refuse(
        &paper_with("phi_rad = 0.0", "phi_rad = 1.2"),
        "initial.phi_rad",
        Problem::OutOfRange,
        &["60°"],
    );
}

#[test]
fn singular_custom_rotor_layout_is_refused() {
    // All four rotors on the x axis: no roll authority, B is singular.
    let rotors = r#"
[[vehicle.rotor]]
x_m = 0.2
y_m = 0.0
spin = "cw"
[[vehicle.rotor]]
x_m = 0.1
y_m = 0.0
spin = "ccw"
[[vehicle.rotor]]
x_m = -0.1
y_m = 0.0
spin = "cw"
[[vehicle.rotor]]
x_m = -0.2
y_m = 0.0
spin = "ccw"
"#;
    let text = MINIMAL.replace("[plant]", &format!("{rotors}\n[plant]"));
    refuse(
        &text,
        "vehicle.rotor",
        Problem::Invalid,
        &["singular allocation matrix B"],
    );
    // Same positions with spins that all turn one way: no yaw authority.
    let text = MINIMAL
        .replace("preset = \"paper\"", "preset = \"paper\"\nframe = \"x\"")
        .replace("[plant]", &format!("{rotors}\n[plant]"));
    refuse(
        &text,
        "vehicle.rotor",
        Problem::Invalid,
        &["either `frame` or four [[vehicle.rotor]]"],
    );
    let three = rotors.rsplit_once("[[vehicle.rotor]]").unwrap().0;
    refuse(
        &MINIMAL.replace("[plant]", &format!("{three}\n[plant]")),
        "vehicle.rotor",
        Problem::WrongType,
        &["got 3"],
    );
}

#[test]
fn vehicle_that_cannot_hover_is_refused() {
    refuse(
        &paper_with("force_max_n = 9.81", "force_max_n = 4.0"),
        "vehicle.force_max_n",
        Problem::OutOfRange,
        &["hover force"],
    );
    refuse(
        &paper_with("arm_m = 0.2", "arm_m = -0.2"),
        "vehicle.arm_m",
        Problem::OutOfRange,
        &["must be > 0"],
    );
}

#[test]
fn unknown_string_values_are_refused() {
    refuse(
        &paper_with("frame = \"plus\"", "frame = \"hexa\""),
        "vehicle.frame",
        Problem::UnknownValue,
        &["`hexa`", "`plus`", "`x`"],
    );
    refuse(
        &paper_with("model = \"paper\"", "model = \"gazebo\""),
        "plant.model",
        Problem::UnknownValue,
        &["`rigid_body`"],
    );
    refuse(
        &paper_with("output = \"normalized_force\"", "output = \"pwm\""),
        "output",
        Problem::UnknownValue,
        &["`normalized_rotor_speed`"],
    );
    refuse(
        &paper_with(
            "kind = \"offset\"\nstart_s = 16.0",
            "kind = \"stuck\"\nstart_s = 16.0",
        ),
        "fault[2].kind",
        Problem::UnknownValue,
        &["`partial`"],
    );
}

#[test]
fn fault_keys_that_do_not_belong_to_the_kind_are_refused() {
    refuse(
        &paper_with("bias_n = 1.962", "bias_n = 1.962\nfraction = 0.4"),
        "fault[2].fraction",
        Problem::UnknownKey,
        &["kind = \"offset\""],
    );
    refuse(
        &paper_with(
            "kind = \"offset\"\nstart_s = 16.0\nramp_s = 1.0\nbias_n = 1.962",
            "kind = \"partial\"\nstart_s = 16.0\nramp_s = 1.0\nbias_n = 1.962",
        ),
        "fault[2].bias_n",
        Problem::UnknownKey,
        &["kind = \"partial\""],
    );
    refuse(
        &paper_with(
            "kind = \"offset\"\nstart_s = 16.0\nramp_s = 1.0\nbias_n = 1.962",
            "kind = \"partial\"\nstart_s = 16.0\nramp_s = 1.0",
        ),
        "fault[2].fraction",
        Problem::Missing,
        &["partial"],
    );
    refuse(
        &paper_with(
            "kind = \"offset\"\nstart_s = 16.0\nramp_s = 1.0\nbias_n = 1.962",
            "kind = \"partial\"\nstart_s = 16.0\nramp_s = 1.0\nfraction = 1.5",
        ),
        "fault[2].fraction",
        Problem::OutOfRange,
        &["(0, 1]", "1.5"],
    );
    refuse(
        &paper_with("amp_n = 0.5", "amp_n = 1.5"),
        "fault[0].amp_n",
        Problem::OutOfRange,
        &["≤ bias_n"],
    );
    refuse(
        &paper_with(
            "model = \"paper\"",
            "model = \"paper\"\nmotor_time_constant_s = 0.02",
        ),
        "plant.motor_time_constant_s",
        Problem::UnknownKey,
        &["rigid_body"],
    );
}

#[test]
fn faults_out_of_order_or_outside_the_run_are_refused() {
    refuse(
        &paper_with("start_s = 16.0", "start_s = 10.0"),
        "fault[2].start_s",
        Problem::Invalid,
        &["order of start_s"],
    );
    refuse(
        &paper_with("start_s = 16.0", "start_s = 25.0"),
        "fault[2].start_s",
        Problem::OutOfRange,
        &["end of the run"],
    );
    refuse(
        &paper_with("bias_n = 1.962", "bias_n = 1.962\nend_s = 16.0"),
        "fault[2].end_s",
        Problem::OutOfRange,
        &["after start_s"],
    );
}

#[test]
fn criterion_with_min_above_max_is_refused() {
    let text = paper_with(
        "metric = \"tracking.post_fault.h_m.rms\"\nmax = 0.05",
        "metric = \"tracking.post_fault.h_m.rms\"\nmin = 0.1\nmax = 0.05",
    );
    refuse(
        &text,
        "criteria[0].min",
        Problem::OutOfRange,
        &["above max"],
    );
}

#[test]
fn negative_seed_and_negative_noise_are_refused() {
    let text = format!("{MINIMAL}\n[noise]\nseed = -1\n");
    refuse(&text, "noise.seed", Problem::OutOfRange, &["-1"]);
    let text = format!("{MINIMAL}\n[noise]\nseed = 1\nbaro_std_m = -0.1\n");
    refuse(&text, "noise.baro_std_m", Problem::OutOfRange, &["≥ 0"]);
    refuse(
        &format!("{MINIMAL}\n[noise]\nbaro_std_m = 0.1\n"),
        "noise.seed",
        Problem::Missing,
        &["required"],
    );
}

#[test]
fn rigid_body_start_below_the_ground_is_refused() {
    let text = MINIMAL
        .replace("model = \"paper\"", "model = \"rigid_body\"")
        .replace("[initial]", "[initial]\nh_m = -1.0");
    refuse(&text, "initial.h_m", Problem::OutOfRange, &["ground"]);
    // Without ground contact it is a valid (if odd) start.
    let text = text.replace(
        "model = \"rigid_body\"",
        "model = \"rigid_body\"\nground_contact = false",
    );
    assert_eq!(common::parse(&text).initial.xi1[3], -1.0);
}

#[test]
fn toml_syntax_error_names_the_file_and_line() {
    let text = paper_with("rate_hz = 1000.0", "rate_hz = = 1000.0");
    let err = Scenario::from_toml_str(&text, "scenarios/bad.toml").unwrap_err();
    let line = text.lines().position(|l| l.starts_with("rate_hz")).unwrap() + 1;
    assert!(matches!(err, ScenarioError::Syntax { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.starts_with("scenarios/bad.toml: not valid TOML"),
        "{msg}"
    );
    assert!(msg.contains(&format!("line {line}")), "{msg}");
    let dup = paper_with("[sim]", "[sim]\nduration_s = 3.0\n[sim]");
    let msg = Scenario::from_toml_str(&dup, "scenarios/bad.toml")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("duplicate"), "{msg}");
}

#[test]
fn unreadable_file_names_the_path() {
    let err = Scenario::load(std::path::Path::new("/nonexistent/dir/x.toml")).unwrap_err();
    assert!(matches!(err, ScenarioError::Read { .. }));
    assert!(
        err.to_string()
            .starts_with("/nonexistent/dir/x.toml: cannot read"),
        "{err}"
    );
}

#[test]
fn validation_errors_carry_the_line_of_the_key() {
    let text = paper_with(
        "ramp_s = 1.0\nbias_n = 1.4715",
        "ramp_s = -1.0\nbias_n = 1.4715",
    );
    let err = Scenario::from_toml_str(&text, "scenarios/bad.toml").unwrap_err();
    let line = text.lines().position(|l| l == "ramp_s = -1.0").unwrap() + 1;
    assert_eq!(
        err.location().map(|l| (l.line, l.column)),
        Some((line, 1)),
        "{err}"
    );
}

/// The air and allocation keys: each bad value is refused naming its key.
#[test]
fn bad_wind_damping_and_allocation_keys_are_refused() {
    let rigid = |extra: &str| {
        MINIMAL.replace(
            "model = \"paper\"",
            &format!("model = \"rigid_body\"\nground_contact = false\n{extra}"),
        )
    };
    refuse(
        &rigid("angular_damping_n_m_s_rad = [0.0, 0.0, -0.1]"),
        "plant.angular_damping_n_m_s_rad[2]",
        Problem::OutOfRange,
        &["≥ 0"],
    );
    refuse(
        &rigid("quadratic_drag_n_s2_m2 = -1.0"),
        "plant.quadratic_drag_n_s2_m2",
        Problem::OutOfRange,
        &["≥ 0"],
    );
    refuse(
        &rigid(
            "turbulence = { seed = 1, std_ned_m_s = [1.0, 1.0, 1.0], length_ned_m = [30.0, 0.0, 5.0] }",
        ),
        "plant.turbulence.length_ned_m[1]",
        Problem::OutOfRange,
        &["> 0"],
    );
    refuse(
        &rigid(
            "turbulence = { seed = 1, std_ned_m_s = [1.0, -1.0, 1.0], length_ned_m = [30.0, 30.0, 5.0] }",
        ),
        "plant.turbulence.std_ned_m_s[1]",
        Problem::OutOfRange,
        &["≥ 0"],
    );
    refuse(
        &rigid("gust = [{ start_s = 1.0, duration_s = 0.0, peak_ned_m_s = [4.0, 0.0, 0.0] }]"),
        "plant.gust[0].duration_s",
        Problem::OutOfRange,
        &["> 0"],
    );
    let nine = ["{ start_s = 1.0, duration_s = 1.0, peak_ned_m_s = [1.0, 0.0, 0.0] }"; 9];
    refuse(
        &rigid(&format!("gust = [{}]", nine.join(", "))),
        "plant.gust",
        Problem::OutOfRange,
        &["at most 8"],
    );
    // Air on the paper's model, which has none.
    refuse(
        &MINIMAL.replace(
            "model = \"paper\"",
            "model = \"paper\"\nturbulence = { seed = 1, std_ned_m_s = [1.0, 1.0, 1.0], length_ned_m = [30.0, 30.0, 5.0] }",
        ),
        "plant.turbulence",
        Problem::UnknownKey,
        &["rigid_body"],
    );
    refuse(
        &MINIMAL.replace(
            "rate_hz = 1000",
            "rate_hz = 1000\nallocation = \"sequential\"",
        ),
        "controller.allocation",
        Problem::UnknownValue,
        &["`prioritized`", "`clip`"],
    );
}
