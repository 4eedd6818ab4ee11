//! What ftquad logs, declared once: the ULog topics (name, fields, types and units) and, in
//! [`csv`], the CSV logs' columns. The autopilot's
//! `flight.ulg` and plant-sim's `truth.ulg` are written with these formats, `sil` reads its
//! report back by these names, and `docs/logs.md` lists them.
//!
//! PX4 topics carry PX4's names and field names (the subset ftquad has values for; PX4's
//! float fields are `float`, unused entries NaN as PX4 writes them). The `dobc_*` topics are
//! ftquad's own, at the control rate and in `double`, so that `sil` rebuilds the report from
//! them to the precision of the sim link (the same numbers the CSV logs carry).
//!
//! Every topic starts with `uint64_t timestamp` [µs]: the autopilot's clock (sim time in
//! lockstep), or the plant's sim time in `truth.ulg`.

use crate::{Field, Format, Type};

const fn s(name: &'static str, ty: Type, unit: &'static str) -> Field {
    Field::scalar(name, ty, unit)
}
const fn a(name: &'static str, ty: Type, len: usize, unit: &'static str) -> Field {
    Field::array(name, ty, len, unit)
}

const TS: Field = s("timestamp", Type::U64, "us");
const TS_SAMPLE: Field = s("timestamp_sample", Type::U64, "us");

/// PX4 `vehicle_attitude`: body FRD → NED quaternion (w, x, y, z) of the state received.
pub const VEHICLE_ATTITUDE: Format = Format {
    name: "vehicle_attitude",
    fields: &[TS, TS_SAMPLE, a("q", Type::F32, 4, "")],
};

/// PX4 `vehicle_local_position`: NED position and velocity of the state received.
pub const VEHICLE_LOCAL_POSITION: Format = Format {
    name: "vehicle_local_position",
    fields: &[
        TS,
        TS_SAMPLE,
        s("xy_valid", Type::Bool, ""),
        s("z_valid", Type::Bool, ""),
        s("v_xy_valid", Type::Bool, ""),
        s("v_z_valid", Type::Bool, ""),
        s("x", Type::F32, "m"),
        s("y", Type::F32, "m"),
        s("z", Type::F32, "m"),
        s("vx", Type::F32, "m/s"),
        s("vy", Type::F32, "m/s"),
        s("vz", Type::F32, "m/s"),
        s("heading", Type::F32, "rad"),
    ],
};

/// PX4 `vehicle_attitude_setpoint`: the reference attitude (ZYX Euler → quaternion) and the
/// collective thrust, normalised by 4 F_max, along body −z.
pub const VEHICLE_ATTITUDE_SETPOINT: Format = Format {
    name: "vehicle_attitude_setpoint",
    fields: &[
        TS,
        s("roll_body", Type::F32, "rad"),
        s("pitch_body", Type::F32, "rad"),
        s("yaw_body", Type::F32, "rad"),
        a("q_d", Type::F32, 4, ""),
        a("thrust_body", Type::F32, 3, ""),
    ],
};

/// PX4 `vehicle_local_position_setpoint`: the altitude reference (z = −h_ref, NED) and the
/// yaw reference; x, y, their rates and horizontal accelerations are the position loop's
/// horizontal reference when it flies (a scenario flying positions, in AUTO.MISSION), else NaN
/// (not controlled, as PX4 writes them).
pub const VEHICLE_LOCAL_POSITION_SETPOINT: Format = Format {
    name: "vehicle_local_position_setpoint",
    fields: &[
        TS,
        s("x", Type::F32, "m"),
        s("y", Type::F32, "m"),
        s("z", Type::F32, "m"),
        s("vx", Type::F32, "m/s"),
        s("vy", Type::F32, "m/s"),
        s("vz", Type::F32, "m/s"),
        a("acceleration", Type::F32, 3, "m/s^2"),
        s("yaw", Type::F32, "rad"),
        s("yawspeed", Type::F32, "rad/s"),
    ],
};

/// PX4 `actuator_motors`: normalised motor commands in [0, 1], motors 1–4 (the rest NaN).
pub const ACTUATOR_MOTORS: Format = Format {
    name: "actuator_motors",
    fields: &[
        TS,
        TS_SAMPLE,
        s("reversible_flags", Type::U16, ""),
        a("control", Type::F32, 12, ""),
    ],
};

/// PX4 `vehicle_status` (subset): arming state (1 standby, 2 armed), PX4 navigation state
/// (3 AUTO.MISSION, 1 ALTCTL, 14 OFFBOARD, 17 AUTO.TAKEOFF, 18 AUTO.LAND, 4 AUTO.LOITER),
/// and ftquad's law selection (`dobc_en`).
pub const VEHICLE_STATUS: Format = Format {
    name: "vehicle_status",
    fields: &[
        TS,
        s("arming_state", Type::U8, ""),
        s("nav_state", Type::U8, ""),
        s("px4_main_mode", Type::U8, ""),
        s("px4_sub_mode", Type::U8, ""),
        s("dobc_en", Type::Bool, ""),
    ],
};

/// PX4 `sensor_combined`: the `HIL_SENSOR` gyro and accelerometer the plant sent (FRD).
pub const SENSOR_COMBINED: Format = Format {
    name: "sensor_combined",
    fields: &[
        TS,
        a("gyro_rad", Type::F32, 3, "rad/s"),
        s("gyro_integral_dt", Type::U32, "us"),
        s("accelerometer_timestamp_relative", Type::I32, "us"),
        a("accelerometer_m_s2", Type::F32, 3, "m/s^2"),
        s("accelerometer_integral_dt", Type::U32, "us"),
    ],
};

/// PX4 `failure_detector_status` (subset): `fail_motor` and the per-motor mask (bit i =
/// motor i + 1) from ftquad's fault detector.
pub const FAILURE_DETECTOR_STATUS: Format = Format {
    name: "failure_detector_status",
    fields: &[
        TS,
        s("fail_roll", Type::Bool, ""),
        s("fail_pitch", Type::Bool, ""),
        s("fail_alt", Type::Bool, ""),
        s("fail_motor", Type::Bool, ""),
        s("motor_failure_mask", Type::U16, ""),
    ],
};

/// ftquad `dobc_state`: the state the controller used, in the paper's coordinates:
/// ξ1 = (φ, θ, ψ [rad], h [m]), ξ2 = (φ̇, θ̇, ψ̇ [rad/s], ḣ [m/s]); `timestamp_sample` is the
/// sim time of the state sample (equal to `timestamp` in lockstep).
pub const DOBC_STATE: Format = Format {
    name: "dobc_state",
    fields: &[
        TS,
        TS_SAMPLE,
        a("xi1", Type::F64, 4, "rad,rad,rad,m"),
        a("xi2", Type::F64, 4, "rad/s,rad/s,rad/s,m/s"),
    ],
};

/// ftquad `dobc_reference`: ξ1d and its first two derivatives.
pub const DOBC_REFERENCE: Format = Format {
    name: "dobc_reference",
    fields: &[
        TS,
        a("xi1d", Type::F64, 4, "rad,rad,rad,m"),
        a("xi1d_rate", Type::F64, 4, "rad/s,rad/s,rad/s,m/s"),
        a("xi1d_acc", Type::F64, 4, "rad/s^2,rad/s^2,rad/s^2,m/s^2"),
    ],
};

/// ftquad `dobc_observer`: the fault estimate ΔF̂ per motor, S1 = ξ1 − ξ1d, S2 (eq. 26), the
/// saturation flag per motor, a refused input, and the fault detector's flag per motor.
pub const DOBC_OBSERVER: Format = Format {
    name: "dobc_observer",
    fields: &[
        TS,
        a("df_hat", Type::F64, 4, "N"),
        a("s1", Type::F64, 4, "rad,rad,rad,m"),
        a("s2", Type::F64, 4, "rad/s,rad/s,rad/s,m/s"),
        a("saturated", Type::Bool, 4, ""),
        s("input_rejected", Type::Bool, ""),
        a("fault_flagged", Type::Bool, 4, ""),
    ],
};

/// ftquad `dobc_control`: the force per motor commanded (limited to [0, F_max]) and demanded
/// by the law before limiting, and the normalised commands sent.
pub const DOBC_CONTROL: Format = Format {
    name: "dobc_control",
    fields: &[
        TS,
        a("force", Type::F64, 4, "N"),
        a("force_demand", Type::F64, 4, "N"),
        a("control", Type::F32, 4, ""),
        s("armed", Type::Bool, ""),
    ],
};

/// ftquad `dobc_position`: the outer position loop at each control step where it set φd, θd
/// (no rows otherwise): the NED north/east position and velocity it was given (the state
/// received), the horizontal reference it followed (position, velocity, acceleration), the
/// waypoint being flown to and the one reached at this step (−1: none, or no waypoints), the
/// mission complete flag, the distance from the current leg's line while a leg is flown (NaN
/// otherwise), and whether the tilt limit projected the acceleration.
pub const DOBC_POSITION: Format = Format {
    name: "dobc_position",
    fields: &[
        TS,
        a("pos_ne", Type::F64, 2, "m"),
        a("vel_ne", Type::F64, 2, "m/s"),
        a("pos_ne_ref", Type::F64, 2, "m"),
        a("vel_ne_ref", Type::F64, 2, "m/s"),
        a("acc_ne_ref", Type::F64, 2, "m/s^2"),
        s("waypoint_target", Type::I32, ""),
        s("waypoint_reached", Type::I32, ""),
        s("mission_complete", Type::Bool, ""),
        s("cross_track", Type::F64, "m"),
        s("tilt_limited", Type::Bool, ""),
    ],
};

/// ftquad `plant_truth` (plant-sim's `truth.ulg`): the true ΔF per motor for the command at
/// t_k (applied − commanded), the true state in the paper's coordinates, the force applied.
pub const PLANT_TRUTH: Format = Format {
    name: "plant_truth",
    fields: &[
        TS,
        a("df_true", Type::F64, 4, "N"),
        a("xi1", Type::F64, 4, "rad,rad,rad,m"),
        a("xi2", Type::F64, 4, "rad/s,rad/s,rad/s,m/s"),
        a("force_applied", Type::F32, 4, "N"),
        s("armed", Type::Bool, ""),
        s("on_ground", Type::Bool, ""),
    ],
};

/// PX4 `vehicle_local_position_groundtruth` (plant-sim's `truth.ulg`): true NED position and
/// velocity, as PX4 SITL logs it.
pub const VEHICLE_LOCAL_POSITION_GROUNDTRUTH: Format = Format {
    name: "vehicle_local_position_groundtruth",
    fields: VEHICLE_LOCAL_POSITION.fields,
};

/// PX4 `vehicle_attitude_groundtruth` (plant-sim's `truth.ulg`).
pub const VEHICLE_ATTITUDE_GROUNDTRUTH: Format = Format {
    name: "vehicle_attitude_groundtruth",
    fields: VEHICLE_ATTITUDE.fields,
};

/// The topics of the autopilot's `flight.ulg`, in subscription order.
pub const FLIGHT_TOPICS: &[Format] = &[
    DOBC_STATE,
    DOBC_REFERENCE,
    DOBC_OBSERVER,
    DOBC_CONTROL,
    VEHICLE_ATTITUDE,
    VEHICLE_LOCAL_POSITION,
    VEHICLE_ATTITUDE_SETPOINT,
    VEHICLE_LOCAL_POSITION_SETPOINT,
    ACTUATOR_MOTORS,
    SENSOR_COMBINED,
    VEHICLE_STATUS,
    FAILURE_DETECTOR_STATUS,
    DOBC_POSITION,
];

/// The topics of plant-sim's `truth.ulg`, in subscription order.
pub const TRUTH_TOPICS: &[Format] = &[
    PLANT_TRUTH,
    VEHICLE_ATTITUDE_GROUNDTRUTH,
    VEHICLE_LOCAL_POSITION_GROUNDTRUTH,
];

/// PX4's topics are logged at about this rate (PX4's default logger profile logs attitude,
/// position and motors at 50–100 Hz); the `dobc_*` topics at every control step.
pub const PX4_TOPIC_RATE_HZ: f64 = 100.0;
/// `vehicle_status` and `failure_detector_status`: this often, and at every change.
pub const STATUS_RATE_HZ: f64 = 10.0;

/// Every `k`-th control step of a loop at `rate_hz` gives about `topic_rate_hz` (k ≥ 1).
pub fn decimation(rate_hz: f64, topic_rate_hz: f64) -> u64 {
    ((rate_hz / topic_rate_hz).round() as u64).max(1)
}

/// The CSV logs' column names (`docs/telemetry.md` § "Per-step logs"), SI units in every
/// name: `flight.csv` ([`FLIGHT_LOG_COLUMNS`], the autopilot), `truth.csv`
/// ([`TRUTH_LOG_COLUMNS`], plant-sim) and `steps.csv` ([`STEPS_COLUMNS`], `sil`: the flight
/// columns then the truth columns, what the report reads).
pub mod csv {
    /// Sample time.
    pub const TIME_COLUMN: &str = "t_s";

    /// State the controller saw, ξ1 then ξ2.
    pub const STATE_COLUMNS: [&str; 8] = [
        "phi_rad",
        "theta_rad",
        "psi_rad",
        "h_m",
        "phi_rate_rad_s",
        "theta_rate_rad_s",
        "psi_rate_rad_s",
        "h_rate_m_s",
    ];
    /// Reference ξ1d.
    pub const REF_POS_COLUMNS: [&str; 4] =
        ["phi_ref_rad", "theta_ref_rad", "psi_ref_rad", "h_ref_m"];
    /// dξ1d/dt.
    pub const REF_VEL_COLUMNS: [&str; 4] = [
        "phi_ref_rate_rad_s",
        "theta_ref_rate_rad_s",
        "psi_ref_rate_rad_s",
        "h_ref_rate_m_s",
    ];
    /// d²ξ1d/dt².
    pub const REF_ACC_COLUMNS: [&str; 4] = [
        "phi_ref_acc_rad_s2",
        "theta_ref_acc_rad_s2",
        "psi_ref_acc_rad_s2",
        "h_ref_acc_m_s2",
    ];
    /// Observer estimate ΔF̂ per motor.
    pub const DF_HAT_COLUMNS: [&str; 4] = ["df_hat1_n", "df_hat2_n", "df_hat3_n", "df_hat4_n"];
    /// Commanded (limited) force per motor.
    pub const FORCE_COLUMNS: [&str; 4] = ["f1_n", "f2_n", "f3_n", "f4_n"];
    /// Demanded (unlimited) force per motor.
    pub const FORCE_DEMAND_COLUMNS: [&str; 4] =
        ["f_demand1_n", "f_demand2_n", "f_demand3_n", "f_demand4_n"];
    /// Saturation flag per motor (0/1).
    pub const SAT_COLUMNS: [&str; 4] = ["sat1", "sat2", "sat3", "sat4"];
    /// S1 = ξ1 − ξ1d.
    pub const S1_COLUMNS: [&str; 4] = ["s1_phi_rad", "s1_theta_rad", "s1_psi_rad", "s1_h_m"];
    /// S2, eq. (26).
    pub const S2_COLUMNS: [&str; 4] =
        ["s2_phi_rad_s", "s2_theta_rad_s", "s2_psi_rad_s", "s2_h_m_s"];
    /// True ΔF per motor for the command at t_k.
    pub const DF_TRUE_COLUMNS: [&str; 4] = ["df_true1_n", "df_true2_n", "df_true3_n", "df_true4_n"];
    /// True state, ξ1 then ξ2.
    pub const TRUE_STATE_COLUMNS: [&str; 8] = [
        "true_phi_rad",
        "true_theta_rad",
        "true_psi_rad",
        "true_h_m",
        "true_phi_rate_rad_s",
        "true_theta_rate_rad_s",
        "true_psi_rate_rad_s",
        "true_h_rate_m_s",
    ];

    macro_rules! concat_columns {
        ($($group:expr),+ $(,)?) => {{
            const N: usize = 0 $(+ $group.len())+;
            const fn build() -> [&'static str; N] {
                let mut out = [""; N];
                let mut n = 0;
                $(
                    let g = $group;
                    let mut i = 0;
                    while i < g.len() {
                        out[n] = g[i];
                        n += 1;
                        i += 1;
                    }
                )+
                out
            }
            build()
        }};
    }

    /// The autopilot's side of a step: `t_s`, then what the controller saw and computed.
    pub const FLIGHT_COLUMNS: &[&str] = &concat_columns!(
        [TIME_COLUMN],
        STATE_COLUMNS,
        REF_POS_COLUMNS,
        REF_VEL_COLUMNS,
        REF_ACC_COLUMNS,
        DF_HAT_COLUMNS,
        FORCE_COLUMNS,
        FORCE_DEMAND_COLUMNS,
        SAT_COLUMNS,
        S1_COLUMNS,
        S2_COLUMNS,
    );

    /// The plant's side of a step: `t_s`, the true ΔF and the true state.
    pub const TRUTH_COLUMNS: &[&str] =
        &concat_columns!([TIME_COLUMN], DF_TRUE_COLUMNS, TRUE_STATE_COLUMNS);

    /// Every column of `steps.csv`, in the order written: [`FLIGHT_COLUMNS`] then
    /// [`TRUTH_COLUMNS`] without its `t_s`.
    pub const STEPS_COLUMNS: &[&str] = &concat_columns!(
        [TIME_COLUMN],
        STATE_COLUMNS,
        REF_POS_COLUMNS,
        REF_VEL_COLUMNS,
        REF_ACC_COLUMNS,
        DF_HAT_COLUMNS,
        FORCE_COLUMNS,
        FORCE_DEMAND_COLUMNS,
        SAT_COLUMNS,
        S1_COLUMNS,
        S2_COLUMNS,
        DF_TRUE_COLUMNS,
        TRUE_STATE_COLUMNS,
    );

    /// The autopilot's own columns after [`FLIGHT_COLUMNS`] in `flight.csv`: the sim time of the
    /// state sample used (equal to `t_s` in lockstep), the normalised controls sent, the mode.
    pub const FLIGHT_EXTRA_COLUMNS: [&str; 10] = [
        "state_t_s",
        "control1",
        "control2",
        "control3",
        "control4",
        "armed",
        "dobc_en",
        "px4_main_mode",
        "px4_sub_mode",
        "input_rejected",
    ];

    /// Every column of the autopilot's `flight.csv`, in file order.
    pub const FLIGHT_LOG_COLUMNS: &[&str] = &concat_columns!(
        [TIME_COLUMN],
        STATE_COLUMNS,
        REF_POS_COLUMNS,
        REF_VEL_COLUMNS,
        REF_ACC_COLUMNS,
        DF_HAT_COLUMNS,
        FORCE_COLUMNS,
        FORCE_DEMAND_COLUMNS,
        SAT_COLUMNS,
        S1_COLUMNS,
        S2_COLUMNS,
        FLIGHT_EXTRA_COLUMNS,
    );

    /// plant-sim's own columns after [`TRUTH_COLUMNS`] in `truth.csv`: the rest of the rigid-body
    /// truth (NED position and velocity, attitude quaternion, body rates), the commanded and
    /// applied forces, the armed and on-ground flags.
    pub const TRUTH_EXTRA_COLUMNS: [&str; 23] = [
        "north_m",
        "east_m",
        "down_m",
        "v_north_m_s",
        "v_east_m_s",
        "v_down_m_s",
        "q_w",
        "q_x",
        "q_y",
        "q_z",
        "p_rad_s",
        "q_rad_s",
        "r_rad_s",
        "f_cmd1_n",
        "f_cmd2_n",
        "f_cmd3_n",
        "f_cmd4_n",
        "f_applied1_n",
        "f_applied2_n",
        "f_applied3_n",
        "f_applied4_n",
        "armed",
        "on_ground",
    ];

    /// Every column of plant-sim's `truth.csv`, in file order.
    pub const TRUTH_LOG_COLUMNS: &[&str] = &concat_columns!(
        [TIME_COLUMN],
        DF_TRUE_COLUMNS,
        TRUE_STATE_COLUMNS,
        TRUTH_EXTRA_COLUMNS,
    );
}
