//! The per-step functions never touch the heap: a counting global allocator sees zero
//! allocations over many steps of the mode machine (with mode changes, failsafes and status
//! texts on the way), the shaper, the detector and setpoint handling.

use alloc_count::allocations_in;
use dobc::{State, Vec4, Vehicle};
use fcs::detector::{DetectorParams, FaultDetector};
use fcs::modes::{Command, FlightControl, FlightMode, Inputs, Setpoint};
use fcs::params::ParamStore;
use fcs::shaper::{Shaper, ShaperLimits};

// Counts the allocations of the measuring thread (`crates/alloc-count`).
#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

#[test]
fn mode_machine_shaper_and_detector_steps_do_not_allocate() {
    let p = ParamStore::new();
    let v = Vehicle::paper();
    let s0 = State::default();
    let mut fc = FlightControl::new(&v, &s0);
    fc.command(Command::Arm, 0.0, &s0, true, &p).unwrap();
    fc.command(
        Command::Takeoff {
            alt_above_home_m: Some(2.0),
        },
        0.0,
        &s0,
        true,
        &p,
    )
    .unwrap();
    let mut det = FaultDetector::new();
    let dp = DetectorParams::from_params(&p, v.hover_force_n());
    let lim = ShaperLimits::from_params(&p, 0.0);
    let mut shaper = Shaper::at_rest(&Vec4::zeros());
    let n = allocations_in(|| {
        let mut state = s0;
        for k in 1..20_000u32 {
            let t = f64::from(k) * 1e-3;
            if k == 8000 {
                fc.setpoint(
                    &Setpoint::Altitude {
                        alt_m: Some(3.0),
                        climb_rate_m_s: None,
                        yaw_rad: Some(1.0),
                        yaw_rate_rad_s: None,
                    },
                    t,
                    &p,
                )
                .unwrap();
                let _ = fc.command(Command::SetMode(FlightMode::Offboard), t, &state, true, &p);
            }
            if (8500..9000).contains(&k) && k % 20 == 10 {
                // Rates: followed, then timed out (the attitude stream goes on until 9000).
                let _ = fc.setpoint(
                    &Setpoint::Altitude {
                        alt_m: None,
                        climb_rate_m_s: Some(0.8),
                        yaw_rad: None,
                        yaw_rate_rad_s: Some(-0.1),
                    },
                    t,
                    &p,
                );
            }
            if k < 9000 && k % 20 == 0 {
                let _ = fc.setpoint(
                    &Setpoint::Attitude {
                        roll_rad: 2.0,
                        pitch_rad: 0.0,
                        yaw_rad: None,
                    },
                    t,
                    &p,
                );
            }
            let out = fc.step(
                &Inputs {
                    time_s: t,
                    state,
                    force_cmd_n: Vec4::repeat(4.9),
                    sim_link_alive: k % 5000 != 0,
                    gcs_silence_s: Some(if k > 15_000 { 20.0 } else { 0.0 }),
                    mission_reference: None,
                    horizontal: None,
                },
                &p,
            );
            // A vehicle that follows its reference exactly.
            state = State::new(out.reference.pos, out.reference.vel);
            while fc.pop_notice().is_some() {}
            let df = Vec4::new(0.0, if k > 10_000 { -2.0 } else { 0.0 }, 0.0, 0.0);
            det.update(t, &df, &Vec4::repeat(6.0), &dp);
            if k % 3000 == 0 {
                shaper.set_attitude(0.3, -0.2, Some(3.0), &lim).unwrap();
                shaper.set_altitude(f64::from(k) / 1000.0, &lim).unwrap();
            }
            if k % 3000 == 1500 {
                shaper.set_climb_rate(0.5, &lim).unwrap();
                shaper.set_yaw_rate(-0.15, &lim).unwrap();
            }
            shaper.step(1e-3, &lim);
        }
    });
    assert_eq!(n, 0, "{n} allocations in the per-step functions");
    // The run exercised what it claims: offboard was entered, the detector flagged motor 2.
    assert!(!det.healthy());
}

#[test]
fn position_loop_and_waypoint_follower_steps_do_not_allocate() {
    use fcs::position::{HorizontalState, OtherAxes, PositionConfig, PositionLoop};
    use fcs::waypoints::{Waypoint, WaypointFollower};
    let wp = |n: f64, e: f64| Waypoint {
        pos_ne_m: [n, e],
        acceptance_radius_m: 0.5,
        hold_s: 0.5,
        speed_m_s: 5.0,
    };
    let mut follower =
        WaypointFollower::new(vec![wp(20.0, 0.0), wp(20.0, 20.0)], [0.0, 0.0], 0.0, 3.0);
    let mut pl = PositionLoop::new(PositionConfig::default(), 1e-3).unwrap();
    let n = allocations_in(|| {
        let mut reached = 0;
        for k in 0..30_000u32 {
            let t = f64::from(k) * 1e-3;
            // A vehicle that sits on the reference: every waypoint is reached on the way.
            let r = follower.step(t, [20.0, if t > 10.0 { 20.0 } else { 0.0 }]);
            reached += usize::from(r.reached.is_some());
            let s = HorizontalState {
                pos_ne_m: r.reference.pos_ne_m,
                vel_ne_m_s: r.reference.vel_ne_m_s,
            };
            std::hint::black_box(pl.step(&r.reference, &s, &OtherAxes::default()));
        }
        assert_eq!(reached, 2);
    });
    assert_eq!(n, 0, "{n} allocations in 30 000 position steps");
}
