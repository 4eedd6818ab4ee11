//! The OFFBOARD keep-alive with two streams (attitude and a climb rate) when the lockstep runs
//! faster than the ground tool streams: both kinds are re-applied, so the climb rate is not
//! timed out while its stream is alive on the wall clock.

use super::{FlightComputer, Start, initial_params};
use dobc::Law;
use link::gcs::{Loopback, Px4Mode, Request, Setpoint, Snapshot, VehicleCommand};
use plant::Plant;
use scenario::Scenario;

/// `sil up`'s vehicle: the paper's quadrotor as a rigid body on the ground.
const SCENARIO: &str = include_str!("../../../sil/assets/interactive.toml");

struct Sim {
    scenario: Scenario,
    plant: Box<dyn Plant + Send>,
    fc: FlightComputer,
    gcs: Loopback,
    k: u64,
    last: Option<Snapshot>,
}

impl Sim {
    fn new() -> Self {
        let scenario = Scenario::from_toml_str(SCENARIO, "interactive.toml").unwrap();
        let (params, problems) = initial_params(&scenario, Law::Dobc);
        assert!(problems.is_empty(), "{problems:?}");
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
            last: None,
        }
    }

    fn run_s(&mut self, seconds: f64) {
        let dt = self.scenario.dt_s;
        for _ in 0..(seconds / dt).round() as u64 {
            self.fc.poll_with(&mut |_| Ok(false)).unwrap();
            let state = self.plant.truth().state;
            let s = self.fc.step(self.k as f64 * dt, &state);
            self.plant.step(dt, &s.status.force_n);
            self.k += 1;
            self.last = self.gcs.snapshots().last().copied().or(self.last);
            self.gcs.events();
        }
    }

    fn last(&self) -> Snapshot {
        self.last.expect("snapshots")
    }
}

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
