//! Mission files: the TOML description of a rendezvous (field, aircraft, target, UAVs).
//!
//! Parsing is two-staged. Serde reads the raw shape (unknown keys rejected, types checked,
//! with the line of any syntax or type error); then [`validate`] checks the meaning and
//! reports *every* problem at once, each with its file, line and dotted field path, because
//! a user fixing a mission file wants the whole list rather than one error per run.
//!
//! Coordinates are local ENU metres (x east, y north, z up) from the geodetic `origin`.

use crate::geometry::{Obstacle, Vec3};
use crate::ids::SystemId;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Default number of candidate paths per UAV.
pub const DEFAULT_K: usize = 5;
/// Largest accepted `k`: Yen's algorithm is O(k * n * Dijkstra); beyond this it is a typo.
pub const MAX_K: usize = 100;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RendezvousMode {
    /// The paper's method: every path is lengthened to the reference length.
    #[default]
    EqualLength,
    /// Speeds within each aircraft's airspeed range absorb length differences first.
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
            min_interval_s: 15.0,
            stop_before_s: 15.0,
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
            min_airspeed_mps: 20.0,
            max_airspeed_mps: 20.0,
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

/// One UAV of the mission, with its limits resolved (file defaults plus its overrides).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavSpec {
    pub id: String,
    pub sysid: SystemId,
    pub position: Vec3,
    /// Course over ground, degrees from north, clockwise, in [0, 360).
    pub heading_deg: f64,
    pub aircraft: Aircraft,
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
        let raw: RawScenario = parse_toml(text, file)?;
        let mut v = Validator { problems: Vec::new() };
        let scenario = v.scenario(raw);
        if v.problems.is_empty() { Ok(scenario) } else { Err(located_error(text, file, v.problems)) }
    }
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

// ---------------------------------------------------------------------------------------
// Raw shape (what serde reads).

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    k: Option<i64>,
    origin: RawOrigin,
    bounds: RawBounds,
    #[serde(default)]
    aircraft: RawAircraft,
    target: RawTarget,
    #[serde(default, rename = "obstacle")]
    obstacles: Vec<RawObstacle>,
    #[serde(default, rename = "uav")]
    uavs: Vec<RawUav>,
    #[serde(default)]
    rendezvous: RendezvousMode,
    #[serde(default)]
    after_arrival: AfterArrival,
    #[serde(default)]
    altitude_frame: AltitudeFrame,
    #[serde(default)]
    discretise: RawDiscretise,
    #[serde(default)]
    control: RawControl,
    #[serde(default)]
    planner: RawPlanner,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawPlanner {
    max_overlap: Option<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawControl {
    enabled: Option<bool>,
    on_infeasible: Option<OnInfeasible>,
    deadband_mps: Option<f64>,
    min_interval_s: Option<f64>,
    stop_before_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOrigin {
    lat: f64,
    lon: f64,
    alt_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBounds {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Debug, Deserialize, Default, Clone)]
#[serde(deny_unknown_fields)]
struct RawAircraft {
    airspeed_mps: Option<f64>,
    min_airspeed_mps: Option<f64>,
    max_airspeed_mps: Option<f64>,
    max_load_factor: Option<f64>,
    sensor_range_m: Option<f64>,
    clearance_m: Option<f64>,
    acceptance_radius_m: Option<f64>,
    guidance: Option<Guidance>,
    max_climb_mps: Option<f64>,
    max_sink_mps: Option<f64>,
    max_bank_deg: Option<f64>,
    l1_period_s: Option<f64>,
    l1_damping: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    position: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    kind: Option<String>,
    center: Vec<f64>,
    radius: f64,
    height_m: Option<f64>,
    base_m: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUav {
    id: String,
    sysid: i64,
    position: [f64; 3],
    heading_deg: f64,
    airspeed_mps: Option<f64>,
    min_airspeed_mps: Option<f64>,
    max_airspeed_mps: Option<f64>,
    max_load_factor: Option<f64>,
    sensor_range_m: Option<f64>,
    clearance_m: Option<f64>,
    acceptance_radius_m: Option<f64>,
    guidance: Option<Guidance>,
    max_climb_mps: Option<f64>,
    max_sink_mps: Option<f64>,
    max_bank_deg: Option<f64>,
    l1_period_s: Option<f64>,
    l1_damping: Option<f64>,
}

impl RawUav {
    /// The `[aircraft]` keys this UAV overrides.
    fn limits(&self) -> RawAircraft {
        RawAircraft {
            airspeed_mps: self.airspeed_mps,
            min_airspeed_mps: self.min_airspeed_mps,
            max_airspeed_mps: self.max_airspeed_mps,
            max_load_factor: self.max_load_factor,
            sensor_range_m: self.sensor_range_m,
            clearance_m: self.clearance_m,
            acceptance_radius_m: self.acceptance_radius_m,
            guidance: self.guidance,
            max_climb_mps: self.max_climb_mps,
            max_sink_mps: self.max_sink_mps,
            max_bank_deg: self.max_bank_deg,
            l1_period_s: self.l1_period_s,
            l1_damping: self.l1_damping,
        }
    }
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawDiscretise {
    chord_tolerance_m: Option<f64>,
    min_spacing_factor: Option<f64>,
}

// ---------------------------------------------------------------------------------------
// Validation.

/// One step of a key path into a TOML document: `obstacle[3].radius` is
/// `[Key("obstacle"), Index(3), Key("radius")]`.
#[derive(Debug, Clone, PartialEq)]
pub enum Seg {
    Key(&'static str),
    Index(usize),
}

pub type KeyPath = Vec<Seg>;

fn path_string(p: &[Seg]) -> String {
    let mut s = String::new();
    for seg in p {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

macro_rules! path {
    ($($seg:expr),* $(,)?) => { vec![$(Seg::from($seg)),*] };
}

impl From<&'static str> for Seg {
    fn from(k: &'static str) -> Seg {
        Seg::Key(k)
    }
}
impl From<usize> for Seg {
    fn from(i: usize) -> Seg {
        Seg::Index(i)
    }
}

struct Validator {
    problems: Vec<(KeyPath, String)>,
}

impl Validator {
    fn err(&mut self, path: KeyPath, msg: impl Into<String>) {
        self.problems.push((path, msg.into()));
    }

    /// Check a number is finite; returns it (or 0.0 after recording the problem).
    fn finite(&mut self, path: KeyPath, x: f64) -> f64 {
        if x.is_finite() {
            x
        } else {
            self.err(path, format!("must be a finite number, got {x}"));
            0.0
        }
    }

    fn vec3(&mut self, path: KeyPath, a: [f64; 3]) -> Vec3 {
        let mut out = [0.0; 3];
        for i in 0..3 {
            let mut p = path.clone();
            p.push(Seg::Index(i));
            out[i] = self.finite(p, a[i]);
        }
        Vec3::from(out)
    }

    fn positive(&mut self, path: KeyPath, x: f64, what: &str) -> f64 {
        let x = self.finite(path.clone(), x);
        if x <= 0.0 {
            self.err(path, format!("{what} must be positive, got {x}"));
        }
        x
    }

    fn non_negative(&mut self, path: KeyPath, x: f64, what: &str) -> f64 {
        let x = self.finite(path.clone(), x);
        if x < 0.0 {
            self.err(path, format!("{what} must not be negative, got {x}"));
        }
        x
    }

    fn aircraft(&mut self, base: KeyPath, defaults: Aircraft, raw: &RawAircraft, given_speed_range: bool) -> Aircraft {
        let RawAircraft {
            airspeed_mps: airspeed,
            min_airspeed_mps: min_as,
            max_airspeed_mps: max_as,
            max_load_factor: eta,
            sensor_range_m: sensor,
            clearance_m: clearance,
            acceptance_radius_m: accept,
            guidance,
            max_climb_mps,
            max_sink_mps,
            max_bank_deg,
            l1_period_s,
            l1_damping,
        } = raw.clone();
        let at = |k: &'static str| {
            let mut p = base.clone();
            p.push(Seg::Key(k));
            p
        };
        let mut a = defaults;
        if let Some(x) = airspeed {
            a.airspeed_mps = self.positive(at("airspeed_mps"), x, "airspeed");
            if !given_speed_range {
                // A speed range not written anywhere follows the cruise speed.
                a.min_airspeed_mps = a.airspeed_mps;
                a.max_airspeed_mps = a.airspeed_mps;
            }
        }
        if let Some(x) = min_as {
            a.min_airspeed_mps = self.positive(at("min_airspeed_mps"), x, "minimum airspeed");
        }
        if let Some(x) = max_as {
            a.max_airspeed_mps = self.positive(at("max_airspeed_mps"), x, "maximum airspeed");
        }
        if let Some(x) = eta {
            let x = self.finite(at("max_load_factor"), x);
            if x <= 1.0 {
                self.err(
                    at("max_load_factor"),
                    format!("must be greater than 1 (lift must exceed weight to turn), got {x}"),
                );
            }
            a.max_load_factor = x;
        }
        if let Some(x) = sensor {
            a.sensor_range_m = self.non_negative(at("sensor_range_m"), x, "sensor range");
        }
        if let Some(x) = clearance {
            a.clearance_m = self.non_negative(at("clearance_m"), x, "clearance");
        }
        if let Some(x) = accept {
            a.acceptance_radius_m = self.positive(at("acceptance_radius_m"), x, "acceptance radius");
        }
        if let Some(g) = guidance {
            a.guidance = g;
        }
        if let Some(x) = max_climb_mps {
            a.max_climb_mps = self.positive(at("max_climb_mps"), x, "climb rate limit");
        }
        if let Some(x) = max_sink_mps {
            a.max_sink_mps = self.positive(at("max_sink_mps"), x, "sink rate limit");
        }
        if let Some(x) = max_bank_deg {
            let x = self.finite(at("max_bank_deg"), x);
            if !(x > 0.0 && x < 90.0) {
                self.err(at("max_bank_deg"), format!("bank limit must be within (0, 90) degrees, got {x}"));
            }
            a.max_bank_deg = x;
        }
        if let Some(x) = l1_period_s {
            a.l1_period_s = self.positive(at("l1_period_s"), x, "L1 period");
        }
        if let Some(x) = l1_damping {
            a.l1_damping = self.positive(at("l1_damping"), x, "L1 damping");
        }
        a
    }

    fn check_speed_range(&mut self, base: KeyPath, a: &Aircraft) {
        if a.min_airspeed_mps > a.max_airspeed_mps {
            let mut p = base.clone();
            p.push(Seg::Key("min_airspeed_mps"));
            self.err(
                p,
                format!(
                    "inconsistent aircraft limits: min_airspeed_mps {} exceeds max_airspeed_mps {}",
                    a.min_airspeed_mps, a.max_airspeed_mps
                ),
            );
        } else if a.airspeed_mps < a.min_airspeed_mps || a.airspeed_mps > a.max_airspeed_mps {
            let mut p = base.clone();
            p.push(Seg::Key("airspeed_mps"));
            self.err(
                p,
                format!(
                    "inconsistent aircraft limits: airspeed_mps {} is outside [min_airspeed_mps {}, max_airspeed_mps {}]",
                    a.airspeed_mps, a.min_airspeed_mps, a.max_airspeed_mps
                ),
            );
        }
    }

    fn scenario(&mut self, raw: RawScenario) -> Scenario {
        if raw.name.trim().is_empty() {
            self.err(path!["name"], "must not be empty");
        }
        let k = match raw.k {
            None => DEFAULT_K,
            Some(k) if k < 1 => {
                self.err(path!["k"], format!("must be at least 1, got {k}"));
                1
            }
            Some(k) if k as u64 > MAX_K as u64 => {
                self.err(path!["k"], format!("must be at most {MAX_K}, got {k}"));
                MAX_K
            }
            Some(k) => k as usize,
        };

        let lat = self.finite(path!["origin", "lat"], raw.origin.lat);
        if !(-90.0..=90.0).contains(&lat) {
            self.err(path!["origin", "lat"], format!("latitude must be within [-90, 90] degrees, got {lat}"));
        }
        let lon = self.finite(path!["origin", "lon"], raw.origin.lon);
        if !(-180.0..=180.0).contains(&lon) {
            self.err(path!["origin", "lon"], format!("longitude must be within [-180, 180] degrees, got {lon}"));
        }
        let alt_m = self.finite(path!["origin", "alt_m"], raw.origin.alt_m);
        let origin = Origin { lat, lon, alt_m };

        let min = self.vec3(path!["bounds", "min"], raw.bounds.min);
        let max = self.vec3(path!["bounds", "max"], raw.bounds.max);
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            if min[i] >= max[i] {
                self.err(
                    path!["bounds", "max", i],
                    format!("bounds.max {axis} ({}) must be greater than bounds.min {axis} ({})", max[i], min[i]),
                );
            }
        }
        let bounds = Bounds { min, max };

        let ra = &raw.aircraft;
        let given_range = ra.min_airspeed_mps.is_some() || ra.max_airspeed_mps.is_some();
        let defaults = self.aircraft(path!["aircraft"], Aircraft::default(), ra, given_range);
        self.check_speed_range(path!["aircraft"], &defaults);

        let chord_tolerance_m = match raw.discretise.chord_tolerance_m {
            Some(x) => self.positive(path!["discretise", "chord_tolerance_m"], x, "chord tolerance"),
            None => Discretise::default().chord_tolerance_m,
        };
        let min_spacing_factor = match raw.discretise.min_spacing_factor {
            Some(x) => self.non_negative(path!["discretise", "min_spacing_factor"], x, "minimum spacing factor"),
            None => Discretise::default().min_spacing_factor,
        };

        let d = ControlSettings::default();
        let rc = &raw.control;
        let control = ControlSettings {
            enabled: rc.enabled.unwrap_or(d.enabled),
            on_infeasible: rc.on_infeasible.unwrap_or(d.on_infeasible),
            deadband_mps: rc
                .deadband_mps
                .map_or(d.deadband_mps, |x| self.non_negative(path!["control", "deadband_mps"], x, "dead band")),
            min_interval_s: rc.min_interval_s.map_or(d.min_interval_s, |x| {
                self.non_negative(path!["control", "min_interval_s"], x, "command interval")
            }),
            stop_before_s: rc
                .stop_before_s
                .map_or(d.stop_before_s, |x| self.non_negative(path!["control", "stop_before_s"], x, "stop time")),
        };

        let max_overlap = match raw.planner.max_overlap {
            Some(x) => {
                let x = self.finite(path!["planner", "max_overlap"], x);
                if !(0.0..=1.0).contains(&x) {
                    self.err(
                        path!["planner", "max_overlap"],
                        format!("must be within [0, 1] (a share of length), got {x}"),
                    );
                }
                x
            }
            None => DEFAULT_MAX_OVERLAP,
        };
        let planner = PlannerSettings { max_overlap };

        let mut obstacles = Vec::with_capacity(raw.obstacles.len());
        for (i, o) in raw.obstacles.iter().enumerate() {
            if let Some(ob) = self.obstacle(i, o) {
                obstacles.push(ob);
            }
        }

        let target = self.vec3(path!["target", "position"], raw.target.position);
        let margin = defaults.clearance_m;
        self.placement(path!["target", "position"], "the target", target, &bounds, &obstacles, margin);

        if raw.uavs.is_empty() {
            self.err(path!["uav"], "at least one [[uav]] is required");
        }
        let mut uavs: Vec<UavSpec> = Vec::with_capacity(raw.uavs.len());
        for (i, u) in raw.uavs.iter().enumerate() {
            let base = path!["uav", i];
            if u.id.trim().is_empty() {
                self.err(path!["uav", i, "id"], "must not be empty");
            } else if let Some(j) = uavs.iter().position(|o| o.id == u.id) {
                self.err(path!["uav", i, "id"], format!("duplicate id \"{}\" (also uav[{j}])", u.id));
            }
            let sysid = if !(*SystemId::VEHICLES.start() as i64..=*SystemId::VEHICLES.end() as i64).contains(&u.sysid) {
                self.err(
                    path!["uav", i, "sysid"],
                    format!(
                        "must be a vehicle system id in 1..=254 (0 is broadcast, 255 a ground station's), got {}",
                        u.sysid
                    ),
                );
                SystemId(0)
            } else {
                let s = SystemId(u.sysid as u8);
                if let Some(j) = uavs.iter().position(|o| o.sysid == s) {
                    self.err(path!["uav", i, "sysid"], format!("duplicate sysid {} (also uav[{j}])", u.sysid));
                }
                s
            };
            let position = self.vec3(path!["uav", i, "position"], u.position);
            let heading = self.finite(path!["uav", i, "heading_deg"], u.heading_deg).rem_euclid(360.0);
            let own_range = u.min_airspeed_mps.is_some() || u.max_airspeed_mps.is_some() || given_range;
            let aircraft = self.aircraft(base.clone(), defaults, &u.limits(), own_range);
            self.check_speed_range(base.clone(), &aircraft);
            let what = format!("uav \"{}\"", u.id);
            self.placement(path!["uav", i, "position"], &what, position, &bounds, &obstacles, aircraft.clearance_m);
            if position.metric_distance(&target) < 1e-6 {
                self.err(path!["uav", i, "position"], format!("{what} starts at the target"));
            }
            uavs.push(UavSpec { id: u.id.clone(), sysid, position, heading_deg: heading, aircraft });
        }

        Scenario {
            name: raw.name,
            k,
            origin,
            bounds,
            target,
            obstacles,
            uavs,
            rendezvous: raw.rendezvous,
            after_arrival: raw.after_arrival,
            altitude_frame: raw.altitude_frame,
            discretise: Discretise { chord_tolerance_m, min_spacing_factor },
            control,
            planner,
        }
    }

    fn obstacle(&mut self, i: usize, o: &RawObstacle) -> Option<Obstacle> {
        let kind = o.kind.as_deref().unwrap_or("sphere");
        let radius = self.positive(path!["obstacle", i, "radius"], o.radius, "radius");
        let center: Vec<f64> =
            o.center.iter().enumerate().map(|(j, &c)| self.finite(path!["obstacle", i, "center", j], c)).collect();
        match kind {
            "sphere" => {
                if o.height_m.is_some() || o.base_m.is_some() {
                    self.err(path!["obstacle", i, "height_m"], "only a kind = \"cylinder\" obstacle has a height");
                }
                if center.len() != 3 {
                    self.err(
                        path!["obstacle", i, "center"],
                        format!("a sphere's center needs 3 coordinates [x, y, z], got {}", center.len()),
                    );
                    return None;
                }
                Some(Obstacle::Sphere { center: Vec3::new(center[0], center[1], center[2]), radius })
            }
            "cylinder" => {
                if center.len() != 2 {
                    self.err(
                        path!["obstacle", i, "center"],
                        format!("a cylinder's center needs 2 coordinates [x, y], got {}", center.len()),
                    );
                    return None;
                }
                let base = match o.base_m {
                    Some(b) => self.finite(path!["obstacle", i, "base_m"], b),
                    None => 0.0,
                };
                let Some(h) = o.height_m else {
                    self.err(path!["obstacle", i, "kind"], "a cylinder needs height_m (its top above the origin)");
                    return None;
                };
                let top = self.positive(path!["obstacle", i, "height_m"], h, "height");
                if top <= base {
                    self.err(
                        path!["obstacle", i, "height_m"],
                        format!("height_m ({top}) must be above base_m ({base})"),
                    );
                }
                Some(Obstacle::Cylinder { cx: center[0], cy: center[1], radius, base_z: base, top_z: top })
            }
            other => {
                self.err(
                    path!["obstacle", i, "kind"],
                    format!("unknown obstacle kind \"{other}\" (expected \"sphere\" or \"cylinder\")"),
                );
                None
            }
        }
    }

    fn placement(
        &mut self,
        path: KeyPath,
        what: &str,
        p: Vec3,
        bounds: &Bounds,
        obstacles: &[Obstacle],
        clearance: f64,
    ) {
        if !bounds.contains(p) {
            self.err(
                path.clone(),
                format!(
                    "{what} at [{}, {}, {}] is outside the bounds [{}, {}, {}]..[{}, {}, {}]",
                    p.x, p.y, p.z, bounds.min.x, bounds.min.y, bounds.min.z, bounds.max.x, bounds.max.y, bounds.max.z
                ),
            );
        }
        for (j, o) in obstacles.iter().enumerate() {
            let d = o.signed_distance(p);
            if d < 0.0 {
                self.err(path.clone(), format!("{what} is inside obstacle[{j}] ({:.2} m deep)", -d));
            } else if d < clearance {
                self.err(
                    path.clone(),
                    format!("{what} is {d:.2} m from obstacle[{j}], closer than the clearance of {clearance} m"),
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Locating a key path in the source text.

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
    (line, col)
}

struct Locator<'a> {
    text: &'a str,
    doc: Option<toml_edit::Document<String>>,
}

impl<'a> Locator<'a> {
    fn new(text: &'a str) -> Self {
        Locator { text, doc: toml_edit::Document::parse(text.to_string()).ok() }
    }

    /// Line and column of the deepest part of `path` present in the file.
    fn find(&self, path: &[Seg]) -> (usize, usize) {
        let Some(doc) = &self.doc else { return (0, 0) };
        let mut best: Option<std::ops::Range<usize>> = doc.as_table().span();
        let mut item: Option<&toml_edit::Item> = None;
        let mut table: Option<&toml_edit::Table> = Some(doc.as_table());
        let mut value: Option<&toml_edit::Value> = None;
        for seg in path {
            match seg {
                Seg::Key(k) => {
                    let (key_span, next) = if let Some(t) = table {
                        (t.key(k).and_then(|key| key.span()), t.get(k))
                    } else if let Some(toml_edit::Value::InlineTable(t)) = value {
                        (t.key(k).and_then(|key| key.span()), None)
                    } else {
                        (None, None)
                    };
                    if key_span.is_none() && next.is_none() {
                        break;
                    }
                    if let Some(s) = key_span {
                        best = Some(s);
                    }
                    item = next;
                    table = item.and_then(|i| i.as_table());
                    value = item.and_then(|i| i.as_value());
                }
                Seg::Index(i) => {
                    if let Some(toml_edit::Item::ArrayOfTables(a)) = item {
                        let Some(t) = a.get(*i) else { break };
                        if let Some(s) = t.span() {
                            best = Some(s);
                        }
                        table = Some(t);
                        value = None;
                        item = None;
                    } else if let Some(toml_edit::Value::Array(a)) = value {
                        let Some(v) = a.get(*i) else { break };
                        if let Some(s) = v.span() {
                            best = Some(s);
                        }
                        value = Some(v);
                        table = None;
                    } else {
                        break;
                    }
                }
            }
        }
        best.map(|s| line_col(self.text, s.start)).unwrap_or((0, 0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const EXAMPLE: &str = r#"
name = "t"
k = 3
[origin]
lat = 22.3149
lon = 87.3105
alt_m = 50.0
[bounds]
min = [-500.0, -500.0, 60.0]
max = [5500.0, 5500.0, 600.0]
[aircraft]
airspeed_mps = 20.0
max_load_factor = 2.5
sensor_range_m = 40.0
clearance_m = 15.0
[target]
position = [5000.0, 5000.0, 300.0]
[[obstacle]]
center = [1200.0, 900.0, 250.0]
radius = 20.0
[[obstacle]]
kind = "cylinder"
center = [2500.0, 2600.0]
radius = 60.0
height_m = 420.0
[[uav]]
id = "uav1"
sysid = 1
position = [0.0, 300.0, 200.0]
heading_deg = 45.0
[[uav]]
id = "uav2"
sysid = 2
position = [300.0, 0.0, 200.0]
heading_deg = 405.0
airspeed_mps = 25.0
"#;

    fn problems(text: &str) -> Vec<Problem> {
        Scenario::parse(text, "m.toml").unwrap_err().problems
    }

    #[test]
    fn example_parses_with_overrides() {
        let s = Scenario::parse(EXAMPLE, "m.toml").unwrap();
        assert_eq!(s.k, 3);
        assert_eq!(s.obstacles.len(), 2);
        assert!(matches!(s.obstacles[1], Obstacle::Cylinder { top_z, .. } if top_z == 420.0));
        assert_eq!(s.uavs[1].aircraft.airspeed_mps, 25.0);
        assert_eq!(s.uavs[1].aircraft.max_airspeed_mps, 25.0);
        assert_eq!(s.uavs[1].heading_deg, 45.0);
        assert_eq!(s.uavs[0].aircraft.airspeed_mps, 20.0);
        assert_eq!(s.rendezvous, RendezvousMode::EqualLength);
    }

    #[test]
    fn negative_radius_names_line_and_field() {
        let text = EXAMPLE.replace("radius = 20.0", "radius = -20.0");
        let p = problems(&text);
        assert_eq!(p.len(), 1, "{p:?}");
        assert_eq!(p[0].field, "obstacle[0].radius");
        assert_eq!(p[0].line, 20);
        assert!(p[0].message.contains("positive"));
    }

    #[test]
    fn unknown_key_is_rejected_with_line() {
        let text = EXAMPLE.replace("k = 3", "k = 3\nspeed = 4");
        let err = Scenario::parse(&text, "m.toml").unwrap_err();
        assert_eq!(err.problems[0].line, 4, "{err}");
        assert!(err.to_string().contains("speed"), "{err}");
    }

    #[test]
    fn planner_max_overlap_is_parsed_and_checked() {
        assert_eq!(Scenario::parse(EXAMPLE, "m.toml").unwrap().planner.max_overlap, DEFAULT_MAX_OVERLAP);
        let text = format!("{EXAMPLE}\n[planner]\nmax_overlap = 0.3\n");
        assert_eq!(Scenario::parse(&text, "m.toml").unwrap().planner.max_overlap, 0.3);
        let text = format!("{EXAMPLE}\n[planner]\nmax_overlap = 1.5\n");
        let err = Scenario::parse(&text, "m.toml").unwrap_err();
        assert_eq!(err.problems[0].field, "planner.max_overlap", "{err}");
        assert!(err.problems[0].line > 0, "{err}");
        let text = format!("{EXAMPLE}\n[planner]\nmax_overlap = 0.3\ndiversity = 2\n");
        let err = Scenario::parse(&text, "m.toml").unwrap_err();
        assert!(err.to_string().contains("diversity"), "{err}");
    }

    #[test]
    fn every_listed_problem_is_reported() {
        let text = EXAMPLE
            .replace("k = 3", "k = 0")
            .replace("max_load_factor = 2.5", "max_load_factor = 1.0")
            .replace("id = \"uav2\"", "id = \"uav1\"")
            .replace("sysid = 2", "sysid = 1")
            .replace("position = [5000.0, 5000.0, 300.0]", "position = [5000.0, 5000.0, nan]")
            .replace("position = [300.0, 0.0, 200.0]", "position = [1200.0, 900.0, 250.0]");
        let err = Scenario::parse(&text, "m.toml").unwrap_err();
        let fields: Vec<&str> = err.problems.iter().map(|p| p.field.as_str()).collect();
        for f in ["k", "aircraft.max_load_factor", "uav[1].id", "uav[1].sysid", "target.position[2]", "uav[1].position"]
        {
            assert!(fields.contains(&f), "{f} missing in {err}");
        }
        let text = err.to_string();
        assert!(text.contains("inside obstacle[0]"), "{text}");
        assert!(text.lines().all(|l| l.starts_with("m.toml:")), "{text}");
    }

    #[test]
    fn target_outside_bounds_and_infinite_values() {
        let text = EXAMPLE
            .replace("position = [5000.0, 5000.0, 300.0]", "position = [9000.0, 5000.0, 300.0]")
            .replace("heading_deg = 45.0", "heading_deg = inf");
        let p = problems(&text);
        assert!(p.iter().any(|p| p.field == "target.position" && p.message.contains("outside the bounds")));
        assert!(p.iter().any(|p| p.field == "uav[0].heading_deg" && p.message.contains("finite")));
    }

    #[test]
    fn inconsistent_speed_range() {
        let text = EXAMPLE
            .replace("airspeed_mps = 20.0", "airspeed_mps = 20.0\nmin_airspeed_mps = 30.0\nmax_airspeed_mps = 25.0");
        let p = problems(&text);
        assert!(p.iter().any(|p| p.message.contains("inconsistent aircraft limits")), "{p:?}");
    }

    #[test]
    fn envelope_defaults_overrides_and_bad_values() {
        let s = Scenario::parse(EXAMPLE, "m.toml").unwrap();
        let a = s.uavs[0].aircraft;
        assert_eq!(a.guidance, Guidance::Autopilot);
        assert_eq!((a.max_climb_mps, a.max_sink_mps, a.max_bank_deg), (5.0, 5.0, 45.0));
        assert_eq!((a.l1_period_s, a.l1_damping), (DEFAULT_L1_PERIOD_S, DEFAULT_L1_DAMPING));
        let text = EXAMPLE
            .replace("clearance_m = 15.0", "clearance_m = 15.0\nguidance = \"paper\"\nmax_climb_mps = 3.0")
            .replace("airspeed_mps = 25.0", "airspeed_mps = 25.0\nguidance = \"autopilot\"\nmax_bank_deg = 30.0");
        let s = Scenario::parse(&text, "m.toml").unwrap();
        assert_eq!((s.uavs[0].aircraft.guidance, s.uavs[0].aircraft.max_climb_mps), (Guidance::Paper, 3.0));
        let b = s.uavs[1].aircraft;
        assert_eq!((b.guidance, b.max_climb_mps, b.max_bank_deg), (Guidance::Autopilot, 3.0, 30.0));
        let text = EXAMPLE.replace(
            "clearance_m = 15.0",
            "clearance_m = 15.0\nmax_bank_deg = 90.0\nmax_sink_mps = -1.0\nl1_period_s = 0.0",
        );
        let fields: Vec<String> = problems(&text).into_iter().map(|p| p.field).collect();
        for f in ["aircraft.max_bank_deg", "aircraft.max_sink_mps", "aircraft.l1_period_s"] {
            assert!(fields.iter().any(|x| x == f), "{f} missing in {fields:?}");
        }
        let err = Scenario::parse(&EXAMPLE.replace("clearance_m = 15.0", "guidance = \"ardu\""), "m.toml").unwrap_err();
        assert!(err.to_string().starts_with("m.toml:15:") && err.to_string().contains("`ardu`"), "{err}");
    }

    #[test]
    fn garbage_never_panics() {
        for text in ["", "[[[", "name = 1", "k = 99999999999999999999", "\u{0}", &EXAMPLE[..200]] {
            assert!(Scenario::parse(text, "x.toml").is_err());
        }
    }
}
