//! Mission items as a ground station uploads them, their validation, and the plan they become
//! in local NED around home.
//!
//! An [`Item`] carries MAVLink's numbering (the `MAV_CMD` and `MAV_FRAME` ids below), as
//! [`crate::modes`] carries PX4's custom-mode numbers: the upload check and the wire agree on one
//! numbering, and `link` only copies fields. Every item is checked on its own
//! ([`check_item`]: command, frame, each parameter, the coordinate, the distance from home
//! against `GF_MAX_HOR_DIST`); [`plan`] checks a whole list and gives the first refusal with the
//! item number. What a refusal means on the wire (`MAV_MISSION_RESULT`) is [`Problem::result`].
//!
//! Pure: no I/O. A plan is built once per accepted upload (it allocates then, never in a step).

use std::fmt;

/// `MAV_CMD_NAV_WAYPOINT`: fly to the point; param1 hold [s], param2 acceptance radius [m].
pub const NAV_WAYPOINT: u16 = 16;
/// `MAV_CMD_NAV_LOITER_TIME`: fly to the point and hold there param1 seconds.
pub const NAV_LOITER_TIME: u16 = 19;
/// `MAV_CMD_NAV_RETURN_TO_LAUNCH`: fly home at the current altitude, then land.
pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
/// `MAV_CMD_NAV_LAND`: land at the point (or where the vehicle is when lat = lon = 0).
pub const NAV_LAND: u16 = 21;
/// `MAV_CMD_NAV_TAKEOFF`: climb to z above home (at the point, or here when lat = lon = 0).
pub const NAV_TAKEOFF: u16 = 22;
/// `MAV_CMD_DO_CHANGE_SPEED`: param2 the speed of the following legs [m/s] (−1: unchanged).
pub const DO_CHANGE_SPEED: u16 = 178;

/// `MAV_FRAME_GLOBAL`: lat, lon, altitude above mean sea level.
pub const FRAME_GLOBAL: u8 = 0;
/// `MAV_FRAME_MISSION`: not a position (DO_ items).
pub const FRAME_MISSION: u8 = 2;
/// `MAV_FRAME_GLOBAL_RELATIVE_ALT`: lat, lon, altitude above home (QGroundControl's default).
pub const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;
/// `MAV_FRAME_GLOBAL_INT` (the same as [`FRAME_GLOBAL`] for `MISSION_ITEM_INT`).
pub const FRAME_GLOBAL_INT: u8 = 5;
/// `MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`.
pub const FRAME_GLOBAL_RELATIVE_ALT_INT: u8 = 6;

/// Largest distance of a position item from home [m], whatever `GF_MAX_HOR_DIST` says: the
/// local frame is flat earth around home (the GLOBAL_POSITION_INT conversion), whose error
/// grows with distance; 100 km is also the parameter's upper end.
pub const FLAT_EARTH_RANGE_M: f64 = 100_000.0;
/// Most items a mission may hold (a larger upload gets `MAV_MISSION_NO_SPACE`, a larger file
/// is refused).
pub const MAX_ITEMS: u16 = 1000;
/// Acceptance radius of a waypoint that gives none (param2 = 0) [m].
pub const DEFAULT_ACCEPTANCE_RADIUS_M: f64 = 1.0;
/// Largest speed `DO_CHANGE_SPEED` may ask for [m/s].
pub const MAX_SPEED_M_S: f64 = 20.0;

/// Earth radius of the flat-earth conversion [m] (WGS-84 equatorial) (the one `link` uses for
/// GLOBAL_POSITION_INT).
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// One mission item, as `MISSION_ITEM_INT` carries it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Item {
    /// Sequence number (its index in the mission).
    pub seq: u16,
    /// `MAV_FRAME` id.
    pub frame: u8,
    /// `MAV_CMD` id.
    pub command: u16,
    /// The item flagged current by the sender.
    pub current: u8,
    /// Continue to the next item when done.
    pub autocontinue: u8,
    /// param1..param4.
    pub params: [f32; 4],
    /// Latitude [degE7] (param5).
    pub x: i32,
    /// Longitude [degE7] (param6).
    pub y: i32,
    /// Altitude [m] in the item's frame (param7).
    pub z: f32,
}

/// Why an item was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Problem {
    /// The command is not one this autopilot flies.
    UnsupportedCommand(u16),
    /// The frame is not one accepted for this command.
    UnsupportedFrame(u8),
    /// Parameter `index` (1..=7) is invalid; `what` says which value and why.
    Param {
        /// 1..=7 (5 latitude, 6 longitude, 7 altitude).
        index: u8,
        /// Reason, short (it goes into a 50-byte STATUSTEXT).
        what: &'static str,
    },
    /// The position is farther from home than the limit.
    TooFar {
        /// Horizontal distance from home [m].
        distance_m: f64,
        /// The limit (`GF_MAX_HOR_DIST`, or [`FLAT_EARTH_RANGE_M`]) [m].
        limit_m: f64,
    },
}

/// `MAV_MISSION_RESULT` values a refusal maps to (MAVLink numbering).
pub mod result {
    /// `MAV_MISSION_ACCEPTED`.
    pub const ACCEPTED: u8 = 0;
    /// `MAV_MISSION_ERROR`.
    pub const ERROR: u8 = 1;
    /// `MAV_MISSION_UNSUPPORTED_FRAME`.
    pub const UNSUPPORTED_FRAME: u8 = 2;
    /// `MAV_MISSION_UNSUPPORTED`.
    pub const UNSUPPORTED: u8 = 3;
    /// `MAV_MISSION_NO_SPACE`.
    pub const NO_SPACE: u8 = 4;
    /// `MAV_MISSION_INVALID_PARAM1` (…`PARAM4` = 8).
    pub const INVALID_PARAM1: u8 = 6;
    /// `MAV_MISSION_INVALID_PARAM5_X` (latitude).
    pub const INVALID_PARAM5_X: u8 = 10;
    /// `MAV_MISSION_INVALID_PARAM6_Y` (longitude).
    pub const INVALID_PARAM6_Y: u8 = 11;
    /// `MAV_MISSION_INVALID_PARAM7` (altitude).
    pub const INVALID_PARAM7: u8 = 12;
    /// `MAV_MISSION_INVALID_SEQUENCE`.
    pub const INVALID_SEQUENCE: u8 = 13;
    /// `MAV_MISSION_DENIED`.
    pub const DENIED: u8 = 14;
}

impl Problem {
    /// The `MAV_MISSION_RESULT` of this refusal. A position beyond the home-distance limit is
    /// an invalid latitude/longitude pair, `MAV_MISSION_INVALID_PARAM5_X` (PX4 checks the
    /// geofence after the transfer; here it is refused at upload).
    pub fn result(&self) -> u8 {
        match *self {
            Problem::UnsupportedCommand(_) => result::UNSUPPORTED,
            Problem::UnsupportedFrame(_) => result::UNSUPPORTED_FRAME,
            Problem::Param { index, .. } => match index {
                1..=4 => result::INVALID_PARAM1 + (index - 1),
                5 => result::INVALID_PARAM5_X,
                6 => result::INVALID_PARAM6_Y,
                _ => result::INVALID_PARAM7,
            },
            Problem::TooFar { .. } => result::INVALID_PARAM5_X,
        }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Problem::UnsupportedCommand(c) => write!(f, "command {c} unsupported"),
            Problem::UnsupportedFrame(fr) => write!(f, "frame {fr} unsupported"),
            Problem::Param { index, what } => write!(f, "param{index} {what}"),
            Problem::TooFar {
                distance_m,
                limit_m,
            } => write!(f, "{distance_m:.0} m from home > {limit_m:.0} m"),
        }
    }
}

/// A refused item: its number and the reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ItemError {
    /// Sequence number of the item.
    pub seq: u16,
    /// Why.
    pub problem: Problem,
}

impl fmt::Display for ItemError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "item {}: {}", self.seq, self.problem)
    }
}

/// Home: the geodetic origin of the local NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    /// Latitude [degE7].
    pub lat_e7: i32,
    /// Longitude [degE7].
    pub lon_e7: i32,
    /// Altitude above mean sea level [m] (h = 0).
    pub alt_msl_m: f64,
}

impl Home {
    /// (north, east) of a geodetic point [m], flat earth around home.
    pub fn to_ne_m(&self, lat_e7: i32, lon_e7: i32) -> [f64; 2] {
        let dlat = (f64::from(lat_e7) - f64::from(self.lat_e7)) * 1e-7;
        let dlon = (f64::from(lon_e7) - f64::from(self.lon_e7)) * 1e-7;
        let cos_lat = (f64::from(self.lat_e7) * 1e-7).to_radians().cos();
        [
            dlat.to_radians() * EARTH_RADIUS_M,
            dlon.to_radians() * EARTH_RADIUS_M * cos_lat,
        ]
    }
}

/// What a checked item does, in local coordinates (north, east [m]; altitude above home [m]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Climb to `alt_m`; at `ne_m`, or where the vehicle is when `None`.
    Takeoff {
        /// Position, or here.
        ne_m: Option<[f64; 2]>,
        /// Altitude above home [m].
        alt_m: f64,
    },
    /// Fly to the point, reach it within the radius, hold.
    Waypoint {
        /// Position.
        ne_m: [f64; 2],
        /// Altitude above home [m].
        alt_m: f64,
        /// Hold once reached [s].
        hold_s: f64,
        /// Acceptance radius [m].
        acceptance_radius_m: f64,
    },
    /// Fly to the point (or stay here) and hold for `time_s`.
    LoiterTime {
        /// Position, or here.
        ne_m: Option<[f64; 2]>,
        /// Altitude above home [m].
        alt_m: f64,
        /// Hold time [s].
        time_s: f64,
    },
    /// Land at the point, or where the vehicle is.
    Land {
        /// Position, or here.
        ne_m: Option<[f64; 2]>,
    },
    /// Fly home at the current altitude, then land.
    ReturnToLaunch,
    /// Speed of the following legs [m/s]; `None`: unchanged.
    ChangeSpeed {
        /// New cruise speed, if given.
        speed_m_s: Option<f64>,
    },
}

/// A checked mission: one action per item, in order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plan {
    /// The actions, index = item sequence number.
    pub actions: Vec<Action>,
}

impl Plan {
    /// No items.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
}

fn is_global(frame: u8) -> bool {
    matches!(
        frame,
        FRAME_GLOBAL | FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_INT | FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

fn relative(frame: u8) -> bool {
    matches!(
        frame,
        FRAME_GLOBAL_RELATIVE_ALT | FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

/// A param that must be finite and ≥ 0.
fn non_negative(index: u8, v: f32, what: &'static str) -> Result<f64, Problem> {
    if v.is_finite() && v >= 0.0 {
        Ok(f64::from(v))
    } else {
        Err(Problem::Param { index, what })
    }
}

/// A param that is not used: anything but ±∞ (NaN means "unset" in MAVLink).
fn unused(index: u8, v: f32) -> Result<(), Problem> {
    if v.is_infinite() {
        Err(Problem::Param {
            index,
            what: "is infinite",
        })
    } else {
        Ok(())
    }
}

/// The item's position, checked: latitude and longitude in range, and within `limit_m` of home.
/// `here_if_zero`: lat = lon = 0 means "where the vehicle is" (takeoff, land, loiter).
fn position(
    item: &Item,
    home: &Home,
    limit_m: f64,
    here_if_zero: bool,
) -> Result<Option<[f64; 2]>, Problem> {
    if here_if_zero && item.x == 0 && item.y == 0 {
        return Ok(None);
    }
    if !(-900_000_000..=900_000_000).contains(&item.x) {
        return Err(Problem::Param {
            index: 5,
            what: "latitude beyond +-90 deg",
        });
    }
    if !(-1_800_000_000..=1_800_000_000).contains(&item.y) {
        return Err(Problem::Param {
            index: 6,
            what: "longitude beyond +-180 deg",
        });
    }
    let ne = home.to_ne_m(item.x, item.y);
    let distance_m = ne[0].hypot(ne[1]);
    let limit_m = if limit_m > 0.0 {
        limit_m.min(FLAT_EARTH_RANGE_M)
    } else {
        FLAT_EARTH_RANGE_M
    };
    if distance_m > limit_m {
        return Err(Problem::TooFar {
            distance_m,
            limit_m,
        });
    }
    Ok(Some(ne))
}

/// The item's altitude above home [m]: finite and not below home.
fn altitude(item: &Item, home: &Home) -> Result<f64, Problem> {
    if !item.z.is_finite() {
        return Err(Problem::Param {
            index: 7,
            what: "altitude not finite",
        });
    }
    let z = f64::from(item.z);
    let alt_m = if relative(item.frame) {
        z
    } else {
        z - home.alt_msl_m
    };
    if alt_m < 0.0 {
        return Err(Problem::Param {
            index: 7,
            what: "altitude below home",
        });
    }
    Ok(alt_m)
}

/// Checks one item against the supported commands and frames, its parameters and
/// coordinates, and the home-distance limit `max_hor_dist_m` (`GF_MAX_HOR_DIST`, 0 = none).
pub fn check_item(item: &Item, home: &Home, max_hor_dist_m: f64) -> Result<Action, Problem> {
    let [p1, p2, p3, p4] = item.params;
    let nav = matches!(
        item.command,
        NAV_WAYPOINT | NAV_LOITER_TIME | NAV_RETURN_TO_LAUNCH | NAV_LAND | NAV_TAKEOFF
    );
    if !nav && item.command != DO_CHANGE_SPEED {
        return Err(Problem::UnsupportedCommand(item.command));
    }
    // NAV items need a global frame (RTL has no position: MISSION too); DO items MISSION, or
    // a global frame as some tools send.
    let frame_ok = match item.command {
        NAV_RETURN_TO_LAUNCH | DO_CHANGE_SPEED => {
            is_global(item.frame) || item.frame == FRAME_MISSION
        }
        _ => is_global(item.frame),
    };
    if !frame_ok {
        return Err(Problem::UnsupportedFrame(item.frame));
    }
    match item.command {
        NAV_WAYPOINT => {
            let hold_s = non_negative(1, p1, "hold time < 0 or not finite")?;
            let r = non_negative(2, p2, "acceptance radius < 0 or NaN")?;
            unused(3, p3)?;
            unused(4, p4)?;
            let ne_m = position(item, home, max_hor_dist_m, false)?.unwrap_or([0.0; 2]);
            let alt_m = altitude(item, home)?;
            Ok(Action::Waypoint {
                ne_m,
                alt_m,
                hold_s,
                acceptance_radius_m: if r > 0.0 {
                    r
                } else {
                    DEFAULT_ACCEPTANCE_RADIUS_M
                },
            })
        }
        NAV_TAKEOFF => {
            for (i, p) in [p1, p2, p3, p4].into_iter().enumerate() {
                unused(i as u8 + 1, p)?;
            }
            let ne_m = position(item, home, max_hor_dist_m, true)?;
            let alt_m = altitude(item, home)?;
            if alt_m <= 0.0 {
                return Err(Problem::Param {
                    index: 7,
                    what: "takeoff altitude must be > 0",
                });
            }
            Ok(Action::Takeoff { ne_m, alt_m })
        }
        NAV_LOITER_TIME => {
            let time_s = non_negative(1, p1, "loiter time < 0 or not finite")?;
            for (i, p) in [p2, p3, p4].into_iter().enumerate() {
                unused(i as u8 + 2, p)?;
            }
            let ne_m = position(item, home, max_hor_dist_m, true)?;
            let alt_m = altitude(item, home)?;
            Ok(Action::LoiterTime {
                ne_m,
                alt_m,
                time_s,
            })
        }
        NAV_LAND => {
            for (i, p) in [p1, p2, p3, p4].into_iter().enumerate() {
                unused(i as u8 + 1, p)?;
            }
            unused(7, item.z)?;
            let ne_m = position(item, home, max_hor_dist_m, true)?;
            Ok(Action::Land { ne_m })
        }
        NAV_RETURN_TO_LAUNCH => Ok(Action::ReturnToLaunch),
        _ => {
            // DO_CHANGE_SPEED: param1 speed type (any), param2 speed (−1 or < 0: unchanged).
            unused(1, p1)?;
            if p2.is_nan() || p2.is_infinite() || f64::from(p2) > MAX_SPEED_M_S {
                return Err(Problem::Param {
                    index: 2,
                    what: "speed not finite or > 20 m/s",
                });
            }
            let speed_m_s = (p2 > 0.0).then_some(f64::from(p2));
            Ok(Action::ChangeSpeed { speed_m_s })
        }
    }
}

/// Checks a whole mission (items in sequence order, `items[i].seq == i`): the plan, or the
/// first refused item.
pub fn plan(items: &[Item], home: &Home, max_hor_dist_m: f64) -> Result<Plan, ItemError> {
    let mut actions = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let seq = u16::try_from(i).unwrap_or(u16::MAX);
        let a =
            check_item(item, home, max_hor_dist_m).map_err(|problem| ItemError { seq, problem })?;
        actions.push(a);
    }
    Ok(Plan { actions })
}

/// The short name of a supported command, for texts ("NAV_WAYPOINT"); `None` for others.
pub fn command_name(command: u16) -> Option<&'static str> {
    Some(match command {
        NAV_WAYPOINT => "NAV_WAYPOINT",
        NAV_LOITER_TIME => "NAV_LOITER_TIME",
        NAV_RETURN_TO_LAUNCH => "NAV_RETURN_TO_LAUNCH",
        NAV_LAND => "NAV_LAND",
        NAV_TAKEOFF => "NAV_TAKEOFF",
        DO_CHANGE_SPEED => "DO_CHANGE_SPEED",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME: Home = Home {
        lat_e7: 473_977_420,
        lon_e7: 85_455_940,
        alt_msl_m: 488.0,
    };

    /// degE7 per metre north (flat earth).
    fn north_e7(m: f64) -> i32 {
        HOME.lat_e7 + ((m / EARTH_RADIUS_M).to_degrees() * 1e7).round() as i32
    }

    fn wp(seq: u16, north_m: f64, alt_m: f32) -> Item {
        Item {
            seq,
            frame: FRAME_GLOBAL_RELATIVE_ALT_INT,
            command: NAV_WAYPOINT,
            current: 0,
            autocontinue: 1,
            params: [0.0, 0.5, 0.0, f32::NAN],
            x: north_e7(north_m),
            y: HOME.lon_e7,
            z: alt_m,
        }
    }

    #[test]
    fn a_waypoint_becomes_its_local_position_and_altitude() {
        let a = check_item(&wp(0, 20.0, 5.0), &HOME, 0.0).unwrap();
        let Action::Waypoint {
            ne_m,
            alt_m,
            hold_s,
            acceptance_radius_m,
        } = a
        else {
            panic!("{a:?}")
        };
        // degE7 rounding: 1e-7° of latitude is 1.1 cm.
        assert!((ne_m[0] - 20.0).abs() < 0.011, "{ne_m:?}");
        assert!(ne_m[1].abs() < 1e-9);
        assert_eq!((alt_m, hold_s, acceptance_radius_m), (5.0, 0.0, 0.5));
        // AMSL frame: the same point 5 m above home.
        let mut amsl = wp(0, 20.0, 493.0);
        amsl.frame = FRAME_GLOBAL_INT;
        let Ok(Action::Waypoint { alt_m, .. }) = check_item(&amsl, &HOME, 0.0) else {
            panic!()
        };
        assert!((alt_m - 5.0).abs() < 1e-9);
        // No radius given: the default.
        let mut r0 = wp(0, 20.0, 5.0);
        r0.params[1] = 0.0;
        assert!(matches!(
            check_item(&r0, &HOME, 0.0),
            Ok(Action::Waypoint { acceptance_radius_m, .. }) if acceptance_radius_m == DEFAULT_ACCEPTANCE_RADIUS_M
        ));
    }

    #[test]
    fn each_refusal_names_its_parameter_and_result() {
        let cases: Vec<(Item, u8)> = vec![
            (
                Item {
                    command: 17, // NAV_LOITER_UNLIM
                    ..wp(0, 1.0, 5.0)
                },
                result::UNSUPPORTED,
            ),
            (
                Item {
                    frame: 1, // LOCAL_NED
                    ..wp(0, 1.0, 5.0)
                },
                result::UNSUPPORTED_FRAME,
            ),
            (wp(0, 1.0, f32::NAN), result::INVALID_PARAM7),
            (wp(0, 1.0, -1.0), result::INVALID_PARAM7),
            (
                Item {
                    params: [-1.0, 0.5, 0.0, 0.0],
                    ..wp(0, 1.0, 5.0)
                },
                result::INVALID_PARAM1,
            ),
            (
                Item {
                    params: [0.0, f32::NAN, 0.0, 0.0],
                    ..wp(0, 1.0, 5.0)
                },
                result::INVALID_PARAM1 + 1,
            ),
            (
                Item {
                    x: 910_000_000,
                    ..wp(0, 1.0, 5.0)
                },
                result::INVALID_PARAM5_X,
            ),
            (
                Item {
                    y: -1_810_000_000,
                    ..wp(0, 1.0, 5.0)
                },
                result::INVALID_PARAM6_Y,
            ),
        ];
        for (item, want) in cases {
            let p = check_item(&item, &HOME, 0.0).unwrap_err();
            assert_eq!(p.result(), want, "{item:?}: {p}");
        }
    }

    #[test]
    fn the_home_distance_limit_refuses_only_beyond_it() {
        assert!(check_item(&wp(0, 99.0, 5.0), &HOME, 100.0).is_ok());
        let p = check_item(&wp(0, 101.0, 5.0), &HOME, 100.0).unwrap_err();
        assert!(
            matches!(p, Problem::TooFar { limit_m, .. } if limit_m == 100.0),
            "{p:?}"
        );
        assert_eq!(p.to_string(), "101 m from home > 100 m");
        // No limit: still the flat-earth range (a waypoint at 0°, 0° is 5,000 km away).
        assert!(check_item(&wp(0, 101.0, 5.0), &HOME, 0.0).is_ok());
        let far = Item {
            x: 0,
            y: 0,
            ..wp(0, 0.0, 5.0)
        };
        assert!(matches!(
            check_item(&far, &HOME, 0.0),
            Err(Problem::TooFar { .. })
        ));
    }

    #[test]
    fn takeoff_land_rtl_loiter_and_speed_items() {
        let takeoff = Item {
            command: NAV_TAKEOFF,
            x: 0,
            y: 0,
            params: [0.0, 0.0, 0.0, f32::NAN],
            ..wp(0, 0.0, 5.0)
        };
        assert_eq!(
            check_item(&takeoff, &HOME, 0.0),
            Ok(Action::Takeoff {
                ne_m: None,
                alt_m: 5.0
            })
        );
        assert_eq!(
            check_item(&Item { z: 0.0, ..takeoff }, &HOME, 0.0)
                .unwrap_err()
                .result(),
            result::INVALID_PARAM7
        );
        let land = Item {
            command: NAV_LAND,
            z: 0.0,
            ..wp(0, 3.0, 0.0)
        };
        assert!(matches!(
            check_item(&land, &HOME, 0.0),
            Ok(Action::Land { ne_m: Some(p) }) if (p[0] - 3.0).abs() < 0.011
        ));
        let rtl = Item {
            command: NAV_RETURN_TO_LAUNCH,
            frame: FRAME_MISSION,
            ..Item::default()
        };
        assert_eq!(check_item(&rtl, &HOME, 0.0), Ok(Action::ReturnToLaunch));
        let loiter = Item {
            command: NAV_LOITER_TIME,
            params: [3.0, 0.0, 0.0, 0.0],
            ..wp(0, 2.0, 4.0)
        };
        assert!(matches!(
            check_item(&loiter, &HOME, 0.0),
            Ok(Action::LoiterTime {
                time_s: 3.0,
                alt_m: 4.0,
                ..
            })
        ));
        let speed = Item {
            command: DO_CHANGE_SPEED,
            frame: FRAME_MISSION,
            params: [1.0, 5.0, -1.0, 0.0],
            ..Item::default()
        };
        assert_eq!(
            check_item(&speed, &HOME, 0.0),
            Ok(Action::ChangeSpeed {
                speed_m_s: Some(5.0)
            })
        );
        let unchanged = Item {
            params: [1.0, -1.0, -1.0, 0.0],
            ..speed
        };
        assert_eq!(
            check_item(&unchanged, &HOME, 0.0),
            Ok(Action::ChangeSpeed { speed_m_s: None })
        );
        assert_eq!(
            check_item(
                &Item {
                    params: [1.0, 50.0, 0.0, 0.0],
                    ..speed
                },
                &HOME,
                0.0
            )
            .unwrap_err()
            .result(),
            result::INVALID_PARAM1 + 1
        );
        // A waypoint in MAV_FRAME_MISSION has no position: refused by frame.
        assert_eq!(
            check_item(
                &Item {
                    frame: FRAME_MISSION,
                    ..wp(0, 1.0, 5.0)
                },
                &HOME,
                0.0
            )
            .unwrap_err(),
            Problem::UnsupportedFrame(FRAME_MISSION)
        );
    }

    #[test]
    fn a_plan_names_the_first_refused_item() {
        let items = [wp(0, 1.0, 5.0), wp(1, 2.0, 5.0), wp(2, 3.0, f32::NAN)];
        let e = plan(&items, &HOME, 0.0).unwrap_err();
        assert_eq!(e.seq, 2);
        assert_eq!(e.to_string(), "item 2: param7 altitude not finite");
        let ok = plan(&items[..2], &HOME, 0.0).unwrap();
        assert_eq!(ok.len(), 2);
    }
}
