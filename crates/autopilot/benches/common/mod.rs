//! The control step that the ULog bench (`benches/flight_ulog.rs`) and the instruction-count
//! example (`examples/ulog_steps.rs`) both log: one definition, so the two measure the same thing.
use autopilot::flight_computer::initial_params;
use autopilot::{ControlStep, FlightUlog, ModeColumns};
use dobc::{Law, Reference, State, StepStatus, Vec4};
use scenario::Scenario;

/// A flight ULog of the paper scenario (DOBC's parameters, 1 kHz, F_max 7 N) writing into `out`.
pub fn paper_log<W: std::io::Write>(out: W) -> FlightUlog<W> {
    let scenario = Scenario::paper();
    let (params, _) = initial_params(&scenario, Law::Dobc);
    FlightUlog::new(out, "paper", 1000.0, 7.0, &params).unwrap()
}

/// A mid-flight step: small attitude errors, motor 1 estimated 1.2 N down, all rotors at 3.5 N.
pub fn sample_step() -> ControlStep {
    ControlStep {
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
    }
}

/// AUTO.MISSION with DOBC on.
pub fn sample_mode() -> ModeColumns {
    ModeColumns {
        dobc_en: true,
        px4_main_mode: 4,
        px4_sub_mode: 4,
    }
}
