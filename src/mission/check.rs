//! Checks of missions before anything is sent: a plan JSON is user input (edited by hand,
//! produced by another tool), and an autopilot stores whatever it is given — a NaN
//! altitude, a latitude of 200 degrees, every item marked current — or rejects it halfway
//! through an upload that has already replaced its mission.
//!
//! Every item is checked: its `seq` (0..n in order), `current` (0 or 1, and only item 0
//! may be current), `autocontinue` (0 or 1), a MAV_FRAME and MAV_CMD the dialect knows,
//! latitude and longitude in range in global frames, and its numbers against what the
//! command uses ([`param_rules`]): a parameter or altitude the command needs must be
//! finite; NaN is accepted only where MAVLink reads it as "unused" or "keep the current
//! value"; infinity never. Across UAVs: system ids of vehicles (1..=254) and unique, ids
//! unique. Every problem is reported at once, naming the UAV, item and field.

use crate::ids::SystemId;
use crate::mission::MissionItem;
use crate::mission::items::{cmd, frame};
use mavlink::dialects::common::{MavCmd, MavFrame};
use num_traits::FromPrimitive;
use std::fmt;

/// One UAV's mission to check.
#[derive(Debug, Clone, Copy)]
pub struct MissionToCheck<'a> {
    pub id: &'a str,
    pub sysid: u8,
    pub items: &'a [MissionItem],
}

/// One thing wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The UAV's id (empty when checking a bare item list).
    pub uav: String,
    /// Index of the item in the UAV's `mission_items`, if the problem is an item's.
    pub item: Option<usize>,
    /// The field (`z`, `param2`, `current`, `sysid`, ...).
    pub field: &'static str,
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.uav.is_empty() {
            write!(f, "UAV {}: ", self.uav)?;
        }
        if let Some(i) = self.item {
            write!(f, "item {i}: ")?;
        }
        write!(f, "`{}`: {}", self.field, self.message)
    }
}

/// Every problem of the missions checked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct CheckError {
    pub problems: Vec<Problem>,
}

impl fmt::Display for CheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{p}")?;
        }
        Ok(())
    }
}

/// How a command uses a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Use {
    /// Read as a value: must be finite.
    Value,
    /// Read, but NaN means "keep the current value" (yaw of NAV_WAYPOINT, ...).
    NanKeeps,
    /// Not read by the command: NaN or any finite number.
    Unused,
}

/// What a command reads: params 1-4, and whether x/y/z are a position (in a global or
/// local frame; z is then an altitude and must be finite).
#[derive(Debug, Clone, Copy)]
pub struct ParamRules {
    pub name: &'static str,
    pub params: [Use; 4],
    pub position: bool,
}

/// The rules of the mission commands this program and common planners write (MAVLink
/// common.xml); other commands the dialect knows get [`Use::Unused`] everywhere (NaN or
/// finite) and no position rule.
pub fn param_rules(command: u16) -> Option<ParamRules> {
    use Use::*;
    let r = |name, params, position| Some(ParamRules { name, params, position });
    match command {
        cmd::NAV_WAYPOINT => r("NAV_WAYPOINT", [Value, Value, Value, NanKeeps], true),
        cmd::NAV_LOITER_UNLIM => r("NAV_LOITER_UNLIM", [Unused, Unused, Value, NanKeeps], true),
        18 => r("NAV_LOITER_TURNS", [Value, Value, Value, NanKeeps], true),
        19 => r("NAV_LOITER_TIME", [Value, Value, Value, NanKeeps], true),
        cmd::NAV_RETURN_TO_LAUNCH => r("NAV_RETURN_TO_LAUNCH", [Unused; 4], false),
        21 => r("NAV_LAND", [Value, Value, Unused, NanKeeps], true),
        22 => r("NAV_TAKEOFF", [Value, Unused, Unused, NanKeeps], true),
        31 => r("NAV_LOITER_TO_ALT", [Value, Value, Unused, Value], true),
        82 => r("NAV_SPLINE_WAYPOINT", [Value, Unused, Unused, Unused], true),
        112 => r("CONDITION_DELAY", [Value, Unused, Unused, Unused], false),
        177 => r("DO_JUMP", [Value, Value, Unused, Unused], false),
        cmd::DO_CHANGE_SPEED => r("DO_CHANGE_SPEED", [Value, Value, Value, Unused], false),
        _ => None,
    }
}

/// Frames whose x/y are latitude/longitude (1e-7 degrees in MISSION_ITEM_INT).
pub fn is_global_frame(f: u8) -> bool {
    matches!(
        f,
        frame::GLOBAL
            | frame::GLOBAL_RELATIVE_ALT
            | frame::GLOBAL_INT
            | frame::GLOBAL_RELATIVE_ALT_INT
            | frame::GLOBAL_TERRAIN_ALT
            | frame::GLOBAL_TERRAIN_ALT_INT
    )
}

/// Check one mission's items (see the module doc).
pub fn check_items(items: &[MissionItem]) -> Vec<Problem> {
    let mut out = Vec::new();
    let mut bad = |item: usize, field: &'static str, message: String| {
        out.push(Problem { uav: String::new(), item: Some(item), field, message })
    };
    if items.len() > u16::MAX as usize {
        bad(items.len() - 1, "seq", format!("a mission holds at most 65535 items, this one {}", items.len()));
    }
    for (i, it) in items.iter().enumerate() {
        if it.seq as usize != i {
            bad(i, "seq", format!("is {}, must be {i} (items are numbered 0..n in order)", it.seq));
        }
        match it.current {
            0 => {}
            1 if i == 0 => {}
            1 => bad(i, "current", "is 1: only item 0 may be marked current".into()),
            c => bad(i, "current", format!("is {c}, must be 0 or 1")),
        }
        if it.autocontinue > 1 {
            bad(i, "autocontinue", format!("is {}, must be 0 or 1", it.autocontinue));
        }
        if MavFrame::from_u8(it.frame).is_none() {
            bad(i, "frame", format!("{} is not a MAV_FRAME this program knows", it.frame));
        }
        if MavCmd::from_u16(it.command).is_none() {
            bad(i, "command", format!("{} is not a MAV_CMD this program knows", it.command));
        }
        if is_global_frame(it.frame) {
            let (lat, lon) = (it.x as f64 * 1e-7, it.y as f64 * 1e-7);
            if !(-90.0..=90.0).contains(&lat) {
                bad(i, "x", format!("latitude {lat:.7} degrees is outside -90..90"));
            }
            if !(-180.0..=180.0).contains(&lon) {
                bad(i, "y", format!("longitude {lon:.7} degrees is outside -180..180"));
            }
        }
        let rules = param_rules(it.command);
        let name = rules.map_or("this command", |r| r.name);
        let params = [("param1", it.param1), ("param2", it.param2), ("param3", it.param3), ("param4", it.param4)];
        for (k, (field, v)) in params.into_iter().enumerate() {
            let use_ = rules.map_or(Use::Unused, |r| r.params[k]);
            if v.is_infinite() {
                bad(i, field, format!("is infinite ({v})"));
            } else if v.is_nan() && use_ == Use::Value {
                bad(i, field, format!("is NaN (null in the plan): {name} needs a number here"));
            }
        }
        let position = rules.is_some_and(|r| r.position);
        if it.z.is_infinite() {
            bad(i, "z", format!("is infinite ({})", it.z));
        } else if position && it.z.is_nan() {
            bad(i, "z", format!("is NaN (null in the plan): {name} needs an altitude"));
        }
        if position && it.frame == frame::MISSION {
            bad(i, "frame", format!("{name} needs a position frame, not MISSION (2)"));
        }
    }
    out
}

/// Check every UAV's mission and the UAVs together; `Ok` only when nothing is wrong.
pub fn check_missions(missions: &[MissionToCheck<'_>]) -> Result<(), CheckError> {
    let mut problems = Vec::new();
    for (i, m) in missions.iter().enumerate() {
        let whole = |field, message| Problem { uav: m.id.to_string(), item: None, field, message };
        if !SystemId(m.sysid).is_vehicle_id() {
            problems.push(whole(
                "sysid",
                format!("{} is not a vehicle system id (1..=254; 0 is broadcast, 255 a ground station's)", m.sysid),
            ));
        }
        if let Some(o) = missions[..i].iter().find(|o| o.sysid == m.sysid) {
            problems.push(whole(
                "sysid",
                format!("{} is also UAV {}'s: two uploads would go to one vehicle", m.sysid, o.id),
            ));
        }
        if missions[..i].iter().any(|o| o.id == m.id) {
            problems.push(whole("id", format!("`{}` is used by two UAVs", m.id)));
        }
        problems.extend(check_items(m.items).into_iter().map(|p| Problem { uav: m.id.to_string(), ..p }));
    }
    if problems.is_empty() { Ok(()) } else { Err(CheckError { problems }) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mission() -> Vec<MissionItem> {
        let mut v = vec![
            MissionItem::nav_waypoint(0, frame::GLOBAL, 223_149_000, 873_105_000, 50.0),
            MissionItem {
                command: cmd::DO_CHANGE_SPEED,
                frame: frame::MISSION,
                param2: 20.0,
                param3: -1.0,
                param4: f32::NAN,
                ..MissionItem::nav_waypoint(1, frame::MISSION, 0, 0, 0.0)
            },
        ];
        for s in 2..5 {
            v.push(MissionItem {
                param2: 2.0,
                param4: f32::NAN,
                ..MissionItem::nav_waypoint(
                    s,
                    frame::GLOBAL_RELATIVE_ALT_INT,
                    223_150_000 + s as i32,
                    873_105_000,
                    200.0,
                )
            });
        }
        v.push(MissionItem { command: cmd::NAV_RETURN_TO_LAUNCH, param1: f32::NAN, ..v[1] });
        v[5].seq = 5;
        v[5].param1 = f32::NAN;
        v
    }

    fn fields(p: &[Problem]) -> Vec<(Option<usize>, &'static str)> {
        p.iter().map(|p| (p.item, p.field)).collect()
    }

    #[test]
    fn a_good_mission_passes_with_nan_where_mavlink_allows_it() {
        assert_eq!(check_items(&mission()), vec![]);
        assert_eq!(check_items(&[]), vec![]);
        let mut m = mission();
        m[0].current = 1;
        assert_eq!(check_items(&m), vec![]);
    }

    #[test]
    fn each_bad_field_is_named() {
        let mut m = mission();
        m[2].z = f32::NAN;
        m[3].x = 2_000_000_000;
        m[4].y = -1_900_000_000;
        m[3].param2 = f32::NAN;
        m[4].param1 = f32::INFINITY;
        m[3].seq = 9;
        m[4].current = 1;
        m[2].autocontinue = 2;
        m[5].frame = 99;
        m[1].command = 60_000;
        let p = check_items(&m);
        assert_eq!(
            fields(&p),
            vec![
                (Some(1), "command"),
                (Some(2), "autocontinue"),
                (Some(2), "z"),
                (Some(3), "seq"),
                (Some(3), "x"),
                (Some(3), "param2"),
                (Some(4), "current"),
                (Some(4), "y"),
                (Some(4), "param1"),
                (Some(5), "frame"),
            ],
            "{p:#?}"
        );
        assert!(p[2].message.contains("NaN (null in the plan): NAV_WAYPOINT needs an altitude"), "{}", p[2]);
        assert!(p[4].message.contains("latitude 200.0000000 degrees"), "{}", p[4]);
        assert!(p[5].message.contains("NAV_WAYPOINT needs a number here"), "{}", p[5]);
    }

    #[test]
    fn uavs_need_vehicle_ids_of_their_own() {
        let m = mission();
        let ms = [
            MissionToCheck { id: "a", sysid: 7, items: &m },
            MissionToCheck { id: "b", sysid: 7, items: &m },
            MissionToCheck { id: "a", sysid: 255, items: &m },
            MissionToCheck { id: "c", sysid: 0, items: &m },
        ];
        let e = check_missions(&ms).unwrap_err();
        let got: Vec<String> = e.problems.iter().map(|p| p.to_string()).collect();
        assert_eq!(got.len(), 4, "{got:#?}");
        assert!(got[0].starts_with("UAV b: `sysid`: 7 is also UAV a's"), "{}", got[0]);
        assert!(got[1].starts_with("UAV a: `sysid`: 255 is not a vehicle system id"), "{}", got[1]);
        assert!(got[2].starts_with("UAV a: `id`"), "{}", got[2]);
        assert!(got[3].starts_with("UAV c: `sysid`: 0"), "{}", got[3]);
        assert!(check_missions(&ms[..1]).is_ok());
    }
}
