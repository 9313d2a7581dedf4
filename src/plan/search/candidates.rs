//! No dead ends (issue 13): a candidate whose smoothing fails at a corner is first repaired
//! at that corner ([`fix_corners`], other transitions that keep clearance); if no transition
//! works there, the corner (the pair of graph edges through its node) is forbidden and the
//! search runs again ([`flyable_candidates`]), so a UAV's k candidates are k flyable paths.
//! Only when the graph has no flyable path left is it an error, naming the UAV and the
//! obstacles that blocked its corners.
//!
//! Distinct as flown (issue 23): the candidates are held apart on their shortcut polylines,
//! what is flown ([`super::flown`]), not on graph edges; a graph path that shortcuts to a
//! kept candidate's flown path is a duplicate and dropped.
//!
//! [`fix_corners`]: crate::plan::flyable::smooth::fix_corners

use super::flown::{flown_overlap, same_flown_path};
use super::kbest::{Corner3, DistanceToGo, GraphPath, NO_NODE, Rules, distinct_paths};
use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::envelope::ProfileError;
use crate::plan::flyable::fit::{Smoothing, smooth_path};
use crate::plan::flyable::smooth::{SmoothError, failing_turn, smooth_geometry};
use crate::plan::flyable::validate::validate_path;
use crate::plan::graph::WaypointGraph;
use crate::scenario::{Aircraft, Bounds};
use rustc_hash::FxHashSet;
use std::collections::{HashMap, HashSet};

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
/// `speeds`: smoothing ([`smooth_path`], with [`fix_corners`]) and [`validate_path`]; the
/// smoothed paths if they are.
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
) -> Result<Vec<Smoothing>, Blocked> {
    let w: Vec<Vec3> = short.nodes.iter().map(|&n| graph.nodes[n as usize]).collect();
    let (start, target) = (w[0], *w.last().expect("a path has two nodes"));
    let mut out = Vec::with_capacity(speeds.len());
    for &v in speeds {
        let at = Aircraft { airspeed_mps: v, ..*a };
        let smoothed = smooth_path(&w, course, &at, obstacles, bounds);
        let ok = smoothed.as_ref().is_ok_and(|p| validate_path(p, start, target, &at, obstacles, bounds).is_empty());
        if ok {
            out.extend(smoothed.ok().map(|path| Smoothing { waypoints: w.clone(), course, aircraft: at, path }));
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
    Ok(out)
}

/// The flyable candidates of one UAV, with their shortcuts and overlaps.
pub struct Flyable {
    pub candidates: Vec<GraphPath>,
    pub shortcuts: Vec<GraphPath>,
    /// Per candidate, its shortcut smoothed at each airspeed it was checked at.
    pub smoothed: Vec<Vec<Smoothing>>,
    /// Per candidate, its largest overlap as flown ([`flown_overlap`] of the shortcut
    /// polylines) with a better-ranked one; at most `max_overlap`.
    pub overlaps: Vec<f64>,
    /// Graph paths the search found (in the round kept) that fly the same path as a better
    /// one ([`same_flown_path`]), dropped.
    pub duplicates: usize,
    /// Obstacles that blocked a corner of some rejected candidate.
    pub blocking: Vec<usize>,
    /// Why the best-ranked candidate rejected for its altitude had none (the climb does
    /// not fit its run), if any was.
    pub climb: Option<ProfileError>,
}

impl Flyable {
    fn empty() -> Flyable {
        Flyable {
            candidates: Vec::new(),
            shortcuts: Vec::new(),
            smoothed: Vec::new(),
            overlaps: Vec::new(),
            duplicates: 0,
            blocking: Vec::new(),
            climb: None,
        }
    }
}

/// Graph paths searched per wanted candidate when flown duplicates and overlaps leave fewer
/// than `k` candidates of the first `k` paths (one search more, this many times `k`).
pub const MAX_POOL_PER_CANDIDATE: usize = 4;

/// Up to `k` candidates of the UAV at graph node `source` whose shortcut paths are flyable
/// at every airspeed of `speeds` and distinct as flown: none the same flown path as a
/// better one ([`same_flown_path`]), none overlapping a better one by more than
/// `max_overlap` as flown ([`flown_overlap`]). Corners that fail are forbidden and the
/// search is run again; when the flown paths are too alike the search asks the graph for
/// more paths ([`MAX_POOL_PER_CANDIDATE`] `* k`); at most [`MAX_REPAIR_ROUNDS`] more
/// searches in all.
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
    let mut flyable: HashMap<Vec<u32>, Vec<Smoothing>> = HashMap::new();
    let mut shortcuts: HashMap<Vec<u32>, GraphPath> = HashMap::new();
    let mut climb: Option<ProfileError> = None;
    let mut best = Flyable::empty();
    let mut want = k;
    let points = |p: &GraphPath| -> Vec<Vec3> { p.nodes.iter().map(|&n| graph.nodes[n as usize]).collect() };
    for _ in 0..=MAX_REPAIR_ROUNDS {
        let rules = Rules { allowed, forbidden: &forbidden, penalty: None };
        let found = distinct_paths(graph, dtg, source, graph.target_node, want, max_overlap, &rules);
        if found.is_empty() {
            break;
        }
        let mut out = Flyable::empty();
        let mut flown: Vec<Vec<Vec3>> = Vec::new();
        let mut alike = 0;
        let mut new_forbidden = Vec::new();
        for d in &found {
            if out.candidates.len() >= k {
                break;
            }
            if rejected.contains(&d.path.nodes) {
                continue;
            }
            let short = shortcuts.entry(d.path.nodes.clone()).or_insert_with(|| shortcut(&d.path)).clone();
            let w = points(&short);
            if flown.iter().any(|f| same_flown_path(f, &w)) {
                out.duplicates += 1;
                alike += 1;
                continue;
            }
            let overlap = flown.iter().map(|f| flown_overlap(f, &w)).fold(0.0, f64::max);
            if overlap > max_overlap {
                alike += 1;
                continue;
            }
            let checked = match flyable.get(&d.path.nodes) {
                Some(known) => Ok(known.clone()),
                None => check(graph, &d.path, &short, course, a, speeds, obstacles, bounds),
            };
            match checked {
                Ok(smoothed) => {
                    flyable.insert(d.path.nodes.clone(), smoothed.clone());
                    out.candidates.push(d.path.clone());
                    out.shortcuts.push(short);
                    out.smoothed.push(smoothed);
                    out.overlaps.push(overlap);
                    flown.push(w);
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
        let short_of_flown = out.candidates.len() < k && alike > 0 && found.len() >= want;
        let grow = short_of_flown && want < k * MAX_POOL_PER_CANDIDATE;
        let repaired = new_forbidden.iter().any(|c| !forbidden.contains(c));
        let done = out.candidates.len() >= k || !(repaired || grow);
        if out.candidates.len() >= best.candidates.len() {
            best = out;
        }
        if done {
            break;
        }
        if grow {
            want = k * MAX_POOL_PER_CANDIDATE;
        }
        forbidden.extend(new_forbidden);
    }
    blocking.sort_unstable();
    blocking.dedup();
    best.blocking = blocking;
    best.climb = climb;
    best
}
