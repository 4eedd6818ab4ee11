//! A 6-DoF rigid-body quadrotor: what the paper's small-angle model (1) approximates.
//!
//! State: NED position and velocity of the centre of mass, attitude quaternion (body FRD →
//! NED), body rates (p, q, r) in FRD, and, with motor lag, the force each rotor produces.
//!
//! Dynamics (SI, NED world, FRD body, `R` the attitude as a rotation matrix):
//!
//! - translation: `m v̇ = R (0, 0, −T) + m g e_z + D + N`, with `T = Σ Fᵢ` (row 4 of `B`,
//!   eq. 6), `D = −k_d v_a − k_q |v_a| v_a` the air drag on the air-relative velocity
//!   `v_a = v − w` (linear: rotor drag, which grows with airspeed at a given thrust; quadratic:
//!   body profile drag), `w` the wind (below), and `N` the ground contact force (below);
//! - attitude: `q̇ = ½ q ⊗ (0, ω)`, the quaternion renormalised after every step;
//! - rotation: `I ω̇ = τ − ω × I ω` (Euler's equations, the full gyroscopic coupling that
//!   eq. (1) writes with Euler-angle rates in place of body rates), diagonal `I` from
//!   [`Vehicle::inertia_kg_m2`], and `τ = (l B₁·F, l B₂·F, B₃·F)` from the rows of the same
//!   allocation matrix `B` the controller uses ([`Model::b`]): τx = −y F, τy = x F per rotor,
//!   τz = ±(d/c) F from the spin (each rotor's drag, or reaction, torque `Q = d ω² = (d/c) F`
//!   from the force it actually produces, so a rotor that has stopped gives neither thrust nor
//!   torque), plus two body terms:
//!   - the moment of the air drag about the centre of mass, `r_cp × Rᵀ D`, with `r_cp` the
//!     centre of pressure in FRD ([`RigidBodyOptions::centre_of_pressure_frd_m`]): how wind
//!     tilts the vehicle;
//!   - aerodynamic rotational damping, `−D₁ ω − D₂ |ω| ω` per body axis (linear and quadratic
//!     in the body rate; [`RigidBodyOptions::angular_damping_n_m_s_rad`],
//!     [`RigidBodyOptions::angular_drag_n_m_s2_rad2`]): what bounds the yaw rate when the
//!     rotors' reaction torques no longer balance;
//! - motors (optional): `Ḟ = (F_cmd + ΔF − F) / τ_m`, a first-order lag of each rotor's force
//!   toward the faulted command; with `τ_m = 0` the rotors produce `F_cmd + ΔF` at once.
//!
//! Faults ([`FaultSchedule::apply`]) act on the commanded force and are evaluated at the RK4
//! stage times, exactly as in [`crate::PaperPlant`]. The command is held over the step
//! (zero-order hold). The rotors produce what they are asked for (no clamp at `F_max`): the
//! controller saturates its demand and the sim link encodes forces in `[0, F_max]`.
//!
//! ## Wind
//!
//! `w(t) = w̄ + w_turb(t) + Σ w_gust(t)`, held over each step (evaluated at its start):
//!
//! - `w̄`, the steady wind ([`RigidBodyOptions::wind_ned_m_s`]);
//! - `w_turb`, seeded turbulence ([`Turbulence`]): per NED axis a first-order Gauss–Markov
//!   process with standard deviation σ and correlation time L / V, which is the Dryden
//!   longitudinal spectrum of MIL-F-8785C / MIL-HDBK-1797, `Φ(Ω) = σ² (2L/π) / (1 + (LΩ)²)`,
//!   with the frozen turbulence field carried past the hovering vehicle at the mean wind speed
//!   V = max(|w̄|, 1 m/s); the lateral and vertical components use the same first-order form
//!   (not the handbook's second-order ones). Discretised exactly:
//!   `x_{k+1} = e^{−V dt/L} x_k + σ √(1 − e^{−2V dt/L}) n_k`, `n_k` standard normal from a
//!   ChaCha8 stream of the given seed, `x_0` drawn from the stationary distribution;
//! - `w_gust`, discrete 1-cosine gusts ([`Gust`]): `w = w_peak ½ (1 − cos(2π (t − t₀)/T))` for
//!   `t ∈ [t₀, t₀ + T]`, zero outside (the rise-and-return form used for gust loads;
//!   MIL-F-8785C's discrete gust is its rising half followed by a hold).
//!
//! Wind acts on the body only through `D` (and its moment `r_cp × Rᵀ D`): with zero drag
//! coefficients the vehicle does not feel it.
//!
//! ## Not modelled
//!
//! Rotor inertia (the gyroscopic torque of the spinning rotors and the reaction to their
//! acceleration), blade flapping, ground effect, the change of thrust with inflow.
//!
//! ## Ground contact
//!
//! With [`RigidBodyOptions::ground_contact`], the plane NED z = 0 (h = 0) is the ground. The
//! contact is a simple non-penetrating, perfectly inelastic one with sticking friction:
//!
//! - at the start of each step the vehicle is *resting* when it is on or below the ground
//!   (z ≥ 0), not moving up (v_z ≥ 0), and the net vertical force of gravity, thrust and drag
//!   pushes it down (≥ 0 along NED z). A resting vehicle is held for the whole step: z = 0,
//!   velocity and body rates zero, attitude unchanged; the ground supplies whatever force holds
//!   it (so the accelerometer reads `Rᵀ (0, 0, −g)`). Only the motor lag state evolves.
//! - otherwise the step is free flight; if it ends below the ground, z is set to 0 and any
//!   downward velocity to 0 (upward velocity kept). The next step then rests or flies.
//!
//! So a vehicle sits on the ground at zero thrust without drift and lifts off as soon as the
//! vertical component of thrust exceeds the weight.

use crate::{FaultSchedule, Plant, StepClock, Truth};
use dobc::kinematics::RigidState;
use dobc::{Mat4, Model, Vec4, Vehicle, VehicleError};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::fmt;

/// Largest number of RK4 sub-steps per [`Plant::step`] used to resolve a fast motor lag.
/// Sub-steps are no longer than `τ_m / 2` (well inside RK4's stability limit of about
/// `2.8 τ_m`); a lag shorter than `dt / (2 · MAX_SUBSTEPS)` is not resolved by the step and is
/// treated as instantaneous.
pub const MAX_SUBSTEPS: usize = 64;

/// Options of the rigid-body plant beyond the vehicle itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyOptions {
    /// First-order motor lag time constant \[s\]; 0 = instantaneous force.
    pub motor_time_constant_s: f64,
    /// Ground plane at h = 0 (NED z = 0): the vehicle rests on it, cannot sink below it.
    pub ground_contact: bool,
    /// Steady wind, NED \[m/s\].
    pub wind_ned_m_s: Vector3<f64>,
    /// Linear translational drag `k_d` \[N per m/s of air-relative velocity\]; 0 = none.
    pub linear_drag_n_s_m: f64,
    /// Quadratic translational drag `k_q` \[N per (m/s)² of air-relative speed\]: the drag is
    /// `−k_q |v_a| v_a` (`½ ρ C_D A` of the body); 0 = none.
    pub quadratic_drag_n_s2_m2: f64,
    /// Where the air drag acts, relative to the centre of mass, FRD \[m\]: its moment is
    /// `r_cp × Rᵀ D`. Zero: drag exerts no moment.
    pub centre_of_pressure_frd_m: Vector3<f64>,
    /// Linear rotational damping `D₁` per body axis (x, y, z) \[N m per rad/s\].
    pub angular_damping_n_m_s_rad: Vector3<f64>,
    /// Quadratic rotational drag `D₂` per body axis (x, y, z) \[N m per (rad/s)²\].
    pub angular_drag_n_m_s2_rad2: Vector3<f64>,
    /// Seeded turbulence on top of the steady wind; `None` = none.
    pub turbulence: Option<Turbulence>,
    /// Discrete 1-cosine gusts (up to [`MAX_GUSTS`]); unused slots `None`.
    pub gusts: [Option<Gust>; MAX_GUSTS],
}

/// Largest number of discrete gusts a rigid body holds (fixed, so the options stay `Copy`).
pub const MAX_GUSTS: usize = 8;

/// Turbulence: per NED axis a first-order Dryden (Gauss–Markov) process, see the
/// [module docs](self#wind).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Turbulence {
    /// Standard deviation σ per NED axis \[m/s\] (≥ 0).
    pub std_ned_m_s: Vector3<f64>,
    /// Scale length L per NED axis \[m\] (> 0); MIL-F-8785C at low altitude uses
    /// L = h / (0.177 + 0.000823 h)^1.2 ft, a few tens of metres near the ground.
    pub length_ned_m: Vector3<f64>,
    /// Seed of its random stream.
    pub seed: u64,
}

/// A discrete 1-cosine gust, see the [module docs](self#wind).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gust {
    /// Onset \[s\].
    pub start_s: f64,
    /// Length T \[s\] (> 0): the gust peaks at `start_s + T/2` and is gone at `start_s + T`.
    pub duration_s: f64,
    /// Wind added at the peak, NED \[m/s\].
    pub peak_ned_m_s: Vector3<f64>,
}

impl Gust {
    /// The gust's wind at `t_s` \[m/s, NED\].
    pub fn wind_ned_m_s(&self, t_s: f64) -> Vector3<f64> {
        let since = t_s - self.start_s;
        if since <= 0.0 || since >= self.duration_s {
            return Vector3::zeros();
        }
        let phase = 2.0 * std::f64::consts::PI * since / self.duration_s;
        self.peak_ned_m_s * (0.5 * (1.0 - phase.cos()))
    }
}

impl Default for RigidBodyOptions {
    fn default() -> Self {
        Self {
            motor_time_constant_s: 0.0,
            ground_contact: true,
            wind_ned_m_s: Vector3::zeros(),
            linear_drag_n_s_m: 0.0,
            quadratic_drag_n_s2_m2: 0.0,
            centre_of_pressure_frd_m: Vector3::zeros(),
            angular_damping_n_m_s_rad: Vector3::zeros(),
            angular_drag_n_m_s2_rad2: Vector3::zeros(),
            turbulence: None,
            gusts: [None; MAX_GUSTS],
        }
    }
}

impl RigidBodyOptions {
    /// Checks that every option is finite and the lag and drag are ≥ 0.
    pub fn validate(&self) -> Result<(), RigidBodyError> {
        let [d1x, d1y, d1z] = self.angular_damping_n_m_s_rad.into();
        let [d2x, d2y, d2z] = self.angular_drag_n_m_s2_rad2.into();
        let nonneg = [
            ("motor_time_constant_s", self.motor_time_constant_s),
            ("linear_drag_n_s_m", self.linear_drag_n_s_m),
            ("quadratic_drag_n_s2_m2", self.quadratic_drag_n_s2_m2),
            ("angular_damping_n_m_s_rad[0]", d1x),
            ("angular_damping_n_m_s_rad[1]", d1y),
            ("angular_damping_n_m_s_rad[2]", d1z),
            ("angular_drag_n_m_s2_rad2[0]", d2x),
            ("angular_drag_n_m_s2_rad2[1]", d2y),
            ("angular_drag_n_m_s2_rad2[2]", d2z),
        ];
        for (name, value) in nonneg {
            if !(value.is_finite() && value >= 0.0) {
                return Err(RigidBodyError::Option { name, value });
            }
        }
        for (i, r) in self.centre_of_pressure_frd_m.iter().enumerate() {
            if !r.is_finite() {
                return Err(RigidBodyError::Option {
                    name: [
                        "centre_of_pressure_frd_m[0]",
                        "centre_of_pressure_frd_m[1]",
                        "centre_of_pressure_frd_m[2]",
                    ][i],
                    value: *r,
                });
            }
        }
        if let Some(t) = &self.turbulence {
            for k in 0..3 {
                let sd = t.std_ned_m_s[k];
                if !(sd.is_finite() && sd >= 0.0) {
                    return Err(RigidBodyError::Option {
                        name: "turbulence.std_ned_m_s",
                        value: sd,
                    });
                }
                let l = t.length_ned_m[k];
                if !(l.is_finite() && l > 0.0) {
                    return Err(RigidBodyError::Option {
                        name: "turbulence.length_ned_m",
                        value: l,
                    });
                }
            }
        }
        for g in self.gusts.iter().flatten() {
            if !(g.start_s.is_finite() && g.duration_s.is_finite() && g.duration_s > 0.0) {
                return Err(RigidBodyError::Option {
                    name: "gust.duration_s",
                    value: g.duration_s,
                });
            }
            if let Some(v) = g.peak_ned_m_s.iter().find(|v| !v.is_finite()) {
                return Err(RigidBodyError::Option {
                    name: "gust.peak_ned_m_s",
                    value: *v,
                });
            }
        }
        for (i, w) in self.wind_ned_m_s.iter().enumerate() {
            if !w.is_finite() {
                return Err(RigidBodyError::Option {
                    name: ["wind_ned_m_s[0]", "wind_ned_m_s[1]", "wind_ned_m_s[2]"][i],
                    value: *w,
                });
            }
        }
        Ok(())
    }
}

/// Why a rigid body could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum RigidBodyError {
    /// The vehicle does not validate (or its rotor layout gives a singular `B`).
    Vehicle(VehicleError),
    /// An option is out of range.
    Option { name: &'static str, value: f64 },
    /// The initial state is not finite.
    InitialState,
}

impl fmt::Display for RigidBodyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RigidBodyError::Vehicle(e) => write!(f, "rigid body: {e}"),
            RigidBodyError::Option { name, value } => {
                write!(
                    f,
                    "rigid body option {name} must be finite (≥ 0 for lag, drag, damping and turbulence σ; > 0 for lengths and durations), got {value}"
                )
            }
            RigidBodyError::InitialState => write!(f, "rigid body initial state is not finite"),
        }
    }
}

impl std::error::Error for RigidBodyError {}

impl From<VehicleError> for RigidBodyError {
    fn from(e: VehicleError) -> Self {
        RigidBodyError::Vehicle(e)
    }
}

/// The integrated state; the quaternion is not kept unit inside a step (RK4 stages), only
/// after it.
#[derive(Debug, Clone, Copy)]
struct X {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    quat: Quaternion<f64>,
    omega: Vector3<f64>,
    motor: Vec4,
}

impl X {
    fn axpy(&self, k: &X, h: f64) -> X {
        X {
            pos: self.pos + k.pos * h,
            vel: self.vel + k.vel * h,
            quat: self.quat + k.quat * h,
            omega: self.omega + k.omega * h,
            motor: self.motor + k.motor * h,
        }
    }
}

/// The 6-DoF rigid-body plant. See the [module docs](self) for the equations.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidBody {
    vehicle: Vehicle,
    /// Rows: (τx, τy, τz, T) per newton of each rotor: `B` with its first two rows times `l`.
    wrench_per_force: Mat4,
    inertia_kg_m2: Vector3<f64>,
    options: RigidBodyOptions,
    state: RigidState,
    /// Force each rotor produces \[N\] (the lag state; equals the faulted command without lag).
    motor_force_n: Vec4,
    clock: StepClock,
    faults: FaultSchedule,
    force_cmd_n: Vec4,
    on_ground: bool,
    specific_force_frd_m_s2: Vector3<f64>,
    /// The wind over the current step, NED \[m/s\] (steady + turbulence + gusts).
    wind_now_ned_m_s: Vector3<f64>,
    /// Turbulence state per NED axis \[m/s\] and its random stream.
    turbulence_ned_m_s: Vector3<f64>,
    rng: ChaCha8Rng,
}

impl RigidBody {
    /// A rigid body at `initial` at time 0, with the command (and the rotor forces) at hover,
    /// `m g / 4` each, as [`crate::PaperPlant::new`] starts.
    ///
    /// # Panics
    /// If the vehicle does not validate ([`Model::new`]), an option is out of range
    /// ([`RigidBodyOptions::validate`]) or `initial` is not finite; [`RigidBody::try_new`]
    /// returns these as errors instead.
    pub fn new(
        vehicle: Vehicle,
        initial: RigidState,
        faults: FaultSchedule,
        options: RigidBodyOptions,
    ) -> Self {
        match Self::try_new(vehicle, initial, faults, options) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        }
    }

    /// [`RigidBody::new`], returning bad input as an error.
    pub fn try_new(
        vehicle: Vehicle,
        initial: RigidState,
        faults: FaultSchedule,
        options: RigidBodyOptions,
    ) -> Result<Self, RigidBodyError> {
        let model = Model::new(vehicle)?;
        options.validate()?;
        if !initial.is_finite() {
            return Err(RigidBodyError::InitialState);
        }
        let mut wrench_per_force = *model.b();
        for i in 0..4 {
            wrench_per_force[(0, i)] *= vehicle.arm_m;
            wrench_per_force[(1, i)] *= vehicle.arm_m;
        }
        let [ix, iy, iz] = vehicle.inertia_kg_m2;
        let hover = Vec4::repeat(vehicle.hover_force_n());
        let mut state = initial;
        state.attitude = UnitQuaternion::new_normalize(state.attitude.into_inner());
        let mut rb = Self {
            vehicle,
            wrench_per_force,
            inertia_kg_m2: Vector3::new(ix, iy, iz),
            options,
            state,
            motor_force_n: faults.apply(0.0, &hover),
            clock: StepClock::default(),
            faults,
            force_cmd_n: hover,
            on_ground: false,
            specific_force_frd_m_s2: Vector3::zeros(),
            wind_now_ned_m_s: options.wind_ned_m_s,
            turbulence_ned_m_s: Vector3::zeros(),
            rng: ChaCha8Rng::seed_from_u64(options.turbulence.map_or(0, |t| t.seed)),
        };
        if let Some(t) = options.turbulence {
            // Start in the stationary distribution, so the statistics hold from t = 0.
            for k in 0..3 {
                let n: f64 = rb.rng.sample(StandardNormal);
                rb.turbulence_ned_m_s[k] = t.std_ned_m_s[k] * n;
            }
        }
        rb.wind_now_ned_m_s = rb.wind_at(0.0);
        rb.update_outputs();
        Ok(rb)
    }

    /// The rigid-body state.
    pub fn state(&self) -> &RigidState {
        &self.state
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The options.
    pub fn options(&self) -> &RigidBodyOptions {
        &self.options
    }

    /// Sets the steady wind (NED, m/s) from now on. A wind with a non-finite component is
    /// refused: the previous wind stays.
    pub fn set_wind_ned_m_s(&mut self, wind_ned_m_s: Vector3<f64>) {
        if wind_ned_m_s.iter().all(|w| w.is_finite()) {
            self.options.wind_ned_m_s = wind_ned_m_s;
            self.wind_now_ned_m_s = self.wind_at(self.clock.time_s());
        }
    }

    /// The wind acting over the current step, NED \[m/s\]: steady + turbulence + gusts.
    pub fn wind_ned_m_s(&self) -> Vector3<f64> {
        self.wind_now_ned_m_s
    }

    /// Steady wind, the current turbulence sample and the gusts at `t_s`.
    fn wind_at(&self, t_s: f64) -> Vector3<f64> {
        let mut w = self.options.wind_ned_m_s + self.turbulence_ned_m_s;
        for g in self.options.gusts.iter().flatten() {
            w += g.wind_ned_m_s(t_s);
        }
        w
    }

    /// Advances the turbulence over a step of `dt_s` (exact discretisation, module docs).
    fn advance_turbulence(&mut self, dt_s: f64) {
        let Some(t) = self.options.turbulence else {
            return;
        };
        let v = self.options.wind_ned_m_s.norm().max(1.0);
        for k in 0..3 {
            let phi = (-v * dt_s / t.length_ned_m[k]).exp();
            let n: f64 = self.rng.sample(StandardNormal);
            self.turbulence_ned_m_s[k] =
                phi * self.turbulence_ned_m_s[k] + t.std_ned_m_s[k] * (1.0 - phi * phi).sqrt() * n;
        }
    }

    /// Air drag `D` on the vehicle at velocity `vel` in the current wind, NED \[N\].
    fn drag_ned(&self, vel: &Vector3<f64>) -> Vector3<f64> {
        let va = vel - self.wind_now_ned_m_s;
        -(self.options.linear_drag_n_s_m + self.options.quadratic_drag_n_s2_m2 * va.norm()) * va
    }

    /// Force each rotor produces now \[N\] (after faults and motor lag).
    pub fn motor_force_n(&self) -> &Vec4 {
        &self.motor_force_n
    }

    fn lagged(&self) -> bool {
        self.options.motor_time_constant_s > 0.0
    }

    /// Net force on the vehicle without the ground, NED \[N\], and thrust in FRD \[N\].
    fn forces(
        &self,
        rot: &Matrix3<f64>,
        vel: &Vector3<f64>,
        force_n: &Vec4,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let thrust_frd = Vector3::new(
            0.0,
            0.0,
            -self.wrench_per_force.row(3).dot(&force_n.transpose()),
        );
        let drag_ned = self.drag_ned(vel);
        let weight_ned = Vector3::new(0.0, 0.0, self.vehicle.mass_kg * self.vehicle.gravity_m_s2);
        (rot * thrust_frd + drag_ned + weight_ned, thrust_frd)
    }

    /// Whether the vehicle at `s` with rotor forces `force_n` rests on the ground (see the
    /// module docs).
    fn resting(&self, s: &RigidState, force_n: &Vec4) -> bool {
        self.resting_with(s, || *force_n)
    }

    /// [`Self::resting`] with the rotor forces computed only when the position and velocity
    /// allow contact at all.
    fn resting_with(&self, s: &RigidState, force_n: impl FnOnce() -> Vec4) -> bool {
        if !self.options.ground_contact || s.position_ned_m.z < 0.0 || s.velocity_ned_m_s.z < 0.0 {
            return false;
        }
        let rot = s.attitude.to_rotation_matrix().into_inner();
        let (net_ned, _) = self.forces(&rot, &s.velocity_ned_m_s, &force_n());
        net_ned.z >= 0.0
    }

    /// Derivative of the integrated state at time `t` with the command `cmd` held; `held` for
    /// a resting step (only the motors move).
    fn deriv(&self, t: f64, x: &X, cmd: &Vec4, held: bool, lag: Option<f64>) -> X {
        let target = self.faults.apply(t, cmd);
        let (force, motor_dot) = match lag {
            Some(tau) => (x.motor, (target - x.motor) / tau),
            None => (target, Vec4::zeros()),
        };
        if held {
            return X {
                pos: Vector3::zeros(),
                vel: Vector3::zeros(),
                quat: Quaternion::new(0.0, 0.0, 0.0, 0.0),
                omega: Vector3::zeros(),
                motor: motor_dot,
            };
        }
        let unit = UnitQuaternion::new_normalize(x.quat);
        let rot = unit.to_rotation_matrix().into_inner();
        let (net_ned, _) = self.forces(&rot, &x.vel, &force);
        let w = self.wrench_per_force * force;
        let mut torque = Vector3::new(w[0], w[1], w[2]);
        let o = &self.options;
        if o.centre_of_pressure_frd_m != Vector3::zeros() {
            torque += o
                .centre_of_pressure_frd_m
                .cross(&(rot.transpose() * self.drag_ned(&x.vel)));
        }
        torque -= o.angular_damping_n_m_s_rad.component_mul(&x.omega)
            + o.angular_drag_n_m_s2_rad2
                .component_mul(&x.omega.abs())
                .component_mul(&x.omega);
        let i = &self.inertia_kg_m2;
        let iw = i.component_mul(&x.omega);
        let omega_dot = (torque - x.omega.cross(&iw)).component_div(i);
        X {
            pos: x.vel,
            vel: net_ned / self.vehicle.mass_kg,
            quat: x.quat * Quaternion::from_imag(x.omega) * 0.5,
            omega: omega_dot,
            motor: motor_dot,
        }
    }

    /// One classical RK4 step of length `h` from `t`.
    fn rk4(&self, t: f64, x: &X, h: f64, cmd: &Vec4, held: bool, lag: Option<f64>) -> X {
        let k1 = self.deriv(t, x, cmd, held, lag);
        let k2 = self.deriv(t + h / 2.0, &x.axpy(&k1, h / 2.0), cmd, held, lag);
        let k3 = self.deriv(t + h / 2.0, &x.axpy(&k2, h / 2.0), cmd, held, lag);
        let k4 = self.deriv(t + h, &x.axpy(&k3, h), cmd, held, lag);
        X {
            pos: x.pos + (k1.pos + 2.0 * k2.pos + 2.0 * k3.pos + k4.pos) * (h / 6.0),
            vel: x.vel + (k1.vel + 2.0 * k2.vel + 2.0 * k3.vel + k4.vel) * (h / 6.0),
            quat: x.quat + (k1.quat + k2.quat * 2.0 + k3.quat * 2.0 + k4.quat) * (h / 6.0),
            omega: x.omega + (k1.omega + 2.0 * k2.omega + 2.0 * k3.omega + k4.omega) * (h / 6.0),
            motor: x.motor + (k1.motor + 2.0 * k2.motor + 2.0 * k3.motor + k4.motor) * (h / 6.0),
        }
    }

    /// Recomputes `on_ground` and the specific force at the current sample.
    fn update_outputs(&mut self) {
        let s = self.state;
        let force = self.motor_force_n;
        self.on_ground = self.resting(&s, &force);
        let rot = s.attitude.to_rotation_matrix().into_inner();
        let m = self.vehicle.mass_kg;
        self.specific_force_frd_m_s2 = if self.on_ground {
            // The ground cancels every other force: the accelerometer reads −g, up.
            rot.transpose() * Vector3::new(0.0, 0.0, -self.vehicle.gravity_m_s2)
        } else {
            let (_, thrust_frd) = self.forces(&rot, &s.velocity_ned_m_s, &force);
            let drag_ned = self.drag_ned(&s.velocity_ned_m_s);
            (thrust_frd + rot.transpose() * drag_ned) / m
        };
    }
}

impl Plant for RigidBody {
    fn truth(&self) -> Truth {
        Truth {
            time_s: self.clock.time_s(),
            state: self.state,
            specific_force_frd_m_s2: self.specific_force_frd_m_s2,
            force_cmd_n: self.force_cmd_n,
            force_applied_n: self.motor_force_n,
            delta_f_n: self.faults.delta_f(self.clock.time_s(), &self.force_cmd_n),
            on_ground: self.on_ground,
        }
    }

    fn time_s(&self) -> f64 {
        self.clock.time_s()
    }

    /// Integrates over `[t, t + dt_s]` by RK4 (sub-stepped to resolve the motor lag, see
    /// [`MAX_SUBSTEPS`]). A `dt_s` that is not finite and positive leaves the plant unchanged.
    /// If the step would produce a non-finite state, the last good state is kept and time
    /// advances.
    fn step(&mut self, dt_s: f64, force_cmd_n: &Vec4) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let cmd = force_cmd_n.map(|f| if f.is_finite() { f } else { 0.0 });
        let t0 = self.clock.time_s();
        let tau = self.options.motor_time_constant_s;
        let (lag, substeps) = if self.lagged() {
            let n = (2.0 * dt_s / tau).ceil();
            if n <= MAX_SUBSTEPS as f64 {
                (Some(tau), (n as usize).max(1))
            } else {
                (None, 1)
            }
        } else {
            (None, 1)
        };
        // Without a resolved lag, the rotors produce the faulted command at once: the contact
        // decision uses the force at the start of the step with the new command.
        let held = self.resting_with(&self.state, || {
            if lag.is_some() {
                self.motor_force_n
            } else {
                self.faults.apply(t0, &cmd)
            }
        });

        let s = &self.state;
        let mut x = X {
            pos: s.position_ned_m,
            vel: s.velocity_ned_m_s,
            quat: s.attitude.into_inner(),
            omega: s.rates_frd_rad_s,
            motor: self.motor_force_n,
        };
        if held {
            x.pos.z = 0.0;
            x.vel = Vector3::zeros();
            x.omega = Vector3::zeros();
        }
        let h = dt_s / substeps as f64;
        for k in 0..substeps {
            x = self.rk4(t0 + k as f64 * h, &x, h, &cmd, held, lag);
        }
        let t1 = self.clock.peek_after(dt_s);
        let motor = if lag.is_some() {
            x.motor
        } else {
            self.faults.apply(t1, &cmd)
        };

        let mut next = RigidState {
            position_ned_m: x.pos,
            velocity_ned_m_s: x.vel,
            attitude: UnitQuaternion::new_normalize(x.quat),
            rates_frd_rad_s: x.omega,
        };
        if self.options.ground_contact && next.position_ned_m.z > 0.0 {
            next.position_ned_m.z = 0.0;
            next.velocity_ned_m_s.z = next.velocity_ned_m_s.z.min(0.0);
        }
        self.clock.advance(dt_s);
        self.advance_turbulence(dt_s);
        self.wind_now_ned_m_s = self.wind_at(self.clock.time_s());
        self.force_cmd_n = cmd;
        if next.is_finite() && motor.iter().all(|f| f.is_finite()) {
            self.state = next;
            self.motor_force_n = motor;
        }
        self.update_outputs();
    }

    fn faults_mut(&mut self) -> &mut FaultSchedule {
        &mut self.faults
    }

    fn faults(&self) -> &FaultSchedule {
        &self.faults
    }
}
