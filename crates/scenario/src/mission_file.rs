//! Mission files as ground stations write them, read into `fcs::mission` items and checked
//! with the checks of a MAVLink upload (`fcs::mission::check_item`, through
//! `fcs::mission::plan`): a QGroundControl `.plan` (JSON) or a `QGC WPL 110` waypoint list
//! (the `.waypoints`/`.txt` files of Mission Planner and MAVProxy's `wp save`).
//!
//! - `.plan`: `mission.items[]`, each `"type": "SimpleItem"` with `command`, `frame`,
//!   `params` (7 numbers, `null` for NaN: "unset") and `autoContinue`. `ComplexItem`s
//!   (surveys, corridor and structure scans) are refused: QGroundControl expands them into
//!   simple items only when it uploads.
//! - WPL: the line `QGC WPL 110`, then one row per item, `index current frame command p1 p2
//!   p3 p4 latitude longitude altitude autocontinue` separated by tabs (or spaces). Row 0 is
//!   home (QGroundControl's convention) and not an item; the items follow as rows 1, 2, ….
//!
//! Latitude and longitude are degrees (rounded to degE7, as `MISSION_ITEM_INT` carries
//! them), altitude metres in the item's frame. A DO_CHANGE_SPEED or NAV_RETURN_TO_LAUNCH has
//! no position: its latitude and longitude columns are ignored (0), as for a legacy
//! `MISSION_ITEM` upload.
//!
//! A refused file gives a [`MissionFileError`] naming the file, the place (the WPL line
//! number, or the `.plan` item as `mission.items[i]`) and the reason, e.g.
//! `my.plan: mission.items[3]: command 17 unsupported (…)`.
//!
//! Pure: the only I/O is [`load`] reading the file.

use fcs::mission::{self, Home, Item, Plan, Problem};
use std::fmt;
use std::path::{Path, PathBuf};

/// The two formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// QGroundControl `.plan` (JSON).
    Plan,
    /// `QGC WPL 110` (one row per item).
    Wpl,
}

/// Where in a mission file a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    /// The file as a whole (unreadable, not JSON, no item list, no items).
    File,
    /// A line of a WPL file, from 1.
    Line(usize),
    /// An item of a `.plan`, its index in `mission.items` (from 0, = its sequence number).
    Item(usize),
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::File => Ok(()),
            Place::Line(n) => write!(f, "line {n}"),
            Place::Item(i) => write!(f, "mission.items[{i}]"),
        }
    }
}

/// Why a mission file was refused. `Display`: `FILE: PLACE: REASON` (FILE only from
/// [`load`], PLACE only when the problem has one).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionFileError {
    /// The file ([`load`]); `None` for [`parse`] on a text.
    pub file: Option<PathBuf>,
    /// Where in it.
    pub place: Place,
    /// What is wrong.
    pub reason: String,
    /// The refusal of `fcs::mission::check_item`, when it is one.
    pub problem: Option<Problem>,
}

impl MissionFileError {
    fn new(place: Place, reason: impl Into<String>) -> Self {
        Self {
            file: None,
            place,
            reason: reason.into(),
            problem: None,
        }
    }
}

impl fmt::Display for MissionFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.file {
            write!(f, "{}: ", file.display())?;
        }
        if self.place != Place::File {
            write!(f, "{}: ", self.place)?;
        }
        f.write_str(&self.reason)
    }
}

impl std::error::Error for MissionFileError {}

type Result<T> = std::result::Result<T, MissionFileError>;

/// A mission read from a file and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionFile {
    /// The format it was written in.
    pub format: Format,
    /// The items, `seq` = index; item 0 flagged current.
    pub items: Vec<Item>,
    /// Their checked plan (local NED around home).
    pub plan: Plan,
}

/// Reads the mission file at `path` and checks it against `home` and the home-distance limit
/// `max_hor_dist_m` (`GF_MAX_HOR_DIST`, 0 = none). A `.plan` extension means JSON; any other
/// file is JSON if its first non-blank character is `{`, else WPL.
pub fn load(path: &Path, home: &Home, max_hor_dist_m: f64) -> Result<MissionFile> {
    let named = |mut e: MissionFileError| {
        e.file = Some(path.to_path_buf());
        e
    };
    let text = std::fs::read_to_string(path).map_err(|e| {
        named(MissionFileError::new(
            Place::File,
            format!("cannot read: {e}"),
        ))
    })?;
    let format = if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("plan"))
    {
        Format::Plan
    } else {
        sniff(&text)
    };
    parse_as(format, &text, home, max_hor_dist_m).map_err(named)
}

/// JSON if the first non-blank character is `{`, else WPL.
fn sniff(text: &str) -> Format {
    if text.trim_start().starts_with('{') {
        Format::Plan
    } else {
        Format::Wpl
    }
}

/// [`load`] on the text of a file (its format recognised by the first non-blank character).
pub fn parse(text: &str, home: &Home, max_hor_dist_m: f64) -> Result<MissionFile> {
    parse_as(sniff(text), text, home, max_hor_dist_m)
}

/// [`parse`] in a given format.
pub fn parse_as(
    format: Format,
    text: &str,
    home: &Home,
    max_hor_dist_m: f64,
) -> Result<MissionFile> {
    let (items, places) = match format {
        Format::Plan => parse_plan(text)?,
        Format::Wpl => parse_wpl(text)?,
    };
    if items.is_empty() {
        return Err(MissionFileError::new(Place::File, "no mission items"));
    }
    if items.len() > usize::from(fcs::mission::MAX_ITEMS) {
        return Err(MissionFileError::new(
            Place::File,
            format!("{} items, at most {}", items.len(), fcs::mission::MAX_ITEMS),
        ));
    }
    let plan = mission::plan(&items, home, max_hor_dist_m).map_err(|e| {
        let place = places
            .get(usize::from(e.seq))
            .copied()
            .unwrap_or(Place::File);
        let reason = match e.problem {
            Problem::UnsupportedCommand(_) => format!(
                "{}; supported: NAV_WAYPOINT 16, NAV_LOITER_TIME 19, NAV_RETURN_TO_LAUNCH 20, \
                 NAV_LAND 21, NAV_TAKEOFF 22, DO_CHANGE_SPEED 178",
                e.problem
            ),
            Problem::UnsupportedFrame(_) => format!(
                "{}; supported: 0 GLOBAL, 3 GLOBAL_RELATIVE_ALT (and their _INT 5, 6), \
                 2 MISSION for DO_CHANGE_SPEED and NAV_RETURN_TO_LAUNCH",
                e.problem
            ),
            Problem::TooFar { limit_m, .. } if limit_m < mission::FLAT_EARTH_RANGE_M => {
                format!("{} (GF_MAX_HOR_DIST)", e.problem)
            }
            Problem::TooFar { .. } => {
                format!("{} (the range of the flat-earth local frame)", e.problem)
            }
            Problem::Param { .. } => e.problem.to_string(),
        };
        MissionFileError {
            file: None,
            place,
            reason,
            problem: Some(e.problem),
        }
    })?;
    Ok(MissionFile {
        format,
        items,
        plan,
    })
}

/// Degrees → degE7; NaN, ±∞ and values beyond what degE7 can hold are refused (the ±90°/±180°
/// ranges are `check_item`'s).
fn degrees_e7(v: f64, index: u8, what: &str, place: Place) -> Result<i32> {
    if !v.is_finite() {
        return Err(MissionFileError::new(
            place,
            format!("param{index} {what} {v} is not finite"),
        ));
    }
    let e7 = (v * 1e7).round();
    if e7.abs() > f64::from(i32::MAX) {
        return Err(MissionFileError::new(
            place,
            format!(
                "param{index} {what} {} deg is not a coordinate",
                if v.abs() >= 1e9 {
                    format!("{v:e}")
                } else {
                    v.to_string()
                }
            ),
        ));
    }
    Ok(e7 as i32)
}

/// One item from the fields both formats carry: `p` = param1..4, latitude, longitude,
/// altitude.
fn item_of(
    seq: usize,
    frame: u64,
    command: u64,
    autocontinue: bool,
    p: [f64; 7],
    place: Place,
) -> Result<Item> {
    let command = u16::try_from(command)
        .map_err(|_| MissionFileError::new(place, format!("command {command} out of range")))?;
    let frame = u8::try_from(frame)
        .map_err(|_| MissionFileError::new(place, format!("frame {frame} out of range")))?;
    let seq =
        u16::try_from(seq).map_err(|_| MissionFileError::new(place, "more than 65535 items"))?;
    let positional = !matches!(
        command,
        mission::DO_CHANGE_SPEED | mission::NAV_RETURN_TO_LAUNCH
    );
    let (x, y) = if positional {
        (
            degrees_e7(p[4], 5, "latitude", place)?,
            degrees_e7(p[5], 6, "longitude", place)?,
        )
    } else {
        (0, 0)
    };
    Ok(Item {
        seq,
        frame,
        command,
        current: u8::from(seq == 0),
        autocontinue: u8::from(autocontinue),
        params: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
        x,
        y,
        z: p[6] as f32,
    })
}

fn parse_plan(text: &str) -> Result<(Vec<Item>, Vec<Place>)> {
    use serde_json::Value;
    let doc: Value = serde_json::from_str(text).map_err(|e| {
        MissionFileError::new(
            Place::File,
            format!("not a QGroundControl plan: not valid JSON: {e}"),
        )
    })?;
    if doc.get("fileType").and_then(Value::as_str) != Some("Plan") {
        return Err(MissionFileError::new(
            Place::File,
            "not a QGroundControl plan: no \"fileType\": \"Plan\"",
        ));
    }
    let list = doc
        .pointer("/mission/items")
        .and_then(Value::as_array)
        .ok_or_else(|| {
            MissionFileError::new(Place::File, "no \"mission\": {\"items\": [...]} list")
        })?;
    let mut items = Vec::with_capacity(list.len());
    let mut places = Vec::with_capacity(list.len());
    for (i, it) in list.iter().enumerate() {
        let place = Place::Item(i);
        let err = |reason: String| MissionFileError::new(place, reason);
        match it.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => {}
            Some("ComplexItem") => {
                let kind = it
                    .get("complexItemType")
                    .and_then(Value::as_str)
                    .unwrap_or("unnamed");
                return Err(err(format!(
                    "ComplexItem \"{kind}\" unsupported: only SimpleItems are flown (a survey, \
                     corridor or structure scan must be converted to waypoints)"
                )));
            }
            Some(other) => {
                return Err(err(format!(
                    "\"type\": \"{other}\" unsupported: only SimpleItem"
                )));
            }
            None => return Err(err("no \"type\" (\"SimpleItem\")".into())),
        }
        let integer = |key: &str| -> Result<u64> {
            match it.get(key) {
                None => Err(err(format!("no \"{key}\""))),
                Some(v) => v
                    .as_u64()
                    .ok_or_else(|| err(format!("\"{key}\": {v} is not a whole number ≥ 0"))),
            }
        };
        let command = integer("command")?;
        let frame = integer("frame")?;
        let params = match it.get("params") {
            None => return Err(err("no \"params\"".into())),
            Some(Value::Array(a)) if a.len() == 7 => a,
            Some(v) => return Err(err(format!("\"params\": {v} is not a list of 7"))),
        };
        let mut p = [f64::NAN; 7];
        for (k, v) in params.iter().enumerate() {
            p[k] = match v {
                Value::Null => f64::NAN,
                v => v
                    .as_f64()
                    .ok_or_else(|| err(format!("params[{k}]: {v} is not a number or null")))?,
            };
        }
        let autocontinue = match it.get("autoContinue") {
            None => true,
            Some(v) => v
                .as_bool()
                .ok_or_else(|| err(format!("\"autoContinue\": {v} is not true or false")))?,
        };
        items.push(item_of(i, frame, command, autocontinue, p, place)?);
        places.push(place);
    }
    Ok((items, places))
}

/// The column names of a WPL row.
const WPL_COLUMNS: [&str; 12] = [
    "index",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "latitude",
    "longitude",
    "altitude",
    "autocontinue",
];

/// The first line of a WPL file.
pub const WPL_HEADER: &str = "QGC WPL 110";

fn parse_wpl(text: &str) -> Result<(Vec<Item>, Vec<Place>)> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    match lines.next() {
        Some((_, WPL_HEADER)) => {}
        Some((n, l)) => {
            let shown: String = l.chars().take(40).collect();
            return Err(MissionFileError::new(
                Place::Line(n),
                format!(
                    "\"{shown}\": a mission file starts with \"{WPL_HEADER}\" or is a \
                     QGroundControl plan (JSON)"
                ),
            ));
        }
        None => return Err(MissionFileError::new(Place::File, "empty file")),
    }
    let mut items = Vec::new();
    let mut places = Vec::new();
    let mut home_seen = false;
    for (n, line) in lines {
        let place = Place::Line(n);
        let err = |reason: String| MissionFileError::new(place, reason);
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != WPL_COLUMNS.len() {
            return Err(err(format!(
                "{} columns, a WPL row has {} ({})",
                f.len(),
                WPL_COLUMNS.len(),
                WPL_COLUMNS.join(" ")
            )));
        }
        let whole = |k: usize| -> Result<u64> {
            f[k].parse::<u64>().map_err(|_| {
                err(format!(
                    "{} \"{}\" is not a whole number ≥ 0",
                    WPL_COLUMNS[k], f[k]
                ))
            })
        };
        let number = |k: usize| -> Result<f64> {
            f[k].parse::<f64>()
                .map_err(|_| err(format!("{} \"{}\" is not a number", WPL_COLUMNS[k], f[k])))
        };
        let index = whole(0)?;
        whole(1)?;
        let frame = whole(2)?;
        let command = whole(3)?;
        let mut p = [0.0; 7];
        for (k, v) in p.iter_mut().enumerate() {
            *v = number(4 + k)?;
        }
        let autocontinue = whole(11)?;
        if !home_seen {
            // Row 0: home, where the ground station planned from; not flown (the vehicle's
            // home is the origin of its local frame).
            if index != 0 {
                return Err(err(format!(
                    "index {index}: the first row is home, index 0"
                )));
            }
            home_seen = true;
            continue;
        }
        let seq = items.len();
        if index != seq as u64 + 1 {
            return Err(err(format!("index {index}, expected {}", seq + 1)));
        }
        items.push(item_of(seq, frame, command, autocontinue != 0, p, place)?);
        places.push(place);
    }
    Ok((items, places))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fcs::mission::Action;

    /// PX4 SITL's home, the autopilot's and `sil up`'s default (`link::GeoOrigin::PX4_SITL_HOME`).
    const HOME: Home = Home {
        lat_e7: 473_977_420,
        lon_e7: 85_455_940,
        alt_msl_m: 488.0,
    };

    fn shipped_path(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(name)
    }

    fn shipped(name: &str) -> MissionFile {
        load(&shipped_path(name), &HOME, 0.0).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Field by field, a NaN param equal to a NaN param (both "unset").
    fn same_item(a: &Item, b: &Item) -> bool {
        let p = a
            .params
            .iter()
            .zip(&b.params)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()));
        p && (
            a.seq,
            a.frame,
            a.command,
            a.current,
            a.autocontinue,
            a.x,
            a.y,
        ) == (
            b.seq,
            b.frame,
            b.command,
            b.current,
            b.autocontinue,
            b.x,
            b.y,
        ) && (a.z == b.z || (a.z.is_nan() && b.z.is_nan()))
    }

    #[test]
    fn the_shipped_square_is_the_same_mission_in_both_formats() {
        let plan = shipped("square.plan");
        let wpl = shipped("square.waypoints");
        assert_eq!((plan.format, wpl.format), (Format::Plan, Format::Wpl));
        assert_eq!(plan.items.len(), wpl.items.len());
        for (a, b) in plan.items.iter().zip(&wpl.items) {
            assert!(same_item(a, b), "\n{a:?}\n{b:?}");
        }
        assert_eq!(plan.plan, wpl.plan);
        let commands: Vec<u16> = plan.items.iter().map(|i| i.command).collect();
        assert_eq!(
            commands,
            [
                mission::NAV_TAKEOFF,
                mission::DO_CHANGE_SPEED,
                mission::NAV_WAYPOINT,
                mission::NAV_WAYPOINT,
                mission::NAV_WAYPOINT,
                mission::NAV_WAYPOINT,
                mission::NAV_LAND
            ]
        );
        assert_eq!(plan.items[0].current, 1);
        assert!(plan.items[1..].iter().all(|i| i.current == 0));
    }

    #[test]
    fn the_shipped_square_is_a_20_m_square_at_5_m_flown_at_5_m_s_around_home() {
        let m = shipped("square.plan");
        let a = &m.plan.actions;
        assert_eq!(a.len(), 7);
        let Action::Takeoff { ne_m, alt_m } = a[0] else {
            panic!("{:?}", a[0])
        };
        assert_eq!(alt_m, 5.0);
        assert!(ne_m.is_some_and(|p| p[0].hypot(p[1]) < 1e-9), "{ne_m:?}");
        assert_eq!(
            a[1],
            Action::ChangeSpeed {
                speed_m_s: Some(5.0)
            }
        );
        // North, north-east, east, home: four 20 m sides.
        let corners = [[20.0, 0.0], [20.0, 20.0], [0.0, 20.0], [0.0, 0.0]];
        for (k, want) in corners.iter().enumerate() {
            let Action::Waypoint {
                ne_m,
                alt_m,
                hold_s,
                acceptance_radius_m,
            } = a[2 + k]
            else {
                panic!("{:?}", a[2 + k])
            };
            // Rounding to degE7: at most 0.56 cm north, 0.38 cm east at 47.4°.
            assert!(
                (ne_m[0] - want[0]).abs() < 0.006 && (ne_m[1] - want[1]).abs() < 0.004,
                "corner {k}: {ne_m:?}"
            );
            assert_eq!((alt_m, hold_s, acceptance_radius_m), (5.0, 1.0, 0.5));
            // The same local position as Home::to_ne_m gives for the item.
            let it = &m.items[2 + k];
            assert_eq!(HOME.to_ne_m(it.x, it.y), ne_m);
        }
        let Action::Land { ne_m: Some(land) } = a[6] else {
            panic!("{:?}", a[6])
        };
        assert!(land[0].hypot(land[1]) < 1e-9, "{land:?}");
    }

    /// A one-item plan with `item` as its JSON.
    fn plan_with(item: &str) -> String {
        format!(r#"{{"fileType": "Plan", "mission": {{"items": [{item}]}}}}"#)
    }

    /// A waypoint 20 m north of home as a `.plan` item, with `change` replacing text.
    fn plan_wp(from: &str, to: &str) -> String {
        let wp = r#"{"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true,
                     "params": [0, 0.5, 0, null, 47.3979217, 8.545594, 5]}"#;
        assert!(wp.contains(from), "{from}");
        plan_with(&wp.replacen(from, to, 1))
    }

    fn refused(text: &str) -> MissionFileError {
        parse(text, &HOME, 0.0).expect_err("refused")
    }

    #[test]
    fn a_plan_is_refused_with_the_item_and_the_reason() {
        assert!(parse(&plan_wp("", ""), &HOME, 0.0).is_ok());
        let cases: [(String, Place, &str); 14] = [
            (
                "{\"fileType\": \"Plan\", \"mission\": {\"items\": [}".into(),
                Place::File,
                "not a QGroundControl plan: not valid JSON: expected value at line 1 column 44",
            ),
            (
                r#"{"fileType": "Fence"}"#.into(),
                Place::File,
                "not a QGroundControl plan: no \"fileType\": \"Plan\"",
            ),
            (
                r#"{"fileType": "Plan", "mission": {}}"#.into(),
                Place::File,
                "no \"mission\": {\"items\": [...]} list",
            ),
            (plan_with(""), Place::File, "no mission items"),
            (
                plan_with(r#"{"type": "ComplexItem", "complexItemType": "survey"}"#),
                Place::Item(0),
                "ComplexItem \"survey\" unsupported: only SimpleItems are flown (a survey, \
                 corridor or structure scan must be converted to waypoints)",
            ),
            (
                plan_wp("\"type\": \"SimpleItem\", ", ""),
                Place::Item(0),
                "no \"type\" (\"SimpleItem\")",
            ),
            (
                plan_wp("\"command\": 16, ", ""),
                Place::Item(0),
                "no \"command\"",
            ),
            (
                plan_wp("\"frame\": 3", "\"frame\": -3"),
                Place::Item(0),
                "\"frame\": -3 is not a whole number ≥ 0",
            ),
            (
                plan_wp(", 5]", "]"),
                Place::Item(0),
                "\"params\": [0,0.5,0,null,47.3979217,8.545594] is not a list of 7",
            ),
            (
                plan_wp("0.5", "\"x\""),
                Place::Item(0),
                "params[1]: \"x\" is not a number or null",
            ),
            (
                plan_wp("\"command\": 16", "\"command\": 17"),
                Place::Item(0),
                "command 17 unsupported; supported: NAV_WAYPOINT 16, NAV_LOITER_TIME 19, \
                 NAV_RETURN_TO_LAUNCH 20, NAV_LAND 21, NAV_TAKEOFF 22, DO_CHANGE_SPEED 178",
            ),
            (
                plan_wp("47.3979217", "null"),
                Place::Item(0),
                "param5 latitude NaN is not finite",
            ),
            (
                plan_wp("47.3979217", "91"),
                Place::Item(0),
                "param5 latitude beyond +-90 deg",
            ),
            (
                plan_wp("47.3979217", "1e300"),
                Place::Item(0),
                "param5 latitude 1e300 deg is not a coordinate",
            ),
        ];
        for (text, place, reason) in cases {
            let e = refused(&text);
            assert_eq!((e.place, e.reason.as_str()), (place, reason), "{text}");
        }
        // Altitude null (NaN) on a waypoint: check_item's reason, with its Problem.
        let e = refused(&plan_wp(", 5]", ", null]"));
        assert_eq!(
            e.to_string(),
            "mission.items[0]: param7 altitude not finite"
        );
        assert!(matches!(e.problem, Some(Problem::Param { index: 7, .. })));
        // Beyond GF_MAX_HOR_DIST (20 m north > 10 m).
        let e = parse(&plan_wp("", ""), &HOME, 10.0).expect_err("too far");
        assert_eq!(
            e.to_string(),
            "mission.items[0]: 20 m from home > 10 m (GF_MAX_HOR_DIST)"
        );
        // The second item is named by its index.
        let two = r#"{"fileType": "Plan", "mission": {"items": [
                {"type": "SimpleItem", "command": 20, "frame": 2, "params": [0,0,0,0,0,0,0]},
                {"type": "SimpleItem", "command": 16, "frame": 1, "params": [0,0,0,0,47.4,8.5,5]}]}}"#;
        let e = refused(two);
        assert_eq!(e.place, Place::Item(1));
        assert!(e.reason.starts_with("frame 1 unsupported;"), "{e}");
    }

    const HOME_ROW: &str = "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488\t1";

    fn wpl(rows: &[&str]) -> String {
        format!("QGC WPL 110\n{HOME_ROW}\n{}\n", rows.join("\n"))
    }

    #[test]
    fn a_file_of_more_items_than_a_mission_holds_is_refused() {
        let row = |i: usize| format!("{i}\t0\t3\t16\t0\t0.5\t0\tnan\t47.3979217\t8.545594\t5\t1");
        let rows: Vec<String> = (1..=usize::from(fcs::mission::MAX_ITEMS))
            .map(row)
            .collect();
        let refs: Vec<&str> = rows.iter().map(String::as_str).collect();
        assert!(parse(&wpl(&refs), &HOME, 0.0).is_ok());
        let one_more = row(refs.len() + 1);
        let mut refs = refs;
        refs.push(&one_more);
        let e = parse(&wpl(&refs), &HOME, 0.0).unwrap_err();
        assert_eq!(e.place, Place::File);
        assert!(e.to_string().contains("1001 items, at most 1000"), "{e}");
    }

    #[test]
    fn a_waypoint_file_is_refused_with_the_line_and_the_reason() {
        let good = "1\t0\t3\t16\t0\t0.5\t0\tnan\t47.3979217\t8.545594\t5\t1";
        assert!(parse(&wpl(&[good]), &HOME, 0.0).is_ok());
        let cases: [(String, Place, &str); 9] = [
            ("".into(), Place::File, "empty file"),
            (
                "QGC WPL 120\n".into(),
                Place::Line(1),
                "\"QGC WPL 120\": a mission file starts with \"QGC WPL 110\" or is a \
                 QGroundControl plan (JSON)",
            ),
            (
                format!("QGC WPL 110\n{HOME_ROW}\n"),
                Place::File,
                "no mission items",
            ),
            (
                wpl(&["1\t0\t3\t16\t0\t0.5\t0\t0\t47.3979217\t8.545594\t5"]),
                Place::Line(3),
                "11 columns, a WPL row has 12 (index current frame command param1 param2 \
                 param3 param4 latitude longitude altitude autocontinue)",
            ),
            (
                wpl(&[good, "2\t0\t3\t16\t0\tx\t0\t0\t47.3979217\t8.545594\t5\t1"]),
                Place::Line(4),
                "param2 \"x\" is not a number",
            ),
            (
                wpl(&["1\t0\t3\t16.5\t0\t0.5\t0\t0\t47.3979217\t8.545594\t5\t1"]),
                Place::Line(3),
                "command \"16.5\" is not a whole number ≥ 0",
            ),
            (
                wpl(&["2\t0\t3\t16\t0\t0.5\t0\t0\t47.3979217\t8.545594\t5\t1"]),
                Place::Line(3),
                "index 2, expected 1",
            ),
            (
                wpl(&[good, "2\t0\t3\t17\t0\t0\t0\t0\t47.3979217\t8.545594\t5\t1"]),
                Place::Line(4),
                "command 17 unsupported; supported: NAV_WAYPOINT 16, NAV_LOITER_TIME 19, \
                 NAV_RETURN_TO_LAUNCH 20, NAV_LAND 21, NAV_TAKEOFF 22, DO_CHANGE_SPEED 178",
            ),
            (
                wpl(&["1\t0\t3\t16\t0\t0.5\t0\t0\t47.3979217\tinf\t5\t1"]),
                Place::Line(3),
                "param6 longitude inf is not finite",
            ),
        ];
        for (text, place, reason) in cases {
            let e = refused(&text);
            assert_eq!((e.place, e.reason.as_str()), (place, reason), "{text}");
        }
        // The home row must come first.
        let e = refused(&format!("QGC WPL 110\n{good}\n"));
        assert_eq!(
            e.to_string(),
            "line 2: index 1: the first row is home, index 0"
        );
    }

    #[test]
    fn load_names_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let broken = dir.join("broken.plan");
        std::fs::write(&broken, "QGC WPL 110\n").unwrap();
        // A .plan is JSON whatever it holds.
        let e = load(&broken, &HOME, 0.0).unwrap_err();
        assert_eq!(e.file.as_deref(), Some(broken.as_path()));
        assert!(
            e.to_string().starts_with(&format!(
                "{}: not a QGroundControl plan: not valid JSON",
                broken.display()
            )),
            "{e}"
        );
        let missing = dir.join("missing.waypoints");
        let e = load(&missing, &HOME, 0.0).unwrap_err();
        assert!(
            e.to_string()
                .starts_with(&format!("{}: cannot read: ", missing.display())),
            "{e}"
        );
    }
}
