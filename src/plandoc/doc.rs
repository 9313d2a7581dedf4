//! The JSON plan: what `rendezvous plan` writes and `export`, `upload` and the daemon read.
//!
//! One schema, versioned by `schema`; fields are added by later stages, never renamed.
//! Readers ignore unknown fields so that an older reader can still upload a newer plan.

use crate::geometry::{Obstacle, Segment, Vec3};
use crate::mission::MissionItem;
use crate::plan::flyable::transitions::TransitionKind;
use crate::scenario::{Bounds, Origin, RendezvousMode};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const SCHEMA_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanDoc {
    pub schema: u32,
    pub mission: String,
    pub origin: Origin,
    pub bounds: Bounds,
    pub target: Vec3,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    pub uavs: Vec<UavPlan>,
    /// Length of the reference UAV's final path (the paper's `L_ref`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_length_m: Option<f64>,
    /// The plan's one common arrival time after the start, seconds: when every mission
    /// arrives on the flight model (the paper's model: along the waypoint polylines).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arrival_time_s: Option<f64>,
    /// The earliest any common arrival can be: over the UAVs, the largest of each one's
    /// shortest flyable candidate at its maximum airspeed, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_bound_s: Option<f64>,
    /// `arrival_time_s / lower_bound_s` (1 is time-optimal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arrival_over_lower_bound: Option<f64>,
    /// `equal_length` or `common_time`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rendezvous_mode: Option<RendezvousMode>,
    /// Arrival time the other mode would give (null when infeasible).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_mode_arrival_time_s: Option<f64>,
    /// Set when the reference had to be raised: why, and to what.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_raised: Option<String>,
    /// Wall time of each planning stage, milliseconds.
    #[serde(default)]
    pub timings_ms: BTreeMap<String, f64>,
    /// Size of the waypoint graph: Voronoi sites (and how many are surface sites), nodes,
    /// edges, Qhull's input points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph: Option<crate::plan::graph::GraphStats>,
    /// What the plan does that a user should know: e.g. a `paper` path steeper than the
    /// aircraft's climb or sink rate.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The closest two aircraft come at the same moment on the planned missions
    /// ([`crate::mission::separation`]); absent with fewer than two UAVs or no missions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separation: Option<SeparationDoc>,
    /// Where the aircraft arrive (issue 20): the geometry, the separation kept, and each
    /// UAV's arrival point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arrival: Option<ArrivalDoc>,
}

/// The plan's arrival geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArrivalDoc {
    /// `ring`, `stack` or `point`.
    pub geometry: crate::scenario::ArrivalGeometry,
    /// The course through a ring's points (`tangent`: counter-clockwise along the ring;
    /// `inbound`: towards the target); absent for a stack or a point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub course: Option<crate::scenario::ArrivalCourse>,
    /// The ring's radius round the target, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ring_radius_m: Option<f64>,
    /// The altitudes of the ring's tiers (ENU metres), where it is split into circles
    /// `vertical_separation_m` apart in height because one at the target's altitude has
    /// no room for every UAV; absent for one circle.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ring_levels_m: Vec<f64>,
    pub separation_m: f64,
    pub vertical_separation_m: f64,
    /// Each UAV's arrival point (ENU metres), in the order of `uavs`.
    pub points: Vec<Vec3>,
    /// Each UAV's arrival course, degrees from north, where one is flown (a ring's).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub courses_deg: Vec<f64>,
}

/// The plan's smallest separation: between which two UAVs, how far (3-D), when (seconds
/// after the start) and how far apart in height.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeparationDoc {
    pub min_m: f64,
    pub uavs: [String; 2],
    pub time_s: f64,
    pub vertical_m: f64,
    /// Whether every pair keeps `separation_m`, or `vertical_separation_m` in height, at
    /// every moment (a `point` plan never does).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub separated: Option<bool>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavPlan {
    pub id: String,
    pub sysid: u8,
    pub candidates: Vec<CandidateDoc>,
    /// How many distinct candidates the UAV had: its candidates, no two of which fly the same
    /// path (within `plan::search::flown::FLOWN_SAME_TOLERANCE_M`) or overlap as flown by
    /// more than `[planner] max_overlap`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distinct_candidates: Option<usize>,
    /// Graph paths the search found that flew the same path as a kept candidate, dropped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicates_dropped: Option<usize>,
    /// Rank of the candidate flown (1-based).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chosen_rank: Option<usize>,
    /// Smoothed length of the chosen candidate before lengthening.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_length_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_length_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub airspeed_mps: Option<f64>,
    /// The flown path.
    #[serde(default)]
    pub segments: Vec<Segment>,
    #[serde(default)]
    pub transitions: Vec<TransitionDoc>,
    /// Lateral detours added to match the length (rarely needed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bumps: Vec<BumpDoc>,
    /// Climbing or descending circles (and level loiter circles) at the start or at the
    /// target, where the route is too short for its height change or its turns cannot
    /// absorb the time it must lose.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub helices: Vec<HelixDoc>,
    /// The MAVLink mission exactly as it is sent (item 0 home, x/y in 1e-7 degrees), each
    /// item with its planned time after the common start.
    #[serde(default)]
    pub mission_items: Vec<MissionItem>,
    /// Airspeed commanded by the mission (the planned one trimmed so the waypoint
    /// polyline takes exactly the common arrival time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission_airspeed_mps: Option<f64>,
    /// Length of the waypoint polyline the autopilot flies.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission_length_m: Option<f64>,
    /// Every aircraft limit the plan used, and where it came from (mission file or
    /// autopilot parameter).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub limits: Vec<LimitDoc>,
    /// The flight envelope the path was planned in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub envelope: Option<EnvelopeDoc>,
    /// The airspeed range the plan used, and where it came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub airspeed_range: Option<AirspeedRangeDoc>,
}

/// A UAV's airspeed range as the plan used it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AirspeedRangeDoc {
    pub min_mps: f64,
    pub max_mps: f64,
    /// `file` (the mission file writes it), `autopilot` (`fly` read AIRSPEED_MIN/MAX, the file
    /// writing none) or `default` (neither: cruise +-20%).
    pub source: crate::scenario::AirspeedRangeSource,
}

/// The flight envelope of one UAV's plan (`plan::flyable::envelope`): what its turns and lines keep to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeDoc {
    /// `autopilot` (level turns, climb-limited lines) or `paper` (inclined planes).
    pub guidance: crate::scenario::Guidance,
    /// Radius of every level turn (autopilot), metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_radius_m: Option<f64>,
    /// Steepest climb and descent of a line, rise over run (autopilot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub climb_gradient: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sink_gradient: Option<f64>,
    /// True airspeed per equivalent airspeed the envelope was sized for.
    pub tas_factor: f64,
}

/// One aircraft limit as the plan used it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LimitDoc {
    /// The mission-file key it stands for (`max_bank_deg`, `min_airspeed_mps`, ...).
    pub name: String,
    pub value: f64,
    /// `mission file`, or `autopilot NAME` when the autopilot's parameter was stricter.
    pub source: String,
    /// The mission file's value (or its default).
    pub mission: f64,
    /// What the autopilot reported, if it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub autopilot: Option<f64>,
}

/// One turn of a smoothed path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitionDoc {
    /// `simple`, `gamma1`, `gamma2` or `loop`.
    #[serde(rename = "type")]
    pub kind: TransitionKind,
    /// Index of the corner's waypoint in `waypoints` (0: the turn from the UAV's course).
    pub waypoint: usize,
    /// `dg / ds` in [0, 1]: 1 simple, 0 through the waypoint.
    pub gamma: f64,
    pub extra_loops: u32,
    pub radius_m: f64,
    pub plane_inclination_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HelixDoc {
    /// `start` (flown from the UAV's position) or `target` (ending at the target).
    pub at: String,
    /// Centre of its circle, at the height it starts at.
    pub center: Vec3,
    pub radius_m: f64,
    /// Full turns.
    pub turns: f64,
    /// `left` (counter-clockwise seen from above) or `right`.
    pub direction: String,
    /// Height gained (negative: lost) over the turns, metres.
    pub rise_m: f64,
    /// Rise over the turns' ground run.
    pub gradient: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BumpDoc {
    /// Index of the waypoint segment it sits on.
    pub segment: usize,
    pub alpha_rad: f64,
    pub extra_loops: u32,
    pub radius_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateDoc {
    pub rank: usize,
    /// The waypoints smoothing flies: the shortcut path (`shortcut_waypoints`).
    pub waypoints: Vec<Vec3>,
    /// Indices of the waypoint-graph nodes of the graph path (the paper's node sequences).
    pub nodes: Vec<usize>,
    /// Length of the graph path through `nodes`.
    pub polyline_length_m: f64,
    /// The graph path with every waypoint dropped whose neighbours see each other (line of
    /// sight with clearance, within the climb limits).
    #[serde(default)]
    pub shortcut_waypoints: Vec<Vec3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shortcut_length_m: Option<f64>,
    /// Largest overlap as flown with a better-ranked candidate of the same UAV: the larger
    /// share of either shortcut polyline's length within
    /// `plan::search::flown::FLOWN_SAME_TOLERANCE_M` of the other (at most the mission's
    /// `[planner] max_overlap`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overlap: Option<f64>,
    /// Length after smoothing at the nominal airspeed (absent when rejected).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothed_length_m: Option<f64>,
    /// Why smoothing rejected this candidate (e.g. lost clearance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejected: Option<String>,
    #[serde(default)]
    pub transitions: Vec<TransitionDoc>,
    #[serde(default)]
    pub segments: Vec<Segment>,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    #[error("{path}: {source}")]
    Read { path: String, source: crate::input::ReadError },
    #[error("{path}:{line}:{column}: not a rendezvous plan: {message}")]
    Parse { path: String, line: usize, column: usize, message: String },
    #[error("{path}: plan schema {found} is newer than this program understands ({SCHEMA_VERSION})")]
    Schema { path: String, found: u32 },
}

impl PlanDoc {
    /// Read a plan (`-`: standard input), at most [`crate::input::MAX_INPUT_BYTES`] of a
    /// regular file.
    pub fn load(path: &Path) -> Result<PlanDoc, PlanFileError> {
        let p = crate::input::display_name(path);
        let bytes = crate::input::read_input(path).map_err(|source| PlanFileError::Read { path: p.clone(), source })?;
        let json = bytes.strip_prefix(crate::input::BOM).unwrap_or(&bytes);
        let doc: PlanDoc = serde_json::from_slice(json).map_err(|e| PlanFileError::Parse {
            path: p.clone(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        if doc.schema > SCHEMA_VERSION {
            return Err(PlanFileError::Schema { path: p, found: doc.schema });
        }
        Ok(doc)
    }

    pub fn uav(&self, id: &str) -> Option<&UavPlan> {
        self.uavs.iter().find(|u| u.id == id)
    }
}
