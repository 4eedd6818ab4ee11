//! # ftquad-fcs — the flight control system around the paper's controller
//!
//! Pure logic that the `autopilot` binary wraps: no MAVLink, no async, no I/O, no clock reads
//! (time comes in as arguments, on the autopilot clock), no allocation in the per-step
//! functions.
//!
//! | module | what |
//! |---|---|
//! | [`params`] | every tunable declared once, [`params::ParamStore`], persistence, `docs/parameters.md` |
//! | [`shaper`] | raw setpoints → C² references ξ1d, ξ̇1d, ξ̈1d (eqs. 25–26) inside the envelope |
//! | [`detector`] | per-motor fault detection and isolation on the observer's ΔF̂ (eq. 13) |
//! | [`modes`] | flight modes (PX4 custom-mode encoding), arming, takeoff/land, failsafes |
//! | [`text`] | fixed-capacity status texts (`STATUSTEXT`) |
//! | [`position`] | the outer position loop: NE position error → φd, θd with exact ξ̇1d, ξ̈1d (command-filtered, tilt-limited) |
//! | [`mission`] | uploaded mission items (MAVLink numbering), their validation and the plan in local NED |
//! | [`recovery_switch`] | the switch to three rotors on a complete loss (detector and estimate → `dobc::recovery::Recovery`), shared by `sil batch` and the autopilot |
//! | [`waypoints`] | straight legs with a C⁴ speed profile, and waypoint sequencing (acceptance radius, hold) |
//!
//! One control step of the autopilot, in order:
//!
//! 1. [`modes::FlightControl::step`] with the measured state → the reference and the state to
//!    control with (yaw aligned to the reference);
//! 2. `dobc::Dobc::step(state, reference)` → `StepStatus` (forces, ΔF̂);
//! 3. [`detector::FaultDetector::update`] with that status → fault events and motor health.

pub mod detector;
pub mod mission;
pub mod modes;
pub mod params;
pub mod position;
pub mod recovery_switch;
pub mod shaper;
pub mod text;
pub mod waypoints;
