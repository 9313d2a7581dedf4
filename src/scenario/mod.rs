//! Mission files: the TOML description of a rendezvous (field, aircraft, target, UAVs).
//!
//! Parsing is two-staged. Serde reads the raw shape (`raw`: unknown keys rejected, types
//! checked, with the line of any syntax or type error); then `validate` checks the meaning
//! and reports *every* problem at once, each with its file, line and dotted field path
//! (`locate`), because a user fixing a mission file wants the whole list rather than one
//! error per run. This file holds the validated types and the entry points
//! ([`Scenario::load`], [`Scenario::parse`], [`parse_toml`], [`located_error`]).
//!
//! Coordinates are local ENU metres (x east, y north, z up) from the geodetic `origin`.
//!
//! Imports: `ids`, `input` and `geometry` only (the layers below); nothing above.

mod locate;
mod raw;
#[cfg(test)]
mod tests;
mod validate;

pub use locate::{KeyPath, Seg};

use crate::geometry::{Obstacle, Vec3};
use crate::ids::SystemId;
use locate::{Locator, line_col, path_string};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Default number of candidate paths per UAV.
pub const DEFAULT_K: usize = 5;
/// Largest accepted `k`: Yen's algorithm is O(k * n * Dijkstra); beyond this it is a typo.
pub const MAX_K: usize = 100;
/// Most obstacles in a mission file (the largest shipped has 200, the 50-UAV benchmark
/// field 5,000): a file with more is refused before it is parsed, so that a huge one
/// cannot cost gigabytes of memory first.
pub const MAX_OBSTACLES: usize = 10_000;
/// Longest `name`, in characters (it goes into the plan, the picture and the output).
pub const MAX_NAME_CHARS: usize = 256;
/// Longest UAV `id` or obstacle `kind`, in characters.
pub const MAX_ID_CHARS: usize = 64;

/// Share of the cruise airspeed above and below it that an aircraft may fly when its mission
/// file writes no `min_airspeed_mps`/`max_airspeed_mps` (ArduPlane's own range,
/// AIRSPEED_MIN..AIRSPEED_MAX, is far wider; `fly` uses the autopilot's where it has one).
pub const DEFAULT_SPEED_BAND: f64 = 0.2;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RendezvousMode {
    /// The paper's method: every path is lengthened to the reference length.
    EqualLength,
    /// Time-optimal (the default): the UAV whose shortest flyable path takes longest flies
    /// it at its maximum airspeed; the others match that time, slowing down within their
    /// airspeed ranges and lengthening their paths for the rest.
    #[default]
    CommonTime,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AfterArrival {
    /// NAV_LOITER_UNLIM at the target.
    #[default]
    Loiter,
    /// NAV_RETURN_TO_LAUNCH.
    Rtl,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AltitudeFrame {
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: height above home.
    #[default]
    Relative,
    /// MAV_FRAME_GLOBAL_INT: above mean sea level.
    Amsl,
}

/// `[target] arrival`: where each aircraft arrives (issue 20).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ArrivalGeometry {
    /// Each aircraft at its own point of a circle around the target, the points at least
    /// `separation_m` apart, all at the target's altitude, at the one arrival time.
    #[default]
    Ring,
    /// Every aircraft over the target, at altitudes `vertical_separation_m` apart.
    Stack,
    /// Every aircraft at the target point itself (the paper's case): a plan with more than
    /// one aircraft carries a warning that names the collision.
    Point,
}

/// `[target] arrival_course`: the course a `ring` arrival flies through its point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ArrivalCourse {
    /// Along the circle, counter-clockwise seen from above: every aircraft arrives on the
    /// one orbit it loiters on afterwards, the others a ring spacing ahead and behind.
    #[default]
    Tangent,
    /// Through the circle towards the target.
    Inbound,
}

/// `[target] on_conflict`: what a flight does when two aircraft come closer than
/// `min_separation_m`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnConflict {
    /// An event and a warning, nothing commanded.
    #[default]
    Warn,
    /// The later-arriving aircraft of the pair is commanded to LOITER where it is.
    Loiter,
}

/// Default `[target] separation_m`: the least planned distance between two aircraft.
pub const DEFAULT_SEPARATION_M: f64 = 60.0;
/// Default `[target] vertical_separation_m`: a pair this far apart in height is separated
/// whatever their horizontal distance (and a `stack`'s levels are this far apart).
pub const DEFAULT_VERTICAL_SEPARATION_M: f64 = 30.0;
/// Default `[target] min_separation_m`: the hard floor in flight.
pub const DEFAULT_MIN_SEPARATION_M: f64 = 20.0;
/// Largest accepted separation (either kind), metres: beyond it is a typo.
pub const MAX_SEPARATION_M: f64 = 10_000.0;

/// The arrival geometry and the separation the plan and the flight keep (`[target]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArrivalSettings {
    pub geometry: ArrivalGeometry,
    pub course: ArrivalCourse,
    pub separation_m: f64,
    pub vertical_separation_m: f64,
    pub min_separation_m: f64,
    pub on_conflict: OnConflict,
}

impl Default for ArrivalSettings {
    fn default() -> Self {
        ArrivalSettings {
            geometry: ArrivalGeometry::Ring,
            course: ArrivalCourse::Tangent,
            separation_m: DEFAULT_SEPARATION_M,
            vertical_separation_m: DEFAULT_VERTICAL_SEPARATION_M,
            min_separation_m: DEFAULT_MIN_SEPARATION_M,
            on_conflict: OnConflict::Warn,
        }
    }
}

impl ArrivalSettings {
    /// Whether two aircraft `distance_m` apart (3-D), `vertical_m` in height, keep the
    /// planned separation: far enough apart, or far enough apart in height.
    pub fn separated(&self, distance_m: f64, vertical_m: f64) -> bool {
        distance_m >= self.separation_m - SEPARATION_TOL_M
            || vertical_m >= self.vertical_separation_m - SEPARATION_TOL_M
    }
}

/// Rounding allowed on a separation check, metres: mission items carry their altitudes as
/// `f32` (a few hundredths of a millimetre at these heights), so two aircraft planned
/// exactly `vertical_separation_m` apart read back a hair under it.
pub const SEPARATION_TOL_M: f64 = 0.01;

/// Which flight envelope the plan is made for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Guidance {
    /// What an autopilot in AUTO flies (ArduPlane: L1 + TECS): flat turns within the bank
    /// limit and wide enough for the L1 law, climbs and descents within the TECS limits.
    #[default]
    Autopilot,
    /// The paper's point-mass model: turns in inclined planes bounded by the load factor.
    Paper,
}

/// What closed-loop arrival control does when an aircraft cannot make the common time
/// even at its airspeed limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnInfeasible {
    /// Move the common time, for everyone, to the earliest time all can make.
    #[default]
    MoveTime,
    /// Keep the common time; the late aircraft flies at its limit and arrives late.
    LetLate,
}

/// `[control]`: in-flight airspeed control towards the common arrival time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlSettings {
    pub enabled: bool,
    pub on_infeasible: OnInfeasible,
    /// Smallest airspeed change worth a command, m/s.
    pub deadband_mps: f64,
    /// Shortest time between two commands to one aircraft, vehicle seconds.
    pub min_interval_s: f64,
    /// No commands within this many seconds of the common time.
    pub stop_before_s: f64,
}

impl Default for ControlSettings {
    fn default() -> Self {
        ControlSettings {
            enabled: true,
            on_infeasible: OnInfeasible::MoveTime,
            deadband_mps: 0.2,
            // ArduPlane ramps its airspeed demand at about 1.1 m/s^2 up and 0.8 down
            // (docs/autopilots.md): the sub-m/s changes of the control are flown within a
            // second or two, so a command 8 s before the target still acts, and one every 8 s
            // corrects the last stretch, where the flight model's errors show, twice as often
            // as at 15 s (city-0 on ArduPlane SITL: 0.07-0.51 s, where 15 s gave 0.10-0.91 s).
            min_interval_s: 8.0,
            stop_before_s: 8.0,
        }
    }
}

/// Default of `[planner] max_overlap`.
pub const DEFAULT_MAX_OVERLAP: f64 = 0.5;

/// `[planner]`: how candidate paths are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlannerSettings {
    /// Largest share of a candidate's length (of the shorter of two candidates) it may share
    /// with a better candidate of the same UAV, in `[0, 1]`: candidates that are almost the
    /// same path give the rendezvous nothing to choose from.
    pub max_overlap: f64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings { max_overlap: DEFAULT_MAX_OVERLAP }
    }
}

/// Geodetic origin of the local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Origin {
    pub lat: f64,
    pub lon: f64,
    /// AMSL altitude of local z = 0, metres.
    pub alt_m: f64,
}

/// The flyable box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub min: Vec3,
    pub max: Vec3,
}

impl Bounds {
    /// No box at all (every coordinate allowed): for library callers and tests that plan
    /// without a flyable box. Mission files always give a finite one.
    pub const UNBOUNDED: Bounds = Bounds {
        min: Vec3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY),
        max: Vec3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY),
    };
    /// The box shrunk by `margin[i]` on both faces of axis `i` (a margin above half the
    /// extent collapses that axis onto the box's centre).
    pub fn inset(&self, margin: Vec3) -> Bounds {
        let c = self.center();
        let half = self.size() * 0.5;
        let h = (half - margin).sup(&Vec3::zeros());
        Bounds { min: c - h, max: c + h }
    }
    pub fn contains(&self, p: Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
}

/// Performance and safety limits of one aircraft (all SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aircraft {
    pub airspeed_mps: f64,
    pub min_airspeed_mps: f64,
    pub max_airspeed_mps: f64,
    /// Maximum load factor `eta` (lift / weight); must exceed 1 for any turn to exist.
    pub max_load_factor: f64,
    /// `d_sensor` of the paper: how far a turn may pass from its waypoint.
    pub sensor_range_m: f64,
    /// Keep-out margin beyond every obstacle's surface.
    pub clearance_m: f64,
    /// Waypoint acceptance radius sent in NAV_WAYPOINT param 2.
    pub acceptance_radius_m: f64,
    /// The flight envelope the plan is made for.
    pub guidance: Guidance,
    /// Steepest climb the autopilot flies (ArduPlane `TECS_CLMB_MAX`), m/s.
    pub max_climb_mps: f64,
    /// Steepest descent the autopilot flies (ArduPlane `TECS_SINK_MAX`), m/s.
    pub max_sink_mps: f64,
    /// Bank limit of the autopilot (ArduPlane `ROLL_LIMIT_DEG`), degrees.
    pub max_bank_deg: f64,
    /// Period of the L1 guidance law (ArduPlane `NAVL1_PERIOD`), seconds: its look-ahead, and
    /// so the tightest curve it tracks, grows with it.
    pub l1_period_s: f64,
    /// Damping of the L1 law (ArduPlane `NAVL1_DAMPING`).
    pub l1_damping: f64,
    /// True airspeed per equivalent airspeed the plan's turns and gradients are sized for.
    /// ArduPlane holds its airspeed as EAS, so it flies faster (and turns wider) up high;
    /// [`crate::plan::flyable_plan`] sets it from the mission's origin and ceiling for
    /// autopilot guidance. 1 (sea level) otherwise.
    #[serde(default = "unit_tas_factor")]
    pub tas_factor: f64,
}

fn unit_tas_factor() -> f64 {
    1.0
}

/// ArduPlane 4.5's defaults of the envelope parameters (`TECS_CLMB_MAX`, `TECS_SINK_MAX`,
/// `ROLL_LIMIT_DEG`, `NAVL1_PERIOD`, `NAVL1_DAMPING`), used where neither the mission file
/// nor the autopilot gives a value.
pub const DEFAULT_MAX_CLIMB_MPS: f64 = 5.0;
pub const DEFAULT_MAX_SINK_MPS: f64 = 5.0;
pub const DEFAULT_MAX_BANK_DEG: f64 = 45.0;
pub const DEFAULT_L1_PERIOD_S: f64 = 17.0;
pub const DEFAULT_L1_DAMPING: f64 = 0.75;

impl Default for Aircraft {
    fn default() -> Self {
        Aircraft {
            airspeed_mps: 20.0,
            min_airspeed_mps: 20.0 * (1.0 - DEFAULT_SPEED_BAND),
            max_airspeed_mps: 20.0 * (1.0 + DEFAULT_SPEED_BAND),
            max_load_factor: 2.5,
            sensor_range_m: 40.0,
            clearance_m: 15.0,
            acceptance_radius_m: 2.0,
            guidance: Guidance::Autopilot,
            max_climb_mps: DEFAULT_MAX_CLIMB_MPS,
            max_sink_mps: DEFAULT_MAX_SINK_MPS,
            max_bank_deg: DEFAULT_MAX_BANK_DEG,
            l1_period_s: DEFAULT_L1_PERIOD_S,
            l1_damping: DEFAULT_L1_DAMPING,
            tas_factor: 1.0,
        }
    }
}

/// Where a UAV's airspeed range (`min_airspeed_mps..max_airspeed_mps`) came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AirspeedRangeSource {
    /// The mission file writes it (`min_airspeed_mps` or `max_airspeed_mps`, in `[aircraft]`
    /// or the UAV's own table). A written range always wins over the autopilot's (`fly`
    /// still keeps it within what the autopilot accepts).
    File,
    /// Read from the autopilot by `fly` (ArduPlane `AIRSPEED_MIN`..`AIRSPEED_MAX`, PX4
    /// `FW_AIRSPD_MIN`..`FW_AIRSPD_MAX`), the file writing none.
    Autopilot,
    /// Neither: [`DEFAULT_SPEED_BAND`] about the cruise speed.
    #[default]
    Default,
}

impl AirspeedRangeSource {
    /// `file`, `autopilot` or `default`, as the plan JSON writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            AirspeedRangeSource::File => "file",
            AirspeedRangeSource::Autopilot => "autopilot",
            AirspeedRangeSource::Default => "default",
        }
    }
}

/// One UAV of the mission, with its limits resolved (file defaults plus its overrides).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavSpec {
    pub id: String,
    pub sysid: SystemId,
    pub position: Vec3,
    /// Course over ground, degrees from north, clockwise, in [0, 360).
    pub heading_deg: f64,
    pub aircraft: Aircraft,
    /// Where `aircraft`'s airspeed range came from.
    #[serde(default)]
    pub airspeed_range: AirspeedRangeSource,
}

impl UavSpec {
    /// Unit ENU direction of the course (horizontal).
    pub fn course(&self) -> Vec3 {
        course_vector(self.heading_deg)
    }
}

/// ENU unit vector of a course given in degrees from north, clockwise.
pub fn course_vector(heading_deg: f64) -> Vec3 {
    let h = heading_deg.to_radians();
    Vec3::new(h.sin(), h.cos(), 0.0)
}

/// How arcs become waypoints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Discretise {
    /// Largest allowed distance between an arc and the chord that replaces it.
    pub chord_tolerance_m: f64,
    /// Minimum waypoint spacing as a multiple of the acceptance radius.
    pub min_spacing_factor: f64,
}

impl Default for Discretise {
    fn default() -> Self {
        Discretise { chord_tolerance_m: 2.0, min_spacing_factor: 3.0 }
    }
}

/// A validated mission file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub name: String,
    pub k: usize,
    pub origin: Origin,
    pub bounds: Bounds,
    pub target: Vec3,
    /// `[target]`'s arrival geometry and separation (absent from plans stored before it:
    /// the defaults).
    #[serde(default)]
    pub arrival: ArrivalSettings,
    pub obstacles: Vec<Obstacle>,
    pub uavs: Vec<UavSpec>,
    pub rendezvous: RendezvousMode,
    pub after_arrival: AfterArrival,
    pub altitude_frame: AltitudeFrame,
    pub discretise: Discretise,
    pub control: ControlSettings,
    pub planner: PlannerSettings,
}

impl Scenario {
    /// Largest clearance any UAV asks for: the shared waypoint graph honours it for all.
    pub fn max_clearance(&self) -> f64 {
        self.uavs.iter().map(|u| u.aircraft.clearance_m).fold(0.0, f64::max)
    }

    pub fn uav(&self, id: &str) -> Option<&UavSpec> {
        self.uavs.iter().find(|u| u.id == id)
    }

    /// Read and validate a mission file (`-`: standard input), at most
    /// [`crate::input::MAX_INPUT_BYTES`] of a regular file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let file = crate::input::display_name(path);
        let text = crate::input::read_input_text(path).map_err(|e| ScenarioError {
            file: file.clone(),
            problems: vec![Problem { line: 0, column: 0, field: String::new(), message: e.to_string() }],
        })?;
        Scenario::parse(&text, &file)
    }

    /// Parse and validate `text`; `file` names it in error messages.
    pub fn parse(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        too_many_obstacles(text, file)?;
        let raw: raw::RawScenario = parse_toml(text, file)?;
        let mut v = validate::Validator { problems: Vec::new() };
        let scenario = v.scenario(raw);
        if v.problems.is_empty() { Ok(scenario) } else { Err(located_error(text, file, v.problems)) }
    }
}

/// More `[[obstacle]]` tables than [`MAX_OBSTACLES`], found by a scan of the lines before
/// the file is parsed: an error at the first one over the cap. (Obstacles given another
/// way, as an inline array, are counted after parsing, in the validation.)
fn too_many_obstacles(text: &str, file: &str) -> Result<(), ScenarioError> {
    let is_header = |l: &str| {
        let l = l.trim_start();
        let Some(rest) = l.strip_prefix("[[") else { return false };
        let Some(end) = rest.find("]]") else { return false };
        rest[..end].trim() == "obstacle"
    };
    let Some((line, _)) = text.lines().enumerate().filter(|(_, l)| is_header(l)).nth(MAX_OBSTACLES) else {
        return Ok(());
    };
    Err(ScenarioError {
        file: file.to_string(),
        problems: vec![Problem {
            line: line + 1,
            column: 1,
            field: format!("obstacle[{MAX_OBSTACLES}]"),
            message: format!("a mission file holds at most {MAX_OBSTACLES} obstacles (the limit); this one has more"),
        }],
    })
}

/// Read the raw shape of any TOML file with serde, a syntax, type or unknown-key error
/// becoming one [`Problem`] at its line and column (the daemon's configuration file is
/// read this way too, so both files report errors alike).
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, file: &str) -> Result<T, ScenarioError> {
    toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((0, 0));
        ScenarioError {
            file: file.to_string(),
            problems: vec![Problem { line, column, field: String::new(), message: e.message().trim().to_string() }],
        }
    })
}

/// Every (key path, message) found by a validation of `text`, each placed at the line and
/// column of the deepest part of its path present in the file.
pub fn located_error(text: &str, file: &str, problems: Vec<(KeyPath, String)>) -> ScenarioError {
    let locator = Locator::new(text);
    let problems = problems
        .into_iter()
        .map(|(path, message)| {
            let (line, column) = locator.find(&path);
            Problem { line, column, field: path_string(&path), message }
        })
        .collect();
    ScenarioError { file: file.to_string(), problems }
}

/// One thing wrong with a mission file.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// 1-based; 0 when the problem has no place in the file (e.g. a missing table).
    pub line: usize,
    pub column: usize,
    /// Dotted path such as `obstacle[3].radius`; empty for syntax errors.
    pub field: String,
    pub message: String,
}

/// Every problem found in one mission file (or another TOML file read with [`parse_toml`]
/// and [`located_error`], such as the daemon's configuration).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ScenarioError {
    pub file: String,
    pub problems: Vec<Problem>,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.problems.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{}", self.file)?;
            if p.line > 0 {
                write!(f, ":{}:{}", p.line, p.column)?;
            }
            if p.field.is_empty() {
                write!(f, ": {}", p.message)?;
            } else {
                write!(f, ": `{}`: {}", p.field, p.message)?;
            }
        }
        Ok(())
    }
}
