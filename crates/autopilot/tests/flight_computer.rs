//! The flight computer with ground-station requests, in one process and without sockets
//! (`link::gcs::Loopback`), flying the rigid body of `sil up`'s built-in scenario.

use autopilot::flight_computer::{FlightComputer, Start, initial_params};
use dobc::Law;
use link::gcs::{Event, Loopback, Px4Mode, Request, Setpoint, Snapshot, VehicleCommand};
use link::{CommandOutcome, FailureCommand, Motors};
use plant::{FaultEvent, FaultKind, Plant};
use scenario::Scenario;

struct Sim {
    scenario: Scenario,
    plant: Box<dyn Plant + Send>,
    fc: FlightComputer,
    gcs: Loopback,
    k: u64,
    forwarded: Vec<FailureCommand>,
    last_force_n: dobc::Vec4,
    events: Vec<Event>,
    snapshots: Vec<Snapshot>,
}

impl Sim {
    fn new() -> Self {
        let scenario =
            Scenario::from_toml_str(sil::up::INTERACTIVE_SCENARIO, "interactive.toml").unwrap();
        let (params, problems) = initial_params(&scenario, Law::Dobc);
        assert!(problems.is_empty(), "{problems:?}");
        // Snapshots every 20 ms of autopilot time, as the default DF stream needs.
        let (port, gcs) = Loopback::new(20_000);
        let fc = FlightComputer::new(
            &scenario,
            scenario.rate_hz,
            params,
            Start::Ground,
            Some(port),
        );
        Self {
            plant: scenario.build_plant(),
            scenario,
            fc,
            gcs,
            k: 0,
            forwarded: Vec::new(),
            last_force_n: dobc::Vec4::zeros(),
            events: Vec::new(),
            snapshots: Vec::new(),
        }
    }

    fn t_s(&self) -> f64 {
        self.k as f64 * self.scenario.dt_s
    }

    /// One control step: drain requests, step, apply the forces to the plant.
    fn step(&mut self) {
        let forwarded = &mut self.forwarded;
        self.fc
            .poll_with(&mut |c| {
                forwarded.push(*c);
                Ok(true)
            })
            .unwrap();
        let state = self.plant.truth().state;
        let s = self.fc.step(self.t_s(), &state);
        self.last_force_n = s.status.force_n;
        self.plant.step(self.scenario.dt_s, &s.status.force_n);
        self.k += 1;
        self.events.extend(self.gcs.events());
        self.snapshots.extend(self.gcs.snapshots());
    }

    fn run_s(&mut self, seconds: f64) {
        let n = (seconds / self.scenario.dt_s).round() as u64;
        for _ in 0..n {
            self.step();
        }
    }

    fn acks(&self) -> Vec<(u16, CommandOutcome)> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::CommandAck { ticket, outcome } => Some((ticket.command_id(), *outcome)),
                _ => None,
            })
            .collect()
    }

    fn texts(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::StatusText { text, .. } => Some(text.as_str().to_owned()),
                _ => None,
            })
            .collect()
    }

    fn altitude_m(&self) -> f64 {
        -self.plant.truth().state.position_ned_m.z
    }

    fn last(&self) -> Snapshot {
        *self.snapshots.last().expect("snapshots")
    }
}

#[test]
fn on_the_ground_disarmed_and_takeoff_is_refused_until_armed() {
    let mut sim = Sim::new();
    sim.run_s(0.5);
    let s = sim.last();
    assert!(!s.armed);
    assert_eq!(s.mode, Px4Mode::ALTCTL);
    assert_eq!(s.landed, link::gcs::LandedState::OnGround);
    assert!(s.prearm_ok);
    assert_eq!(sim.last_force_n, dobc::Vec4::zeros(), "disarmed: no force");
    assert!(sim.altitude_m().abs() < 1e-9);
    // 25 snapshots in 0.5 s: one per 20 ms of autopilot time.
    assert!(
        (25..=26).contains(&sim.snapshots.len()),
        "{}",
        sim.snapshots.len()
    );

    sim.gcs.command(VehicleCommand::Takeoff {
        altitude_m: Some(2.0),
    });
    sim.run_s(0.01);
    assert_eq!(sim.acks(), vec![(22, CommandOutcome::Denied)]);
    assert!(
        sim.texts().iter().any(|t| t == "refused: not armed"),
        "{:?}",
        sim.texts()
    );
}

#[test]
fn takeoff_hold_fault_detected_law_switch_at_the_next_step_and_land() {
    let mut sim = Sim::new();
    sim.run_s(0.1);
    sim.gcs.command(VehicleCommand::Arm { force: false });
    sim.gcs.command(VehicleCommand::Takeoff {
        altitude_m: Some(2.0),
    });
    sim.run_s(10.0);
    assert_eq!(
        sim.acks(),
        vec![
            (400, CommandOutcome::Accepted),
            (22, CommandOutcome::Accepted)
        ]
    );
    let s = sim.last();
    assert!(s.armed && s.mode == Px4Mode::ALTCTL, "{s:?}");
    assert!(
        (sim.altitude_m() - 2.0).abs() < 0.01,
        "{}",
        sim.altitude_m()
    );

    // A 30 % loss on motor 2, applied in the plant (the autopilot never sees it): the
    // detector names motor 2 within 0.3 s of onset and the snapshot's health follows.
    let onset_s = sim.t_s();
    sim.plant.faults_mut().inject(FaultEvent {
        motor: 1,
        start_s: onset_s,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Partial { fraction: 0.3 },
    });
    let n0 = sim.events.len();
    let mut detected_at = None;
    for _ in 0..3000 {
        sim.step();
        if detected_at.is_none()
            && sim.events[n0..]
                .iter()
                .any(|e| matches!(e, Event::StatusText { text, .. } if text.as_str().starts_with("motor 2: thrust loss")))
        {
            detected_at = Some(sim.t_s());
        }
    }
    let delay_s = detected_at.expect("motor 2 reported") - onset_s;
    eprintln!(
        "30 % abrupt loss on motor 2 at hover: reported {:.0} ms after onset",
        delay_s * 1e3
    );
    assert!(delay_s <= 0.3, "detection delay {delay_s} s");
    assert_eq!(sim.last().motor_fault, [false, true, false, false]);
    assert!(!sim.last().motors_healthy());
    assert!(
        (sim.altitude_m() - 2.0).abs() < 0.05,
        "{}",
        sim.altitude_m()
    );
    let df2 = sim.last().df_hat_n[1];
    assert!(
        (df2 + 0.3 * sim.last_force_n[1]).abs() < 0.05,
        "ΔF̂2 = {df2}, F2 = {}",
        sim.last_force_n[1]
    );

    // DOBC_EN = 0 from the next step: motor 2's command drops by the compensation −ΔF̂2.
    let before = sim.last_force_n[1];
    let en = fcs::params::index_of("DOBC_EN").unwrap();
    assert!(sim.gcs.request(Request::Param {
        index: en,
        value: 0.0
    }));
    sim.step();
    let jump = before - sim.last_force_n[1];
    assert!(
        (jump - (-df2)).abs() < 0.1,
        "F2 {before} → {} (ΔF̂2 = {df2})",
        sim.last_force_n[1]
    );
    assert_eq!(sim.fc.law(), Law::Backstepping);
    assert!(sim.gcs.request(Request::Param {
        index: en,
        value: 1.0
    }));
    sim.run_s(3.0);
    assert!((sim.altitude_m() - 2.0).abs() < 0.05);

    // A setpoint outside OFFBOARD is recorded, not flown; AUTO.LAND lands and disarms.
    sim.gcs.request(Request::Setpoint {
        origin: *sim.gcs.command(VehicleCommand::Land).origin(),
        setpoint: Setpoint::Position {
            altitude_m: Some(5.0),
            climb_rate_m_s: None,
            yaw_rad: None,
            yaw_rate_rad_s: None,
        },
    });
    sim.run_s(15.0);
    let s = sim.last();
    assert!(!s.armed, "disarmed on touchdown: {s:?}");
    assert!(sim.altitude_m() < 0.01);
    assert!(
        sim.texts().iter().any(|t| t == "landed, disarmed"),
        "{:?}",
        sim.texts()
    );
}

#[test]
fn failure_injections_are_forwarded_and_the_plant_answer_relayed() {
    let mut sim = Sim::new();
    sim.run_s(0.1);
    let c = FailureCommand::Inject {
        motors: Motors::One(1),
        kind: FaultKind::Partial { fraction: 0.3 },
        ramp_s: 0.0,
    };
    let ticket = sim.gcs.command(VehicleCommand::InjectFailure(c));
    sim.step();
    assert_eq!(sim.forwarded, vec![c]);
    assert!(sim.acks().is_empty(), "answered when the plant answers");
    sim.fc.plant_ack(CommandOutcome::Accepted);
    sim.step();
    assert_eq!(
        sim.acks(),
        vec![(ticket.command_id(), CommandOutcome::Accepted)]
    );
}

#[test]
fn offboard_stream_liveness_is_kept_on_the_wall_clock_when_the_sim_runs_faster() {
    let mut sim = Sim::new();
    sim.run_s(0.1);
    sim.gcs.command(VehicleCommand::Arm { force: false });
    sim.gcs.command(VehicleCommand::Takeoff {
        altitude_m: Some(2.0),
    });
    sim.run_s(8.0);
    let origin = *sim
        .gcs
        .command(VehicleCommand::SetMode(Px4Mode::ALTCTL))
        .origin();
    let up = Setpoint::Position {
        altitude_m: Some(3.0),
        climb_rate_m_s: None,
        yaw_rad: None,
        yaw_rate_rad_s: None,
    };
    sim.gcs.request(Request::Setpoint {
        origin,
        setpoint: up,
    });
    sim.gcs.command(VehicleCommand::SetMode(Px4Mode::OFFBOARD));
    // One setpoint, then 4 s of autopilot time in a few milliseconds of wall time: a ground
    // tool streaming at wall rate could not have sent more, and the stream is alive.
    let t0 = std::time::Instant::now();
    sim.run_s(4.0);
    assert!(
        t0.elapsed().as_secs_f64() < 0.25,
        "the test needs the sim faster than real time"
    );
    assert_eq!(sim.last().mode, Px4Mode::OFFBOARD, "{:?}", sim.texts());
    assert!(
        (sim.altitude_m() - 3.0).abs() < 0.02,
        "{}",
        sim.altitude_m()
    );
    // Silent for longer than COM_OF_LOSS_T (0.3 s) of wall time and of autopilot time: lost.
    std::thread::sleep(std::time::Duration::from_millis(400));
    sim.run_s(0.5);
    // COM_OBL_ACT 1: hold position (AUTO.LOITER).
    assert_eq!(sim.last().mode, Px4Mode::new(4, 3));
    assert!(
        sim.texts()
            .iter()
            .any(|t| t == "failsafe: offboard lost, holding"),
        "{:?}",
        sim.texts()
    );
}

#[test]
fn loading_the_parameter_file_sweeps_temporaries_of_killed_writers() {
    // A SIGKILL between write and rename leaves `.params.txt.tmp<pid>`; the next start removes
    // it (its writer is dead) and says so, and reads the real file as before.
    let scenario =
        Scenario::from_toml_str(sil::up::INTERACTIVE_SCENARIO, "interactive.toml").unwrap();
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("params.txt");
    let mut saved = fcs::params::ParamStore::new();
    saved.set("DOBC_EN", 0.0).unwrap();
    std::fs::write(&path, saved.to_text()).unwrap();
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let dead = child.id();
    assert!(child.wait().unwrap().success());
    let stale = d.path().join(format!(".params.txt.tmp{dead}"));
    std::fs::write(&stale, "DOBC_EN 1\nhalf a li").unwrap();

    let (params, problems) =
        autopilot::flight_computer::load_params(&scenario, Law::Dobc, Some(&path)).unwrap();
    assert!(!stale.exists(), "stale temporary kept: {problems:?}");
    assert!(
        problems
            .iter()
            .any(|p| p.contains("removed 1 stale temporary")),
        "{problems:?}"
    );
    assert_eq!(
        params.get("DOBC_EN"),
        Some(0.0),
        "the real file was not the one read"
    );
    // A law switched off in an earlier session is said at start, not flown silently.
    assert!(
        problems
            .iter()
            .any(|p| p.contains("differs from the scenario")
                && p.contains("DOBC_EN=0 (scenario: 1)")),
        "{problems:?}"
    );
}

/// The OFFBOARD keep-alive with two streams (attitude and a climb rate) when the lockstep runs
/// faster than the ground tool streams: both kinds are re-applied, so the climb rate is not
/// timed out while its stream is alive on the wall clock.
#[test]
fn attitude_and_climb_rate_streams_are_both_kept_alive() {
    let mut sim = Sim::new();
    sim.run_s(0.1);
    sim.gcs.command(VehicleCommand::Arm { force: false });
    sim.gcs.command(VehicleCommand::Takeoff {
        altitude_m: Some(2.0),
    });
    sim.run_s(8.0);
    assert_eq!(sim.last().mode, Px4Mode::ALTCTL, "takeoff complete");
    let origin = *sim
        .gcs
        .command(VehicleCommand::SetMode(Px4Mode::ALTCTL))
        .origin();
    // One setpoint of each kind, the climb rate first: the attitude is the newest.
    for setpoint in [
        Setpoint::Position {
            altitude_m: None,
            climb_rate_m_s: Some(0.5),
            yaw_rad: None,
            yaw_rate_rad_s: None,
        },
        Setpoint::Attitude {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            yaw_rad: 0.0,
            q_wxyz: [1.0, 0.0, 0.0, 0.0],
            thrust: None,
        },
    ] {
        sim.gcs.request(Request::Setpoint { origin, setpoint });
    }
    sim.gcs.command(VehicleCommand::SetMode(Px4Mode::OFFBOARD));
    // 2 s of autopilot time in a few milliseconds of wall time: both streams are alive, and
    // the climb rate (COM_OF_LOSS_T = 0.3 s of its own) goes on.
    let t0 = std::time::Instant::now();
    sim.run_s(2.0);
    assert!(
        t0.elapsed().as_secs_f64() < 0.25,
        "the test needs the sim faster than real time"
    );
    let s = sim.last();
    assert_eq!(s.mode, Px4Mode::OFFBOARD);
    assert!(
        (s.target_climb_rate_m_s - 0.5).abs() < 1e-9,
        "climb rate reference {} after 2 s",
        s.target_climb_rate_m_s
    );
    // The rigid body follows: measured vz = −0.49997 m/s.
    assert!(
        (s.velocity_ned_m_s[2] + 0.5).abs() < 1e-3,
        "vz {}",
        s.velocity_ned_m_s[2]
    );
}

/// A scenario flying positions, armed in AUTO.MISSION as `sil run` starts it, without ground
/// stations: the position loop sets φd, θd from the received state and is logged per step.
fn fly_mission(name: &str, seconds: f64) -> Vec<autopilot::flight_computer::ControlStep> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(format!("{name}.toml"));
    let scenario = Scenario::load(&path).unwrap();
    let (params, _) = initial_params(&scenario, Law::Dobc);
    let mut fc = FlightComputer::new(&scenario, scenario.rate_hz, params, Start::Mission, None);
    let mut plant = scenario.build_plant();
    let n = (seconds / scenario.dt_s).round() as u64;
    (0..=n)
        .map(|k| {
            let s = fc.step(k as f64 * scenario.dt_s, &plant.truth().state);
            plant.step(scenario.dt_s, &s.status.force_n);
            s
        })
        .collect()
}

#[test]
fn a_waypoint_scenario_flies_the_position_loop_in_auto_mission() {
    // The square mission's first leg: 20 m north at 5 m/s, waypoint 1 reached at 7.646 s and
    // held for 1 s (`sil batch scenarios/square-mission.toml`, metrics.json).
    let steps = fly_mission("square-mission", 8.0);
    assert!(steps.iter().all(|s| s.armed && s.position.is_some()));
    let last = steps.last().unwrap().position.unwrap();
    // The vehicle went where the loop sent it: at the first waypoint, holding.
    assert!(
        (last.pos_ne_m[0] - 20.0).abs() < 0.05 && last.pos_ne_m[1].abs() < 0.05,
        "{:?}",
        last.pos_ne_m
    );
    let reached: Vec<_> = steps.iter().filter_map(|s| s.position?.reached).collect();
    assert_eq!(reached, [0], "waypoint 1 reached once");
    // Flying north means pitching nose down (θd < 0) during the acceleration.
    let min_pitch = steps.iter().map(|s| s.reference.pos[1]).fold(0.0, f64::min);
    assert!(min_pitch < -0.05, "θd min {min_pitch} rad");
}

#[test]
fn an_attitude_scenario_logs_no_position_loop() {
    let steps = fly_mission("paper", 0.1);
    assert!(steps.iter().all(|s| s.position.is_none()));
}

#[test]
fn a_parameter_file_edited_by_hand_is_flown_and_said_to_be_edited() {
    // A user changes one value of params.txt in an editor: the checksum no longer matches, and
    // the autopilot must still start from the file (every value checked), saying it was edited.
    let scenario =
        Scenario::from_toml_str(sil::up::INTERACTIVE_SCENARIO, "interactive.toml").unwrap();
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("params.txt");
    let written = fcs::params::ParamStore::new().to_text();
    let a2 = written
        .lines()
        .find(|l| l.starts_with("DOBC_A2 "))
        .unwrap()
        .to_owned();
    std::fs::write(&path, written.replacen(&a2, "DOBC_A2 15", 1)).unwrap();
    let (params, problems) =
        autopilot::flight_computer::load_params(&scenario, Law::Dobc, Some(&path)).unwrap();
    assert_eq!(params.get("DOBC_A2"), Some(15.0), "{problems:?}");
    assert!(
        problems.iter().any(|p| p.contains("edited by hand")),
        "{problems:?}"
    );
    // Cut inside its last line (a write that did not finish): refused, the autopilot does
    // not start on half a file.
    let cut = &written[..written.len() - 5];
    std::fs::write(&path, cut).unwrap();
    let e = autopilot::flight_computer::load_params(&scenario, Law::Dobc, Some(&path))
        .expect_err("a file cut short was loaded");
    assert!(format!("{e:#}").contains("cut short"), "{e:#}");
}

#[test]
fn the_yaw_reference_is_taken_relative_to_the_heading_at_arming() {
    // RotorPy's case: the plant starts facing east while the scenario starts (and references)
    // yaw 0. The flight computer flies the scenario's file; the plant is the same scenario
    // started at ψ = π/2.
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/rotorpy.toml");
    let scenario = Scenario::load(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let east = Scenario::from_toml_str(
        &text.replace(
            "h_m = 1.0               #",
            "psi_rad = 1.5707963267948966\nh_m = 1.0 #",
        ),
        "rotorpy-east.toml",
    )
    .unwrap();
    assert_eq!(east.initial.xi1[2], std::f64::consts::FRAC_PI_2);
    let (params, _) = initial_params(&scenario, Law::Dobc);
    let mut fc = FlightComputer::new(&scenario, scenario.rate_hz, params, Start::Mission, None);
    let mut plant = east.build_plant();
    let mut worst_yaw_err: f64 = 0.0;
    for k in 0..=(1.5 / scenario.dt_s).round() as u64 {
        let s = fc.step(k as f64 * scenario.dt_s, &plant.truth().state);
        // ψd = 0 + (π/2 − 0): the heading at arming, not a 90° step to north.
        // To rounding: the east plant's ψ comes through its quaternion (measured 2.2e-16 off).
        assert!(
            (s.reference.pos[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
            "step {k}: {}",
            s.reference.pos[2]
        );
        worst_yaw_err = worst_yaw_err.max((s.state.xi1[2] - std::f64::consts::FRAC_PI_2).abs());
        plant.step(scenario.dt_s, &s.status.force_n);
    }
    // Held (measured 0 to rounding: nothing disturbs yaw before the scenario's 2 s fault).
    assert!(worst_yaw_err < 1e-6, "{worst_yaw_err}");
    // A plant that starts where the scenario says gets the scenario's yaw reference exactly.
    let steps = fly_mission("rotorpy", 0.1);
    assert!(steps.iter().all(|s| s.reference.pos[2] == 0.0));
}

#[test]
fn a_lost_rotor_switches_to_three_rotors_and_tells_the_ground() {
    // `scenarios/lost-rotor.toml` as `sil run` flies it (armed in AUTO.MISSION), with
    // a ground-station port: motor 1 stops at 10 s.
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/lost-rotor.toml");
    let scenario = Scenario::load(&path).unwrap();
    let (params, _) = initial_params(&scenario, Law::Dobc);
    let (port, mut gcs) = Loopback::new(20_000);
    let mut fc = FlightComputer::new(
        &scenario,
        scenario.rate_hz,
        params,
        Start::Mission,
        Some(port),
    );
    let mut plant = scenario.build_plant();
    let (mut events, mut snapshots, mut f1_after_n) = (Vec::new(), Vec::new(), 0.0f64);
    let n = (11.0 / scenario.dt_s).round() as u64;
    for k in 0..=n {
        let t = k as f64 * scenario.dt_s;
        let s = fc.step(t, &plant.truth().state);
        plant.step(scenario.dt_s, &s.status.force_n);
        events.extend(gcs.events());
        snapshots.extend(gcs.snapshots().into_iter().map(|s| (t, s)));
        if t > 10.2 {
            f1_after_n = f1_after_n.max(s.status.force_n[0]);
        }
    }
    // Felt: the plant's motor 1 gives nothing after the onset.
    assert_eq!(plant.truth().force_applied_n[0], 0.0);
    // The switch: motor 1, within 0.15 s of the onset (`sil batch`: 0.114 s).
    let st = fc.recovery_status().expect("the scenario has [recovery]");
    assert_eq!(st.lost_motor, Some(0));
    let after_s = st.switched_s.unwrap() - 10.0;
    assert!(
        (0.0..0.15).contains(&after_s),
        "switched {after_s} s after the onset"
    );
    assert_eq!(f1_after_n, 0.0, "motor 1 is not commanded once switched");
    assert_eq!(fc.motor_flagged(), [true, false, false, false]);
    // Told: one text, the recovery state and the motor fault in the telemetry.
    let texts: Vec<String> = events
        .iter()
        .filter_map(|e| match e {
            Event::StatusText { text, .. } => Some(text.as_str().to_owned()),
            _ => None,
        })
        .collect();
    let lost: Vec<_> = texts.iter().filter(|t| t.contains("lost")).collect();
    assert_eq!(
        lost,
        ["motor 1: lost, yaw given up, holding position"],
        "{texts:?}"
    );
    let before: Vec<_> = snapshots.iter().filter(|(t, _)| *t < 10.0).collect();
    assert!(!before.is_empty());
    assert!(
        before
            .iter()
            .all(|(_, s)| s.recovery == link::gcs::RecoveryState::Watching && s.motors_healthy())
    );
    let (_, last) = snapshots.last().unwrap();
    assert_eq!(
        last.recovery,
        link::gcs::RecoveryState::ThreeRotors { lost_motor: 0 }
    );
    assert!(!last.motors_healthy());
    assert_eq!(last.system_state, link::gcs::SystemState::Critical);
    assert_eq!(last.force_cmd_n[0], 0.0);
}
