//! A 6-DoF rigid-body quadrotor: what the paper's small-angle model (1) approximates.
//!
//! State: NED position and velocity of the centre of mass, attitude quaternion (body FRD →
//! NED), body rates (p, q, r) in FRD, and, with motor lag, the force each rotor produces.
//!
//! Dynamics (SI, NED world, FRD body, `R` the attitude as a rotation matrix):
//!
//! - translation: `m v̇ = R (0, 0, −T) + m g e_z + D + N`, with `T = Σ Fᵢ` (row 4 of `B`,
//!   eq. 6), `D = −k_d (v − w)` linear air drag against the wind `w`, and `N` the ground
//!   contact force (below);
//! - attitude: `q̇ = ½ q ⊗ (0, ω)`, the quaternion renormalised after every step;
//! - rotation: `I ω̇ = τ − ω × I ω` (Euler's equations, the full gyroscopic coupling that
//!   eq. (1) writes with Euler-angle rates in place of body rates), diagonal `I` from
//!   [`Vehicle::inertia_kg_m2`], and `τ = (l B₁·F, l B₂·F, B₃·F)` from the rows of the same
//!   allocation matrix `B` the controller uses ([`Model::b`]): τx = −y F, τy = x F per rotor,
//!   τz = ±(d/c) F from the spin;
//! - motors (optional): `Ḟ = (F_cmd + ΔF − F) / τ_m`, a first-order lag of each rotor's force
//!   toward the faulted command; with `τ_m = 0` the rotors produce `F_cmd + ΔF` at once.
//!
//! Faults ([`FaultSchedule::apply`]) act on the commanded force and are evaluated at the RK4
//! stage times, exactly as in [`crate::PaperPlant`]. The command is held over the step
//! (zero-order hold). The rotors produce what they are asked for (no clamp at `F_max`): the
//! controller saturates its demand and the sim link encodes forces in `[0, F_max]`.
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
    /// Linear translational drag \[N per m/s of air-relative velocity\]; 0 = none.
    pub linear_drag_n_s_m: f64,
}

impl Default for RigidBodyOptions {
    fn default() -> Self {
        Self {
            motor_time_constant_s: 0.0,
            ground_contact: true,
            wind_ned_m_s: Vector3::zeros(),
            linear_drag_n_s_m: 0.0,
        }
    }
}

impl RigidBodyOptions {
    /// Checks that every option is finite and the lag and drag are ≥ 0.
    pub fn validate(&self) -> Result<(), RigidBodyError> {
        let nonneg = [
            ("motor_time_constant_s", self.motor_time_constant_s),
            ("linear_drag_n_s_m", self.linear_drag_n_s_m),
        ];
        for (name, value) in nonneg {
            if !(value.is_finite() && value >= 0.0) {
                return Err(RigidBodyError::Option { name, value });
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
                    "rigid body option {name} must be finite (and ≥ 0 for lag and drag), got {value}"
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
        };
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
        }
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
        let drag_ned = -self.options.linear_drag_n_s_m * (vel - self.options.wind_ned_m_s);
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
        let torque = Vector3::new(w[0], w[1], w[2]);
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
            let drag_ned =
                -self.options.linear_drag_n_s_m * (s.velocity_ned_m_s - self.options.wind_ned_m_s);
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
