//! Planned paths -> MAVLink missions with one common arrival time.
//!
//! Each mission: item 0 home (ArduPilot reads it as home and overwrites it), item 1
//! DO_CHANGE_SPEED, then NAV_WAYPOINTs along the discretised path ending at the target,
//! then the after-arrival item. A mission with a start waypoint (what `fly` uploads) has
//! the start waypoint at item 1 and DO_CHANGE_SPEED after it: `fly` starts it with a
//! set-current to its first NAV item, which would skip a DO item before it, and ArduPlane
//! runs the DO items that follow a NAV item when that item completes, i.e. at the start
//! point, where the planned times begin. The aircraft flies the waypoint polyline, whose chords are
//! shorter than the arcs they replace, so the arrival time is recomputed from the polyline
//! lengths: every UAV's commanded airspeed is trimmed (only ever down, so turn radii stay
//! within their bounds) until all polylines take the same time.

use super::discretise::{DiscretiseError, DiscretiseOptions, discretise, polyline_length};
use super::items::{MissionItem, cmd, frame};
use crate::geometry::frames::{EnuFrame, Geodetic, deg_to_e7};
use crate::geometry::{G, Path, Vec3};
use crate::scenario::{AfterArrival, AltitudeFrame, Scenario};

/// Largest share by which the arrival-time correction may slow an aircraft below its
/// planned airspeed (polyline chords are shorter than arcs by far less than this).
pub const MAX_SPEED_TRIM: f64 = 0.02;
/// Loiter radius at the target, in level minimum turn radii.
const LOITER_TURN_RADII: f64 = 2.0;

/// What one UAV's mission is built from.
#[derive(Debug, Clone)]
pub struct MissionInput<'a> {
    pub id: &'a str,
    pub path: Path,
    /// Planned airspeed along the path.
    pub airspeed_mps: f64,
    /// Lowest airspeed the aircraft may be commanded.
    pub min_airspeed_mps: f64,
    pub max_load_factor: f64,
    pub acceptance_radius_m: f64,
    /// Home (item 0) and the reference of relative altitudes; the origin when `None`.
    pub home: Option<Geodetic>,
    /// Begin with a waypoint at the path's start (planned time 0): for an aircraft that is
    /// still flying towards its start point when the mission begins (see `flight`).
    pub start_waypoint: bool,
}

/// One UAV's mission.
#[derive(Debug, Clone, PartialEq)]
pub struct UavMission {
    pub items: Vec<MissionItem>,
    /// ENU waypoints from the start (not an item) to the target.
    pub polyline: Vec<Vec3>,
    pub polyline_length_m: f64,
    /// Commanded airspeed after the arrival-time correction.
    pub airspeed_mps: f64,
    pub arrival_time_s: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("uav \"{uav}\": {error}")]
    Discretise { uav: String, error: DiscretiseError },
    #[error(
        "uav \"{uav}\": matching the arrival time needs {needed:.3} m/s, below its lowest allowed airspeed {min:.3} m/s"
    )]
    TooSlow { uav: String, needed: f64, min: f64 },
    #[error("uav \"{uav}\": {count} mission items exceed MAVLink's 65535")]
    TooManyItems { uav: String, count: usize },
}

/// Build the missions of all UAVs so that their planned arrival times agree.
pub fn build_missions(scenario: &Scenario, inputs: &[MissionInput]) -> Result<Vec<UavMission>, MissionError> {
    let enu = EnuFrame::new(Geodetic::new(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt_m));
    let mut polylines = Vec::with_capacity(inputs.len());
    for inp in inputs {
        let opt = DiscretiseOptions {
            chord_tolerance_m: scenario.discretise.chord_tolerance_m,
            min_spacing_m: scenario.discretise.min_spacing_factor * inp.acceptance_radius_m,
        };
        let poly =
            discretise(&inp.path, opt).map_err(|error| MissionError::Discretise { uav: inp.id.to_string(), error })?;
        polylines.push(poly);
    }
    let lengths: Vec<f64> = polylines.iter().map(|p| polyline_length(p)).collect();
    let arrival = lengths.iter().zip(inputs).map(|(l, i)| l / i.airspeed_mps).fold(0.0, f64::max);
    let mut out = Vec::with_capacity(inputs.len());
    for ((inp, poly), len) in inputs.iter().zip(polylines).zip(lengths) {
        let speed = if arrival > 0.0 { len / arrival } else { inp.airspeed_mps };
        let floor = inp.min_airspeed_mps.min(inp.airspeed_mps * (1.0 - MAX_SPEED_TRIM));
        if speed < floor - 1e-9 {
            return Err(MissionError::TooSlow { uav: inp.id.to_string(), needed: speed, min: floor });
        }
        let items = mission_items(scenario, &enu, inp, &poly, speed)?;
        out.push(UavMission {
            items,
            polyline: poly,
            polyline_length_m: len,
            airspeed_mps: speed,
            arrival_time_s: arrival,
        });
    }
    Ok(out)
}

fn mission_items(
    scenario: &Scenario,
    enu: &EnuFrame,
    inp: &MissionInput,
    poly: &[Vec3],
    speed: f64,
) -> Result<Vec<MissionItem>, MissionError> {
    let home = inp.home.unwrap_or_else(|| enu.origin());
    let (nav_frame, alt_of) = match scenario.altitude_frame {
        AltitudeFrame::Relative => (frame::GLOBAL_RELATIVE_ALT_INT, home.alt),
        AltitudeFrame::Amsl => (frame::GLOBAL_INT, 0.0),
    };
    let blank = MissionItem {
        seq: 0,
        frame: frame::MISSION,
        command: 0,
        current: 0,
        autocontinue: 1,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x: 0,
        y: 0,
        z: 0.0,
        planned_time_s: None,
    };
    let mut items = Vec::with_capacity(poly.len() + 3);
    items.push(MissionItem::nav_waypoint(0, frame::GLOBAL, deg_to_e7(home.lat), deg_to_e7(home.lon), home.alt as f32));
    let change_speed = MissionItem {
        command: cmd::DO_CHANGE_SPEED,
        param1: 0.0, // airspeed
        param2: speed as f32,
        param3: -1.0, // throttle unchanged
        planned_time_s: Some(0.0),
        ..blank
    };
    let at = |p: Vec3| {
        let g = enu.to_geodetic(p);
        (deg_to_e7(g.lat), deg_to_e7(g.lon), (g.alt - alt_of) as f32)
    };
    let waypoint = |p: Vec3, t: f64| {
        let (x, y, z) = at(p);
        MissionItem {
            param2: inp.acceptance_radius_m as f32,
            planned_time_s: Some(t),
            ..MissionItem::nav_waypoint(0, nav_frame, x, y, z)
        }
    };
    if inp.start_waypoint {
        items.push(waypoint(poly[0], 0.0));
    }
    items.push(change_speed);
    let mut flown = 0.0;
    for w in poly.windows(2) {
        flown += w[0].metric_distance(&w[1]);
        items.push(waypoint(w[1], flown / speed));
    }
    let arrival = flown / speed;
    let (x, y, z) = at(*poly.last().expect("a polyline has an end"));
    match scenario.after_arrival {
        AfterArrival::Loiter => {
            let level_radius = speed * speed / (G * (inp.max_load_factor * inp.max_load_factor - 1.0).sqrt());
            items.push(MissionItem {
                frame: nav_frame,
                command: cmd::NAV_LOITER_UNLIM,
                param3: (LOITER_TURN_RADII * level_radius) as f32,
                x,
                y,
                z,
                planned_time_s: Some(arrival),
                ..blank
            })
        }
        AfterArrival::Rtl => {
            items.push(MissionItem { command: cmd::NAV_RETURN_TO_LAUNCH, planned_time_s: Some(arrival), ..blank })
        }
    }
    if items.len() > u16::MAX as usize {
        return Err(MissionError::TooManyItems { uav: inp.id.to_string(), count: items.len() });
    }
    for (i, it) in items.iter_mut().enumerate() {
        it.seq = i as u16;
    }
    Ok(items)
}
