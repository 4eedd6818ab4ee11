//! The composite DOBC law of Proposition 2, eqs. (25)–(26), plain backstepping beside it, and
//! the fixed-rate step that ties observer and law together.

use crate::Vec4;
use crate::allocation::AllocationStage;
use crate::model::{Model, State};
use crate::observer::{FaultObserver, Terms};

/// Largest `gain · dt` accepted for every entry of K1, K2 and A, the one bound every path
/// checks (scenario files, `PARAM_SET`, [`Dobc::set_gains`]). The observer's forward Euler step
/// is stable for `a dt < 2` and free of sign-alternating error for `a dt ≤ 1`, but with a gain's
/// `dt` above 0.5 its time constant is under two samples and the continuous-time design (the
/// paper's, with its closed forms) no longer describes the sampled loop; the same holds for the
/// backstepping poles set by K1 and K2. At 1 kHz: gains up to 500 /s.
pub const MAX_GAIN_DT: f64 = 0.5;

/// Controller and observer gains: the diagonals of K1, K2 (eqs. 25–26) and A (eq. 11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Diagonal of K1 in (φ, θ, ψ, h) order [1/s].
    pub k1: Vec4,
    /// Diagonal of K2 in (φ, θ, ψ, h) order [1/s].
    pub k2: Vec4,
    /// Diagonal of A, observer bandwidth per motor [1/s].
    pub a: Vec4,
}

impl Gains {
    /// Section V: K1 = K2 = diag(2, 2, 0.1, 2), A = diag(10, 10, 10, 10).
    pub fn paper() -> Self {
        Self {
            k1: Vec4::new(2.0, 2.0, 0.1, 2.0),
            k2: Vec4::new(2.0, 2.0, 0.1, 2.0),
            a: Vec4::repeat(10.0),
        }
    }

    /// True when every gain is finite and strictly positive (K1, K2, A positive definite).
    pub fn is_valid(&self) -> bool {
        self.k1
            .iter()
            .chain(self.k2.iter())
            .chain(self.a.iter())
            .all(|g| g.is_finite() && *g > 0.0)
    }

    /// [`Gains::is_valid`] and, for a loop period `dt_s`, every entry of K1, K2 and A times
    /// `dt_s` at most [`MAX_GAIN_DT`].
    pub fn is_valid_for(&self, dt_s: f64) -> bool {
        self.is_valid()
            && dt_s.is_finite()
            && dt_s > 0.0
            && [&self.k1, &self.k2, &self.a]
                .iter()
                .all(|g| g.iter().all(|g| g * dt_s <= MAX_GAIN_DT))
    }
}

impl Default for Gains {
    fn default() -> Self {
        Self::paper()
    }
}

/// A C² reference ξ1d with its first two derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// ξ1d = (φd, θd, ψd, hd) [rad, rad, rad, m].
    pub pos: Vec4,
    /// dξ1d/dt.
    pub vel: Vec4,
    /// d²ξ1d/dt².
    pub acc: Vec4,
}

impl Reference {
    /// Holds `pos` with zero derivatives.
    pub fn hold(pos: Vec4) -> Self {
        Self {
            pos,
            vel: Vec4::zeros(),
            acc: Vec4::zeros(),
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        crate::all_finite(&self.pos) & crate::all_finite(&self.vel) & crate::all_finite(&self.acc)
    }
}

/// Which control law flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Law {
    /// The composite law, eq. (25): compensates the observer's estimate with −ΔF̂.
    #[default]
    Dobc,
    /// Plain integrator backstepping: eq. (25) without −ΔF̂. The observer still runs as a monitor.
    Backstepping,
}

impl Law {
    /// A short lower-case name ("dobc", "backstepping").
    pub fn name(self) -> &'static str {
        match self {
            Law::Dobc => "dobc",
            Law::Backstepping => "backstepping",
        }
    }
}

/// What the law computes before any limit is applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawOutput {
    /// Rotor forces demanded by eq. (25) [N].
    pub force_n: Vec4,
    /// Tracking error S1 = ξ1 − ξ1d.
    pub s1: Vec4,
    /// Virtual-control error S2 = ξ2 − ξ̇1d + K1 S1, eq. (26).
    pub s2: Vec4,
}

/// Eq. (25)–(26):
///
/// ```text
/// S1 = ξ1 − ξ1d,  S2 = ξ2 − ξ̇1d + K1 S1
/// F  = −ΔF̂ + B⁻¹ G⁻¹(ξ1) [ −f(ξ2) + ξ̈1d − K1 (S2 − K1 S1) − S1 − K2 S2 ]
/// ```
///
/// Pass `df_hat = 0` for plain backstepping.
pub fn control_law(
    model: &Model,
    gains: &Gains,
    state: &State,
    reference: &Reference,
    df_hat: &Vec4,
) -> LawOutput {
    control_law_with(
        model,
        gains,
        state,
        reference,
        df_hat,
        &model.g_inv_diag(&state.xi1),
        &model.f(&state.xi2),
    )
}

/// [`control_law`] with `G⁻¹(ξ1)` and `f(ξ2)` already computed.
fn control_law_with(
    model: &Model,
    gains: &Gains,
    state: &State,
    reference: &Reference,
    df_hat: &Vec4,
    g_inv: &Vec4,
    f: &Vec4,
) -> LawOutput {
    let s1 = state.xi1 - reference.pos;
    let s2 = state.xi2 - reference.vel + gains.k1.component_mul(&s1);
    let v = -f + reference.acc
        - gains.k1.component_mul(&(s2 - gains.k1.component_mul(&s1)))
        - s1
        - gains.k2.component_mul(&s2);
    let force_n = -df_hat + model.b_inv() * g_inv.component_mul(&v);
    LawOutput { force_n, s1, s2 }
}

/// Limits each force to [0, F_max] (the paper has no limits; a rotor cannot push down or
/// exceed its maximum). Returns the limited forces and which motors were limited.
pub fn saturate(force_n: &Vec4, force_max_n: f64) -> (Vec4, [bool; 4]) {
    let mut out = *force_n;
    let mut sat = [false; 4];
    for i in 0..4 {
        let f = force_n[i];
        if f < 0.0 {
            out[i] = 0.0;
            sat[i] = true;
        } else if f > force_max_n {
            out[i] = force_max_n;
            sat[i] = true;
        }
    }
    (out, sat)
}

/// Everything one control step computed: the feed for flight logs and fault telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepStatus {
    /// Observer estimate ΔF̂ at this sample [N per motor, negative = lost force].
    pub df_hat: Vec4,
    /// Tracking error S1 = ξ1 − ξ1d.
    pub s1: Vec4,
    /// S2, eq. (26).
    pub s2: Vec4,
    /// Forces demanded by the law before limiting [N].
    pub force_demand_n: Vec4,
    /// Forces commanded to the rotors, within [0, F_max] by the model's allocation rule
    /// ([`crate::allocation`]) [N].
    pub force_n: Vec4,
    /// Per motor: the demand was outside [0, F_max], so the allocation changed the command.
    pub saturated: [bool; 4],
    /// Which allocation rule produced `force_n`.
    pub allocation: AllocationStage,
    /// Yaw torque the allocation added to the demand [N m].
    pub yaw_shift_n_m: f64,
    /// Collective thrust the allocation added to the demand [N] (negative: reduced).
    pub thrust_shift_n: f64,
    /// The input (state or reference) was not finite: the step was refused, the previous
    /// command is held and the observer was not advanced.
    pub input_rejected: bool,
}

impl StepStatus {
    /// True when any motor was limited this step.
    pub fn any_saturated(&self) -> bool {
        self.saturated.iter().any(|s| *s)
    }
}

/// The fixed-rate loop of Fig. 1: at each sample t_k the observer gives ΔF̂_k = ẑ_k + P(ξ_k),
/// the law gives F_k, F_k is brought within [0, F_max] by the model's allocation rule
/// ([`crate::allocation`]), and ẑ advances to t_k + dt with that limited F_k held (the force
/// the rotors are asked for, which is what the observer must compare against).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dobc {
    model: Model,
    gains: Gains,
    law: Law,
    observer: FaultObserver,
    dt_s: f64,
    last: StepStatus,
}

impl Dobc {
    /// A controller for `model` with `gains` at loop period `dt_s`, observer initialised so that
    /// ΔF̂ = 0 at `initial`. Precondition: `gains.is_valid_for(dt_s)` (checked where gains
    /// enter: scenario files and parameters); violated, the observer may oscillate.
    pub fn new(model: Model, gains: Gains, law: Law, dt_s: f64, initial: &State) -> Self {
        let observer = FaultObserver::new(&model, &gains.a, initial);
        let hover = Vec4::repeat(model.vehicle().hover_force_n());
        Self {
            dt_s,
            model,
            gains,
            law,
            observer,
            last: StepStatus {
                force_n: hover,
                force_demand_n: hover,
                ..StepStatus::default()
            },
        }
    }

    /// One control step at the sample `state` with reference `reference`.
    pub fn step(&mut self, state: &State, reference: &Reference) -> StepStatus {
        if !state.is_finite() || !reference.is_finite() {
            self.last.input_rejected = true;
            return self.last;
        }
        let a = self.gains.a;
        let terms = Terms::new(&self.model, &a, state);
        let df_hat = self.observer.z_hat() + terms.p;
        let compensation = match self.law {
            Law::Dobc => df_hat,
            Law::Backstepping => Vec4::zeros(),
        };
        let out = control_law_with(
            &self.model,
            &self.gains,
            state,
            reference,
            &compensation,
            &terms.g_inv,
            &terms.f,
        );
        let alloc = self.model.allocate(&out.force_n);
        let force_n = alloc.force_n;
        self.observer
            .advance_with(&self.model, &a, self.dt_s, &terms, &force_n);
        self.last = StepStatus {
            df_hat,
            s1: out.s1,
            s2: out.s2,
            force_demand_n: out.force_n,
            force_n,
            saturated: alloc.saturated,
            allocation: alloc.stage,
            yaw_shift_n_m: alloc.yaw_shift_n_m,
            thrust_shift_n: alloc.thrust_shift_n,
            input_rejected: false,
        };
        self.last
    }

    /// The model in use.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The gains in use.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// The law in use.
    pub fn law(&self) -> Law {
        self.law
    }

    /// The loop period [s].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The observer.
    pub fn observer(&self) -> &FaultObserver {
        &self.observer
    }

    /// The last step's status.
    pub fn last(&self) -> &StepStatus {
        &self.last
    }

    /// Switches the law from the next step on. The observer is untouched: it runs in both.
    pub fn set_law(&mut self, law: Law) {
        self.law = law;
    }

    /// Changes gains from the next step on. Changing A changes P, so the observer state is
    /// shifted to keep the current estimate continuous: ẑ' = ΔF̂(ξ) − P'(ξ) at `state`.
    /// Invalid gains (see [`Gains::is_valid_for`] at the current period) are refused and
    /// `false` returned; the old gains stay.
    pub fn set_gains(&mut self, gains: Gains, state: &State) -> bool {
        if !gains.is_valid_for(self.dt_s) {
            return false;
        }
        if gains.a != self.gains.a && state.is_finite() {
            let df = self.observer.estimate(&self.model, &self.gains.a, state);
            self.observer =
                FaultObserver::from_z(df - FaultObserver::p(&self.model, &gains.a, state));
        }
        self.gains = gains;
        true
    }

    /// Changes the loop period. Refused (returns `false`) unless the gains stay valid for it.
    pub fn set_dt(&mut self, dt_s: f64) -> bool {
        if !self.gains.is_valid_for(dt_s) {
            return false;
        }
        self.dt_s = dt_s;
        true
    }

    /// Restarts the observer with a zero estimate at `state` (e.g. on arming).
    pub fn reset_observer(&mut self, state: &State) {
        self.observer = FaultObserver::new(&self.model, &self.gains.a, state);
    }
}
