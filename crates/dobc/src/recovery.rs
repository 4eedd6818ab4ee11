//! Flying on three rotors: the relaxed hover of Mueller & D'Andrea ("Stability and control of a
//! quadrocopter despite the complete loss of one, two, or three propellers", ICRA 2014;
//! "Relaxed hover solutions for multicopters", IJRR 2016).
//!
//! With one rotor stopped the remaining three cannot balance the yaw reaction torque, so yaw is
//! given up: the vehicle spins, at the rate where the rotors' reaction torque meets the yaw
//! drag, about a **primary axis** `n̄` fixed in the body. What is controlled is the direction of
//! that axis in the world (a reduced attitude, two degrees of freedom) and the thrust along it;
//! pointing `n̄` along the force the position loop wants moves the vehicle like a thrust vector.
//!
//! - [`relaxed_hover`]: the equilibrium (spin `ω̄ ∥ n̄`, rotor forces) for a chosen share `ρ` of
//!   the rotor opposite the lost one, from `τ = ω × Iω + D(ω)` and `f_Σ (n̄ · −e_z) = m g`.
//! - [`Recovery`]: the controller. Position/altitude PD → desired force `f_d` (NED) → desired
//!   axis direction `n_d = f_d / |f_d|`, seen in the body as `h = Rᵀ n_d`; the reduced-attitude
//!   error `h − n̄` decays at `k_h` through the body rates that move `h` (`ḣ = h × ω`), and a
//!   rate loop at `k_ω` turns those rates into roll and pitch torques by inverting
//!   `I ω̇ = τ − ω × Iω − D(ω)`. Collective and the two torques are solved exactly on the three
//!   remaining rotors; the yaw torque is whatever results.
//!
//! Equations, assumptions and the paper-vehicle finding: `docs/math.md`, "Flying on three
//! rotors". Pure: no I/O, no allocation.

use crate::Vec4;
use crate::kinematics::RigidState;
use crate::vehicle::Vehicle;
use nalgebra::{Matrix3, Vector3};
use std::fmt;

/// The rotational damping the controller assumes, the same form as the rigid-body plant's:
/// `D(ω) = D₁ ω + D₂ |ω| ω` per body axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct YawDrag {
    /// Linear coefficients `D₁` per body axis \[N m per rad/s\].
    pub linear_n_m_s_rad: [f64; 3],
    /// Quadratic coefficients `D₂` per body axis \[N m per (rad/s)²\].
    pub quadratic_n_m_s2_rad2: [f64; 3],
}

impl YawDrag {
    /// `D(ω)` \[N m\].
    pub fn torque_n_m(&self, w: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            self.linear_n_m_s_rad[i] * w[i] + self.quadratic_n_m_s2_rad2[i] * w[i].abs() * w[i]
        })
    }
}

/// Why an equilibrium or a controller was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RecoveryError {
    /// The motor index is not 0..=3.
    Motor(usize),
    /// The opposite-rotor share ρ is outside [0, 1] or not finite.
    Share(f64),
    /// The three remaining rotors cannot produce collective, roll and pitch independently.
    SingularRotors,
    /// The remaining reaction torque does not spin the vehicle (no yaw drag, or no torque).
    NoSpin,
    /// Roll and pitch torque needed by ρ > 0 cannot be balanced: `ω × Iω` vanishes (isotropic
    /// inertia) and there is no damping on the tilt axes.
    NoGyroscopicTorque,
    /// The fixed-point iteration for the equilibrium did not converge.
    NoConvergence,
    /// A gain is not finite and positive.
    Gain(&'static str),
}

impl fmt::Display for RecoveryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Motor(m) => write!(f, "lost motor index {m} is not 0..=3"),
            Self::Share(r) => write!(f, "opposite-rotor share {r} must be in [0, 1]"),
            Self::SingularRotors => {
                write!(f, "the three remaining rotors give a singular allocation")
            }
            Self::NoSpin => write!(
                f,
                "no yaw drag or no yaw torque: the spin rate is unbounded or zero"
            ),
            Self::NoGyroscopicTorque => write!(
                f,
                "isotropic inertia and no tilt damping: only share 0 balances roll and pitch"
            ),
            Self::NoConvergence => write!(f, "relaxed-hover equilibrium did not converge"),
            Self::Gain(name) => write!(f, "recovery gain {name} must be finite and > 0"),
        }
    }
}

impl std::error::Error for RecoveryError {}

/// The rotors left when `lost` stops: the one opposite (farthest hub) and the two neighbours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorRoles {
    /// The stopped rotor (0-based).
    pub lost: usize,
    /// The rotor opposite it.
    pub opposite: usize,
    /// Its two neighbours.
    pub neighbours: [usize; 2],
}

impl RotorRoles {
    /// Roles for `lost` on `vehicle`.
    pub fn new(vehicle: &Vehicle, lost: usize) -> Result<Self, RecoveryError> {
        if lost > 3 {
            return Err(RecoveryError::Motor(lost));
        }
        let l = vehicle.rotors[lost];
        let dist = |i: usize| {
            let r = vehicle.rotors[i];
            (r.x_m - l.x_m).hypot(r.y_m - l.y_m)
        };
        let mut others = [0usize; 3];
        for (k, i) in (0..4).filter(|&i| i != lost).enumerate() {
            others[k] = i;
        }
        let far = (0..3)
            .max_by(|&a, &b| dist(others[a]).total_cmp(&dist(others[b])))
            .unwrap_or(0);
        let opposite = others[far];
        let mut neighbours = [0usize; 2];
        for (k, &i) in others.iter().filter(|&&i| i != opposite).enumerate() {
            neighbours[k] = i;
        }
        Ok(Self {
            lost,
            opposite,
            neighbours,
        })
    }
}

/// Body wrench `[τx, τy, τz]` \[N m\] and thrust `f_Σ` \[N\] of rotor forces `f`.
pub fn wrench(vehicle: &Vehicle, f: &Vec4) -> (Vector3<f64>, f64) {
    let k = vehicle.yaw_moment_per_force_m();
    let mut t = Vector3::zeros();
    for (r, fi) in vehicle.rotors.iter().zip(f.iter()) {
        t += Vector3::new(-r.y_m * fi, r.x_m * fi, k * r.spin.yaw_sign() * fi);
    }
    (t, f.sum())
}

/// A relaxed hover: constant body rate `ω̄` along the primary axis `n̄`, rotor forces `f̄`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Body rate `ω̄` (FRD) \[rad/s\].
    pub omega_frd_rad_s: Vector3<f64>,
    /// Primary axis `n̄` (FRD unit vector, pointing up in the world: `n̄_z < 0`).
    pub axis_frd: Vector3<f64>,
    /// Rotor forces, the lost one 0 \[N\].
    pub force_n: Vec4,
    /// Spin rate `|ω̄|` \[rad/s\].
    pub spin_rad_s: f64,
    /// Angle between `n̄` and the thrust axis `−e_z` \[rad\].
    pub tilt_rad: f64,
    /// `1 − max f̄ / F_max`: the thrust left on the most loaded rotor for control.
    pub margin: f64,
}

/// The relaxed hover of `vehicle` with rotor `lost` stopped, the two neighbours of the lost
/// rotor at equal force `f_n` and the opposite one at `ρ f_n`, in the yaw drag `drag`.
///
/// Steady state of `I ω̇ = τ(f) − ω × Iω − D(ω)` with `ω̄ = |ω̄| n̄` and `f_Σ (−n̄_z) = m g`
/// (the thrust along `n̄` carries the weight; its component across `n̄` turns with the body and
/// averages out). Solved by fixed-point iteration on `f_n`: the yaw row gives `r`, the roll and
/// pitch rows, linear in `(p, q)` for a given `r`, give the tilt, and the weight gives `f_n`.
pub fn relaxed_hover(
    vehicle: &Vehicle,
    drag: &YawDrag,
    lost: usize,
    share: f64,
) -> Result<Equilibrium, RecoveryError> {
    if !(share.is_finite() && (0.0..=1.0).contains(&share)) {
        return Err(RecoveryError::Share(share));
    }
    let roles = RotorRoles::new(vehicle, lost)?;
    let [ix, iy, iz] = vehicle.inertia_kg_m2;
    let weight_n = vehicle.mass_kg * vehicle.gravity_m_s2;
    // Forces per unit f_n.
    let mut unit = Vec4::zeros();
    unit[roles.opposite] = share;
    unit[roles.neighbours[0]] = 1.0;
    unit[roles.neighbours[1]] = 1.0;
    let (tau_unit, sum_unit) = wrench(vehicle, &unit);
    let mut f_n = weight_n / sum_unit;
    let mut w: Vector3<f64> = Vector3::zeros();
    for _ in 0..200 {
        let tau = tau_unit * f_n;
        // Yaw row (the p q (Iy − Ix) term from the previous iterate): D1 r + D2 |r| r = τz'.
        let tz = tau.z - (iy - ix) * w.x * w.y;
        let (d1, d2) = (drag.linear_n_m_s_rad[2], drag.quadratic_n_m_s2_rad2[2]);
        let mag = if d2 > 0.0 {
            (-d1 + (d1 * d1 + 4.0 * d2 * tz.abs()).sqrt()) / (2.0 * d2)
        } else if d1 > 0.0 {
            tz.abs() / d1
        } else {
            return Err(RecoveryError::NoSpin);
        };
        if !(mag.is_finite() && mag > 0.0) {
            return Err(RecoveryError::NoSpin);
        }
        let r = mag.copysign(tz);
        // Roll/pitch rows, damping linearised at the previous iterate:
        // τx = (Iz − Iy) q r + D'x p, τy = (Ix − Iz) r p + D'y q.
        let dx = drag.linear_n_m_s_rad[0] + drag.quadratic_n_m_s2_rad2[0] * w.x.abs();
        let dy = drag.linear_n_m_s_rad[1] + drag.quadratic_n_m_s2_rad2[1] * w.y.abs();
        let (a12, a21) = ((iz - iy) * r, (ix - iz) * r);
        let det = dx * dy - a12 * a21;
        let (p, q) = if tau.x.abs() + tau.y.abs() <= 1e-12 * f_n {
            (0.0, 0.0)
        } else if det.abs() <= 1e-15 {
            return Err(RecoveryError::NoGyroscopicTorque);
        } else {
            (
                (dy * tau.x - a12 * tau.y) / det,
                (dx * tau.y - a21 * tau.x) / det,
            )
        };
        let next = Vector3::new(p, q, r);
        let cos_tilt = r.abs() / next.norm();
        let f_next = weight_n / (sum_unit * cos_tilt);
        let done = (f_next - f_n).abs() <= 1e-12 * f_n && (next - w).norm() <= 1e-10 * mag;
        f_n = f_next;
        w = next;
        if done {
            let axis = -w.normalize() * w.z.signum();
            let force_n = unit * f_n;
            return Ok(Equilibrium {
                omega_frd_rad_s: w,
                axis_frd: axis,
                force_n,
                spin_rad_s: w.norm(),
                tilt_rad: (-axis.z).clamp(-1.0, 1.0).acos(),
                margin: 1.0 - force_n.max() / vehicle.force_max_n,
            });
        }
    }
    Err(RecoveryError::NoConvergence)
}

/// Gains and limits of the recovery controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryGains {
    /// Share ρ of the rotor opposite the lost one at the design equilibrium, [0, 1].
    pub opposite_share: f64,
    /// Horizontal position: natural frequency \[rad/s\] of the PD (damping ratio 1).
    pub position_omega_rad_s: f64,
    /// Altitude: natural frequency \[rad/s\] of the PD (damping ratio 1).
    pub altitude_omega_rad_s: f64,
    /// Reduced attitude: decay rate of `h − n̄` \[1/s\].
    pub axis_rate_1_s: f64,
    /// Rate loop bandwidth on roll and pitch rates \[1/s\].
    pub rate_bandwidth_1_s: f64,
    /// Largest angle of the desired axis from vertical \[rad\].
    pub tilt_max_rad: f64,
}

impl Default for RecoveryGains {
    fn default() -> Self {
        Self {
            opposite_share: 0.3,
            position_omega_rad_s: 1.0,
            altitude_omega_rad_s: 2.0,
            axis_rate_1_s: 8.0,
            rate_bandwidth_1_s: 40.0,
            tilt_max_rad: 0.6,
        }
    }
}

/// Where the vehicle should be: NED position \[m\] (altitude h = −z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryTarget {
    /// Target position, NED \[m\].
    pub position_ned_m: Vector3<f64>,
}

/// A reference with feed-forward for [`Recovery::step_reference`]: NED position \[m\],
/// velocity \[m/s\] and acceleration \[m/s²\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryReference {
    /// Position, NED \[m\].
    pub position_ned_m: Vector3<f64>,
    /// Velocity feed-forward, NED \[m/s\].
    pub velocity_ned_m_s: Vector3<f64>,
    /// Acceleration feed-forward, NED \[m/s²\].
    pub acceleration_ned_m_s2: Vector3<f64>,
}

impl RecoveryReference {
    /// Hold `target` (both feed-forwards zero).
    pub fn hold(target: &RecoveryTarget) -> Self {
        Self {
            position_ned_m: target.position_ned_m,
            velocity_ned_m_s: Vector3::zeros(),
            acceleration_ned_m_s2: Vector3::zeros(),
        }
    }
}

/// How the spinning vehicle comes down (see [`Landing`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandingGains {
    /// Descent rate above `flare_alt_m` \[m/s\].
    pub descent_rate_m_s: f64,
    /// Below this altitude the descent slows to `touchdown_rate_m_s` \[m\].
    pub flare_alt_m: f64,
    /// Descent rate from the flare to the ground: the touchdown speed aimed at \[m/s\].
    pub touchdown_rate_m_s: f64,
    /// Landed (motors stopped) once the altitude has stayed at or below this, with a vertical
    /// speed under 0.1 m/s, for `landed_time_s` \[m\].
    pub landed_alt_m: f64,
    /// See `landed_alt_m` \[s\].
    pub landed_time_s: f64,
}

impl Default for LandingGains {
    fn default() -> Self {
        Self {
            descent_rate_m_s: 0.5,
            flare_alt_m: 1.0,
            touchdown_rate_m_s: 0.3,
            landed_alt_m: 0.05,
            landed_time_s: 0.2,
        }
    }
}

/// What the recovery is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoveryPhase {
    /// Spinning hover at the target.
    Hold,
    /// Descending over the target's horizontal position.
    Landing,
    /// On the ground, rotors stopped.
    Landed,
}

/// The landing phase of the recovery: on [`Landing::command`] the altitude reference descends
/// from where the vehicle is at `descent_rate_m_s`, then below `flare_alt_m` at
/// `touchdown_rate_m_s` on to the ground (and on below it, so the thrust keeps falling until
/// contact), with the velocity as feed-forward, over the hold target's north and east; once the
/// vehicle has stayed on the ground (`landed_alt_m`, `landed_time_s`) the rotors stop. Pure and
/// allocation-free; the state it keeps is the command time and altitude and the landed time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landing {
    gains: LandingGains,
    /// Time \[s\] and altitude \[m\] of the command.
    commanded: Option<(f64, f64)>,
    /// Since when the vehicle has been on the ground \[s\].
    low_since_s: Option<f64>,
    landed_s: Option<f64>,
}

impl Landing {
    /// A landing phase not yet commanded. Refuses rates and altitudes that are not finite and
    /// positive (`RecoveryError::Gain`).
    pub fn new(gains: LandingGains) -> Result<Self, RecoveryError> {
        let named = [
            ("descent_rate_m_s", gains.descent_rate_m_s),
            ("flare_alt_m", gains.flare_alt_m),
            ("touchdown_rate_m_s", gains.touchdown_rate_m_s),
            ("landed_alt_m", gains.landed_alt_m),
            ("landed_time_s", gains.landed_time_s),
        ];
        for (name, v) in named {
            if !(v.is_finite() && v > 0.0) {
                return Err(RecoveryError::Gain(name));
            }
        }
        Ok(Self {
            gains,
            commanded: None,
            low_since_s: None,
            landed_s: None,
        })
    }

    /// Its gains.
    pub fn gains(&self) -> &LandingGains {
        &self.gains
    }

    /// Start descending at `t_s` from altitude `alt_m` (`−z`). A second command is ignored.
    pub fn command(&mut self, t_s: f64, alt_m: f64) {
        if self.commanded.is_none() && t_s.is_finite() && alt_m.is_finite() {
            self.commanded = Some((t_s, alt_m));
        }
    }

    /// When the landing was commanded \[s\].
    pub fn commanded_s(&self) -> Option<f64> {
        self.commanded.map(|(t, _)| t)
    }

    /// When the rotors stopped on the ground \[s\].
    pub fn landed_s(&self) -> Option<f64> {
        self.landed_s
    }

    /// Hold, landing or landed.
    pub fn phase(&self) -> RecoveryPhase {
        match (self.commanded, self.landed_s) {
            (_, Some(_)) => RecoveryPhase::Landed,
            (Some(_), None) => RecoveryPhase::Landing,
            (None, None) => RecoveryPhase::Hold,
        }
    }

    /// The descent's altitude \[m\] and climb rate \[m/s\] `tau_s` after a command at `alt0_m`.
    pub fn profile(&self, alt0_m: f64, tau_s: f64) -> (f64, f64) {
        let g = &self.gains;
        let tau = tau_s.max(0.0);
        // Time to reach the flare at the descent rate (0 when commanded below it).
        let t_flare = ((alt0_m - g.flare_alt_m) / g.descent_rate_m_s).max(0.0);
        if tau < t_flare {
            (alt0_m - g.descent_rate_m_s * tau, -g.descent_rate_m_s)
        } else {
            let start = alt0_m.min(g.flare_alt_m);
            (
                start - g.touchdown_rate_m_s * (tau - t_flare),
                -g.touchdown_rate_m_s,
            )
        }
    }

    /// One step of `recovery` at `t_s` in state `s`: hold `hold` until commanded, then descend
    /// over its north and east, then the rotors stopped (all four 0 N) once landed.
    pub fn step(
        &mut self,
        recovery: &Recovery,
        t_s: f64,
        s: &RigidState,
        hold: &RecoveryTarget,
    ) -> RecoveryOutput {
        let Some((t0, alt0)) = self.commanded else {
            return recovery.step(s, hold);
        };
        let alt = -s.position_ned_m.z;
        if self.landed_s.is_none() {
            let low = alt <= self.gains.landed_alt_m && s.velocity_ned_m_s.z.abs() < 0.1;
            match (low, self.low_since_s) {
                (true, None) => self.low_since_s = Some(t_s),
                (false, _) => self.low_since_s = None,
                _ => {}
            }
            if let Some(since) = self.low_since_s
                && t_s - since >= self.gains.landed_time_s - 1e-9
            {
                self.landed_s = Some(t_s);
            }
        }
        if self.landed_s.is_some() {
            return RecoveryOutput {
                force_n: Vec4::zeros(),
                saturated: [false; 4],
                axis_desired_ned: -Vector3::z(),
                axis_error_rad: f64::NAN,
            };
        }
        let (h_ref, climb_ref) = self.profile(alt0, t_s - t0);
        let mut reference = RecoveryReference::hold(hold);
        reference.position_ned_m.z = -h_ref;
        reference.velocity_ned_m_s.z = -climb_ref;
        recovery.step_reference(s, &reference)
    }
}

/// One step's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryOutput {
    /// Rotor forces, limited to [0, F_max], the lost one 0 \[N\].
    pub force_n: Vec4,
    /// Per motor: the demand was outside [0, F_max] and was limited.
    pub saturated: [bool; 4],
    /// Desired primary-axis direction in NED (unit).
    pub axis_desired_ned: Vector3<f64>,
    /// Angle between the primary axis and its desired direction \[rad\].
    pub axis_error_rad: f64,
}

/// The relaxed-hover recovery controller for one lost rotor.
#[derive(Debug, Clone, Copy)]
pub struct Recovery {
    vehicle: Vehicle,
    drag: YawDrag,
    gains: RecoveryGains,
    roles: RotorRoles,
    equilibrium: Equilibrium,
    /// Rotor forces of the three remaining rotors per unit (f_Σ, τx, τy), as columns.
    solve: Matrix3<f64>,
    inertia: Vector3<f64>,
}

impl Recovery {
    /// The controller for `vehicle` with rotor `lost` stopped, assuming rotational damping
    /// `drag`. Its primary axis is the relaxed hover's [`relaxed_hover`] at
    /// `gains.opposite_share`.
    pub fn new(
        vehicle: Vehicle,
        drag: YawDrag,
        lost: usize,
        gains: RecoveryGains,
    ) -> Result<Self, RecoveryError> {
        let named = [
            ("position_omega_rad_s", gains.position_omega_rad_s),
            ("altitude_omega_rad_s", gains.altitude_omega_rad_s),
            ("axis_rate_1_s", gains.axis_rate_1_s),
            ("rate_bandwidth_1_s", gains.rate_bandwidth_1_s),
            ("tilt_max_rad", gains.tilt_max_rad),
        ];
        for (name, v) in named {
            if !(v.is_finite() && v > 0.0) {
                return Err(RecoveryError::Gain(name));
            }
        }
        let roles = RotorRoles::new(&vehicle, lost)?;
        let equilibrium = relaxed_hover(&vehicle, &drag, lost, gains.opposite_share)?;
        let idx = [roles.opposite, roles.neighbours[0], roles.neighbours[1]];
        // Rows: f_Σ, τx, τy; columns: the three remaining rotors.
        let m = Matrix3::from_fn(|row, col| {
            let r = vehicle.rotors[idx[col]];
            match row {
                0 => 1.0,
                1 => -r.y_m,
                _ => r.x_m,
            }
        });
        let solve = m.try_inverse().ok_or(RecoveryError::SingularRotors)?;
        let [ix, iy, iz] = vehicle.inertia_kg_m2;
        Ok(Self {
            vehicle,
            drag,
            gains,
            roles,
            equilibrium,
            solve,
            inertia: Vector3::new(ix, iy, iz),
        })
    }

    /// The design equilibrium.
    pub fn equilibrium(&self) -> &Equilibrium {
        &self.equilibrium
    }

    /// Which rotor is lost and which are left.
    pub fn roles(&self) -> &RotorRoles {
        &self.roles
    }

    /// Rotor forces for collective `f_sum_n` and roll/pitch torques `tau_xy`, exact on the three
    /// remaining rotors (the lost one 0), before limiting.
    pub fn allocate(&self, f_sum_n: f64, tau_x_n_m: f64, tau_y_n_m: f64) -> Vec4 {
        let u = self.solve * Vector3::new(f_sum_n, tau_x_n_m, tau_y_n_m);
        let mut f = Vec4::zeros();
        f[self.roles.opposite] = u[0];
        f[self.roles.neighbours[0]] = u[1];
        f[self.roles.neighbours[1]] = u[2];
        f
    }

    /// One control step in state `s` toward `target`. Allocation-free; a non-finite state gives
    /// the equilibrium forces.
    pub fn step(&self, s: &RigidState, target: &RecoveryTarget) -> RecoveryOutput {
        self.step_reference(s, &RecoveryReference::hold(target))
    }

    /// One control step in state `s` along `reference` (position with velocity and
    /// acceleration feed-forward, e.g. a descent). [`Recovery::step`] is this with both
    /// feed-forwards zero. Allocation-free; a non-finite state gives the equilibrium forces.
    pub fn step_reference(&self, s: &RigidState, reference: &RecoveryReference) -> RecoveryOutput {
        let v = &self.vehicle;
        let g = &self.gains;
        let n_bar = self.equilibrium.axis_frd;
        let finite = s.position_ned_m.iter().all(|x| x.is_finite())
            && s.velocity_ned_m_s.iter().all(|x| x.is_finite())
            && s.rates_frd_rad_s.iter().all(|x| x.is_finite())
            && s.attitude.coords.iter().all(|x| x.is_finite());
        if !finite {
            return RecoveryOutput {
                force_n: self.equilibrium.force_n,
                saturated: [false; 4],
                axis_desired_ned: -Vector3::z(),
                axis_error_rad: f64::NAN,
            };
        }
        // Outer loop: desired acceleration (critically damped PD per axis), horizontal part
        // limited by the tilt limit.
        let e = reference.position_ned_m - s.position_ned_m;
        let ev = s.velocity_ned_m_s - reference.velocity_ned_m_s;
        let ff = &reference.acceleration_ned_m_s2;
        let (wp, wa) = (g.position_omega_rad_s, g.altitude_omega_rad_s);
        let mut acc = Vector3::new(
            wp * wp * e.x - 2.0 * wp * ev.x + ff.x,
            wp * wp * e.y - 2.0 * wp * ev.y + ff.y,
            wa * wa * e.z - 2.0 * wa * ev.z + ff.z,
        );
        acc.z = acc.z.clamp(-0.5 * v.gravity_m_s2, 0.5 * v.gravity_m_s2);
        let horiz = acc.x.hypot(acc.y);
        let horiz_max = (v.gravity_m_s2 - acc.z) * g.tilt_max_rad.tan();
        if horiz > horiz_max {
            acc.x *= horiz_max / horiz;
            acc.y *= horiz_max / horiz;
        }
        // Thrust needed: m (a − g e_z) in NED; the axis points along it.
        let f_des = (acc - Vector3::new(0.0, 0.0, v.gravity_m_s2)) * v.mass_kg;
        let n_des = f_des.normalize();
        let h = s.attitude.inverse_transform_vector(&n_des);
        // Collective: the thrust component along n̄ must supply |f_des|.
        let f_sum = f_des.norm() / (-n_bar.z);

        // Reduced attitude: ḣ = h × ω; want ḣ_xy = −k_h (h − n̄)_xy. Solve for p, q.
        let w = s.rates_frd_rad_s;
        let kh = g.axis_rate_1_s;
        let hz = if h.z.abs() < 0.3 { -0.3 } else { h.z };
        let hdot_x_des = -kh * (h.x - n_bar.x);
        let hdot_y_des = -kh * (h.y - n_bar.y);
        let q_d = (h.y * w.z - hdot_x_des) / hz;
        let p_d = (hdot_y_des + h.x * w.z) / hz;
        // Feed-forward of the desired rates' derivative (ṙ neglected: the spin changes slowly).
        let hdot = h.cross(&w);
        let q_d_dot = (hdot.y * w.z + kh * hdot.x - q_d * hdot.z) / hz;
        let p_d_dot = (-kh * hdot.y + hdot.x * w.z - p_d * hdot.z) / hz;
        let kw = g.rate_bandwidth_1_s;
        let wdot = Vector3::new(p_d_dot + kw * (p_d - w.x), q_d_dot + kw * (q_d - w.y), 0.0);
        // Invert I ω̇ = τ − ω × Iω − D(ω) on the roll and pitch rows.
        let tau = self.inertia.component_mul(&wdot)
            + w.cross(&self.inertia.component_mul(&w))
            + self.drag.torque_n_m(&w);
        // Each force limited to [0, F_max] on its own. A collective-first desaturation (keep
        // f_Σ, then the neighbours' torque, then the opposite rotor's) was measured worse:
        // drift 3.44 m instead of 2.03 m, because the neighbours held at F_max while the
        // opposite rotor is clipped at 0 are what spins the body up (yaw torque k (f₃ + f₄)),
        // and the spin is what gives the tilt authority back (docs/math.md).
        let demand = self.allocate(f_sum, tau.x, tau.y);
        let mut force_n = demand;
        let mut saturated = [false; 4];
        for (i, f) in force_n.iter_mut().enumerate() {
            if i == self.roles.lost {
                *f = 0.0;
                continue;
            }
            let lim = f.clamp(0.0, v.force_max_n);
            saturated[i] = lim != *f;
            *f = lim;
        }
        let n_world = s.attitude.transform_vector(&n_bar);
        RecoveryOutput {
            force_n,
            saturated,
            axis_desired_ned: n_des,
            axis_error_rad: n_world.dot(&n_des).clamp(-1.0, 1.0).acos(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::Vehicle;

    /// PX4 SIH-like quad X with the thrust-to-weight and yaw drag of `scenarios/lost-rotor.toml`.
    fn sih() -> (Vehicle, YawDrag) {
        let v = Vehicle {
            mass_kg: 1.0,
            arm_m: 0.17,
            inertia_kg_m2: [0.025, 0.025, 0.030],
            drag_coeff_n_m_s2: 1.6e-7,
            thrust_coeff_n_s2: 1.0e-5,
            gravity_m_s2: 9.81,
            force_max_n: 6.5,
            rotors: Vehicle::x_rotors(0.17),
        };
        let d = YawDrag {
            linear_n_m_s_rad: [1e-3, 1e-3, 1e-3],
            quadratic_n_m_s2_rad2: [2e-4, 2e-4, 2e-4],
        };
        (v, d)
    }

    #[test]
    fn equilibrium_balances_every_torque_and_the_weight() {
        let (v, d) = sih();
        for share in [0.0, 0.1, 0.3, 0.5] {
            let e = relaxed_hover(&v, &d, 0, share).unwrap();
            let (tau, sum) = wrench(&v, &e.force_n);
            let i = Vector3::new(0.025, 0.025, 0.030);
            let w = e.omega_frd_rad_s;
            let resid = tau - w.cross(&i.component_mul(&w)) - d.torque_n_m(&w);
            assert!(
                resid.norm() < 1e-9,
                "share {share}: residual torque {resid}"
            );
            assert!((sum * (-e.axis_frd.z) - 9.81).abs() < 1e-9);
            assert_eq!(e.force_n[0], 0.0);
            // ω̄ ∥ n̄.
            assert!(w.normalize().cross(&e.axis_frd).norm() < 1e-12);
        }
    }

    #[test]
    fn equilibrium_matches_the_static_closed_form_without_tilt_damping() {
        // No damping on roll/pitch: 2a f_opp = (Iz − Ix) r (p + q)... in the X frame with rotor 1
        // lost, τx = a (f2 + f3 − f4), τy = a (−f2 + f3 − f4), f3 = f4, so τx = a f2 = ΔI q r,
        // τy = −a f2 = −ΔI p r: p = q = a f2 / (ΔI r).
        let (v, mut d) = sih();
        d.linear_n_m_s_rad[0] = 0.0;
        d.linear_n_m_s_rad[1] = 0.0;
        d.quadratic_n_m_s2_rad2[0] = 0.0;
        d.quadratic_n_m_s2_rad2[1] = 0.0;
        let e = relaxed_hover(&v, &d, 0, 0.3).unwrap();
        let a = 0.17 * std::f64::consts::FRAC_1_SQRT_2;
        let w = e.omega_frd_rad_s;
        let f2 = e.force_n[1];
        let expect = a * f2 / (0.005 * w.z);
        assert!((w.x - expect).abs() < 1e-9 && (w.y - expect).abs() < 1e-9);
        // Yaw: k (f2 − f3 − f4) = D1 r + D2 |r| r (rotor 2 CCW, 3 and 4 CW).
        let k = 0.016;
        let tz = k * (f2 - e.force_n[2] - e.force_n[3]);
        assert!((tz - (1e-3 * w.z + 2e-4 * w.z.abs() * w.z)).abs() < 1e-12);
        assert!(
            w.z < 0.0,
            "rotor 1 (CCW) lost: the CW pair spins the body to negative yaw"
        );
    }

    #[test]
    fn paper_vehicle_is_at_the_physical_limit() {
        // Isotropic inertia: ω × Iω = 0, so τx = τy = 0 (plus frame, rotor 1 lost: τy = l f3,
        // τx = l (f4 − f2)) forces f3 = 0 and f2 = f4 = m g / 2 = 9.81 N = F_max.
        let v = Vehicle::paper();
        let d = YawDrag {
            linear_n_m_s_rad: [0.0, 0.0, 0.0],
            quadratic_n_m_s2_rad2: [0.0, 0.0, 1e-3],
        };
        let e = relaxed_hover(&v, &d, 0, 0.0).unwrap();
        assert!((e.force_n[1] - 9.81).abs() < 1e-12 && (e.force_n[3] - 9.81).abs() < 1e-12);
        assert_eq!(e.force_n[2], 0.0);
        assert!(e.margin.abs() < 1e-12, "margin {}", e.margin);
        assert_eq!(
            relaxed_hover(&v, &d, 0, 0.3),
            Err(RecoveryError::NoGyroscopicTorque)
        );
    }

    #[test]
    fn allocation_is_exact_on_the_three_rotors() {
        let (v, d) = sih();
        let r = Recovery::new(v, d, 0, RecoveryGains::default()).unwrap();
        let f = r.allocate(9.0, 0.05, -0.03);
        let (tau, sum) = wrench(&v, &f);
        assert_eq!(f[0], 0.0);
        assert!((sum - 9.0).abs() < 1e-12);
        assert!((tau.x - 0.05).abs() < 1e-12 && (tau.y + 0.03).abs() < 1e-12);
    }

    #[test]
    fn at_the_equilibrium_the_controller_commands_the_equilibrium_forces() {
        let (v, d) = sih();
        let r = Recovery::new(v, d, 0, RecoveryGains::default()).unwrap();
        let e = *r.equilibrium();
        // Attitude with n̄ pointing straight up (−z NED).
        let att = nalgebra::UnitQuaternion::rotation_between(&e.axis_frd, &-Vector3::z()).unwrap();
        let s = RigidState {
            position_ned_m: Vector3::new(0.0, 0.0, -5.0),
            velocity_ned_m_s: Vector3::zeros(),
            attitude: att,
            rates_frd_rad_s: e.omega_frd_rad_s,
        };
        let out = r.step(
            &s,
            &RecoveryTarget {
                position_ned_m: Vector3::new(0.0, 0.0, -5.0),
            },
        );
        assert!(
            (out.force_n - e.force_n).norm() < 1e-9,
            "{} vs {}",
            out.force_n,
            e.force_n
        );
        assert_eq!(out.saturated, [false; 4]);
        assert!(out.axis_error_rad < 1e-7);
    }
}
