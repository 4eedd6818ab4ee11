//! The ground plane at h = 0: resting without drift, lifting off, landing without penetration.

use dobc::kinematics::RigidState;
use dobc::{Vec4, Vehicle};
use nalgebra::{UnitQuaternion, Vector3};
use plant::{FaultSchedule, Plant, RigidBody, RigidBodyOptions};

fn on_ground_at(north_m: f64, east_m: f64) -> RigidState {
    RigidState {
        position_ned_m: Vector3::new(north_m, east_m, 0.0),
        ..RigidState::default()
    }
}

#[test]
fn resting_on_the_ground_with_zero_thrust_stays_put_even_in_wind() {
    let v = Vehicle::paper();
    // Wind and drag push sideways; the contact's sticking friction holds the vehicle.
    let opts = RigidBodyOptions {
        wind_ned_m_s: Vector3::new(5.0, 2.0, 0.0),
        linear_drag_n_s_m: 0.5,
        ..RigidBodyOptions::default()
    };
    let start = on_ground_at(3.0, -4.0);
    let mut rb = RigidBody::new(v, start, FaultSchedule::default(), opts);
    assert!(rb.truth().on_ground);
    for _ in 0..10_000 {
        rb.step(1e-3, &Vec4::zeros());
        let t = rb.truth();
        // Exactly: a held vehicle does not integrate at all.
        assert_eq!(t.state.position_ned_m, start.position_ned_m);
        assert_eq!(t.state.velocity_ned_m_s, Vector3::zeros());
        assert_eq!(t.state.rates_frd_rad_s, Vector3::zeros());
        assert!(t.on_ground);
    }
    // The accelerometer of a vehicle at rest reads the ground's push: −g along body z.
    let f = rb.truth().specific_force_frd_m_s2;
    assert!(
        (f - Vector3::new(0.0, 0.0, -v.gravity_m_s2)).norm() < 1e-12,
        "{f:?}"
    );
}

#[test]
fn hover_thrust_on_the_ground_neither_sinks_nor_climbs() {
    // Thrust exactly equal to the weight: the net vertical force is zero, the vehicle stays
    // on the ground (it rests: it is not pushed up).
    let v = Vehicle::paper();
    let mut rb = RigidBody::new(
        v,
        on_ground_at(0.0, 0.0),
        FaultSchedule::default(),
        RigidBodyOptions::default(),
    );
    for _ in 0..1000 {
        rb.step(1e-3, &Vec4::repeat(v.hover_force_n()));
    }
    assert_eq!(rb.truth().state.position_ned_m, Vector3::zeros());
    assert!(rb.truth().on_ground);
}

#[test]
fn thrust_above_weight_lifts_off_with_the_excess_acceleration() {
    let v = Vehicle::paper();
    let mut rb = RigidBody::new(
        v,
        on_ground_at(0.0, 0.0),
        FaultSchedule::default(),
        RigidBodyOptions::default(),
    );
    let cmd = Vec4::repeat(1.2 * v.hover_force_n()); // net 0.2 g up
    rb.step(1e-3, &cmd);
    assert!(!rb.truth().on_ground);
    for _ in 1..1000 {
        rb.step(1e-3, &cmd);
    }
    let h = -rb.truth().state.position_ned_m.z;
    let expect = 0.5 * 0.2 * v.gravity_m_s2 * 1.0;
    // Lift-off happens in the first step (the contact releases as soon as thrust > weight), so
    // h = a t²/2 with a = 0.2 g; measured |h − a t²/2| = 7.0e-15 m. Bound 1e-9 m.
    assert!((h - expect).abs() < 1e-9, "h = {h}, expected {expect}");
    // Airborne and accelerating: the accelerometer reads the thrust, 1.2 g.
    let f = rb.truth().specific_force_frd_m_s2;
    assert!((f.z + 1.2 * v.gravity_m_s2).abs() < 1e-12);
}

#[test]
fn dropped_vehicle_lands_without_penetrating_and_comes_to_rest() {
    let v = Vehicle::paper();
    let start = RigidState {
        position_ned_m: Vector3::new(0.0, 0.0, -2.0),
        velocity_ned_m_s: Vector3::new(1.0, 0.5, 0.0),
        attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7),
        rates_frd_rad_s: Vector3::new(0.0, 0.0, 0.3),
    };
    let mut rb = RigidBody::new(
        v,
        start,
        FaultSchedule::default(),
        RigidBodyOptions::default(),
    );
    let mut landed_at = None;
    for k in 1..=2000 {
        rb.step(1e-3, &Vec4::zeros());
        let t = rb.truth();
        assert!(
            t.state.position_ned_m.z <= 0.0,
            "penetrated at step {k}: z = {}",
            t.state.position_ned_m.z
        );
        if t.on_ground && landed_at.is_none() {
            landed_at = Some(k as f64 * 1e-3);
        }
    }
    // Free fall from 2 m takes √(2 h / g) = 0.6386 s; the contact is detected at the end of
    // the step that crosses z = 0, so within one step (1 ms) after that.
    let fall_s = (2.0 * 2.0 / v.gravity_m_s2).sqrt();
    let landed_at = landed_at.expect("never landed");
    assert!(
        landed_at >= fall_s && landed_at <= fall_s + 1e-3 + 1e-9,
        "landed at {landed_at}, fall time {fall_s}"
    );
    let s = rb.truth().state;
    assert_eq!(s.position_ned_m.z, 0.0);
    assert_eq!(s.velocity_ned_m_s, Vector3::zeros());
    assert_eq!(s.rates_frd_rad_s, Vector3::zeros());
    // Slid 1 m/s × fall time before landing, then stopped.
    assert!(
        (s.position_ned_m.x - 1.0 * landed_at).abs() < 2e-3,
        "{}",
        s.position_ned_m.x
    );
}

#[test]
fn without_ground_contact_the_vehicle_falls_through_h_zero() {
    let v = Vehicle::paper();
    let opts = RigidBodyOptions {
        ground_contact: false,
        ..RigidBodyOptions::default()
    };
    let mut rb = RigidBody::new(v, on_ground_at(0.0, 0.0), FaultSchedule::default(), opts);
    for _ in 0..100 {
        rb.step(1e-3, &Vec4::zeros());
    }
    assert!(!rb.truth().on_ground);
    assert!((rb.truth().state.position_ned_m.z - 0.5 * v.gravity_m_s2 * 0.01).abs() < 1e-12);
}
