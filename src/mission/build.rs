//! Planned paths -> MAVLink missions with one common arrival time.
//!
//! Each mission: item 0 home (ArduPilot reads it as home and overwrites it), item 1
//! DO_CHANGE_SPEED, then NAV_WAYPOINTs along the discretised path ending at the target,
//! then the after-arrival item. A mission with a start waypoint (what `fly` uploads) has
//! the start waypoint at item 1 and DO_CHANGE_SPEED after it: `fly` starts it with a
//! set-current to its first NAV item, which would skip a DO item before it, and ArduPlane
//! runs the DO items that follow a NAV item when that item completes, i.e. at the start
//! point, where the planned times begin.
//!
//! With the paper's point-mass model (`guidance = "paper"`) the aircraft flies the waypoint
//! polyline, whose chords are shorter than the arcs they replace, so the arrival time is
//! recomputed from the polyline lengths: every UAV's commanded airspeed is trimmed (only
//! ever down, so turn radii stay within their bounds) until all polylines take the same
//! time. An autopilot's mission (`guidance = "autopilot"`, see [`super::autopilot`]) is
//! timed by flying it with the model of ArduPlane's guidance instead, and trimmed the same
//! way. Airspeeds here are equivalent airspeeds, what ArduPlane holds.

use super::autopilot::{self, AutopilotMissionError};
use super::discretise::{DiscretiseError, DiscretiseOptions, discretise, polyline_length};
use super::items::{MissionItem, cmd, frame};
use crate::geometry::frames::{EnuFrame, Geodetic, deg_to_e7};
use crate::geometry::{G, Path, Vec3};
use crate::scenario::{AfterArrival, Aircraft, AltitudeFrame, Guidance, Scenario};

/// Largest share by which the arrival-time correction may slow an aircraft below its
/// planned airspeed (polyline chords are shorter than arcs by far less than this).
pub const MAX_SPEED_TRIM: f64 = 0.02;
/// Loiter radius at the target, in level minimum turn radii.
const LOITER_TURN_RADII: f64 = 2.0;

/// Where an aircraft that arrived at `end` loiters, and the signed radius (negative:
/// counter-clockwise, as ArduPilot and PX4 read NAV_LOITER_UNLIM's param 3): on a `ring`,
/// the ring itself around the target, counter-clockwise (every aircraft on the one orbit,
/// a ring spacing apart, as the tangent arrival flies into it); else round its own
/// arrival point at `radius` (a `stack`'s levels keep their heights apart).
pub fn after_arrival_orbit(scenario: &Scenario, end: Vec3, radius: f64) -> (Vec3, f64) {
    let t = scenario.target;
    let ring = (end - t).xy().norm();
    if scenario.arrival.geometry == crate::scenario::ArrivalGeometry::Ring && ring > 1.0 {
        (Vec3::new(t.x, t.y, end.z), -ring)
    } else {
        (end, radius)
    }
}

/// What one UAV's mission is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionInput<'a> {
    pub id: &'a str,
    pub path: Path,
    /// Planned airspeed along the path (equivalent airspeed, what the autopilot holds; the
    /// plan sized its turns for the true airspeed, see `plan::flyable::envelope`).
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
    /// The aircraft as the mission file (and the autopilot's limits) give it: its guidance
    /// model and, for an autopilot, what the flight model needs.
    pub aircraft: Aircraft,
}

/// One UAV's mission.
#[derive(Debug, Clone, PartialEq)]
pub struct UavMission {
    pub items: Vec<MissionItem>,
    /// ENU waypoints from the start (not an item) to the target.
    pub polyline: Vec<Vec3>,
    pub polyline_length_m: f64,
    /// Commanded airspeed after the arrival-time correction (equivalent airspeed for an
    /// autopilot).
    pub airspeed_mps: f64,
    pub arrival_time_s: f64,
    /// Ground distance the aircraft is expected to fly on each polyline leg (the chord for
    /// the paper's model; what the flight model flew for an autopilot, corners included).
    pub leg_flown_m: Vec<f64>,
    /// When each polyline point is reached, seconds after the start (the flight model's
    /// completion times for an autopilot, the chords at the airspeed for the paper's), the
    /// target at the common arrival: the time-parameterised path [`super::separation`] reads.
    pub vertex_times_s: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("uav \"{uav}\": {error}")]
    Discretise { uav: String, error: DiscretiseError },
    #[error(
        "uav \"{uav}\": matching the arrival time needs {needed:.3} m/s, below its lowest allowed airspeed {min:.3} m/s"
    )]
    TooSlow {
        uav: String,
        needed: f64,
        min: f64,
        /// Index of the UAV in the inputs, the common arrival and the planned airspeed:
        /// what lengthening its path needs ([`MissionError::extra_length_m`]).
        index: usize,
        common_s: f64,
        planned_mps: f64,
    },
    #[error("uav \"{uav}\": {count} mission items exceed MAVLink's 65535")]
    TooManyItems { uav: String, count: usize },
    #[error("uav \"{uav}\": {error}")]
    Autopilot { uav: String, error: AutopilotMissionError },
    #[error(
        "uav \"{uav}\": the flight model arrives at {arrival_s:.2} s at {airspeed_mps:.2} m/s, not at the common {common_s:.2} s, after every airspeed trim (its time does not follow its airspeed smoothly)"
    )]
    Unmatched { uav: String, arrival_s: f64, common_s: f64, airspeed_mps: f64, index: usize },
}

/// Length added to a path whose flight-model time jumps with the airspeed (the waypoint
/// switching moves): a few metres move the switching points and the trim is tried again.
pub const UNMATCHED_NUDGE_M: f64 = 5.0;
/// Share of the missing length a path is lengthened by in one round: the flight model's
/// time is not exactly proportional to length over speed, and a path made too long would
/// arrive after the common time at its planned airspeed (which the trim cannot raise) and
/// move the common time for everyone; the trim closes the rest.
pub const LENGTHEN_SHARE: f64 = 0.8;

impl MissionError {
    /// For a UAV that arrives too early even at its lowest airspeed (or whose time does not
    /// follow its airspeed), the UAV's index and how much longer its path must be to arrive
    /// at the common time at its planned airspeed: time is what is matched, and length is
    /// the continuous parameter that always closes it (issue 23).
    pub fn extra_length_m(&self) -> Option<(usize, f64)> {
        match *self {
            MissionError::TooSlow { index, needed, common_s, planned_mps, .. } => {
                Some((index, (LENGTHEN_SHARE * common_s * (planned_mps - needed)).max(UNMATCHED_NUDGE_M)))
            }
            MissionError::Unmatched { index, arrival_s, common_s, airspeed_mps, .. } => {
                Some((index, ((common_s - arrival_s) * airspeed_mps).max(0.0) + UNMATCHED_NUDGE_M))
            }
            _ => None,
        }
    }

    /// For a UAV too slow for the common time: the airspeed its path needs.
    pub fn too_slow(&self) -> Option<f64> {
        match *self {
            MissionError::TooSlow { needed, .. } => Some(needed),
            _ => None,
        }
    }

    /// The least of [`MissionError::extra_length_m`] that still closes the gap: for a UAV
    /// below its lowest airspeed, what brings it to that airspeed ([`LEAST_EXTRA_SHARE`] of
    /// it, and [`UNMATCHED_NUDGE_M`]), where lengthening by the whole margin to its planned
    /// airspeed finds no room (a dense field's turns and circles cut into obstacles).
    pub fn least_extra_length_m(&self) -> Option<(usize, f64)> {
        match *self {
            MissionError::TooSlow { index, needed, min, common_s, .. } => {
                Some((index, LEAST_EXTRA_SHARE * common_s * (min - needed).max(0.0) + UNMATCHED_NUDGE_M))
            }
            _ => self.extra_length_m(),
        }
    }
}

/// Share of the least missing length ([`MissionError::least_extra_length_m`]) a path is
/// lengthened by: more than all of it, since the flight model's time is not exactly
/// proportional to length over speed.
pub const LEAST_EXTRA_SHARE: f64 = 1.5;

/// Build the missions of all UAVs so that their planned arrival times agree.
pub fn build_missions(scenario: &Scenario, inputs: &[MissionInput]) -> Result<Vec<UavMission>, MissionError> {
    build_every_mission(scenario, inputs).map_err(|mut e| e.0.swap_remove(0))
}

/// The failures of [`build_every_mission`]: every UAV's timing failure, or one other.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionFailures(pub Vec<MissionError>);

impl From<MissionError> for MissionFailures {
    fn from(e: MissionError) -> Self {
        MissionFailures(vec![e])
    }
}

/// [`build_missions`], with every UAV's timing failure ([`MissionError::extra_length_m`])
/// when some fail (any other failure alone).
pub fn build_every_mission(scenario: &Scenario, inputs: &[MissionInput]) -> Result<Vec<UavMission>, MissionFailures> {
    build_every_mission_again(scenario, inputs, &mut MissionMemo::default())
}

/// What [`build_every_mission_again`] worked out for each UAV: its polyline and flight
/// (which depend on its input alone) and its trim (on its input and the common arrival).
/// The time matching builds every mission again after lengthening a few paths; the others
/// are then taken from here, not flown again. Only for one scenario.
#[derive(Default)]
pub struct MissionMemo {
    prepared: Vec<Option<(MemoKey, Prepared)>>,
    trimmed: Vec<Option<(MemoKey, f64, Trimmed)>>,
}

/// A UAV's polyline and its nominal flight (an autopilot's), or the failing stage and why.
type Prepared = Result<(Vec<Vec3>, Option<autopilot::Flown>), (u8, MissionError)>;

/// A UAV's input as the memo keeps it: its id, and the rest of its input (the id blank).
type MemoKey = (String, MissionInput<'static>);

fn memo_key(inp: &MissionInput) -> MemoKey {
    (inp.id.to_string(), MissionInput { id: "", ..inp.clone() })
}

fn is_key_of(k: &MemoKey, inp: &MissionInput) -> bool {
    k.0 == inp.id && k.1 == MissionInput { id: "", ..inp.clone() }
}

impl MissionMemo {
    /// Each UAV's arrival at its nominal airspeed on the flight model, as the last build
    /// flew it (`None` for the paper's aircraft or a UAV that failed before).
    pub fn nominal_arrivals(&self) -> Vec<Option<f64>> {
        self.prepared
            .iter()
            .map(|p| match p {
                Some((_, Ok((_, Some(f))))) => Some(f.arrival_s()),
                _ => None,
            })
            .collect()
    }

    fn prepared(&self, i: usize, inp: &MissionInput) -> Option<Prepared> {
        self.prepared.get(i)?.as_ref().filter(|(k, _)| is_key_of(k, inp)).map(|(_, p)| p.clone())
    }
    fn trimmed(&self, i: usize, inp: &MissionInput, arrival: f64) -> Option<Trimmed> {
        let hit = |(k, a, _): &&(MemoKey, f64, Trimmed)| *a == arrival && is_key_of(k, inp);
        self.trimmed.get(i)?.as_ref().filter(hit).map(|(_, _, t)| t.clone())
    }
}

/// [`build_every_mission`] with what an earlier call on the same scenario worked out
/// (`memo`), which it updates: a UAV whose input is unchanged is not flown again.
pub fn build_every_mission_again(
    scenario: &Scenario,
    inputs: &[MissionInput],
    memo: &mut MissionMemo,
) -> Result<Vec<UavMission>, MissionFailures> {
    let enu = EnuFrame::new(Geodetic::new(scenario.origin.lat, scenario.origin.lon, scenario.origin.alt_m));
    let origin_alt = scenario.origin.alt_m;
    // Nominal commanded airspeed and the lowest it may be trimmed to.
    let nominal: Vec<f64> = inputs.iter().map(|i| i.airspeed_mps).collect();
    let floors: Vec<f64> = inputs
        .iter()
        .zip(&nominal)
        .map(|(i, &v)| i.aircraft.min_airspeed_mps.min(v * (1.0 - MAX_SPEED_TRIM)))
        .collect();
    let params: Vec<_> = inputs.iter().map(|i| autopilot::model_params(&i.aircraft, origin_alt)).collect();
    // Every UAV on its own (on every core; the results in UAV order), unless the memo has
    // it ([`prepare`]). A failure is the first UAV's of the earliest stage, as one UAV after
    // the other, stage by stage, would find it.
    let indices: Vec<usize> = (0..inputs.len()).collect();
    let work = inputs.len() * crate::par::MIN_PARALLEL_WORK;
    let prepared = crate::par::par_map(&indices, work, |&i| -> Prepared {
        memo.prepared(i, &inputs[i]).unwrap_or_else(|| prepare(scenario, &inputs[i], nominal[i], floors[i], &params[i]))
    });
    memo.prepared = inputs.iter().zip(&prepared).map(|(inp, p)| Some((memo_key(inp), p.clone()))).collect();
    let mut first_failure: Option<(u8, MissionError)> = None;
    let mut polylines = Vec::with_capacity(inputs.len());
    let mut flown: Vec<Option<autopilot::Flown>> = Vec::with_capacity(inputs.len());
    for r in prepared {
        match r {
            Ok((poly, f)) => {
                polylines.push(poly);
                flown.push(f);
            }
            Err((stage, e)) => {
                if first_failure.as_ref().is_none_or(|(s, _)| stage < *s) {
                    first_failure = Some((stage, e));
                }
            }
        }
    }
    if let Some((_, e)) = first_failure {
        return Err(e.into());
    }
    let lengths: Vec<f64> = polylines.iter().map(|p| polyline_length(p)).collect();
    let mut arrival: f64 = 0.0;
    for i in 0..inputs.len() {
        arrival = arrival.max(match &flown[i] {
            Some(f) => f.arrival_s(),
            None => lengths[i] / nominal[i],
        });
    }
    let mut speeds = nominal.clone();
    let mut timing: Vec<MissionError> = Vec::new();
    let stage = Stage { inputs, params: &params, nominal: &nominal, floors: &floors };
    let trimmed = stage.trim_all(&polylines, &flown, &lengths, arrival, memo);
    memo.trimmed = inputs.iter().zip(&trimmed).map(|(inp, t)| Some((memo_key(inp), arrival, t.clone()))).collect();
    for (i, (poly, result)) in trimmed.into_iter().enumerate() {
        polylines[i] = poly;
        match result {
            Ok((v, f)) => {
                speeds[i] = v;
                flown[i] = f;
            }
            Err(e) if e.extra_length_m().is_some() => timing.push(e),
            Err(e) => return Err(e.into()),
        }
    }
    if !timing.is_empty() {
        return Err(MissionFailures(timing));
    }
    let mut out = Vec::with_capacity(inputs.len());
    for (i, (inp, poly)) in inputs.iter().zip(polylines).enumerate() {
        let (times, leg_flown_m) = match &flown[i] {
            // The target's time is the common one (the model's is within a navigation tick).
            Some(f) => {
                let mut t = f.times_s.clone();
                *t.last_mut().expect("a start and an end") = arrival;
                (t, f.leg_flown_m.clone())
            }
            None => {
                let legs: Vec<f64> = poly.windows(2).map(|w| w[0].metric_distance(&w[1])).collect();
                let mut t = vec![0.0];
                for l in &legs {
                    t.push(t.last().expect("one") + l / speeds[i]);
                }
                (t, legs)
            }
        };
        let items = mission_items(scenario, &enu, inp, &poly, speeds[i], &times)?;
        out.push(UavMission {
            items,
            polyline_length_m: polyline_length(&poly),
            polyline: poly,
            airspeed_mps: speeds[i],
            arrival_time_s: *times.last().expect("a start and an end"),
            leg_flown_m,
            vertex_times_s: times,
        });
    }
    Ok(out)
}

/// One UAV's polyline; no waypoint the autopilot would miss and circle back for, at the
/// nominal airspeed and at the trim floor (a slower aircraft turns tighter, so between them
/// it flies alike); then an autopilot's mission flown by the model, starting along the
/// path's course (the paper's aircraft fly the chords). A failure names its stage (0-2).
fn prepare(
    scenario: &Scenario,
    inp: &MissionInput,
    nominal: f64,
    floor: f64,
    params: &crate::plan::apmodel::AutopilotParams,
) -> Prepared {
    let mut poly = polyline_of(scenario, inp, nominal).map_err(|e| (0, e))?;
    if inp.aircraft.guidance != Guidance::Autopilot {
        return Ok((poly, None));
    }
    let course = start_course(inp);
    let model_err = |error| MissionError::Autopilot { uav: inp.id.to_string(), error };
    let prune = |poly: &mut Vec<Vec3>, v: f64| {
        autopilot::prune_missed(poly, course, v, inp.acceptance_radius_m, params).map_err(|e| (1, model_err(e)))
    };
    let (_, at_nominal) = prune(&mut poly, nominal)?;
    // Where the floor's pruning left the polyline as it was, the nominal flight of it is the
    // one the first pruning ended with.
    let f = match prune(&mut poly, floor)? {
        (0, _) => at_nominal,
        _ => autopilot::fly_model(&poly, course, nominal, inp.acceptance_radius_m, params)
            .map_err(|e| (2, model_err(e)))?,
    };
    Ok((poly, Some(f)))
}

/// What every UAV's trim needs ([`Stage::trim_all`]).
struct Stage<'a> {
    inputs: &'a [MissionInput<'a>],
    params: &'a [crate::plan::apmodel::AutopilotParams],
    nominal: &'a [f64],
    floors: &'a [f64],
}

/// A UAV's trimmed polyline, with its airspeed and flight (an autopilot's) or why not.
type Trimmed = (Vec<Vec3>, Result<(f64, Option<autopilot::Flown>), MissionError>);

impl Stage<'_> {
    /// Each UAV's trim to the common `arrival` (on every core; in UAV order): an
    /// autopilot's by the flight model ([`Trim`]), the paper's chords by their length.
    fn trim_all(
        &self,
        polylines: &[Vec<Vec3>],
        flown: &[Option<autopilot::Flown>],
        lengths: &[f64],
        arrival: f64,
        memo: &MissionMemo,
    ) -> Vec<Trimmed> {
        let indices: Vec<usize> = (0..self.inputs.len()).collect();
        let work = self.inputs.len() * crate::par::MIN_PARALLEL_WORK;
        crate::par::par_map(&indices, work, |&i| {
            let (inp, nominal, floor) = (&self.inputs[i], self.nominal[i], self.floors[i]);
            if let Some(known) = memo.trimmed(i, inp, arrival) {
                return known;
            }
            let mut poly = polylines[i].clone();
            let result = match flown[i].clone() {
                None => {
                    let v = if arrival > 0.0 { lengths[i] / arrival } else { nominal };
                    if v < floor - 1e-9 {
                        Err(MissionError::TooSlow {
                            uav: inp.id.to_string(),
                            needed: v,
                            min: floor,
                            index: i,
                            common_s: arrival,
                            planned_mps: nominal,
                        })
                    } else {
                        Ok((v, None))
                    }
                }
                Some(f) => {
                    let trim = Trim {
                        index: i,
                        input: inp,
                        course: start_course(inp),
                        params: &self.params[i],
                        nominal,
                        floor,
                    };
                    trim.to(f, &mut poly, arrival).map(|f| (f.eas_mps, Some(f)))
                }
            };
            (poly, result)
        })
    }
}

/// The course a path starts on (the x axis when it has none).
fn start_course(inp: &MissionInput) -> Vec3 {
    inp.path.segments.first().and_then(|s| s.start_tangent()).unwrap_or_else(Vec3::x)
}

/// The waypoint polyline of one UAV's path at commanded airspeed `v`: the autopilot's
/// offset circles, or the chords of the paper's model.
fn polyline_of(scenario: &Scenario, inp: &MissionInput, v: f64) -> Result<Vec<Vec3>, MissionError> {
    let uav = || inp.id.to_string();
    if inp.aircraft.guidance == Guidance::Autopilot {
        let a = &inp.aircraft;
        autopilot::discretise_for_autopilot(&inp.path, a.l1_period_s, a.l1_damping, v, scenario.origin.alt_m)
            .map_err(|error| MissionError::Autopilot { uav: uav(), error })
    } else {
        let opt = DiscretiseOptions {
            chord_tolerance_m: scenario.discretise.chord_tolerance_m,
            min_spacing_m: scenario.discretise.min_spacing_factor * inp.acceptance_radius_m,
        };
        discretise(&inp.path, opt).map_err(|error| MissionError::Discretise { uav: uav(), error })
    }
}

/// The model-based airspeed trim of one autopilot mission.
struct Trim<'a> {
    index: usize,
    input: &'a MissionInput<'a>,
    course: Vec3,
    params: &'a crate::plan::apmodel::AutopilotParams,
    nominal: f64,
    floor: f64,
}

impl Trim<'_> {
    /// Trim the airspeed until the flight model arrives at `arrival`. Time is nearly
    /// inversely proportional to the airspeed on a fixed track; a waypoint missed at the
    /// trimmed speed is removed and the trim goes on.
    fn to(
        &self,
        mut f: autopilot::Flown,
        poly: &mut Vec<Vec3>,
        arrival: f64,
    ) -> Result<autopilot::Flown, MissionError> {
        let uav = || self.input.id.to_string();
        let model_err = |error| MissionError::Autopilot { uav: uav(), error };
        for _ in 0..TRIM_ITERATIONS {
            if (f.arrival_s() - arrival).abs() <= autopilot::TIME_MATCH_TOL_S {
                break;
            }
            let v = (f.eas_mps * f.arrival_s() / arrival).min(self.nominal);
            if v < self.floor - 1e-9 {
                return Err(MissionError::TooSlow {
                    uav: uav(),
                    needed: v,
                    min: self.floor,
                    index: self.index,
                    common_s: arrival,
                    planned_mps: self.nominal,
                });
            }
            f = autopilot::prune_missed(poly, self.course, v, self.input.acceptance_radius_m, self.params)
                .map_err(model_err)?
                .1;
        }
        if (f.arrival_s() - arrival).abs() > autopilot::TIME_MATCH_TOL_S {
            return Err(MissionError::Unmatched {
                uav: uav(),
                arrival_s: f.arrival_s(),
                common_s: arrival,
                airspeed_mps: f.eas_mps,
                index: self.index,
            });
        }
        Ok(f)
    }
}

/// Iterations of the model-based airspeed trim (each re-flies one mission; two are nearly
/// always enough).
const TRIM_ITERATIONS: usize = 5;

/// The items of one mission; `times[k]` is the planned time of polyline vertex `k`.
fn mission_items(
    scenario: &Scenario,
    enu: &EnuFrame,
    inp: &MissionInput,
    poly: &[Vec3],
    speed: f64,
    times: &[f64],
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
    for (k, p) in poly.iter().enumerate().skip(1) {
        items.push(waypoint(*p, times[k]));
    }
    let arrival = *times.last().expect("a start and an end");
    let end = *poly.last().expect("a polyline has an end");
    match scenario.after_arrival {
        AfterArrival::Loiter => {
            let level_radius = match inp.aircraft.guidance {
                Guidance::Paper => speed * speed / (G * (inp.max_load_factor * inp.max_load_factor - 1.0).sqrt()),
                // As tight as the L1 law holds a circle (it widens a loiter itself).
                Guidance::Autopilot => {
                    let tas = speed * crate::plan::apmodel::eas2tas(scenario.origin.alt_m + end.z);
                    autopilot::L1_CIRCLE_OFFSET_PER_PV * inp.aircraft.l1_period_s * tas
                }
            };
            let (centre, radius) = after_arrival_orbit(scenario, end, LOITER_TURN_RADII * level_radius);
            let (x, y, z) = at(centre);
            items.push(MissionItem {
                frame: nav_frame,
                command: cmd::NAV_LOITER_UNLIM,
                param3: radius as f32,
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
