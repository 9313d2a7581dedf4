//! No dead ends (issue 13): a candidate whose smoothing fails at a corner is first repaired
//! at that corner ([`fix_corners`], other transitions that keep clearance); if no transition
//! works there, the corner (the pair of graph edges through its node) is forbidden and the
//! search runs again ([`flyable_candidates`]), so a UAV's k candidates are k flyable paths.
//! Only when the graph has no flyable path left is it an error, naming the UAV and the
//! obstacles that blocked its corners.
//!
//! [`fix_corners`]: crate::plan::flyable::smooth::fix_corners

use super::kbest::{Corner3, DistanceToGo, GraphPath, NO_NODE, Rules, distinct_paths};
use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::envelope::ProfileError;
use crate::plan::flyable::fit::smooth_path;
use crate::plan::flyable::smooth::{SmoothError, failing_turn, smooth_geometry};
use crate::plan::flyable::validate::validate_path;
use crate::plan::graph::WaypointGraph;
use crate::scenario::{Aircraft, Bounds};
use rustc_hash::FxHashSet;
use std::collections::HashSet;

/// Searches after forbidding corners, per UAV, before the candidates found so far are taken.
pub const MAX_REPAIR_ROUNDS: usize = 6;

/// Why a candidate is not flyable, for the search-level repair.
struct Blocked {
    corner: Option<Corner3>,
    obstacle: Option<usize>,
    /// The altitude profile failed: the climb does not fit this route's run.
    climb: Option<Box<ProfileError>>,
}

/// Whether the shortcut waypoints of `graph_path` (`short`) are flyable for `a` at each of
/// `speeds`: smoothing ([`smooth_path`], with [`fix_corners`]) and [`validate_path`].
///
/// [`fix_corners`]: crate::plan::flyable::smooth::fix_corners
#[allow(clippy::too_many_arguments)]
fn check(
    graph: &WaypointGraph,
    graph_path: &GraphPath,
    short: &GraphPath,
    course: Option<Vec3>,
    a: &Aircraft,
    speeds: &[f64],
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Result<(), Blocked> {
    let w: Vec<Vec3> = short.nodes.iter().map(|&n| graph.nodes[n as usize]).collect();
    let (start, target) = (w[0], *w.last().expect("a path has two nodes"));
    for &v in speeds {
        let at = Aircraft { airspeed_mps: v, ..*a };
        let smoothed = smooth_path(&w, course, &at, obstacles, bounds);
        let ok = smoothed.as_ref().is_ok_and(|p| validate_path(p, start, target, &at, obstacles, bounds).is_empty());
        if ok {
            continue;
        }
        if let Err(SmoothError::Profile(e)) = smoothed {
            return Err(Blocked { corner: None, obstacle: None, climb: Some(Box::new(e)) });
        }
        // Which corner: the first failing turn of the plain smoothing.
        let found = smooth_geometry(&w, course, &at)
            .ok()
            .and_then(|p| failing_turn(&p, obstacles, a.clearance_m, bounds).map(|(k, o)| (p.turns[k].waypoint, o)));
        let Some((wi, obstacle)) = found else { return Err(Blocked { corner: None, obstacle: None, climb: None }) };
        let node = short.nodes[wi.min(short.nodes.len() - 1)];
        let corner = graph_path.nodes.iter().position(|&n| n == node).and_then(|pos| {
            let next = *graph_path.nodes.get(pos + 1)?;
            let prev = if pos == 0 { NO_NODE } else { graph_path.nodes[pos - 1] };
            Some([prev, node, next])
        });
        return Err(Blocked { corner, obstacle, climb: None });
    }
    Ok(())
}

/// The flyable candidates of one UAV, with their shortcuts and overlaps.
pub struct Flyable {
    pub candidates: Vec<GraphPath>,
    pub shortcuts: Vec<GraphPath>,
    pub overlaps: Vec<f64>,
    /// Obstacles that blocked a corner of some rejected candidate.
    pub blocking: Vec<usize>,
    /// Why the best-ranked candidate rejected for its altitude had none (the climb does
    /// not fit its run), if any was.
    pub climb: Option<ProfileError>,
}

/// Up to `k` distinct candidates of the UAV at graph node `source` whose shortcut paths are
/// flyable at every airspeed of `speeds`; corners that fail are forbidden and the search is
/// run again (at most [`MAX_REPAIR_ROUNDS`] times).
#[allow(clippy::too_many_arguments)]
pub fn flyable_candidates(
    graph: &WaypointGraph,
    dtg: &DistanceToGo,
    source: u32,
    k: usize,
    max_overlap: f64,
    allowed: &dyn Fn(u32, u32) -> bool,
    shortcut: &dyn Fn(&GraphPath) -> GraphPath,
    course: Option<Vec3>,
    a: &Aircraft,
    speeds: &[f64],
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Flyable {
    let mut forbidden: FxHashSet<Corner3> = Default::default();
    let mut blocking: Vec<usize> = Vec::new();
    let mut rejected: HashSet<Vec<u32>> = HashSet::new();
    let mut climb: Option<ProfileError> = None;
    let mut best = Flyable {
        candidates: Vec::new(),
        shortcuts: Vec::new(),
        overlaps: Vec::new(),
        blocking: Vec::new(),
        climb: None,
    };
    for _ in 0..=MAX_REPAIR_ROUNDS {
        let rules = Rules { allowed, forbidden: &forbidden, penalty: None };
        let found = distinct_paths(graph, dtg, source, graph.target_node, k, max_overlap, &rules);
        if found.is_empty() {
            break;
        }
        let mut out = Flyable {
            candidates: Vec::new(),
            shortcuts: Vec::new(),
            overlaps: Vec::new(),
            blocking: Vec::new(),
            climb: None,
        };
        let mut new_forbidden = Vec::new();
        for d in &found {
            let short = shortcut(&d.path);
            if rejected.contains(&d.path.nodes) {
                continue;
            }
            match check(graph, &d.path, &short, course, a, speeds, obstacles, bounds) {
                Ok(()) => {
                    out.candidates.push(d.path.clone());
                    out.shortcuts.push(short);
                    out.overlaps.push(d.overlap);
                }
                Err(b) => {
                    rejected.insert(d.path.nodes.clone());
                    blocking.extend(b.obstacle);
                    if climb.is_none() {
                        climb = b.climb.map(|e| *e);
                    }
                    if let Some(c) = b.corner {
                        new_forbidden.push(c);
                    }
                }
            }
        }
        let done = out.candidates.len() >= k || new_forbidden.iter().all(|c| forbidden.contains(c));
        if out.candidates.len() >= best.candidates.len() {
            best = out;
        }
        if done {
            break;
        }
        forbidden.extend(new_forbidden);
    }
    blocking.sort_unstable();
    blocking.dedup();
    best.blocking = blocking;
    best.climb = climb;
    best
}
