//! Stage 2: from the raw TOML mirror to a validated [`Scenario`]. Every default of the format
//! is applied here (and documented in `docs/scenarios.md`); every refusal names its key.

use crate::error::{Location, Problem, ScenarioError, span_of};
use crate::raw::*;
use crate::trajectory::{Harmonic, HorizontalTrajectory, SmoothStep, Term, Trajectory};
use crate::{
    Criterion, DEFAULT_LEG_ACCEL_MAX_M_S2, Horizontal, MAX_GAIN_DT, MAX_TILT_RAD, METRIC_PATHS,
    OutputMapping, PlantKind, PositionControl, RATE_HZ_RANGE, RateSource, Scenario, StateSource,
};
use dobc::{Allocation, Gains, Law, Model, State, Vec4, Vehicle, VehicleError};
use nalgebra::Vector3;
use plant::sensors::SensorNoise;
use plant::{FaultEvent, FaultKind, FaultSchedule, Gust, MAX_GUSTS, RigidBodyOptions, Turbulence};
use toml::de::DeTable;

/// Largest number of steps a scenario may ask for (10⁹: about 11.6 days at 1 kHz).
const MAX_STEPS: f64 = 1e9;

/// Relative tolerance within which a given `force_max_n` agrees with `thrust_coeff_n_s2 ·
/// rotor_speed_max_rad_s²` (decimal round-off of the two keys, nothing physical).
const ROTOR_SPEED_FORCE_TOLERANCE: f64 = 1e-9;
/// Relative tolerance on `duration_s · rate_hz` being a whole number.
const STEP_COUNT_REL_TOL: f64 = 1e-9;

/// Slowest motor lag accepted [s].
const MAX_MOTOR_TIME_CONSTANT_S: f64 = 1.0;

type Result<T> = std::result::Result<T, ScenarioError>;

struct Ctx<'a> {
    origin: &'a str,
    text: &'a str,
    root: &'a DeTable<'a>,
}

impl Ctx<'_> {
    fn err(&self, key: &str, problem: Problem, reason: impl Into<String>) -> ScenarioError {
        let location = span_of(self.root, key).map(|s| Location::of_offset(self.text, s.start));
        ScenarioError::Key {
            origin: self.origin.to_owned(),
            key: key.to_owned(),
            problem,
            reason: reason.into(),
            location,
        }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(
                key,
                Problem::NonFinite,
                format!("expected a finite number, got {v}"),
            ))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64> {
        self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, Problem::OutOfRange, format!("must be > 0, got {v}")))
        }
    }

    fn nonneg(&self, key: &str, v: f64) -> Result<f64> {
        self.finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, Problem::OutOfRange, format!("must be ≥ 0, got {v}")))
        }
    }

    fn missing(&self, key: &str, reason: impl Into<String>) -> ScenarioError {
        self.err(key, Problem::Missing, reason)
    }
}

/// Parses `text` (named `origin` in errors) into a validated scenario.
pub(crate) fn parse(text: &str, origin: &str) -> Result<Scenario> {
    let syntax = |e: toml::de::Error| ScenarioError::Syntax {
        origin: origin.to_owned(),
        reason: e.message().to_owned(),
        location: e.span().map(|s| Location::of_offset(text, s.start)),
    };
    let root = DeTable::parse(text).map_err(syntax)?;
    let de = toml::de::Deserializer::parse(text).map_err(syntax)?;
    let ctx = Ctx {
        origin,
        text,
        root: root.get_ref(),
    };
    let raw: RawScenario =
        serde_path_to_error::deserialize(de).map_err(|e| serde_error(&ctx, e))?;
    validate(&ctx, raw)
}

/// Turns a serde error into a key error: the path comes from `serde_path_to_error`, the
/// position from toml's span, the reason is reworded from serde's message.
fn serde_error(ctx: &Ctx<'_>, e: serde_path_to_error::Error<toml::de::Error>) -> ScenarioError {
    let path = e.path().to_string();
    let path = if path == "." { String::new() } else { path };
    let inner = e.into_inner();
    let msg = inner.message().trim().to_owned();
    let location = inner.span().map(|s| Location::of_offset(ctx.text, s.start));
    let join = |field: &str| {
        if path.is_empty() {
            field.to_owned()
        } else {
            format!("{path}.{field}")
        }
    };
    let (key, problem, reason) = if let Some(field) = between(&msg, "missing field `", "`") {
        (
            join(field),
            Problem::Missing,
            "this key is required".to_owned(),
        )
    } else if let Some(rest) = msg.strip_prefix("unknown field `") {
        let expected = rest
            .split_once(", ")
            .map_or(String::new(), |(_, e)| format!("; {e}"));
        (
            path.clone(),
            Problem::UnknownKey,
            format!("not a key of this table{expected}"),
        )
    } else if let Some(rest) = msg.strip_prefix("unknown variant ") {
        (path.clone(), Problem::UnknownValue, format!("got {rest}"))
    } else if let Some(rest) = msg.strip_prefix("invalid type: ") {
        (
            path.clone(),
            Problem::WrongType,
            format!("got {}", plain_types(rest)),
        )
    } else if let Some(rest) = msg.strip_prefix("invalid length ") {
        let (n, expected) = rest.split_once(", ").unwrap_or((rest, ""));
        (
            path.clone(),
            Problem::WrongType,
            format!("got {n} elements, {expected}"),
        )
    } else if let Some(rest) = msg.strip_prefix("invalid value: ") {
        (path.clone(), Problem::OutOfRange, format!("got {rest}"))
    } else {
        (path.clone(), Problem::Invalid, msg.clone())
    };
    let key = if key.is_empty() {
        "(document)".to_owned()
    } else {
        key
    };
    ScenarioError::Key {
        origin: ctx.origin.to_owned(),
        key,
        problem,
        reason,
        location,
    }
}

/// serde's Rust type names in plain words.
fn plain_types(s: &str) -> String {
    s.replace("expected f64", "expected a number")
        .replace("expected u64", "expected a non-negative integer")
        .replace("expected i64", "expected an integer")
        .replace("expected a boolean", "expected true or false")
}

fn between<'a>(s: &'a str, prefix: &str, suffix: &str) -> Option<&'a str> {
    let rest = s.strip_prefix(prefix)?;
    rest.find(suffix).map(|i| &rest[..i])
}

fn validate(ctx: &Ctx<'_>, raw: RawScenario) -> Result<Scenario> {
    let name = raw.name.trim().to_owned();
    if name.is_empty() {
        return Err(ctx.err("name", Problem::Invalid, "must not be empty"));
    }
    let description = raw.description.unwrap_or_default();
    let output = match raw.output {
        None | Some(RawOutput::NormalizedForce) => OutputMapping::NormalizedForce,
        Some(RawOutput::NormalizedRotorSpeed) => OutputMapping::NormalizedRotorSpeed,
    };

    let vehicle = vehicle(ctx, raw.vehicle)?;
    let (gains, rate_hz, dt_s, allocation) = controller(ctx, raw.controller)?;
    let model = model(ctx, vehicle)?.with_allocation(allocation);
    let plant_vehicle_raw = raw.plant.as_ref().and_then(|p| p.vehicle.as_ref());
    let plant_model = plant_model(ctx, &model, plant_vehicle_raw)?;
    let plant = plant(ctx, raw.plant)?;
    let rates = match raw.sim.as_ref().and_then(|s| s.rates) {
        None | Some(RawRates::State) => RateSource::State,
        Some(RawRates::Gyro) => RateSource::Gyro,
    };
    let state_source = state_source(ctx, raw.sim.as_ref(), &plant)?;
    let estimator = estimator_config(ctx, raw.estimator, vehicle.gravity_m_s2)?;
    let gps_noise = match raw.noise.as_ref().and_then(|n| n.gps) {
        None | Some(RawGpsNoise::Exact) => plant::sensors::GpsNoise::Exact,
        Some(RawGpsNoise::Px4Sih) => plant::sensors::GpsNoise::Px4Sih,
    };
    let (duration_s, steps) = sim(ctx, raw.sim, rate_hz)?;
    let initial = initial(ctx, raw.initial, &plant)?;
    let (reference, horizontal_terms) = reference(ctx, raw.reference, raw.waypoint.is_some())?;
    let (horizontal, position) = horizontal(
        ctx,
        horizontal_terms,
        raw.waypoint,
        raw.position,
        &plant,
        dt_s,
        vehicle.gravity_m_s2,
    )?;
    let faults = faults(ctx, raw.fault.unwrap_or_default(), duration_s)?;
    let (noise, seed) = noise(ctx, raw.noise)?;
    let criteria = criteria(ctx, raw.criteria.unwrap_or_default())?;
    let (recovery, recovery_landing) = match recovery(ctx, raw.recovery, &vehicle, &plant)? {
        Some((g, l)) => (Some(g), Some(l)),
        None => (None, None),
    };

    Ok(Scenario {
        name,
        description,
        origin: ctx.origin.to_owned(),
        vehicle,
        model,
        plant_model,
        plant,
        gains,
        rate_hz,
        dt_s,
        duration_s,
        steps,
        initial,
        reference,
        horizontal,
        position,
        faults,
        noise,
        seed,
        output,
        rates,
        criteria,
        recovery,
        state_source,
        estimator,
        gps_noise,
        recovery_landing,
    })
}

/// `sim.state`: `"odometry"` (default) or `"estimator"`; the estimator needs a plant whose
/// accelerometer and GPS agree with its attitude (the rigid body): the paper plant moves in
/// φ, θ, ψ, h only, so a tilted thrust never accelerates it sideways and no velocity-aided
/// estimator can read its tilt.
fn state_source(ctx: &Ctx<'_>, raw: Option<&RawSim>, plant: &PlantKind) -> Result<StateSource> {
    match raw.and_then(|s| s.state) {
        None | Some(RawStateSource::Odometry) => Ok(StateSource::Odometry),
        Some(RawStateSource::Estimator) => match plant {
            PlantKind::RigidBody(_) => Ok(StateSource::Estimator),
            PlantKind::Paper => Err(ctx.err(
                "sim.state",
                Problem::Invalid,
                "\"estimator\" needs plant.model = \"rigid_body\": the paper plant moves in \
                 φ, θ, ψ, h only, so its accelerometer and GPS cannot show its tilt",
            )),
        },
    }
}

/// `[estimator]`: the filter's tuning, each key defaulting to `estimator::Config::default()`.
fn estimator_config(
    ctx: &Ctx<'_>,
    raw: Option<RawEstimator>,
    gravity_m_s2: f64,
) -> Result<estimator::Config> {
    let d = estimator::Config {
        gravity_m_s2,
        mag_field_ned_gauss: plant::sensors::MAG_FIELD_NED_GAUSS,
        ..estimator::Config::default()
    };
    let Some(e) = raw else {
        return Ok(d);
    };
    let key = |name: &str| format!("estimator.{name}");
    let pos = |name: &str, v: Option<f64>, dflt: f64| ctx.positive(&key(name), v.unwrap_or(dflt));
    let nonneg = |name: &str, v: Option<f64>, dflt: f64| ctx.nonneg(&key(name), v.unwrap_or(dflt));
    Ok(estimator::Config {
        rate_cutoff_hz: pos("rate_cutoff_hz", e.rate_cutoff_hz, d.rate_cutoff_hz)?,
        heading_gain_1_s: nonneg("heading_gain_1_s", e.heading_gain_1_s, d.heading_gain_1_s)?,
        tilt_omega_rad_s: nonneg("tilt_omega_rad_s", e.tilt_omega_rad_s, d.tilt_omega_rad_s)?,
        tilt_damping: nonneg("tilt_damping", e.tilt_damping, d.tilt_damping)?,
        gyro_bias_gain_1_s: nonneg(
            "gyro_bias_gain_1_s",
            e.gyro_bias_gain_1_s,
            d.gyro_bias_gain_1_s,
        )?,
        vertical_omega_rad_s: pos(
            "vertical_omega_rad_s",
            e.vertical_omega_rad_s,
            d.vertical_omega_rad_s,
        )?,
        gps_position_gain_1_s: nonneg(
            "gps_position_gain_1_s",
            e.gps_position_gain_1_s,
            d.gps_position_gain_1_s,
        )?,
        ..d
    })
}

/// `[recovery]`: rigid body only; gains finite and positive, the share in [0, 1], and a relaxed
/// hover must exist for every motor lost on this vehicle in this plant's rotational damping.
fn recovery(
    ctx: &Ctx<'_>,
    raw: Option<RawRecovery>,
    vehicle: &Vehicle,
    plant: &PlantKind,
) -> Result<Option<(dobc::recovery::RecoveryGains, crate::RecoveryLanding)>> {
    use dobc::recovery::{Landing, LandingGains, Recovery, RecoveryError, RecoveryGains, YawDrag};
    let Some(raw) = raw else { return Ok(None) };
    let RawRecoveryMethod::RelaxedHover = raw.method;
    let PlantKind::RigidBody(o) = plant else {
        return Err(ctx.err(
            "recovery",
            Problem::Invalid,
            "needs `plant.model = \"rigid_body\"` (the paper's model has no yaw drag to spin against)",
        ));
    };
    let d = RecoveryGains::default();
    let gains = RecoveryGains {
        opposite_share: raw.opposite_share.unwrap_or(d.opposite_share),
        position_omega_rad_s: raw.position_omega_rad_s.unwrap_or(d.position_omega_rad_s),
        altitude_omega_rad_s: raw.altitude_omega_rad_s.unwrap_or(d.altitude_omega_rad_s),
        axis_rate_1_s: raw.axis_rate_1_s.unwrap_or(d.axis_rate_1_s),
        rate_bandwidth_1_s: raw.rate_bandwidth_1_s.unwrap_or(d.rate_bandwidth_1_s),
        tilt_max_rad: raw.tilt_max_rad.unwrap_or(d.tilt_max_rad),
    };
    let drag = YawDrag {
        linear_n_m_s_rad: o.angular_damping_n_m_s_rad.into(),
        quadratic_n_m_s2_rad2: o.angular_drag_n_m_s2_rad2.into(),
    };
    for motor in 0..4 {
        if let Err(e) = Recovery::new(*vehicle, drag, motor, gains) {
            let key = match e {
                RecoveryError::Share(_) => "recovery.opposite_share".to_owned(),
                RecoveryError::Gain(name) => format!("recovery.{name}"),
                _ => "recovery".to_owned(),
            };
            let problem = match e {
                RecoveryError::Share(_) | RecoveryError::Gain(_) => Problem::OutOfRange,
                _ => Problem::Invalid,
            };
            return Err(ctx.err(
                &key,
                problem,
                format!("no relaxed hover with motor {} lost: {e}", motor + 1),
            ));
        }
    }
    let dl = LandingGains::default();
    let positive = |name: &str, v: Option<f64>, d: f64| -> Result<f64> {
        v.map_or(Ok(d), |x| ctx.positive(&format!("recovery.{name}"), x))
    };
    let landing_gains = LandingGains {
        descent_rate_m_s: positive(
            "descent_rate_m_s",
            raw.descent_rate_m_s,
            dl.descent_rate_m_s,
        )?,
        flare_alt_m: positive("flare_alt_m", raw.flare_alt_m, dl.flare_alt_m)?,
        touchdown_rate_m_s: positive(
            "touchdown_rate_m_s",
            raw.touchdown_rate_m_s,
            dl.touchdown_rate_m_s,
        )?,
        ..dl
    };
    Landing::new(landing_gains)
        .map_err(|e| ctx.err("recovery", Problem::OutOfRange, e.to_string()))?;
    let time = |name: &str, v: Option<f64>| -> Result<Option<f64>> {
        match v {
            None => Ok(None),
            Some(x) => {
                let key = format!("recovery.{name}");
                let x = ctx.finite(&key, x)?;
                if x < 0.0 {
                    return Err(ctx.err(
                        &key,
                        Problem::OutOfRange,
                        format!("must be ≥ 0 s, got {x}"),
                    ));
                }
                Ok(Some(x))
            }
        }
    };
    let landing = crate::RecoveryLanding {
        gains: landing_gains,
        at_s: time("land_at_s", raw.land_at_s)?,
        after_switch_s: time("land_after_s", raw.land_after_s)?,
    };
    Ok(Some((gains, landing)))
}

fn vehicle(ctx: &Ctx<'_>, raw: Option<RawVehicle>) -> Result<Vehicle> {
    let v = raw.ok_or_else(|| {
        ctx.missing(
            "vehicle",
            "the [vehicle] table is required (e.g. `preset = \"paper\"`)",
        )
    })?;
    let base = v.preset.map(|RawPreset::Paper| Vehicle::paper());
    let scalar = |name: &str, given: Option<f64>, preset: Option<f64>| -> Result<f64> {
        let key = format!("vehicle.{name}");
        match given.or(preset) {
            Some(x) => ctx.positive(&key, x),
            None => Err(ctx.missing(&key, "required when the vehicle has no `preset`")),
        }
    };
    let mass_kg = scalar("mass_kg", v.mass_kg, base.map(|b| b.mass_kg))?;
    let arm_m = scalar("arm_m", v.arm_m, base.map(|b| b.arm_m))?;
    let drag_coeff_n_m_s2 = scalar(
        "drag_coeff_n_m_s2",
        v.drag_coeff_n_m_s2,
        base.map(|b| b.drag_coeff_n_m_s2),
    )?;
    let thrust_coeff_n_s2 = scalar(
        "thrust_coeff_n_s2",
        v.thrust_coeff_n_s2,
        base.map(|b| b.thrust_coeff_n_s2),
    )?;
    let gravity_m_s2 = scalar("gravity_m_s2", v.gravity_m_s2, base.map(|b| b.gravity_m_s2))?;
    let force_max_n = match v.rotor_speed_max_rad_s {
        // F_max = c · ω_max², so a plant that takes normalised rotor speeds (ω = u · ω_max) and
        // the controller's force limit cannot disagree.
        Some(w) => {
            let w = ctx.positive("vehicle.rotor_speed_max_rad_s", w)?;
            let derived = thrust_coeff_n_s2 * w * w;
            if let Some(given) = v.force_max_n
                && (given - derived).abs() > ROTOR_SPEED_FORCE_TOLERANCE * derived
            {
                return Err(ctx.err(
                    "vehicle.force_max_n",
                    Problem::Invalid,
                    format!(
                        "{given} N disagrees with thrust_coeff_n_s2 · rotor_speed_max_rad_s² = {thrust_coeff_n_s2} · {w}² = {derived} N; give one of the two"
                    ),
                ));
            }
            ctx.positive("vehicle.force_max_n", derived)?
        }
        None => scalar("force_max_n", v.force_max_n, base.map(|b| b.force_max_n))?,
    };
    let inertia_kg_m2 = match v.inertia_kg_m2.or(base.map(|b| b.inertia_kg_m2)) {
        Some(i) => {
            for (k, x) in i.iter().enumerate() {
                ctx.positive(&format!("vehicle.inertia_kg_m2[{k}]"), *x)?;
            }
            i
        }
        None => {
            return Err(ctx.missing(
                "vehicle.inertia_kg_m2",
                "required when the vehicle has no `preset`",
            ));
        }
    };
    let rotors = match (v.frame, v.rotor) {
        (Some(_), Some(_)) => {
            return Err(ctx.err(
                "vehicle.rotor",
                Problem::Invalid,
                "give either `frame` or four [[vehicle.rotor]] tables, not both",
            ));
        }
        (Some(RawFrame::Plus), None) => Vehicle::plus_rotors(arm_m),
        (Some(RawFrame::X), None) => Vehicle::x_rotors(arm_m),
        (None, Some(list)) => {
            if list.len() != 4 {
                return Err(ctx.err(
                    "vehicle.rotor",
                    Problem::WrongType,
                    format!(
                        "expected 4 [[vehicle.rotor]] tables (motors 1..4), got {}",
                        list.len()
                    ),
                ));
            }
            let mut rotors = Vehicle::plus_rotors(arm_m);
            for (i, r) in list.iter().enumerate() {
                rotors[i] = dobc::Rotor {
                    x_m: ctx.finite(&format!("vehicle.rotor[{i}].x_m"), r.x_m)?,
                    y_m: ctx.finite(&format!("vehicle.rotor[{i}].y_m"), r.y_m)?,
                    spin: match r.spin {
                        RawSpin::Cw => dobc::Spin::Cw,
                        RawSpin::Ccw => dobc::Spin::Ccw,
                    },
                };
            }
            rotors
        }
        (None, None) if base.is_some() => Vehicle::plus_rotors(arm_m),
        (None, None) => {
            return Err(ctx.missing(
                "vehicle.frame",
                "required when the vehicle has no `preset`: `frame = \"plus\"` or `\"x\"`, or four [[vehicle.rotor]] tables",
            ));
        }
    };
    Ok(Vehicle {
        mass_kg,
        arm_m,
        inertia_kg_m2,
        drag_coeff_n_m_s2,
        thrust_coeff_n_s2,
        gravity_m_s2,
        force_max_n,
        rotors,
    })
}

fn model(ctx: &Ctx<'_>, vehicle: Vehicle) -> Result<Model> {
    Model::new(vehicle).map_err(|e| {
        let (key, problem) = match &e {
            VehicleError::NotPositive { name, .. } => {
                (format!("vehicle.{name}"), Problem::OutOfRange)
            }
            VehicleError::RotorPosition { motor } => {
                (format!("vehicle.rotor[{}]", motor - 1), Problem::NonFinite)
            }
            VehicleError::SingularAllocation => ("vehicle.rotor".to_owned(), Problem::Invalid),
            VehicleError::CannotHover { .. } => {
                ("vehicle.force_max_n".to_owned(), Problem::OutOfRange)
            }
        };
        ctx.err(&key, problem, e.to_string())
    })
}

fn plant(ctx: &Ctx<'_>, raw: Option<RawPlant>) -> Result<PlantKind> {
    let p = raw.ok_or_else(|| {
        ctx.missing(
            "plant",
            "the [plant] table is required (`model = \"paper\"` or `\"rigid_body\"`)",
        )
    })?;
    match p.model {
        RawPlantModel::Paper => {
            let rigid_only = [
                ("motor_time_constant_s", p.motor_time_constant_s.is_some()),
                ("ground_contact", p.ground_contact.is_some()),
                ("wind_ned_m_s", p.wind_ned_m_s.is_some()),
                ("linear_drag_n_s_m", p.linear_drag_n_s_m.is_some()),
                ("quadratic_drag_n_s2_m2", p.quadratic_drag_n_s2_m2.is_some()),
                (
                    "centre_of_pressure_frd_m",
                    p.centre_of_pressure_frd_m.is_some(),
                ),
                (
                    "angular_damping_n_m_s_rad",
                    p.angular_damping_n_m_s_rad.is_some(),
                ),
                (
                    "angular_drag_n_m_s2_rad2",
                    p.angular_drag_n_m_s2_rad2.is_some(),
                ),
                ("turbulence", p.turbulence.is_some()),
                ("gust", p.gust.is_some()),
            ];
            if let Some((name, _)) = rigid_only.iter().find(|(_, given)| *given) {
                return Err(ctx.err(
                    &format!("plant.{name}"),
                    Problem::UnknownKey,
                    "only a key of `model = \"rigid_body\"`; the paper's model has no motors, ground or air",
                ));
            }
            Ok(PlantKind::Paper)
        }
        RawPlantModel::RigidBody => {
            let d = RigidBodyOptions::default();
            let motor_time_constant_s = match p.motor_time_constant_s {
                Some(x) => {
                    let key = "plant.motor_time_constant_s";
                    ctx.nonneg(key, x)?;
                    if x > MAX_MOTOR_TIME_CONSTANT_S {
                        return Err(ctx.err(
                            key,
                            Problem::OutOfRange,
                            format!("must be ≤ {MAX_MOTOR_TIME_CONSTANT_S} s, got {x}"),
                        ));
                    }
                    x
                }
                None => d.motor_time_constant_s,
            };
            let mut wind = d.wind_ned_m_s;
            if let Some(w) = p.wind_ned_m_s {
                for (k, x) in w.iter().enumerate() {
                    wind[k] = ctx.finite(&format!("plant.wind_ned_m_s[{k}]"), *x)?;
                }
            }
            let linear_drag_n_s_m = match p.linear_drag_n_s_m {
                Some(x) => ctx.nonneg("plant.linear_drag_n_s_m", x)?,
                None => d.linear_drag_n_s_m,
            };
            let vector = |name: &str, v: Option<[f64; 3]>, nonneg: bool| -> Result<Vector3<f64>> {
                let mut out = Vector3::zeros();
                if let Some(v) = v {
                    for (k, x) in v.iter().enumerate() {
                        let key = format!("plant.{name}[{k}]");
                        out[k] = if nonneg {
                            ctx.nonneg(&key, *x)?
                        } else {
                            ctx.finite(&key, *x)?
                        };
                    }
                }
                Ok(out)
            };
            let quadratic_drag_n_s2_m2 = match p.quadratic_drag_n_s2_m2 {
                Some(x) => ctx.nonneg("plant.quadratic_drag_n_s2_m2", x)?,
                None => d.quadratic_drag_n_s2_m2,
            };
            let turbulence = match p.turbulence {
                None => None,
                Some(t) => Some(Turbulence {
                    seed: t.seed,
                    std_ned_m_s: vector("turbulence.std_ned_m_s", Some(t.std_ned_m_s), true)?,
                    length_ned_m: {
                        let mut l = Vector3::zeros();
                        for (k, x) in t.length_ned_m.iter().enumerate() {
                            l[k] =
                                ctx.positive(&format!("plant.turbulence.length_ned_m[{k}]"), *x)?;
                        }
                        l
                    },
                }),
            };
            let raw_gusts = p.gust.unwrap_or_default();
            if raw_gusts.len() > MAX_GUSTS {
                return Err(ctx.err(
                    "plant.gust",
                    Problem::OutOfRange,
                    format!("at most {MAX_GUSTS} gusts, got {}", raw_gusts.len()),
                ));
            }
            let mut gusts = [None; MAX_GUSTS];
            for (i, g) in raw_gusts.iter().enumerate() {
                let start_s = ctx.nonneg(&format!("plant.gust[{i}].start_s"), g.start_s)?;
                let duration_s =
                    ctx.positive(&format!("plant.gust[{i}].duration_s"), g.duration_s)?;
                let mut peak = Vector3::zeros();
                for (k, x) in g.peak_ned_m_s.iter().enumerate() {
                    peak[k] = ctx.finite(&format!("plant.gust[{i}].peak_ned_m_s[{k}]"), *x)?;
                }
                gusts[i] = Some(Gust {
                    start_s,
                    duration_s,
                    peak_ned_m_s: peak,
                });
            }
            Ok(PlantKind::RigidBody(RigidBodyOptions {
                motor_time_constant_s,
                ground_contact: p.ground_contact.unwrap_or(d.ground_contact),
                wind_ned_m_s: wind,
                linear_drag_n_s_m,
                quadratic_drag_n_s2_m2,
                centre_of_pressure_frd_m: vector(
                    "centre_of_pressure_frd_m",
                    p.centre_of_pressure_frd_m,
                    false,
                )?,
                angular_damping_n_m_s_rad: vector(
                    "angular_damping_n_m_s_rad",
                    p.angular_damping_n_m_s_rad,
                    true,
                )?,
                angular_drag_n_m_s2_rad2: vector(
                    "angular_drag_n_m_s2_rad2",
                    p.angular_drag_n_m_s2_rad2,
                    true,
                )?,
                turbulence,
                gusts,
            }))
        }
    }
}

/// The model of the simulated vehicle: `model` with the `[plant.vehicle]` overrides, if any.
fn plant_model(ctx: &Ctx<'_>, model: &Model, raw: Option<&RawPlantVehicle>) -> Result<Model> {
    let Some(v) = raw else {
        return Ok(*model);
    };
    let mut vehicle = *model.vehicle();
    let scalar = |name: &str, given: Option<f64>, base: f64| -> Result<f64> {
        given.map_or(Ok(base), |x| {
            ctx.positive(&format!("plant.vehicle.{name}"), x)
        })
    };
    vehicle.mass_kg = scalar("mass_kg", v.mass_kg, vehicle.mass_kg)?;
    vehicle.drag_coeff_n_m_s2 = scalar(
        "drag_coeff_n_m_s2",
        v.drag_coeff_n_m_s2,
        vehicle.drag_coeff_n_m_s2,
    )?;
    vehicle.thrust_coeff_n_s2 = scalar(
        "thrust_coeff_n_s2",
        v.thrust_coeff_n_s2,
        vehicle.thrust_coeff_n_s2,
    )?;
    if let Some(i) = v.inertia_kg_m2 {
        for (k, x) in i.iter().enumerate() {
            ctx.positive(&format!("plant.vehicle.inertia_kg_m2[{k}]"), *x)?;
        }
        vehicle.inertia_kg_m2 = i;
    }
    Model::new(vehicle).map_err(|e| {
        let key = match &e {
            VehicleError::NotPositive { name, .. } => format!("plant.vehicle.{name}"),
            VehicleError::CannotHover { .. } => "plant.vehicle.mass_kg".to_owned(),
            _ => "plant.vehicle".to_owned(),
        };
        ctx.err(&key, Problem::OutOfRange, e.to_string())
    })
}

fn gain_vector(ctx: &Ctx<'_>, name: &str, values: &[f64]) -> Result<Vec4> {
    let key = format!("controller.{name}");
    if values.len() != 4 {
        return Err(ctx.err(
            &key,
            Problem::WrongType,
            format!(
                "expected 4 positive numbers (φ, θ, ψ, h or motors 1..4), got {}",
                values.len()
            ),
        ));
    }
    let mut v = Vec4::zeros();
    for (i, x) in values.iter().enumerate() {
        v[i] = ctx.positive(&format!("{key}[{i}]"), *x)?;
    }
    Ok(v)
}

fn controller(ctx: &Ctx<'_>, raw: Option<RawController>) -> Result<(Gains, f64, f64, Allocation)> {
    let c = raw.ok_or_else(|| {
        ctx.missing(
            "controller",
            "the [controller] table is required (k1, k2, a, rate_hz)",
        )
    })?;
    let gains = Gains {
        k1: gain_vector(ctx, "k1", &c.k1)?,
        k2: gain_vector(ctx, "k2", &c.k2)?,
        a: gain_vector(ctx, "a", &c.a)?,
    };
    let rate_hz = ctx.finite("controller.rate_hz", c.rate_hz)?;
    let (lo, hi) = RATE_HZ_RANGE;
    if !(lo..=hi).contains(&rate_hz) {
        return Err(ctx.err(
            "controller.rate_hz",
            Problem::OutOfRange,
            format!("must be in {lo} ..= {hi} Hz, got {rate_hz}"),
        ));
    }
    let dt_s = 1.0 / rate_hz;
    for (name, v) in [("k1", &gains.k1), ("k2", &gains.k2), ("a", &gains.a)] {
        for i in 0..4 {
            if v[i] * dt_s > MAX_GAIN_DT {
                return Err(ctx.err(
                    &format!("controller.{name}[{i}]"),
                    Problem::OutOfRange,
                    format!(
                        "gain × dt = {} × {dt_s} s = {} exceeds {MAX_GAIN_DT}: the loop at {rate_hz} Hz is too slow for \
                         this gain; lower the gain or raise rate_hz",
                        v[i],
                        v[i] * dt_s
                    ),
                ));
            }
        }
    }
    let allocation = match c.allocation {
        None | Some(RawAllocation::Prioritized) => Allocation::Prioritized,
        Some(RawAllocation::Clip) => Allocation::Clip,
    };
    Ok((gains, rate_hz, dt_s, allocation))
}

fn sim(ctx: &Ctx<'_>, raw: Option<RawSim>, rate_hz: f64) -> Result<(f64, u64)> {
    let s = raw.ok_or_else(|| ctx.missing("sim", "the [sim] table is required (duration_s)"))?;
    let key = "sim.duration_s";
    let duration_s = ctx.positive(key, s.duration_s)?;
    let n = duration_s * rate_hz;
    let steps = n.round();
    if (n - steps).abs() > STEP_COUNT_REL_TOL * n {
        return Err(ctx.err(
            key,
            Problem::Invalid,
            format!("duration_s × rate_hz = {n} is not a whole number of control steps"),
        ));
    }
    if !(1.0..=MAX_STEPS).contains(&steps) {
        return Err(ctx.err(
            key,
            Problem::OutOfRange,
            format!("gives {steps} control steps at {rate_hz} Hz; must be 1 ..= {MAX_STEPS}"),
        ));
    }
    Ok((duration_s, steps as u64))
}

fn initial(ctx: &Ctx<'_>, raw: Option<RawInitial>, plant: &PlantKind) -> Result<State> {
    let i = raw.ok_or_else(|| {
        ctx.missing(
            "initial",
            "the [initial] table is required (it may be empty: every key defaults to 0)",
        )
    })?;
    let fields = [
        ("phi_rad", i.phi_rad),
        ("theta_rad", i.theta_rad),
        ("psi_rad", i.psi_rad),
        ("h_m", i.h_m),
        ("phi_rate_rad_s", i.phi_rate_rad_s),
        ("theta_rate_rad_s", i.theta_rate_rad_s),
        ("psi_rate_rad_s", i.psi_rate_rad_s),
        ("h_rate_m_s", i.h_rate_m_s),
    ];
    let mut x = [0.0; 8];
    for (k, (name, v)) in fields.iter().enumerate() {
        x[k] = ctx.finite(&format!("initial.{name}"), v.unwrap_or(0.0))?;
    }
    for (k, name) in [(0, "phi_rad"), (1, "theta_rad")] {
        if x[k].abs() >= MAX_TILT_RAD {
            return Err(ctx.err(
                &format!("initial.{name}"),
                Problem::OutOfRange,
                format!(
                    "|{}| must be below {MAX_TILT_RAD:.6} rad (60°), got {}",
                    name, x[k]
                ),
            ));
        }
    }
    let on_ground_plane = matches!(plant, PlantKind::RigidBody(o) if o.ground_contact);
    if on_ground_plane && x[3] < 0.0 {
        return Err(ctx.err(
            "initial.h_m",
            Problem::OutOfRange,
            format!(
                "must be ≥ 0 with plant.ground_contact (the ground is h = 0), got {}",
                x[3]
            ),
        ));
    }
    Ok(State::new(
        Vec4::new(x[0], x[1], x[2], x[3]),
        Vec4::new(x[4], x[5], x[6], x[7]),
    ))
}

fn harmonic(ctx: &Ctx<'_>, key: &str, h: &RawHarmonic) -> Result<Harmonic> {
    Ok(Harmonic {
        omega_rad_s: ctx.finite(&format!("{key}.omega_rad_s"), h.omega_rad_s)?,
        start_s: ctx.finite(&format!("{key}.start_s"), h.start_s.unwrap_or(0.0))?,
        phase_rad: ctx.finite(&format!("{key}.phase_rad"), h.phase_rad.unwrap_or(0.0))?,
    })
}

fn axis(ctx: &Ctx<'_>, name: &str, raw: &RawAxis) -> Result<Vec<Term>> {
    let mut terms = Vec::with_capacity(raw.terms.len());
    for (j, t) in raw.terms.iter().enumerate() {
        let key = format!("reference.{name}.terms[{j}]");
        let amp = ctx.finite(&format!("{key}.amp"), t.amp)?;
        let sin = t
            .sin
            .as_ref()
            .map(|h| harmonic(ctx, &format!("{key}.sin"), h))
            .transpose()?;
        let cos = t
            .cos
            .as_ref()
            .map(|h| harmonic(ctx, &format!("{key}.cos"), h))
            .transpose()?;
        let smoothstep = match &t.smoothstep {
            Some(s) => Some(SmoothStep {
                start_s: ctx.finite(&format!("{key}.smoothstep.start_s"), s.start_s)?,
                duration_s: ctx.positive(&format!("{key}.smoothstep.duration_s"), s.duration_s)?,
            }),
            None => None,
        };
        terms.push(Term {
            amp,
            sin,
            cos,
            smoothstep,
        });
    }
    Ok(terms)
}

/// The four-axis trajectory (φ and θ empty when x/y references are given), and the x/y terms.
fn reference(
    ctx: &Ctx<'_>,
    raw: Option<RawReference>,
    waypoints_given: bool,
) -> Result<(Trajectory, Option<HorizontalTrajectory>)> {
    let r = raw.ok_or_else(|| {
        ctx.missing(
            "reference",
            "the [reference.phi_rad], .theta_rad, .psi_rad and .h_m tables are required",
        )
    })?;
    let horizontal = match (&r.x_m, &r.y_m) {
        (None, None) => None,
        (Some(_), None) => {
            return Err(ctx.missing(
                "reference.y_m",
                "[reference.x_m] is given: a horizontal position reference needs both x_m (north) and y_m (east)",
            ));
        }
        (None, Some(_)) => {
            return Err(ctx.missing(
                "reference.x_m",
                "[reference.y_m] is given: a horizontal position reference needs both x_m (north) and y_m (east)",
            ));
        }
        (Some(x), Some(y)) => Some(HorizontalTrajectory::new([
            position_axis(ctx, "x_m", x)?,
            position_axis(ctx, "y_m", y)?,
        ])),
    };
    let position_given = horizontal.is_some() || waypoints_given;
    let tilt_axis = |name: &str, a: &Option<RawAxis>| -> Result<Vec<Term>> {
        match (a, position_given) {
            (Some(a), false) => axis(ctx, name, a),
            (None, false) => Err(ctx.missing(
                &format!("reference.{name}"),
                format!(
                    "[reference.{name}] is required (or give [reference.x_m] and [reference.y_m] \
                     or [[waypoint]]s, and the position loop makes φd, θd)"
                ),
            )),
            (Some(_), true) => Err(ctx.err(
                &format!("reference.{name}"),
                Problem::Invalid,
                "φ/θ references and x/y position references (or [[waypoint]]s) are mutually \
                 exclusive: the position loop makes φd, θd",
            )),
            (None, true) => Ok(Vec::new()),
        }
    };
    let traj = Trajectory::new([
        tilt_axis("phi_rad", &r.phi_rad)?,
        tilt_axis("theta_rad", &r.theta_rad)?,
        axis(ctx, "psi_rad", &r.psi_rad)?,
        axis(ctx, "h_m", &r.h_m)?,
    ]);
    for (i, name) in [(0, "phi_rad"), (1, "theta_rad")] {
        let bound = traj.abs_bound(i);
        if bound >= MAX_TILT_RAD {
            return Err(ctx.err(
                &format!("reference.{name}"),
                Problem::OutOfRange,
                format!(
                    "the terms can reach |{name}| = {bound:.6} rad ({:.2}°), at or beyond the {:.0}° tilt envelope \
                     (Assumption 2 needs |φ|, |θ| < π/2; bound = |sum of constants| + sum of |amp| of the others)",
                    bound.to_degrees(),
                    MAX_TILT_RAD.to_degrees()
                ),
            ));
        }
    }
    Ok((traj, horizontal))
}

/// An x/y axis: the terms of [`axis`] without smoothstep factors (C² only; the tilt follows the
/// position's second derivative and the inner law needs the tilt's second derivative, so a
/// position reference must be C⁴).
fn position_axis(ctx: &Ctx<'_>, name: &str, raw: &RawAxis) -> Result<Vec<Term>> {
    if let Some(j) = raw.terms.iter().position(|t| t.smoothstep.is_some()) {
        return Err(ctx.err(
            &format!("reference.{name}.terms[{j}].smoothstep"),
            Problem::Invalid,
            "a smoothstep is C² only, and a position reference must be C⁴ (the tilt follows its \
             second derivative, and the inner law needs the tilt's second derivative): use sin/cos \
             terms, or [[waypoint]]s for moves",
        ));
    }
    axis(ctx, name, raw)
}

/// The horizontal mode (attitude references, x/y references or waypoints) and `[position]`.
fn horizontal(
    ctx: &Ctx<'_>,
    terms: Option<HorizontalTrajectory>,
    waypoints: Option<Vec<RawWaypoint>>,
    raw_position: Option<RawPosition>,
    plant: &PlantKind,
    dt_s: f64,
    gravity_m_s2: f64,
) -> Result<(Horizontal, PositionControl)> {
    let horizontal = match (terms, waypoints) {
        (Some(_), Some(_)) => {
            return Err(ctx.err(
                "waypoint",
                Problem::Invalid,
                "[[waypoint]]s and reference.x_m / reference.y_m are mutually exclusive: give one",
            ));
        }
        (Some(t), None) => Horizontal::Position(t),
        (None, Some(w)) => Horizontal::Waypoints(waypoint_list(ctx, &w)?),
        (None, None) => Horizontal::Attitude,
    };
    let key = match &horizontal {
        Horizontal::Position(_) => "reference.x_m",
        Horizontal::Waypoints(_) => "waypoint",
        Horizontal::Attitude => "position",
    };
    if horizontal.uses_position_loop() && !matches!(plant, PlantKind::RigidBody(_)) {
        return Err(ctx.err(
            key,
            Problem::Invalid,
            "horizontal positions need plant.model = \"rigid_body\" (the paper's model (1)/(7) \
             has no x, y)",
        ));
    }
    if !horizontal.uses_position_loop() && raw_position.is_some() {
        return Err(ctx.err(
            "position",
            Problem::Invalid,
            "[position] sets the position loop, which flies only with reference.x_m / reference.y_m \
             or [[waypoint]]s",
        ));
    }
    let d = fcs::position::PositionConfig::default();
    let p = raw_position.unwrap_or(RawPosition {
        k_pos_1_s: None,
        k_vel_1_s: None,
        filter_omega_rad_s: None,
        vel_correction_max_m_s: None,
        accel_feedback_max_m_s2: None,
        tilt_max_rad: None,
        leg_accel_max_m_s2: None,
    });
    let field = |name: &str, v: Option<f64>, default: f64| -> Result<f64> {
        ctx.positive(&format!("position.{name}"), v.unwrap_or(default))
    };
    let config = fcs::position::PositionConfig {
        k_pos_1_s: field("k_pos_1_s", p.k_pos_1_s, d.k_pos_1_s)?,
        k_vel_1_s: field("k_vel_1_s", p.k_vel_1_s, d.k_vel_1_s)?,
        filter_omega_rad_s: field(
            "filter_omega_rad_s",
            p.filter_omega_rad_s,
            d.filter_omega_rad_s,
        )?,
        vel_correction_max_m_s: field(
            "vel_correction_max_m_s",
            p.vel_correction_max_m_s,
            d.vel_correction_max_m_s,
        )?,
        accel_feedback_max_m_s2: field(
            "accel_feedback_max_m_s2",
            p.accel_feedback_max_m_s2,
            d.accel_feedback_max_m_s2,
        )?,
        tilt_max_rad: field("tilt_max_rad", p.tilt_max_rad, d.tilt_max_rad)?,
        gravity_m_s2,
    };
    if let Err(e) = config.validate(dt_s) {
        return Err(ctx.err(
            &format!("position.{}", e.field),
            Problem::OutOfRange,
            e.reason,
        ));
    }
    if let Horizontal::Position(traj) = &horizontal {
        let need = traj.accel_bound_m_s2();
        let can = gravity_m_s2 * config.tilt_max_rad.tan();
        if need >= can {
            return Err(ctx.err(
                "reference.x_m",
                Problem::OutOfRange,
                format!(
                    "the x/y terms can ask for {need:.3} m/s² of horizontal acceleration \
                     (Σ |amp| ω² over both axes), at or beyond g tan(position.tilt_max_rad) = {can:.3} m/s²"
                ),
            ));
        }
    }
    let leg_accel_max_m_s2 = field(
        "leg_accel_max_m_s2",
        p.leg_accel_max_m_s2,
        DEFAULT_LEG_ACCEL_MAX_M_S2,
    )?;
    Ok((
        horizontal,
        PositionControl {
            config,
            leg_accel_max_m_s2,
        },
    ))
}

fn waypoint_list(ctx: &Ctx<'_>, raw: &[RawWaypoint]) -> Result<Vec<fcs::waypoints::Waypoint>> {
    if raw.is_empty() {
        return Err(ctx.err(
            "waypoint",
            Problem::Invalid,
            "at least one [[waypoint]] is needed",
        ));
    }
    raw.iter()
        .enumerate()
        .map(|(i, w)| {
            let key = |f: &str| format!("waypoint[{i}].{f}");
            Ok(fcs::waypoints::Waypoint {
                pos_ne_m: [
                    ctx.finite(&key("north_m"), w.north_m)?,
                    ctx.finite(&key("east_m"), w.east_m)?,
                ],
                acceptance_radius_m: ctx
                    .positive(&key("acceptance_radius_m"), w.acceptance_radius_m)?,
                hold_s: ctx.nonneg(&key("hold_s"), w.hold_s.unwrap_or(0.0))?,
                speed_m_s: ctx.positive(&key("speed_m_s"), w.speed_m_s)?,
            })
        })
        .collect()
}

fn faults(ctx: &Ctx<'_>, raw: Vec<RawFault>, duration_s: f64) -> Result<FaultSchedule> {
    let mut events = Vec::with_capacity(raw.len());
    let mut previous_start: Option<f64> = None;
    for (i, f) in raw.iter().enumerate() {
        let key = |name: &str| format!("fault[{i}].{name}");
        if !(1..=4).contains(&f.motor) {
            return Err(ctx.err(
                &key("motor"),
                Problem::OutOfRange,
                format!("must be 1 ..= 4, got {}", f.motor),
            ));
        }
        let start_s = ctx.nonneg(&key("start_s"), f.start_s)?;
        if start_s >= duration_s {
            return Err(ctx.err(
                &key("start_s"),
                Problem::OutOfRange,
                format!("starts at {start_s} s, at or after the end of the run (sim.duration_s = {duration_s})"),
            ));
        }
        if let Some(p) = previous_start.filter(|&p| start_s < p) {
            return Err(ctx.err(
                &key("start_s"),
                Problem::Invalid,
                format!("faults must be listed in order of start_s: {start_s} s comes after a fault at {p} s"),
            ));
        }
        previous_start = Some(start_s);
        let ramp_s = ctx.nonneg(&key("ramp_s"), f.ramp_s)?;
        let end_s = match f.end_s {
            Some(e) => {
                ctx.finite(&key("end_s"), e)?;
                if e <= start_s {
                    return Err(ctx.err(
                        &key("end_s"),
                        Problem::OutOfRange,
                        format!("must be after start_s = {start_s}, got {e}"),
                    ));
                }
                Some(e)
            }
            None => None,
        };
        let offset_keys = [
            ("bias_n", f.bias_n.is_some()),
            ("amp_n", f.amp_n.is_some()),
            ("omega_rad_s", f.omega_rad_s.is_some()),
            ("phase_rad", f.phase_rad.is_some()),
        ];
        let not_for = |name: &str, kind: &str| {
            ctx.err(
                &key(name),
                Problem::UnknownKey,
                format!("not a key of `kind = \"{kind}\"` faults"),
            )
        };
        let kind = match f.kind {
            RawFaultKind::Offset => {
                if f.fraction.is_some() {
                    return Err(not_for("fraction", "offset"));
                }
                let bias_n = match f.bias_n {
                    Some(b) => ctx.nonneg(&key("bias_n"), b)?,
                    None => {
                        return Err(ctx.missing(&key("bias_n"), "required for `kind = \"offset\"`"));
                    }
                };
                let amp_n = ctx.nonneg(&key("amp_n"), f.amp_n.unwrap_or(0.0))?;
                if amp_n > bias_n {
                    return Err(ctx.err(
                        &key("amp_n"),
                        Problem::OutOfRange,
                        format!(
                            "must be ≤ bias_n = {bias_n} so that the loss bias_n + amp_n sin(·) never turns into a gain, \
                             got {amp_n}"
                        ),
                    ));
                }
                let omega_rad_s = match f.omega_rad_s {
                    Some(w) => ctx.finite(&key("omega_rad_s"), w)?,
                    None if amp_n != 0.0 => {
                        return Err(ctx.missing(&key("omega_rad_s"), "required when amp_n ≠ 0"));
                    }
                    None => 0.0,
                };
                let phase_rad = ctx.finite(&key("phase_rad"), f.phase_rad.unwrap_or(0.0))?;
                FaultKind::Offset {
                    bias_n,
                    amp_n,
                    omega_rad_s,
                    phase_rad,
                }
            }
            RawFaultKind::Partial => {
                if let Some((name, _)) = offset_keys.iter().find(|(_, g)| *g) {
                    return Err(not_for(name, "partial"));
                }
                let fraction = match f.fraction {
                    Some(x) => ctx.finite(&key("fraction"), x)?,
                    None => {
                        return Err(
                            ctx.missing(&key("fraction"), "required for `kind = \"partial\"`")
                        );
                    }
                };
                if !(fraction > 0.0 && fraction <= 1.0) {
                    return Err(ctx.err(
                        &key("fraction"),
                        Problem::OutOfRange,
                        format!("must be in (0, 1] (the share of the commanded force lost), got {fraction}"),
                    ));
                }
                FaultKind::Partial { fraction }
            }
            RawFaultKind::Total => {
                if let Some((name, _)) = offset_keys.iter().find(|(_, g)| *g) {
                    return Err(not_for(name, "total"));
                }
                if f.fraction.is_some() {
                    return Err(not_for("fraction", "total"));
                }
                FaultKind::Total
            }
        };
        events.push(FaultEvent {
            motor: (f.motor - 1) as usize,
            start_s,
            ramp_s,
            end_s,
            kind,
        });
    }
    Ok(FaultSchedule::new(events))
}

fn noise(ctx: &Ctx<'_>, raw: Option<RawNoise>) -> Result<(SensorNoise, u64)> {
    let Some(n) = raw else {
        return Ok((SensorNoise::default(), 0));
    };
    let std = |name: &str, v: Option<f64>| ctx.nonneg(&format!("noise.{name}"), v.unwrap_or(0.0));
    let noise = SensorNoise {
        gyro_std_rad_s: std("gyro_std_rad_s", n.gyro_std_rad_s)?,
        accel_std_m_s2: std("accel_std_m_s2", n.accel_std_m_s2)?,
        baro_std_m: std("baro_std_m", n.baro_std_m)?,
        mag_std_gauss: std("mag_std_gauss", n.mag_std_gauss)?,
        attitude_std_rad: std("attitude_std_rad", n.attitude_std_rad)?,
        rate_std_rad_s: std("rate_std_rad_s", n.rate_std_rad_s)?,
        altitude_std_m: std("altitude_std_m", n.altitude_std_m)?,
        climb_rate_std_m_s: std("climb_rate_std_m_s", n.climb_rate_std_m_s)?,
    };
    Ok((noise, n.seed))
}

fn criteria(ctx: &Ctx<'_>, raw: Vec<RawCriterion>) -> Result<Vec<Criterion>> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, c) in raw.into_iter().enumerate() {
        let key = |name: &str| format!("criteria[{i}].{name}");
        if !METRIC_PATHS.contains(&c.metric.as_str()) {
            return Err(ctx.err(
                &key("metric"),
                Problem::UnknownValue,
                format!(
                    "\"{}\" is not a metric path; valid paths are listed in docs/scenarios.md and scenario::METRIC_PATHS, \
                     e.g. \"tracking.post_fault.h_m.rms\" or \"fault_estimate.post_fault.rms_n.1\" (motor 2)",
                    c.metric
                ),
            ));
        }
        let min = c.min.map(|m| ctx.finite(&key("min"), m)).transpose()?;
        let max = c.max.map(|m| ctx.finite(&key("max"), m)).transpose()?;
        match (min, max) {
            (None, None) => {
                return Err(ctx.missing(&key("max"), "a criterion needs `min`, `max` or both"));
            }
            (Some(lo), Some(hi)) if lo > hi => {
                return Err(ctx.err(
                    &key("min"),
                    Problem::OutOfRange,
                    format!("min = {lo} is above max = {hi}"),
                ));
            }
            _ => {}
        }
        let controller = match c.controller {
            RawLaw::Dobc => Law::Dobc,
            RawLaw::Backstepping => Law::Backstepping,
        };
        out.push(Criterion {
            controller,
            metric: c.metric,
            min,
            max,
        });
    }
    Ok(out)
}
