//! Rate setpoints (OFFBOARD `SET_POSITION_TARGET_LOCAL_NED` with z or yaw masked: MAVSDK's
//! `set_velocity_ned` / `set_velocity_body`): the shaper follows a climb rate and a yaw rate
//! along the same C² S-curve as a position step, clamps them to the envelope, brakes on the
//! altitude envelope, and stops where it can when the rate ends; the mode machine times a
//! rate out with its stream.

mod common;

use common::{DT, Sim};
use dobc::Vec4;
use fcs::modes::{Command, Failsafe, FlightMode, Setpoint};
use fcs::params::ParamStore;
use fcs::shaper::{AxisLimits, SetpointError, Shaper, ShaperLimits, wrap_pi};
use plant::FaultSchedule;
use proptest::prelude::*;
use std::f64::consts::PI;

/// Relative slack on limits for floating-point rounding only.
const ROUND: f64 = 1e-9;

/// Cruise is exact to rounding: measured 0 in velocity and ≤ 3e-11 m/s² in acceleration
/// (the dead-beat entry's last residue, halving every sample) once the ramp is over.
const CRUISE_TOL: f64 = 1e-10;

/// Time for a jerk-limited axis to go from rest to cruise at `v` (limits `a`, `j`), in
/// continuous time: `v/a + a/j` when the acceleration limit is reached (v ≥ a²/j), else
/// `2 sqrt(v/j)`. The distance covered meanwhile is `v` times half of it (the acceleration
/// profile is symmetric), so from rest a distance `d` takes `d/v + ramp/2`.
fn ramp_time(v: f64, a: f64, j: f64) -> f64 {
    if v >= a * a / j {
        v / a + a / j
    } else {
        2.0 * (v / j).sqrt()
    }
}

/// Samples of one axis of the reference: (pos, vel, acc).
fn run(s: &mut Shaper, lim: &ShaperLimits, axis: usize, steps: usize) -> Vec<(f64, f64, f64)> {
    (0..steps)
        .map(|_| {
            let r = s.step(DT, lim);
            (r.pos[axis], r.vel[axis], r.acc[axis])
        })
        .collect()
}

/// C² and inside the limits `l` at every sample.
fn assert_shaped(t: &[(f64, f64, f64)], l: &AxisLimits) {
    for (k, &(_, v, a)) in t.iter().enumerate() {
        assert!(
            v <= l.vel_pos_max * (1.0 + ROUND) && v >= -l.vel_neg_max * (1.0 + ROUND),
            "v[{k}] = {v}"
        );
        assert!(
            a <= l.acc_pos_max * (1.0 + ROUND) && a >= -l.acc_neg_max * (1.0 + ROUND),
            "a[{k}] = {a}"
        );
        if k > 0 {
            let da = (a - t[k - 1].2).abs();
            assert!(da <= l.jerk_max * DT * (1.0 + ROUND) + 1e-15, "jerk at {k}");
        }
    }
}

fn limits() -> ShaperLimits {
    ShaperLimits::from_params(&ParamStore::new(), 0.0)
}

#[test]
fn a_climb_at_1_m_s_reaches_the_altitude_when_the_s_curve_says() {
    let lim = limits();
    let h = lim.axes[3];
    let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 0.0, 3.0));
    for &(rate, dh) in &[(1.0, 3.0), (0.5, 2.0)] {
        let h0 = s.reference().pos[3];
        let c = s.set_climb_rate(rate, &lim).unwrap();
        assert!(!c.any(), "{rate} m/s is inside the envelope");
        let t = run(&mut s, &lim, 3, 12_000);
        assert_shaped(&t, &h);
        let k = t
            .iter()
            .position(|&(x, _, _)| x >= h0 + dh)
            .expect("reached");
        let expected = dh / rate + ramp_time(rate, h.acc_pos_max, h.jerk_max) / 2.0;
        // Measured: 0 ms (1 m/s) and 0.45 ms (0.5 m/s) off the continuous-time value; one
        // sample is the resolution.
        assert!(
            ((k + 1) as f64 * DT - expected).abs() <= 1.5 * DT,
            "{rate} m/s: {dh} m up after {} s, expected {expected} s",
            (k + 1) as f64 * DT
        );
        // Cruise is exactly at the rate once the ramp is over (the dead-beat entry lands on it).
        let ramp = ramp_time(rate, h.acc_pos_max, h.jerk_max);
        let k_cruise = ((ramp + 0.01) / DT) as usize;
        assert!(
            t[k_cruise..]
                .iter()
                .all(|&(_, v, a)| (v - rate).abs() <= CRUISE_TOL && a.abs() <= CRUISE_TOL),
            "{rate} m/s: cruise not exact"
        );
        // The next rate continues from this one: stop first.
        s.set_climb_rate(0.0, &lim).unwrap();
        run(&mut s, &lim, 3, 3000);
        assert!(s.axis(3).v == 0.0 && s.axis(3).a == 0.0);
    }
}

#[test]
fn rates_beyond_the_envelope_are_clamped_to_it_and_non_finite_ones_refused() {
    let lim = limits();
    let h = lim.axes[3];
    let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 0.0, 20.0));
    assert!(s.set_climb_rate(3.0, &lim).unwrap().rate);
    assert_eq!(s.climb_rate(), Some(h.vel_pos_max));
    let t = run(&mut s, &lim, 3, 4000);
    assert_shaped(&t, &h);
    let v = t.last().unwrap().1;
    assert!(
        (v - h.vel_pos_max).abs() <= CRUISE_TOL,
        "climbs at {v}, not MPC_Z_VEL_MAX_UP"
    );
    assert!(s.set_climb_rate(-2.0, &lim).unwrap().rate);
    let t = run(&mut s, &lim, 3, 6000);
    assert_shaped(&t, &h);
    let v = t.last().unwrap().1;
    assert!(
        (v + h.vel_neg_max).abs() <= CRUISE_TOL,
        "descends at {v}, not MPC_Z_VEL_MAX_DN"
    );
    // Yaw: ±MC_YAWRATE_MAX.
    assert!(s.set_yaw_rate(-1.0, &lim).unwrap().rate);
    assert_eq!(s.yaw_rate(), Some(-lim.axes[2].vel_neg_max));
    assert!(!s.set_yaw_rate(0.1, &lim).unwrap().any());
    // Non-finite rates change nothing.
    let before = s;
    assert_eq!(
        s.set_climb_rate(f64::NAN, &lim),
        Err(SetpointError::NonFinite("climb rate"))
    );
    assert_eq!(
        s.set_yaw_rate(f64::INFINITY, &lim),
        Err(SetpointError::NonFinite("yaw rate"))
    );
    assert_eq!(s, before, "a refused rate changed the shaper");
}

#[test]
fn a_climb_brakes_onto_the_altitude_envelope_and_a_descent_onto_home() {
    let p = ParamStore::new();
    let lim = ShaperLimits::from_params(&p, 1.0); // home at 1 m: envelope [1, 51] m
    let h = lim.axes[3];
    let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 0.0, 47.0));
    s.set_climb_rate(1.0, &lim).unwrap();
    let t = run(&mut s, &lim, 3, 10_000);
    assert_shaped(&t, &h);
    // The dead-beat finish may pass its target by J dt³ and reverse by J dt² (as for a
    // position step; measured 0.9 nm and 0.9 µm/s here).
    let (over, back) = (h.jerk_max * DT * DT * DT, h.jerk_max * DT * DT);
    assert!(
        t.iter().all(|&(x, _, _)| x <= lim.alt_max_m + over),
        "passed the envelope"
    );
    assert!(t.iter().all(|&(_, v, _)| v >= -back), "reversed");
    assert!(
        t.iter().any(|&(_, v, _)| (v - 1.0).abs() <= CRUISE_TOL),
        "climbed at the rate"
    );
    assert_eq!(*t.last().unwrap(), (lim.alt_max_m, 0.0, 0.0));
    // Still commanded: it stays there.
    assert_eq!(s.climb_rate(), Some(1.0));
    s.set_climb_rate(-0.5, &lim).unwrap();
    let t = run(&mut s, &lim, 3, 110_000);
    assert_shaped(&t, &h);
    assert!(
        t.iter().all(|&(x, _, _)| x >= lim.alt_min_m - over),
        "passed home"
    );
    assert!(t.iter().all(|&(_, v, _)| v <= back), "reversed");
    assert_eq!(*t.last().unwrap(), (lim.alt_min_m, 0.0, 0.0));
}

#[test]
fn a_zero_rate_or_hold_stops_without_reversing_and_a_position_ends_the_rate() {
    let lim = limits();
    let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 0.0, 5.0));
    s.set_climb_rate(1.0, &lim).unwrap();
    s.set_yaw_rate(0.2, &lim).unwrap();
    run(&mut s, &lim, 3, 6000);
    let predicted = s.axis(3).stop_position(&lim.axes[3]);
    s.set_climb_rate(0.0, &lim).unwrap();
    let t = run(&mut s, &lim, 3, 3000);
    assert!(
        t.iter()
            .all(|&(_, v, _)| v >= -lim.axes[3].jerk_max * DT * DT)
    );
    assert_eq!(*t.last().unwrap(), (predicted, 0.0, 0.0));
    // Repeating the zero rate (a stream of set_velocity_ned(0, 0, 0, …)) keeps it there.
    for _ in 0..100 {
        s.set_climb_rate(0.0, &lim).unwrap();
        s.step(DT, &lim);
    }
    assert_eq!(s.axis(3).x, predicted);
    // Yaw: hold ends the rate.
    assert_eq!(s.axis(2).v, 0.2);
    s.hold(&lim);
    assert_eq!((s.yaw_rate(), s.climb_rate()), (None, None));
    let t = run(&mut s, &lim, 2, 20_000);
    assert!(
        t.iter()
            .all(|&(_, v, _)| v >= -lim.axes[2].jerk_max * DT * DT)
    );
    assert!(s.axis(2).is_settled(0.0));
    // A position target replaces a rate.
    s.set_climb_rate(-0.5, &lim).unwrap();
    run(&mut s, &lim, 3, 500);
    s.set_altitude(7.0, &lim).unwrap();
    assert_eq!(s.climb_rate(), None);
    run(&mut s, &lim, 3, 10_000);
    assert_eq!(s.axis(3).x, 7.0);
}

#[test]
fn a_yaw_rate_turns_at_that_rate_through_the_wrap() {
    let lim = limits();
    let y = lim.axes[2];
    for &rate in &[0.1f64, -0.2] {
        let psi0 = 2.5 * rate.signum();
        let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, psi0, 1.0));
        s.set_yaw_rate(rate, &lim).unwrap();
        let t = run(&mut s, &lim, 2, 40_000);
        let mut unwrapped = psi0;
        for (k, &(x, v, a)) in t.iter().enumerate() {
            assert!(x > -PI && x <= PI, "yaw {x} not wrapped");
            assert!(v.abs() <= rate.abs() * (1.0 + ROUND) && a.abs() <= y.acc_pos_max);
            let prev = if k == 0 { psi0 } else { t[k - 1].0 };
            unwrapped += wrap_pi(x - prev);
        }
        // 40 s at the rate after the ramp: ψ0 + rate (T − ramp/2), through ±π.
        let ramp = ramp_time(rate.abs(), y.acc_pos_max, y.jerk_max);
        let expected = psi0 + rate * (40.0 - ramp / 2.0);
        assert!(expected.abs() > PI, "the test crosses the wrap");
        // Measured: 3e-12 and 1.3e-11 rad (the ramp's switching instants fall on samples here).
        assert!(
            (unwrapped - expected).abs() < 1e-9,
            "{rate} rad/s: turned to {unwrapped}, expected {expected}"
        );
        assert!(
            (t.last().unwrap().1 - rate).abs() <= CRUISE_TOL,
            "cruise not exact"
        );
    }
}

fn climb(rate: f64) -> Setpoint {
    Setpoint::Altitude {
        alt_m: None,
        climb_rate_m_s: Some(rate),
        yaw_rad: None,
        yaw_rate_rad_s: None,
    }
}

fn stream(sim: &mut Sim, sp: Setpoint) {
    let t = sim.time_s();
    let p = sim.params.clone();
    sim.fc.setpoint(&sp, t, &p).unwrap();
}

/// The paper plant hovering at 3 m in OFFBOARD, entered with a stream of `sp`.
fn offboard_with(sp: Setpoint) -> Sim {
    let mut sim = Sim::paper_hover(3.0, FaultSchedule::default());
    sim.run_for(0.1);
    stream(&mut sim, sp);
    let (t, s, p) = (sim.time_s(), sim.state(), sim.params.clone());
    sim.fc
        .command(Command::SetMode(FlightMode::Offboard), t, &s, true, &p)
        .unwrap();
    sim
}

#[test]
fn offboard_flies_a_climb_rate_and_holds_where_it_stops_when_the_stream_stops() {
    let mut sim = offboard_with(climb(1.0));
    let h0 = sim.state().xi1[3];
    // 4 s of climb-rate setpoints at 20 Hz.
    let mut last_sp = 0.0;
    for k in 0..4000 {
        if k % 50 == 0 {
            stream(&mut sim, climb(1.0));
            last_sp = sim.time_s();
        }
        let out = sim.step();
        assert_eq!(out.mode, FlightMode::Offboard);
    }
    let r = *sim.fc.reference();
    assert!(
        (r.vel[3] - 1.0).abs() <= CRUISE_TOL,
        "the reference climbs at {}",
        r.vel[3]
    );
    // The vehicle follows: climbed 4 − ramp/2 = 3.5 m, at 1 m/s. Measured on the paper plant:
    // 1.0 mm above and 1.5 µm/s below (the reference itself is exact to 1e-13 m).
    let s = sim.state();
    assert!(
        (s.xi1[3] - (h0 + 3.5)).abs() < 0.005,
        "climbed to {}",
        s.xi1[3]
    );
    assert!((s.xi2[3] - 1.0).abs() < 1e-4, "climb rate {}", s.xi2[3]);
    // The stream stops: hold within COM_OF_LOSS_T, the altitude comes to rest without
    // reversing where the reference could stop.
    let mut hold_at = None;
    let mut stop = 0.0;
    for _ in 0..1000 {
        let out = sim.step();
        if out.mode == FlightMode::AltCtl {
            assert_eq!(out.failsafe, Some(Failsafe::OffboardLoss));
            hold_at = Some(sim.time_s());
            stop = sim.fc.targets()[3];
            break;
        }
    }
    // Measured: 0.302 s (COM_OF_LOSS_T is 0.3 as f32, then the next sample).
    let delay = hold_at.expect("no fallback") - last_sp;
    assert!(
        delay > 0.29 && delay <= 0.3 + 3.0 * DT,
        "held after {delay} s"
    );
    let back = sim.params.f64(fcs::params::Param::MPC_JERK_AUTO) * DT * DT;
    for _ in 0..5000 {
        sim.step();
        let r = sim.fc.reference();
        assert!(
            r.vel[3] >= -back,
            "the altitude reference reversed: {}",
            r.vel[3]
        );
    }
    let r = *sim.fc.reference();
    assert_eq!((r.pos[3], r.vel[3]), (stop, 0.0));
    // Measured: 0.1 µm from the held altitude 5 s later.
    assert!((sim.state().xi1[3] - stop).abs() < 1e-5);
}

#[test]
fn a_rate_no_setpoint_repeats_stops_while_the_attitude_stream_goes_on() {
    let mut sim = offboard_with(climb(0.8));
    let level = Setpoint::Attitude {
        roll_rad: 0.0,
        pitch_rad: 0.0,
        yaw_rad: None,
    };
    let mut last_rate = 0.0;
    for k in 0..2000 {
        if k % 50 == 0 {
            stream(&mut sim, climb(0.8));
            last_rate = sim.time_s();
        }
        if k % 50 == 25 {
            stream(&mut sim, level);
        }
        sim.step();
    }
    let v = sim.fc.reference().vel[3];
    assert!(
        (v - 0.8).abs() <= CRUISE_TOL,
        "both streams: climbing at {v}"
    );
    // Only the attitude stream goes on: still OFFBOARD, the climb stops COM_OF_LOSS_T after
    // its last setpoint.
    let mut stopped_at = None;
    for k in 0..5000 {
        if k % 50 == 25 {
            stream(&mut sim, level);
        }
        let out = sim.step();
        assert_eq!(out.mode, FlightMode::Offboard);
        if stopped_at.is_none() && sim.fc.reference().vel[3] < 0.8 - CRUISE_TOL {
            stopped_at = Some(sim.time_s());
        }
    }
    // Measured: 0.302 s, as the stream's own timeout.
    let delay = stopped_at.expect("the climb went on") - last_rate;
    assert!(
        delay > 0.29 && delay <= 0.3 + 3.0 * DT,
        "stopped after {delay} s"
    );
    let r = *sim.fc.reference();
    assert_eq!((r.vel[3], r.acc[3]), (0.0, 0.0));
}

#[test]
fn offboard_flies_a_yaw_rate_and_a_stale_rate_does_not_seed_offboard() {
    let yaw_rate = |r: f64| Setpoint::Altitude {
        alt_m: None,
        climb_rate_m_s: None,
        yaw_rad: None,
        yaw_rate_rad_s: Some(r),
    };
    let mut sim = offboard_with(yaw_rate(0.1));
    for k in 0..6000 {
        if k % 50 == 0 {
            stream(&mut sim, yaw_rate(0.1));
        }
        sim.step();
    }
    let r = *sim.fc.reference();
    assert!(
        (r.vel[2] - 0.1).abs() <= CRUISE_TOL,
        "turning at {}",
        r.vel[2]
    );
    // Measured: 2.6e-5 rad/s off on the paper plant.
    assert!((sim.state().xi2[2] - 0.1).abs() < 1e-4);
    // Out of OFFBOARD (hold), the rate ends; back in later with only an old rate recorded:
    // the rate is not resumed.
    let (t, s, p) = (sim.time_s(), sim.state(), sim.params.clone());
    sim.fc
        .command(Command::SetMode(FlightMode::AltCtl), t, &s, true, &p)
        .unwrap();
    sim.run_for(10.0);
    assert_eq!(sim.fc.reference().vel[2], 0.0);
    stream(
        &mut sim,
        Setpoint::Attitude {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: None,
        },
    );
    let (t, s) = (sim.time_s(), sim.state());
    sim.fc
        .command(Command::SetMode(FlightMode::Offboard), t, &s, true, &p)
        .unwrap();
    sim.run_for(0.2);
    let r = *sim.fc.reference();
    assert_eq!((r.vel[2], r.acc[2]), (0.0, 0.0), "a stale rate resumed");
}

#[test]
fn non_finite_rates_are_refused_and_clamped_ones_say_so() {
    let mut sim = Sim::paper_hover(3.0, FaultSchedule::default());
    let (t, p) = (sim.time_s(), sim.params.clone());
    assert_eq!(
        sim.fc.setpoint(&climb(f64::NAN), t, &p),
        Err(SetpointError::NonFinite("climb rate"))
    );
    assert_eq!(
        sim.fc.setpoint(
            &Setpoint::Altitude {
                alt_m: None,
                climb_rate_m_s: None,
                yaw_rad: None,
                yaw_rate_rad_s: Some(f64::NEG_INFINITY),
            },
            t,
            &p
        ),
        Err(SetpointError::NonFinite("yaw rate"))
    );
    let out = sim.fc.setpoint(&climb(5.0), t, &p).unwrap();
    assert!(!out.applied && out.clamped.rate);
    sim.run_for(0.01);
    assert!(sim.has_notice("setpoint clamped: rate outside envelope"));
}

#[derive(Debug, Clone, Copy)]
enum Op {
    Climb(f64),
    YawRate(f64),
    Altitude(f64),
    Yaw(f64),
    Hold,
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (-3.0..3.0f64).prop_map(Op::Climb),
        (-1.0..1.0f64).prop_map(Op::YawRate),
        (-5.0..60.0f64).prop_map(Op::Altitude),
        (-4.0..4.0f64).prop_map(Op::Yaw),
        Just(Op::Hold),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Rates and positions mixed at random instants: the reference stays C², inside the
    /// velocity, acceleration and jerk limits and inside the altitude envelope, whatever the
    /// state a change catches it in.
    #[test]
    fn mixed_rate_and_position_setpoints_stay_shaped_and_in_the_envelope(
        ops in proptest::collection::vec((op(), 1usize..3000), 1..12),
        h0 in 0.0..50.0f64,
    ) {
        let lim = limits();
        let mut s = Shaper::at_rest(&Vec4::new(0.0, 0.0, 0.0, h0));
        let over = lim.axes[3].jerk_max * DT * DT * DT;
        for (op, steps) in ops {
            match op {
                Op::Climb(r) => { s.set_climb_rate(r, &lim).unwrap(); }
                Op::YawRate(r) => { s.set_yaw_rate(r, &lim).unwrap(); }
                Op::Altitude(h) => { s.set_altitude(h, &lim).unwrap(); }
                Op::Yaw(y) => { s.set_yaw(y).unwrap(); }
                Op::Hold => s.hold(&lim),
            }
            let refs: Vec<_> = (0..steps).map(|_| s.step(DT, &lim)).collect();
            let axis = |i: usize| -> Vec<(f64, f64, f64)> {
                refs.iter().map(|r| (r.pos[i], r.vel[i], r.acc[i])).collect()
            };
            assert_shaped(&axis(2), &lim.axes[2]);
            assert_shaped(&axis(3), &lim.axes[3]);
            for r in &refs {
                prop_assert!(
                    r.pos[3] >= lim.alt_min_m - over && r.pos[3] <= lim.alt_max_m + over,
                    "h = {}", r.pos[3]
                );
                prop_assert!(r.pos[2] > -PI && r.pos[2] <= PI, "yaw {} not wrapped", r.pos[2]);
            }
        }
    }
}
