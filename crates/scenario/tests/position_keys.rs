//! Horizontal position references (`reference.x_m`, `reference.y_m`), `[[waypoint]]`s and
//! `[position]`: loaded when valid, refused naming file, key and reason otherwise.

mod common;

use common::{MINIMAL, parse, refuse};
use scenario::{Horizontal, Problem};

/// MINIMAL on the rigid body, φ/θ references removed: the base of every case here.
fn rigid_without_tilt() -> String {
    MINIMAL
        .replace("model = \"paper\"", "model = \"rigid_body\"")
        .replace(
            "[reference.phi_rad]\nterms = []\n[reference.theta_rad]\nterms = []\n",
            "",
        )
}

fn with_xy(x: &str, y: &str) -> String {
    format!(
        "{}\n[reference.x_m]\nterms = {x}\n[reference.y_m]\nterms = {y}\n",
        rigid_without_tilt()
    )
}

const SQUARE: &str = r#"
[[waypoint]]
north_m = 20.0
east_m = 0.0
acceptance_radius_m = 0.5
hold_s = 1.0
speed_m_s = 5.0

[[waypoint]]
north_m = 20.0
east_m = 20.0
acceptance_radius_m = 0.5
speed_m_s = 5.0
"#;

#[test]
fn xy_references_load_with_exact_derivatives_up_to_snap() {
    let s = parse(&with_xy(
        "[{ amp = 2.0 }, { amp = 0.5, sin = { omega_rad_s = 0.4 } }]",
        "[{ amp = -1.0, cos = { omega_rad_s = 0.2, phase_rad = 0.3 } }]",
    ));
    let Horizontal::Position(traj) = &s.horizontal else {
        panic!("expected x/y references, got {:?}", s.horizontal);
    };
    assert!(s.horizontal.uses_position_loop());
    let t = 1.7;
    let r = traj.eval(t);
    let w = 0.4f64;
    assert!((r.pos_ne_m[0] - (2.0 + 0.5 * (w * t).sin())).abs() < 1e-15);
    assert!((r.snap_ne_m_s4[0] - 0.5 * w.powi(4) * (w * t).sin()).abs() < 1e-15);
    let a = 0.2 * t + 0.3;
    assert!((r.jerk_ne_m_s3[1] - (-(0.2f64.powi(3)) * a.sin())).abs() < 1e-15);
    // φ and θ references are identically zero: the position loop writes them.
    assert!(s.reference.terms(0).is_empty() && s.reference.terms(1).is_empty());
    // Defaults of [position] with g from the vehicle.
    assert_eq!(s.position.config.gravity_m_s2, 9.81);
    assert_eq!(s.position.config.k_pos_1_s, 1.0);
    assert_eq!(s.position.leg_accel_max_m_s2, 2.0);
}

#[test]
fn waypoints_and_position_settings_load() {
    let text = format!(
        "{}{SQUARE}\n[position]\nk_pos_1_s = 0.8\nleg_accel_max_m_s2 = 3.0\ntilt_max_rad = 0.5\n",
        rigid_without_tilt()
    );
    let s = parse(&text);
    let Horizontal::Waypoints(w) = &s.horizontal else {
        panic!("expected waypoints, got {:?}", s.horizontal);
    };
    assert_eq!(w.len(), 2);
    assert_eq!(w[0].pos_ne_m, [20.0, 0.0]);
    assert_eq!((w[0].hold_s, w[1].hold_s), (1.0, 0.0));
    assert_eq!(w[1].speed_m_s, 5.0);
    assert_eq!(s.position.config.k_pos_1_s, 0.8);
    assert_eq!(s.position.config.k_vel_1_s, 2.0);
    assert_eq!(s.position.config.tilt_max_rad, 0.5);
    assert_eq!(s.position.leg_accel_max_m_s2, 3.0);
}

#[test]
fn attitude_and_position_references_are_mutually_exclusive() {
    let both = format!("{MINIMAL}\n[reference.x_m]\nterms = []\n[reference.y_m]\nterms = []\n")
        .replace("model = \"paper\"", "model = \"rigid_body\"");
    refuse(
        &both,
        "reference.phi_rad",
        Problem::Invalid,
        &["mutually exclusive", "position loop"],
    );
    refuse(
        &format!("{}{SQUARE}", with_xy("[]", "[]")),
        "waypoint",
        Problem::Invalid,
        &["mutually exclusive"],
    );
    // Neither attitude nor position references: φ/θ are required, and the message says what
    // else would do.
    refuse(
        &rigid_without_tilt(),
        "reference.phi_rad",
        Problem::Missing,
        &["required", "reference.x_m", "[[waypoint]]"],
    );
}

#[test]
fn one_horizontal_axis_without_the_other_is_refused() {
    let text = format!("{}\n[reference.x_m]\nterms = []\n", rigid_without_tilt());
    refuse(
        &text,
        "reference.y_m",
        Problem::Missing,
        &["both x_m (north) and y_m (east)"],
    );
    let text = format!("{}\n[reference.y_m]\nterms = []\n", rigid_without_tilt());
    refuse(&text, "reference.x_m", Problem::Missing, &["both"]);
}

#[test]
fn positions_need_the_rigid_body() {
    let paper = |t: String| t.replace("model = \"rigid_body\"", "model = \"paper\"");
    refuse(
        &paper(with_xy("[]", "[]")),
        "reference.x_m",
        Problem::Invalid,
        &["plant.model = \"rigid_body\"", "no x, y"],
    );
    refuse(
        &paper(format!("{}{SQUARE}", rigid_without_tilt())),
        "waypoint",
        Problem::Invalid,
        &["rigid_body"],
    );
}

#[test]
fn xy_terms_asking_for_more_than_the_tilt_limit_are_refused() {
    // 10 m at 1 rad/s asks for 10 m/s², beyond 9.81 tan(35°) = 6.87 m/s².
    refuse(
        &with_xy("[{ amp = 10.0, sin = { omega_rad_s = 1.0 } }]", "[]"),
        "reference.x_m",
        Problem::OutOfRange,
        &["10.000 m/s²", "6.869 m/s²"],
    );
    // 5 m at 1 rad/s (5 m/s²) fits.
    let s = parse(&with_xy(
        "[{ amp = 5.0, sin = { omega_rad_s = 1.0 } }]",
        "[]",
    ));
    let Horizontal::Position(t) = &s.horizontal else {
        panic!()
    };
    assert!((t.accel_bound_m_s2() - 5.0).abs() < 1e-12);
}

#[test]
fn a_smoothstep_in_a_position_term_is_refused_as_c2_only() {
    refuse(
        &with_xy(
            "[{ amp = 2.0, smoothstep = { start_s = 1.0, duration_s = 2.0 } }]",
            "[]",
        ),
        "reference.x_m.terms[0].smoothstep",
        Problem::Invalid,
        &["C² only", "C⁴", "waypoint"],
    );
}

#[test]
fn bad_waypoint_fields_are_refused_by_index_and_name() {
    let base = format!("{}{SQUARE}", rigid_without_tilt());
    refuse(
        &base.replacen("acceptance_radius_m = 0.5", "acceptance_radius_m = 0.0", 1),
        "waypoint[0].acceptance_radius_m",
        Problem::OutOfRange,
        &["> 0"],
    );
    refuse(
        &base.replacen("hold_s = 1.0", "hold_s = -1.0", 1),
        "waypoint[0].hold_s",
        Problem::OutOfRange,
        &["≥ 0"],
    );
    refuse(
        &base.replace("east_m = 20.0", "east_m = nan"),
        "waypoint[1].east_m",
        Problem::NonFinite,
        &["finite"],
    );
    refuse(
        &base.replacen("speed_m_s = 5.0", "speed_m_s = -5.0", 2),
        "waypoint[0].speed_m_s",
        Problem::OutOfRange,
        &["> 0"],
    );
    refuse(
        &base.replacen("speed_m_s = 5.0", "speed_m_s = 5.0\naltitude_m = 3.0", 1),
        "waypoint[0].altitude_m",
        Problem::UnknownKey,
        &["`north_m`"],
    );
}

#[test]
fn bad_position_settings_are_refused() {
    let base = format!("{}{SQUARE}", rigid_without_tilt());
    refuse(
        &format!("{base}\n[position]\ntilt_max_rad = 1.2\n"),
        "position.tilt_max_rad",
        Problem::OutOfRange,
        &["below 60°"],
    );
    refuse(
        &format!("{base}\n[position]\nfilter_omega_rad_s = 900.0\n"),
        "position.filter_omega_rad_s",
        Problem::OutOfRange,
        &["ω dt"],
    );
    refuse(
        &format!("{base}\n[position]\nk_vel_1_s = 0.0\n"),
        "position.k_vel_1_s",
        Problem::OutOfRange,
        &["> 0"],
    );
    // [position] without anything for it to fly is a mistake, not silently ignored.
    refuse(
        &format!("{MINIMAL}\n[position]\nk_pos_1_s = 1.0\n"),
        "position",
        Problem::Invalid,
        &["x_m", "[[waypoint]]"],
    );
}
