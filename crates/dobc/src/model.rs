//! The paper's model, eqs. (1)–(7), in the compact form (2).

use crate::allocation::{self, Allocation, AllocationResult, Directions};
use crate::vehicle::{Vehicle, VehicleError};
use crate::{Mat4, Vec4};

/// Smallest value of `cos φ cos θ` used where the model divides by it (the fourth entry of
/// `G⁻¹`, eq. (11)). Assumption 2 of the paper keeps |φ|, |θ| < π/2 so that `G` is invertible;
/// this clamp (a combined tilt of about 84°) only keeps the arithmetic finite far outside any
/// flight envelope, where the model itself is no longer meaningful.
pub const MIN_TILT_COSINE: f64 = 0.1;

/// The generalised state of eq. (2): ξ1 = (φ, θ, ψ, h) [rad, rad, rad, m] and
/// ξ2 = (φ̇, θ̇, ψ̇, ḣ) [rad/s, rad/s, rad/s, m/s]. Note that ξ2 holds Euler-angle rates,
/// not body rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// ξ1 = (φ, θ, ψ, h).
    pub xi1: Vec4,
    /// ξ2 = dξ1/dt.
    pub xi2: Vec4,
}

impl State {
    /// A state from its two halves.
    pub fn new(xi1: Vec4, xi2: Vec4) -> Self {
        Self { xi1, xi2 }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        crate::all_finite(&self.xi1) & crate::all_finite(&self.xi2)
    }
}

/// The vehicle with the constant matrices of eq. (2) derived once: `B` (eq. 6) from the rotor
/// geometry, and its inverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    vehicle: Vehicle,
    b: Mat4,
    b_inv: Mat4,
    /// The constant parts of `f`, `G` and `G⁻¹`, derived once so that a step divides only by
    /// `cos φ cos θ`: ((Iy − Iz)/Ix, (Iz − Ix)/Iy, (Ix − Iy)/Iz), (l/Ix, l/Iy, 1/Iz),
    /// (Ix/l, Iy/l, Iz), 1/m.
    gyro: [f64; 3],
    g_const: [f64; 3],
    g_inv_const: [f64; 3],
    inv_mass: f64,
    /// How demands outside `[0, F_max]` are brought inside, and the yaw and thrust columns of
    /// `B⁻¹` it moves along.
    allocation: Allocation,
    directions: Directions,
}

impl Model {
    /// Validates the vehicle and derives `B` and `B⁻¹`.
    ///
    /// Column i of `B` is rotor i's contribution per newton to (roll torque / l,
    /// pitch torque / l, yaw torque, thrust). With thrust along −z body at hub (x, y):
    /// τx = −y F, τy = x F, τz = ±(d/c) F (sign from the spin). For the "+" layout of
    /// [`Vehicle::plus_rotors`] this is exactly eq. (6).
    pub fn new(vehicle: Vehicle) -> Result<Self, VehicleError> {
        vehicle.validate()?;
        let l = vehicle.arm_m;
        let k = vehicle.yaw_moment_per_force_m();
        let mut b = Mat4::zeros();
        for (i, r) in vehicle.rotors.iter().enumerate() {
            b[(0, i)] = -r.y_m / l;
            b[(1, i)] = r.x_m / l;
            b[(2, i)] = k * r.spin.yaw_sign();
            b[(3, i)] = 1.0;
        }
        let b_inv = b.try_inverse().ok_or(VehicleError::SingularAllocation)?;
        // A layout that is invertible only in floating-point noise is as useless as a
        // singular one: refuse if B B⁻¹ is far from I.
        if ((b * b_inv) - Mat4::identity()).amax() > 1e-9 || !b_inv.iter().all(|v| v.is_finite()) {
            return Err(VehicleError::SingularAllocation);
        }
        let [ix, iy, iz] = vehicle.inertia_kg_m2;
        Ok(Self {
            vehicle,
            b,
            b_inv,
            gyro: [(iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz],
            g_const: [l / ix, l / iy, 1.0 / iz],
            g_inv_const: [ix / l, iy / l, iz],
            inv_mass: 1.0 / vehicle.mass_kg,
            allocation: Allocation::default(),
            directions: Directions {
                yaw: b_inv.column(2).into_owned(),
                thrust: b_inv.column(3).into_owned(),
            },
        })
    }

    /// This model with `allocation` as the rule for demands outside `[0, F_max]`
    /// (default [`Allocation::Prioritized`]).
    pub fn with_allocation(mut self, allocation: Allocation) -> Self {
        self.allocation = allocation;
        self
    }

    /// The allocation rule in use.
    pub fn allocation(&self) -> Allocation {
        self.allocation
    }

    /// Brings the demanded rotor forces `demand_n` inside `[0, F_max]` by the model's
    /// allocation rule ([`crate::allocation`]). A demand inside the limits is returned as it is.
    pub fn allocate(&self, demand_n: &Vec4) -> AllocationResult {
        allocation::allocate(
            self.allocation,
            &self.directions,
            demand_n,
            self.vehicle.force_max_n,
        )
    }

    /// The paper's vehicle (Table I, "+" frame).
    pub fn paper() -> Self {
        Self::new(Vehicle::paper()).expect("Table I is a valid vehicle")
    }

    /// The vehicle this model was built from.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The allocation matrix `B`, eq. (6).
    pub fn b(&self) -> &Mat4 {
        &self.b
    }

    /// `B⁻¹`.
    pub fn b_inv(&self) -> &Mat4 {
        &self.b_inv
    }

    /// `f(ξ2)`, eq. (4): gyroscopic coupling and gravity.
    pub fn f(&self, xi2: &Vec4) -> Vec4 {
        let (p, q, r) = (xi2[0], xi2[1], xi2[2]);
        Vec4::new(
            self.gyro[0] * q * r,
            self.gyro[1] * p * r,
            self.gyro[2] * p * q,
            -self.vehicle.gravity_m_s2,
        )
    }

    /// `cos φ cos θ`, clamped below at [`MIN_TILT_COSINE`].
    pub fn tilt_cosine(&self, xi1: &Vec4) -> f64 {
        (xi1[0].cos() * xi1[1].cos()).max(MIN_TILT_COSINE)
    }

    /// Diagonal of `G(ξ1)`, eq. (5): (l/Ix, l/Iy, 1/Iz, cos φ cos θ / m). The last entry uses
    /// the unclamped cosine product: this is the plant's own gain.
    pub fn g_diag(&self, xi1: &Vec4) -> Vec4 {
        self.g_diag_from_cosines(xi1[0].cos() * xi1[1].cos())
    }

    /// [`Model::g_diag`] given `cos φ cos θ` (unclamped).
    pub fn g_diag_from_cosines(&self, cos_phi_cos_theta: f64) -> Vec4 {
        let [gx, gy, gz] = self.g_const;
        Vec4::new(gx, gy, gz, cos_phi_cos_theta * self.inv_mass)
    }

    /// Diagonal of `G⁻¹(ξ1)` = (Ix/l, Iy/l, Iz, m / (cos φ cos θ)) (docs/math.md), with the cosine
    /// product clamped at [`MIN_TILT_COSINE`].
    pub fn g_inv_diag(&self, xi1: &Vec4) -> Vec4 {
        self.g_inv_diag_from_cosines(xi1[0].cos() * xi1[1].cos())
    }

    /// [`Model::g_inv_diag`] given `cos φ cos θ` (clamped here).
    pub fn g_inv_diag_from_cosines(&self, cos_phi_cos_theta: f64) -> Vec4 {
        let [gx, gy, gz] = self.g_inv_const;
        Vec4::new(
            gx,
            gy,
            gz,
            self.vehicle.mass_kg / cos_phi_cos_theta.max(MIN_TILT_COSINE),
        )
    }

    /// `dξ2/dt = f(ξ2) + G(ξ1) B (F + ΔF)`, eq. (7), given the force the rotors actually
    /// produce, `F + ΔF`.
    pub fn xi2_dot(&self, state: &State, applied_force_n: &Vec4) -> Vec4 {
        self.xi2_dot_from_parts(
            &state.xi2,
            state.xi1[0].cos() * state.xi1[1].cos(),
            &self.wrench(applied_force_n),
        )
    }

    /// [`Model::xi2_dot`] from its parts: `cos φ cos θ` of the state (the only way ξ1 enters
    /// eq. 7) and the generalised forces `B (F + ΔF)` ([`Model::wrench`]). An integrator that
    /// knows them cheaply (the cosines from [`crate::trig`], one wrench per distinct force of
    /// an RK4 step) need not recompute them at every stage.
    pub fn xi2_dot_from_parts(&self, xi2: &Vec4, cos_phi_cos_theta: f64, wrench: &Vec4) -> Vec4 {
        self.f(xi2)
            + self
                .g_diag_from_cosines(cos_phi_cos_theta)
                .component_mul(wrench)
    }

    /// Full state derivative of eq. (7).
    pub fn state_dot(&self, state: &State, applied_force_n: &Vec4) -> State {
        State {
            xi1: state.xi2,
            xi2: self.xi2_dot(state, applied_force_n),
        }
    }

    /// The generalised forces `B F` = (τx/l, τy/l, τz, T).
    pub fn wrench(&self, force_n: &Vec4) -> Vec4 {
        self.b * force_n
    }
}
