//! Logs N control steps of `flight.ulg` into `io::sink` (encoding and buffering only), for an
//! instruction count that does not depend on the machine's load:
//!
//! ```sh
//! cargo build --release -p ftquad-autopilot --example ulog_steps
//! valgrind --tool=callgrind target/release/examples/ulog_steps 100000   # minus N = 0, / N
//! ```
use autopilot::flight_computer::initial_params;
use autopilot::{ControlStep, FlightUlog, ModeColumns};
use dobc::kinematics::RigidState;
use dobc::{Law, Reference, State, StepStatus, Vec4};
use scenario::Scenario;

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(100_000);
    let scenario = Scenario::paper();
    let (params, _) = initial_params(&scenario, Law::Dobc);
    let mut log = FlightUlog::new(std::io::sink(), "paper", 1000.0, 7.0, &params).unwrap();
    let mut step = ControlStep {
        t_s: 0.0,
        state: State::new(Vec4::new(0.01, -0.02, 0.1, 5.0), Vec4::repeat(0.001)),
        reference: Reference {
            pos: Vec4::new(0.0, 0.0, 0.1, 5.0),
            vel: Vec4::zeros(),
            acc: Vec4::zeros(),
        },
        status: StepStatus {
            df_hat: Vec4::new(-1.2, 0.0, 0.01, 0.0),
            force_n: Vec4::repeat(3.5),
            force_demand_n: Vec4::repeat(3.5),
            ..StepStatus::default()
        },
        controls: [0.5; 4],
        armed: true,
        position: None,
    };
    let mode = ModeColumns {
        dobc_en: true,
        px4_main_mode: 4,
        px4_sub_mode: 4,
    };
    let state = RigidState::default();
    for k in 0..n {
        step.t_s = k as f64 * 1e-3;
        log.step(
            std::hint::black_box(&step),
            &state,
            k * 1000,
            mode,
            [false; 4],
        )
        .unwrap();
    }
    log.flush().unwrap();
}
