//! AUTO.MISSION flying an uploaded mission ([`crate::mission::Plan`]), item by item, as PX4's
//! navigator does for a multicopter:
//!
//! - `NAV_TAKEOFF`: climb over the current point to the item's altitude; reached when the
//!   altitude reference is there and the vehicle within [`ALT_ACCEPTANCE_M`] of it.
//! - `NAV_WAYPOINT` / `NAV_LOITER_TIME`: the altitude reference moves to the item's altitude
//!   (at `MPC_Z_VEL_MAX_UP` / `_DN`, as every altitude change) while a straight leg
//!   ([`crate::waypoints::Leg`], rest to rest, C⁴) flies from the current hold point to the
//!   item at the mission speed; reached when the leg has arrived, the vehicle is within the
//!   item's acceptance radius horizontally and within [`ALT_ACCEPTANCE_M`] vertically; then
//!   held for the item's hold time. Started on the ground, the vehicle first climbs over its
//!   point to the item's altitude (at least `MIS_TAKEOFF_ALT`), as PX4 inserts a takeoff.
//! - `NAV_LAND`: fly to the point (if it has one), then descend as AUTO.LAND does; reached
//!   at touchdown, then disarmed after `COM_DISARM_LAND`.
//! - `NAV_RETURN_TO_LAUNCH`: reached at once; AUTO.RTL takes over (climb, return, land).
//! - `DO_CHANGE_SPEED`: the speed of the following legs (`MPC_XY_CRUISE` until one is met,
//!   capped at `MPC_XY_VEL_MAX`).
//!
//! At most one item is reached per step, so every `MISSION_ITEM_REACHED` is reported. After
//! the last item the vehicle holds the last point (still AUTO.MISSION, mission complete).
//! Leaving AUTO.MISSION pauses the mission at its current item; coming back resumes that item
//! from where the vehicle is; a complete mission starts again from item 0.

use super::{FlightControl, FlightMode, Horizontal, Refusal};
use crate::mission::{Action, DEFAULT_ACCEPTANCE_RADIUS_M, Plan};
use crate::params::{Param, ParamStore};
use crate::text::{Severity, Text};
use dobc::State;

/// A position item is reached vertically within this distance of its altitude \[m\] (PX4's
/// `NAV_MC_ALT_RAD` default).
pub const ALT_ACCEPTANCE_M: f64 = 0.8;

/// Where an uploaded mission is (the `MISSION_STATE` values `MISSION_CURRENT` carries).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionProgress {
    /// No mission uploaded (1).
    NoMission = 1,
    /// Uploaded, not started (2).
    NotStarted = 2,
    /// Being flown (3).
    Active = 3,
    /// Started, then another mode was selected (4).
    Paused = 4,
    /// Every item done (5).
    Complete = 5,
}

/// The uploaded mission's progress at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionStatus {
    /// The item flown now (or next) \[sequence number\].
    pub current: u16,
    /// Number of items.
    pub total: u16,
    /// The item reached at this step, if any (`MISSION_ITEM_REACHED`).
    pub reached: Option<u16>,
    /// Where the mission is.
    pub progress: MissionProgress,
}

impl MissionStatus {
    /// No mission.
    pub const NONE: MissionStatus = MissionStatus {
        current: 0,
        total: 0,
        reached: None,
        progress: MissionProgress::NoMission,
    };
}

/// What the current item is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Phase {
    /// To be started at the next step.
    Start,
    /// Climbing over the current point to `target_h_m`; then the item is reached (takeoff)
    /// or its leg starts (`then_fly`).
    Climb { target_h_m: f64, then_fly: bool },
    /// Flying the leg to `to`, altitude reference moving to `target_h_m`.
    Fly {
        to: [f64; 2],
        target_h_m: f64,
        radius_m: f64,
        hold_s: f64,
        land: bool,
    },
    /// Reached, holding until `until_s`.
    Hold { until_s: f64 },
    /// Descending to touchdown (a land item).
    Descend,
    /// Touched down (the land item reached), waiting for `COM_DISARM_LAND`.
    Landed,
    /// Every item done.
    Done,
}

/// An uploaded mission and where its flight is.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct PlanRun {
    plan: Plan,
    current: usize,
    pub(super) phase: Phase,
    speed_m_s: Option<f64>,
    started: bool,
    reached: Option<u16>,
}

fn seq(i: usize) -> u16 {
    u16::try_from(i).unwrap_or(u16::MAX)
}

impl FlightControl {
    /// Loads an uploaded mission (`None` or an empty plan: cleared) at autopilot time
    /// `time_s`. AUTO.MISSION flies it from then on instead of a scenario trajectory. Flying
    /// a mission already, the new one starts at its item 0 from where the vehicle is; a
    /// cleared mission in flight leaves the vehicle holding its position (AUTO.LOITER).
    pub fn set_plan(&mut self, plan: Option<Plan>, time_s: f64, p: &ParamStore) {
        let flying = self.flying_plan();
        self.plan = plan.filter(|pl| !pl.is_empty()).map(|plan| PlanRun {
            plan,
            current: 0,
            phase: Phase::Start,
            speed_m_s: None,
            started: false,
            reached: None,
        });
        if self.mode != FlightMode::Mission || !self.armed {
            return;
        }
        if self.plan.is_some() {
            self.enter_mode(FlightMode::Mission, time_s, p);
        } else if flying {
            self.notice(
                time_s,
                Severity::Warning,
                Text::from_str_truncated("mission cleared: holding"),
            );
            let hold = self.hold_mode();
            self.set_mode(hold, time_s, p);
        }
    }

    /// Makes item `seq` the current one (`MISSION_SET_CURRENT`): flying the mission, the
    /// vehicle goes there now.
    pub fn set_mission_current(
        &mut self,
        seq: u16,
        time_s: f64,
        p: &ParamStore,
    ) -> Result<(), Refusal> {
        let flying = self.flying_plan();
        let Some(run) = self.plan.as_mut() else {
            return Err(Refusal::NoMission);
        };
        let total = run.plan.len();
        if usize::from(seq) >= total {
            return Err(Refusal::NoSuchItem {
                seq,
                total: self::seq(total),
            });
        }
        run.current = usize::from(seq);
        run.phase = Phase::Start;
        if flying {
            // Leave a descent or climb where it is: the item starts from the hold point.
            let lim = self.limits(p);
            self.shaper.hold(&lim);
            self.hold_here(time_s, None);
        }
        Ok(())
    }

    /// `MAV_CMD_MISSION_START`: fly the uploaded mission from item `first` (or the current
    /// one).
    pub(super) fn mission_start(
        &mut self,
        first: Option<u16>,
        time_s: f64,
        p: &ParamStore,
    ) -> Result<(), Refusal> {
        if self.plan.is_none() {
            return Err(Refusal::NoMission);
        }
        if !self.armed {
            return Err(Refusal::NotArmed);
        }
        if !self.position_ready() {
            return Err(Refusal::NoPosition);
        }
        if let Some(s) = first {
            self.set_mission_current(s, time_s, p)?;
        }
        self.set_mode(FlightMode::Mission, time_s, p);
        Ok(())
    }

    /// AUTO.MISSION flies an uploaded mission (rather than a scenario trajectory).
    pub(super) fn flying_plan(&self) -> bool {
        self.mode == FlightMode::Mission && self.plan.is_some()
    }

    /// An uploaded mission is loaded.
    pub fn has_plan(&self) -> bool {
        self.plan.is_some()
    }

    /// Entering AUTO.MISSION with a mission: hold here, (re)start the current item.
    pub(super) fn plan_enter(&mut self, t: f64, p: &ParamStore) {
        let lim = self.limits(p);
        self.shaper.hold(&lim);
        self.hold_here(t, None);
        let armed = self.armed;
        let Some(run) = self.plan.as_mut() else {
            return;
        };
        if matches!(run.phase, Phase::Done | Phase::Landed) {
            run.current = 0;
            run.speed_m_s = None;
        }
        run.phase = Phase::Start;
        if armed {
            run.started = true;
        }
    }

    /// The vehicle landed (disarmed after touchdown) or was disarmed: a complete mission
    /// starts again from item 0 next time; an unfinished one resumes at its item.
    pub(super) fn plan_disarmed(&mut self) {
        if let Some(run) = self.plan.as_mut() {
            if run.phase == Phase::Landed {
                run.phase = Phase::Done;
            }
            if run.phase == Phase::Done {
                run.current = 0;
                run.speed_m_s = None;
                run.started = false;
            }
            if !matches!(run.phase, Phase::Done) {
                run.phase = Phase::Start;
            }
        }
    }

    /// The mission's land item touched down.
    pub(super) fn plan_touchdown(&mut self, t: f64) {
        if !self.flying_plan() {
            return;
        }
        if let Some(run) = self.plan.as_mut()
            && run.phase == Phase::Descend
        {
            run.reached = Some(seq(run.current));
            run.phase = Phase::Landed;
            self.notice(
                t,
                Severity::Info,
                Text::from_str_truncated("mission complete"),
            );
        }
    }

    /// Lands (a land item descending, or touched down and waiting to disarm).
    pub(super) fn plan_descending(&self) -> bool {
        self.flying_plan()
            && self
                .plan
                .as_ref()
                .is_some_and(|r| matches!(r.phase, Phase::Descend | Phase::Landed))
    }

    /// The status at this step (call once per step: it hands over the reached item).
    pub(super) fn take_mission_status(&mut self) -> MissionStatus {
        let active = self.flying_plan() && self.armed;
        let Some(run) = self.plan.as_mut() else {
            return MissionStatus::NONE;
        };
        let progress = if matches!(run.phase, Phase::Done | Phase::Landed) {
            MissionProgress::Complete
        } else if active {
            MissionProgress::Active
        } else if run.started {
            MissionProgress::Paused
        } else {
            MissionProgress::NotStarted
        };
        MissionStatus {
            current: seq(run.current.min(run.plan.len().saturating_sub(1))),
            total: seq(run.plan.len()),
            reached: run.reached.take(),
            progress,
        }
    }

    /// One step of the mission's current item (not while descending: the landing logic has
    /// that). `state`: the measured state.
    pub(super) fn plan_step(&mut self, t: f64, state: &State, p: &ParamStore) {
        let Some(run) = self.plan.as_ref() else {
            return;
        };
        let phase = run.phase;
        let current = run.current;
        let action = run.plan.actions.get(current).copied();
        let speed = run
            .speed_m_s
            .unwrap_or(p.f64(Param::MPC_XY_CRUISE))
            .min(p.f64(Param::MPC_XY_VEL_MAX));
        let h = state.xi1[3];
        let lim = self.limits(p);
        match phase {
            Phase::Start => {
                let Some(action) = action else {
                    self.plan_advance(t);
                    return;
                };
                self.notice(
                    t,
                    Severity::Info,
                    Text::format(format_args!("mission: item {current}")),
                );
                let above_home = |alt_m: f64| (self.home_h_m + alt_m).min(lim.alt_max_m);
                match action {
                    Action::Takeoff { alt_m, .. } => {
                        let target_h_m = above_home(alt_m);
                        self.hold_here(t, None);
                        let _ = self.shaper.set_altitude(target_h_m, &lim);
                        self.set_plan_phase(Phase::Climb {
                            target_h_m,
                            then_fly: false,
                        });
                    }
                    Action::Waypoint { alt_m, .. } | Action::LoiterTime { alt_m, .. }
                        if !self.in_air =>
                    {
                        let climb = alt_m.max(p.f64(Param::MIS_TAKEOFF_ALT));
                        let target_h_m = above_home(climb);
                        self.hold_here(t, None);
                        let _ = self.shaper.set_altitude(target_h_m, &lim);
                        self.set_plan_phase(Phase::Climb {
                            target_h_m,
                            then_fly: true,
                        });
                    }
                    Action::Waypoint { .. } | Action::LoiterTime { .. } => {
                        self.plan_fly(t, action, speed, p);
                    }
                    Action::Land { ne_m } => {
                        if !self.in_air {
                            // Nothing to land: done.
                            self.plan_reached(t);
                        } else if let Some(to) = ne_m {
                            self.fly_to(t, to, speed, p);
                            self.set_plan_phase(Phase::Fly {
                                to,
                                target_h_m: self.shaper.axis(3).target(),
                                radius_m: DEFAULT_ACCEPTANCE_RADIUS_M,
                                hold_s: 0.0,
                                land: true,
                            });
                        } else {
                            self.plan_land(t, p);
                        }
                    }
                    Action::ReturnToLaunch => {
                        self.plan_reached(t);
                        if let Some(run) = self.plan.as_mut() {
                            run.phase = Phase::Done;
                        }
                        if self.check_rtl().is_ok() {
                            self.enter_mode(FlightMode::Rtl, t, p);
                        }
                    }
                    Action::ChangeSpeed { speed_m_s } => {
                        if let Some(run) = self.plan.as_mut()
                            && speed_m_s.is_some()
                        {
                            run.speed_m_s = speed_m_s;
                        }
                        self.plan_reached(t);
                    }
                }
            }
            Phase::Climb {
                target_h_m,
                then_fly,
            } => {
                let reference_there = self.shaper.axis(3).is_settled(0.0)
                    && self.shaper.axis(3).x >= target_h_m - 1e-9;
                if reference_there && (h - target_h_m).abs() <= ALT_ACCEPTANCE_M {
                    match (then_fly, action) {
                        (true, Some(a)) => self.plan_fly(t, a, speed, p),
                        _ => self.plan_reached(t),
                    }
                }
            }
            Phase::Fly {
                to,
                target_h_m,
                radius_m,
                hold_s,
                land,
            } => {
                let arrived = match self.horizontal {
                    Horizontal::Leg { leg, start_s } => t - start_s >= leg.duration_s(),
                    _ => true,
                };
                let Some(hs) = self.last_horizontal_state else {
                    return;
                };
                let d = (hs.pos_ne_m[0] - to[0]).hypot(hs.pos_ne_m[1] - to[1]);
                if arrived && d <= radius_m && (h - target_h_m).abs() <= ALT_ACCEPTANCE_M {
                    if land {
                        self.plan_land(t, p);
                    } else if hold_s > 0.0 {
                        self.plan_reached_then_hold(t + hold_s);
                    } else {
                        self.plan_reached(t);
                    }
                }
            }
            Phase::Hold { until_s } => {
                if t >= until_s {
                    self.plan_advance(t);
                }
            }
            Phase::Descend | Phase::Landed | Phase::Done => {}
        }
    }

    fn set_plan_phase(&mut self, phase: Phase) {
        if let Some(run) = self.plan.as_mut() {
            run.phase = phase;
        }
    }

    /// Starts the leg of a waypoint or loiter item.
    fn plan_fly(&mut self, t: f64, action: Action, speed_m_s: f64, p: &ParamStore) {
        let (ne_m, alt_m, radius_m, hold_s) = match action {
            Action::Waypoint {
                ne_m,
                alt_m,
                hold_s,
                acceptance_radius_m,
            } => (Some(ne_m), alt_m, acceptance_radius_m, hold_s),
            Action::LoiterTime {
                ne_m,
                alt_m,
                time_s,
            } => (ne_m, alt_m, DEFAULT_ACCEPTANCE_RADIUS_M, time_s),
            _ => return,
        };
        let lim = self.limits(p);
        let target_h_m = (self.home_h_m + alt_m).min(lim.alt_max_m);
        let _ = self.shaper.set_altitude(target_h_m, &lim);
        let to = match ne_m {
            Some(to) => {
                self.fly_to(t, to, speed_m_s, p);
                to
            }
            None => {
                self.hold_here(t, None);
                self.hold_point(t).unwrap_or(self.home_ne_m)
            }
        };
        self.set_plan_phase(Phase::Fly {
            to,
            target_h_m,
            radius_m,
            hold_s,
            land: false,
        });
    }

    /// Starts the descent of a land item over the hold point.
    fn plan_land(&mut self, t: f64, p: &ParamStore) {
        self.hold_here(t, None);
        let lim = self.limits(p);
        self.shaper.hold(&lim);
        self.shaper.descend();
        self.touchdown_since_s = None;
        self.touched_down_at_s = None;
        if self.in_air {
            self.landed = super::LandedState::Landing;
        }
        self.set_plan_phase(Phase::Descend);
        self.notice(
            t,
            Severity::Info,
            Text::from_str_truncated("mission: landing"),
        );
    }

    /// The current item is reached: report it, go on to the next at the next step.
    fn plan_reached(&mut self, t: f64) {
        if let Some(run) = self.plan.as_mut() {
            run.reached = Some(seq(run.current));
        }
        self.plan_advance(t);
    }

    fn plan_reached_then_hold(&mut self, until_s: f64) {
        if let Some(run) = self.plan.as_mut() {
            run.reached = Some(seq(run.current));
            run.phase = Phase::Hold { until_s };
        }
    }

    /// Next item, or the mission is complete (hold the last point).
    fn plan_advance(&mut self, t: f64) {
        let Some(run) = self.plan.as_mut() else {
            return;
        };
        if run.phase == Phase::Done {
            return;
        }
        if run.current + 1 < run.plan.len() {
            run.current += 1;
            run.phase = Phase::Start;
        } else {
            run.phase = Phase::Done;
            self.notice(
                t,
                Severity::Info,
                Text::from_str_truncated("mission complete"),
            );
        }
    }
}
