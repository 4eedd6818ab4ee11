//! Typed vehicle description: Table I, and rotor geometry from which `B` (eq. 6) is derived.

use std::fmt;

/// Spin direction of a rotor, seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spin {
    /// Clockwise seen from above: its reaction torque yaws the body counter-clockwise
    /// (negative yaw in FRD), so its column of `B` has `−d/c` in the yaw row.
    Cw,
    /// Counter-clockwise seen from above: `+d/c` in the yaw row.
    Ccw,
}

impl Spin {
    /// Sign of the yaw reaction torque in body FRD (z down): CCW → +1, CW → −1.
    pub fn yaw_sign(self) -> f64 {
        match self {
            Spin::Cw => -1.0,
            Spin::Ccw => 1.0,
        }
    }
}

/// One rotor: position of its hub in body FRD (metres) and its spin direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// Forward offset of the hub from the centre of mass [m].
    pub x_m: f64,
    /// Rightward offset of the hub from the centre of mass [m].
    pub y_m: f64,
    /// Spin direction seen from above.
    pub spin: Spin,
}

/// A quadrotor as the paper's model (1) sees it, plus the actuator limit the paper omits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Mass `m` [kg].
    pub mass_kg: f64,
    /// Reference arm length `l` [m]: the torque rows of `B` are torque / l, as in eq. (6).
    pub arm_m: f64,
    /// Principal moments of inertia `(Ix, Iy, Iz)` [kg m²].
    pub inertia_kg_m2: [f64; 3],
    /// Rotor drag coefficient `d` [N m s²].
    pub drag_coeff_n_m_s2: f64,
    /// Rotor thrust coefficient `c` [N s²].
    pub thrust_coeff_n_s2: f64,
    /// Gravitational acceleration `g` [m/s²].
    pub gravity_m_s2: f64,
    /// Largest force one rotor can produce, `F_max` [N]. Commands are limited to [0, F_max].
    pub force_max_n: f64,
    /// The four rotors, motors 1..4.
    pub rotors: [Rotor; 4],
}

impl Vehicle {
    /// Table I of the paper, "+" frame as in eq. (6), and F_max = 9.81 N (thrust-to-weight 2),
    /// as fixed by `docs/paper-scenario.md`.
    pub fn paper() -> Self {
        let arm_m = 0.2;
        Self {
            mass_kg: 2.0,
            arm_m,
            inertia_kg_m2: [1.2416, 1.2416, 1.2416],
            drag_coeff_n_m_s2: 7.5e-7,
            thrust_coeff_n_s2: 3.13e-5,
            gravity_m_s2: 9.81,
            force_max_n: 9.81,
            rotors: Self::plus_rotors(arm_m),
        }
    }

    /// The "+" layout that reproduces eq. (6): 1 rear CW, 2 right CCW, 3 front CW, 4 left CCW.
    pub fn plus_rotors(arm_m: f64) -> [Rotor; 4] {
        [
            Rotor {
                x_m: -arm_m,
                y_m: 0.0,
                spin: Spin::Cw,
            },
            Rotor {
                x_m: 0.0,
                y_m: arm_m,
                spin: Spin::Ccw,
            },
            Rotor {
                x_m: arm_m,
                y_m: 0.0,
                spin: Spin::Cw,
            },
            Rotor {
                x_m: 0.0,
                y_m: -arm_m,
                spin: Spin::Ccw,
            },
        ]
    }

    /// PX4's quad "X" layout (hubs at `arm_m` from the centre, on the diagonals):
    /// 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.
    pub fn x_rotors(arm_m: f64) -> [Rotor; 4] {
        let a = arm_m * std::f64::consts::FRAC_1_SQRT_2;
        [
            Rotor {
                x_m: a,
                y_m: a,
                spin: Spin::Ccw,
            },
            Rotor {
                x_m: -a,
                y_m: -a,
                spin: Spin::Ccw,
            },
            Rotor {
                x_m: a,
                y_m: -a,
                spin: Spin::Cw,
            },
            Rotor {
                x_m: -a,
                y_m: a,
                spin: Spin::Cw,
            },
        ]
    }

    /// Yaw torque per newton of thrust, `d / c` [m].
    pub fn yaw_moment_per_force_m(&self) -> f64 {
        self.drag_coeff_n_m_s2 / self.thrust_coeff_n_s2
    }

    /// Force per rotor at hover, `m g / 4` [N].
    pub fn hover_force_n(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2 / 4.0
    }

    /// Checks the physical preconditions every other part relies on.
    pub fn validate(&self) -> Result<(), VehicleError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("arm_m", self.arm_m),
            ("inertia_kg_m2[0]", self.inertia_kg_m2[0]),
            ("inertia_kg_m2[1]", self.inertia_kg_m2[1]),
            ("inertia_kg_m2[2]", self.inertia_kg_m2[2]),
            ("drag_coeff_n_m_s2", self.drag_coeff_n_m_s2),
            ("thrust_coeff_n_s2", self.thrust_coeff_n_s2),
            ("gravity_m_s2", self.gravity_m_s2),
            ("force_max_n", self.force_max_n),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(VehicleError::NotPositive { name, value: v });
            }
        }
        for (i, r) in self.rotors.iter().enumerate() {
            if !(r.x_m.is_finite() && r.y_m.is_finite()) {
                return Err(VehicleError::RotorPosition { motor: i + 1 });
            }
        }
        if self.force_max_n <= self.hover_force_n() {
            return Err(VehicleError::CannotHover {
                force_max_n: self.force_max_n,
                hover_force_n: self.hover_force_n(),
            });
        }
        Ok(())
    }
}

impl Default for Vehicle {
    fn default() -> Self {
        Self::paper()
    }
}

/// Why a vehicle description was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleError {
    /// A quantity that must be finite and positive is not.
    NotPositive { name: &'static str, value: f64 },
    /// A rotor hub position is not finite.
    RotorPosition { motor: usize },
    /// The rotor layout gives a singular allocation matrix `B`: roll, pitch, yaw and thrust
    /// cannot be commanded independently.
    SingularAllocation,
    /// Four rotors at F_max cannot lift the vehicle with margin.
    CannotHover {
        force_max_n: f64,
        hover_force_n: f64,
    },
}

impl fmt::Display for VehicleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VehicleError::NotPositive { name, value } => {
                write!(f, "vehicle {name} must be finite and > 0, got {value}")
            }
            VehicleError::RotorPosition { motor } => {
                write!(f, "rotor {motor} position is not finite")
            }
            VehicleError::SingularAllocation => write!(
                f,
                "rotor layout gives a singular allocation matrix B (eq. 6): \
                 roll, pitch, yaw and thrust are not independently controllable"
            ),
            VehicleError::CannotHover {
                force_max_n,
                hover_force_n,
            } => write!(
                f,
                "force_max_n = {force_max_n} N is not above the hover force m g / 4 = {hover_force_n} N"
            ),
        }
    }
}

impl std::error::Error for VehicleError {}
