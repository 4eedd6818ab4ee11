//! An uploaded mission flown in AUTO.MISSION, closed loop: `fcs` with its position loop around
//! `dobc::Dobc` on the 6-DoF rigid body (ground contact, 1 kHz), horizontal state from the
//! plant's truth. The mission is the square: takeoff to 5 m, 5 m/s, four waypoints
//! 20 m apart, land, with a 30 % abrupt loss of motor 1 on the way.

mod common;

use common::{DT, Sim};
use fcs::mission::{Action, Plan};
use fcs::modes::{Command, FlightMode, MissionProgress, Refusal};
use plant::{FaultEvent, FaultKind, FaultSchedule};

fn command(sim: &mut Sim, c: Command) -> Result<(), Refusal> {
    let (t, s) = (sim.time_s(), sim.state());
    let r = sim.fc.command(c, t, &s, true, &sim.params);
    while let Some(n) = sim.fc.pop_notice() {
        sim.notices.push(n);
    }
    r
}

const CORNERS: [[f64; 2]; 4] = [[20.0, 0.0], [20.0, 20.0], [0.0, 20.0], [0.0, 0.0]];

/// Takeoff 5 m, DO_CHANGE_SPEED 5 m/s, the four corners (0.5 m acceptance radius), then
/// `last`.
fn square(last: Action) -> Plan {
    let mut actions = vec![
        Action::Takeoff {
            ne_m: None,
            alt_m: 5.0,
        },
        Action::ChangeSpeed {
            speed_m_s: Some(5.0),
        },
    ];
    actions.extend(CORNERS.iter().map(|&ne_m| Action::Waypoint {
        ne_m,
        alt_m: 5.0,
        hold_s: 0.0,
        acceptance_radius_m: 0.5,
    }));
    actions.push(last);
    Plan { actions }
}

/// Distance of `p` from the segment a–b.
fn cross_track(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let s = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
    (p[0] - a[0] - s * dx).hypot(p[1] - a[1] - s * dy)
}

struct Flight {
    reached: Vec<u16>,
    cross_track_rms_m: f64,
    cross_track_max_m: f64,
    min_df_n: f64,
    landed_from_home_m: f64,
    disarmed: bool,
    current_at_fault: u16,
    progress: MissionProgress,
}

/// Arms on the ground, starts the mission with MISSION_START and flies until disarmed (or
/// 120 s), with `faults`.
fn fly(plan: Plan, faults: FaultSchedule, fault_at_s: f64) -> (Sim, Flight) {
    let mut sim = Sim::rigid_on_ground(faults).with_position();
    sim.run_for(0.1);
    sim.fc.set_plan(Some(plan), sim.time_s(), &sim.params);
    command(&mut sim, Command::Arm).unwrap();
    command(&mut sim, Command::MissionStart { first: None }).unwrap();
    assert_eq!(sim.fc.mode(), FlightMode::Mission);
    let mut f = Flight {
        reached: Vec::new(),
        cross_track_rms_m: 0.0,
        cross_track_max_m: 0.0,
        min_df_n: 0.0,
        landed_from_home_m: f64::NAN,
        disarmed: false,
        current_at_fault: u16::MAX,
        progress: MissionProgress::NotStarted,
    };
    let (mut sum2, mut n) = (0.0, 0usize);
    while sim.time_s() < 120.0 {
        let out = sim.step();
        if let Some(r) = out.mission.reached {
            f.reached.push(r);
        }
        f.progress = out.mission.progress;
        if f.current_at_fault == u16::MAX && sim.time_s() >= fault_at_s {
            f.current_at_fault = out.mission.current;
        }
        f.min_df_n = f.min_df_n.min(sim.status.df_hat[0]);
        // Cross-track error on the legs between corners (items 3..=5 fly from corner i−1 to
        // corner i; item 2's leg starts at home below the first corner's line).
        let c = usize::from(out.mission.current);
        if out.mode == FlightMode::Mission && (3..=5).contains(&c) {
            let e = cross_track(sim.horizontal().pos_ne_m, CORNERS[c - 3], CORNERS[c - 2]);
            sum2 += e * e;
            n += 1;
            f.cross_track_max_m = f.cross_track_max_m.max(e);
        }
        if out.just_disarmed {
            f.disarmed = true;
            break;
        }
    }
    f.cross_track_rms_m = (sum2 / n.max(1) as f64).sqrt();
    let p = sim.horizontal().pos_ne_m;
    f.landed_from_home_m = p[0].hypot(p[1]);
    (sim, f)
}

fn motor1_loss_at(start_s: f64) -> FaultSchedule {
    FaultSchedule::new(vec![FaultEvent {
        motor: 0,
        start_s,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Partial { fraction: 0.3 },
    }])
}

#[test]
fn the_square_mission_is_flown_through_a_30_percent_motor_loss_and_lands_home() {
    // The loss at 20 s: the takeoff to 5 m takes about 7 s, each 20 m leg about 6 s, so the
    // vehicle is on the second or third side then (checked below).
    let fault_at_s = 20.0;
    let (sim, f) = fly(
        square(Action::Land { ne_m: None }),
        motor1_loss_at(fault_at_s),
        fault_at_s,
    );
    eprintln!(
        "square: reached {:?}, cross-track RMS {:.4} m, max {:.4} m, ΔF̂1 {:.3} N, landed {:.4} m from home at {:.1} s, fault during item {}",
        f.reached,
        f.cross_track_rms_m,
        f.cross_track_max_m,
        f.min_df_n,
        f.landed_from_home_m,
        sim.time_s(),
        f.current_at_fault
    );
    // The fault struck mid-mission, on a corner-to-corner leg.
    assert!(
        (3..=5).contains(&f.current_at_fault),
        "the fault struck during item {}",
        f.current_at_fault
    );
    // Felt: the observer's estimate on motor 1 reaches the loss (30 % of ≈ 4.4 N hover force
    // per motor ≈ −1.3 N at hover; more while accelerating).
    assert!(f.min_df_n < -1.2, "ΔF̂1 only reached {:.2} N", f.min_df_n);
    // Handled (measured: cross-track 2.9 mm RMS, 1.9 cm at most; landed < 0.1 mm from
    // home): every item reached in order, the mission completed by landing, disarmed.
    assert_eq!(f.reached, (0..7).collect::<Vec<u16>>());
    assert!(f.disarmed, "not disarmed after the land item");
    assert_eq!(f.progress, MissionProgress::Complete);
    // The goal: cross-track error ≤ 10 cm RMS.
    assert!(
        f.cross_track_rms_m <= 0.10,
        "cross-track RMS {:.3} m",
        f.cross_track_rms_m
    );
    // Landed at the last corner, home: within the 0.5 m acceptance radius.
    assert!(
        f.landed_from_home_m < 0.5,
        "landed {:.3} m from home",
        f.landed_from_home_m
    );
    assert!(sim.has_notice("mission complete"));
}

#[test]
fn a_return_item_hands_over_to_rtl_and_the_mission_counts_as_complete() {
    let mut plan = square(Action::ReturnToLaunch);
    // Two corners only, then return from (20, 20).
    plan.actions.drain(4..6);
    let (sim, f) = fly(plan, FaultSchedule::default(), f64::INFINITY);
    assert_eq!(f.reached, vec![0, 1, 2, 3, 4]);
    assert!(f.disarmed, "RTL did not land and disarm");
    assert!(sim.has_notice("RTL: returning"));
    assert!(
        f.landed_from_home_m < 0.5,
        "landed {:.3} m from home",
        f.landed_from_home_m
    );
}

#[test]
fn refusals_change_nothing_and_a_paused_mission_resumes_at_its_item() {
    let mut sim = Sim::rigid_on_ground(FaultSchedule::default()).with_position();
    sim.run_for(0.1);
    // No mission: AUTO.MISSION and MISSION_START refused.
    assert_eq!(
        command(&mut sim, Command::MissionStart { first: None }),
        Err(Refusal::NoMission)
    );
    assert_eq!(
        command(&mut sim, Command::SetMode(FlightMode::Mission)),
        Err(Refusal::NoMission)
    );
    sim.fc
        .set_plan(Some(square(Action::Land { ne_m: None })), 0.1, &sim.params);
    // Disarmed: MISSION_START refused; selecting the mode is allowed (arming then flies it).
    assert_eq!(
        command(&mut sim, Command::MissionStart { first: None }),
        Err(Refusal::NotArmed)
    );
    assert_eq!(
        sim.fc.set_mission_current(9, sim.time_s(), &sim.params),
        Err(Refusal::NoSuchItem { seq: 9, total: 7 })
    );
    assert_eq!(
        Refusal::NoSuchItem { seq: 9, total: 7 }.text().as_str(),
        "refused: no item 9 (mission has 7)"
    );
    command(&mut sim, Command::SetMode(FlightMode::Mission)).unwrap();
    let out = sim.step();
    assert_eq!(out.mission.progress, MissionProgress::NotStarted);
    command(&mut sim, Command::Arm).unwrap();
    // Fly until the first corner is the current item and the vehicle is on its way.
    let mut out = sim.step();
    while sim.time_s() < 30.0 && !(out.mission.current == 2 && sim.horizontal().pos_ne_m[0] > 5.0) {
        out = sim.step();
    }
    assert_eq!(out.mission.progress, MissionProgress::Active);
    // Pause: POSCTL holds where it is; the mission keeps its item.
    command(&mut sim, Command::SetMode(FlightMode::PosCtl)).unwrap();
    let paused_at = sim.horizontal().pos_ne_m;
    // Measured: entered at 5 m/s, the hold overshoots to 13.7 m (3 s later) and is back
    // within 3 mm of the entry point 10 s later (hold has no braking profile yet); bound 5 cm.
    let out = sim.run_for(10.0);
    assert_eq!(out.mission.progress, MissionProgress::Paused);
    assert_eq!(out.mission.current, 2);
    let p = sim.horizontal().pos_ne_m;
    assert!(
        (p[0] - paused_at[0]).hypot(p[1] - paused_at[1]) < 0.05,
        "paused at {paused_at:?}, now {p:?}"
    );
    // Resume: item 2 again from here, and reach it.
    command(&mut sim, Command::SetMode(FlightMode::Mission)).unwrap();
    let mut reached = None;
    while sim.time_s() < 60.0 && reached.is_none() {
        reached = sim.step().mission.reached;
    }
    assert_eq!(reached, Some(2));
    let p = sim.horizontal().pos_ne_m;
    assert!((p[0] - 20.0).hypot(p[1]) <= 0.5, "at {p:?}");
    // Clearing the mission in flight holds position.
    sim.fc.set_plan(None, sim.time_s(), &sim.params);
    assert_eq!(sim.fc.mode(), FlightMode::Loiter);
    let out = sim.run_for(DT * 10.0);
    assert_eq!(out.mission.progress, MissionProgress::NoMission);
}
