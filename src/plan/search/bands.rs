//! A route search that knows the aircraft changes height slowly (autopilot guidance).
//!
//! The graph's nodes stand for their ground positions only; a search label carries the set
//! of altitudes the aircraft can be at there, having flown the route so far within its
//! climb and sink gradients through the free altitudes the obstacles leave along the
//! ground track ([`crate::plan::flyable::altitudes::free_set`]). An edge that no altitude of the set can fly is not
//! taken; the target is reached when its altitude is in the set. Labels whose altitudes are
//! a subset of a cheaper label's at the same node are dropped (dominance), so the search is
//! a multi-label A* on ground length; its heuristic is each node's shortest ground length
//! through the graph to the target ([`ground_to_go`], one Dijkstra for all UAVs), which on
//! the dense fields expands a tenth of the labels the straight-line distance did. A repair
//! searches again with a few nodes forbidden, on the edges already sampled ([`BandLegs`]).
//! A route does not turn back at a node ([`MAX_CORNER_TURN_RAD`]), and its shortcut drops
//! the waypoints where the smoother would fly a loop, where it can ([`ease_loops`]).
//!
//! The k-best search ([`super::kbest`]) ranks routes by their climb-costed weight; where none
//! of its candidates has an altitude profile (dense 3-D fields, where the Voronoi graph
//! threads between obstacles at every height), this search finds a route that has one.

use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::altitudes::{self, Set};
use crate::plan::flyable::envelope::SlopeLimits;
use crate::plan::flyable::profile::PROFILE_EXTRA_MARGIN_M;
use crate::plan::flyable::smooth::smooth_geometry;
use crate::plan::flyable::transitions::TransitionKind;
use crate::plan::graph::WaypointGraph;
use crate::plan::search::shortcut::{MAX_BLOCKED_LOOKAHEAD, SHORTCUT_EXTRA_CLEARANCES};
use crate::scenario::{Aircraft, Bounds};
use rustc_hash::{FxHashMap, FxHashSet};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Largest ground distance between two samples of an edge's free altitudes, metres.
pub const BAND_STEP_M: f64 = 10.0;
/// Share of the gradients the search may use: the smoothed path cuts the route's corners,
/// so its run is a little shorter than the route's (its turns climb too, [`crate::plan::flyable::profile`]).
pub const BAND_GRADIENT_SHARE: f64 = 0.9;
/// Labels kept per node with whatever altitudes they carry (the cheapest that no other
/// dominates); past them a label goes on only with the altitudes no label at the node has
/// reached yet, so every altitude reachable at a node is carried on by some label (the
/// search is complete on the graph's ground tracks; only its cost order is given up).
pub const MAX_LABELS_PER_NODE: usize = 6;
/// Altitude pieces narrower than this are not carried on past [`MAX_LABELS_PER_NODE`]
/// labels at a node, metres.
pub const BAND_SLIVER_M: f64 = 0.5;
/// Labels expanded before the search gives up.
pub const MAX_EXPANSIONS: usize = 400_000;
/// Farthest later waypoint tried by the shortcut of a band route.
const SHORTCUT_SPAN: usize = 40;

/// Free altitudes along a ground leg: per sample after the start, the ground distance from
/// the previous sample and the free set there (a run of samples with the whole box free is
/// one sample, [`BandField::leg`]).
pub type Leg = Vec<(f64, Set)>;

/// What a band search works in.
pub struct BandField<'a> {
    pub obstacles: &'a ObstacleIndex,
    pub bounds: &'a Bounds,
    pub clearance: f64,
    /// The gradients of the search ([`BAND_GRADIENT_SHARE`] of the aircraft's).
    pub slopes: SlopeLimits,
    /// The aircraft at the airspeed of its widest turns, and its course at the start: the
    /// turns [`ease_loops`] smooths the route's corners with.
    pub turns: Option<(Aircraft, Option<Vec3>)>,
}

impl BandField<'_> {
    fn floor_ceil(&self) -> (f64, f64) {
        let f = if self.bounds.min.z.is_finite() { self.bounds.min.z } else { -1e9 };
        let c = if self.bounds.max.z.is_finite() { self.bounds.max.z } else { 1e9 };
        (f, c)
    }

    /// The free altitudes along the ground leg `a -> b` with `margin`.
    fn leg(&self, a: Vec3, b: Vec3, margin: f64) -> Leg {
        let len = (b - a).xy().norm();
        if len < 1e-9 {
            return Vec::new();
        }
        let near = self.obstacles.ground_leg(a, b, margin);
        let steps = (len / BAND_STEP_M).ceil().max(1.0) as usize;
        let ds = len / steps as f64;
        let (floor, ceil) = self.floor_ceil();
        let mut leg: Leg = Vec::new();
        for k in 1..=steps {
            let t = k as f64 / steps as f64;
            let (x, y) = (a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t);
            let free = altitudes::free_set(self.obstacles, near.at(len * t), (x, y), margin, (floor, ceil));
            // Samples with nothing over them are one (growing by the sum and cutting to
            // the box once is what growing and cutting at each of them does).
            let open = |f: &Set| f.len() == 1 && f[0] == (floor, ceil);
            match leg.last_mut() {
                Some(last) if open(&free) && open(&last.1) => last.0 += ds,
                _ => leg.push((ds, free)),
            }
        }
        leg
    }

    /// The altitudes reachable at the end of `leg` from `set` at its start (empty: none).
    pub fn forward(&self, set: &Set, leg: &Leg) -> Set {
        let mut cur = set.clone();
        let mut grown = Vec::with_capacity(set.len() + 4);
        for (ds, free) in leg {
            altitudes::grown_into(&cur, self.slopes.sink * ds, self.slopes.climb * ds, &mut grown);
            altitudes::meet_into(&grown, free, &mut cur);
            if cur.is_empty() {
                break;
            }
        }
        cur
    }

    /// The altitudes at the start of `leg` from which `set` at its end is reachable (not cut
    /// to the box at the start: callers meet it with the altitudes reached there).
    pub fn backward(&self, set: &Set, leg: &Leg) -> Set {
        let mut cur = set.clone();
        let mut grown = Vec::with_capacity(set.len() + 4);
        for k in (0..leg.len()).rev() {
            let ds = leg[k].0;
            altitudes::grown_into(&cur, self.slopes.climb * ds, self.slopes.sink * ds, &mut grown);
            if k > 0 {
                altitudes::meet_into(&grown, &leg[k - 1].1, &mut cur);
            } else {
                std::mem::swap(&mut cur, &mut grown);
            }
            if cur.is_empty() {
                break;
            }
        }
        cur
    }

    /// Altitudes for the waypoints of a ground route whose legs are `legs`, from `z0` to
    /// `zt`, each toward the straight ramp between them; `None` if no profile exists.
    fn altitudes(&self, legs: &[Leg], ground: &[f64], z0: f64, zt: f64) -> Option<Vec<f64>> {
        let mut fwd: Vec<Set> = vec![vec![(z0, z0)]];
        for leg in legs {
            let next = self.forward(fwd.last().expect("one set per node"), leg);
            if next.is_empty() {
                return None;
            }
            fwd.push(next);
        }
        if !altitudes::contains(fwd.last().expect("at least the start"), zt) {
            return None;
        }
        let n = fwd.len();
        let mut back = fwd.clone();
        back[n - 1] = vec![(zt, zt)];
        for j in (0..n - 1).rev() {
            let b = altitudes::meet(&self.backward(&back[j + 1], &legs[j]), &fwd[j]);
            back[j] = if b.is_empty() { fwd[j].clone() } else { b };
        }
        let total = ground.last().copied().unwrap_or(0.0).max(f64::MIN_POSITIVE);
        let mut z = vec![z0];
        for j in 1..n {
            let reach = altitudes::meet(&self.forward(&vec![(z[j - 1], z[j - 1])], &legs[j - 1]), &back[j]);
            let want = z0 + (zt - z0) * ground[j] / total;
            z.push(if reach.is_empty() {
                altitudes::nearest(&back[j], want)
            } else {
                altitudes::nearest(&reach, want)
            });
        }
        z[n - 1] = zt;
        Some(z)
    }
}

/// An entry of a best-first search's open list: the smallest `f` first, then the lowest
/// `label` (the turn search's states too, [`super::turns`]).
#[derive(Clone, Copy, PartialEq)]
pub(super) struct Open {
    pub(super) f: f64,
    pub(super) label: u32,
}
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then_with(|| o.label.cmp(&self.label))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

struct Label {
    node: u32,
    cost: f64,
    set: Set,
    parent: u32,
    dropped: bool,
}

/// Whether every altitude of `a` is in `b` (to [`SUBSET_TOL_M`]). Both sorted (as every
/// [`Set`] is), so one walk: the intervals of `b` that can hold one of `a` end at or above
/// its top, and start at or below its bottom.
fn subset(a: &Set, b: &Set) -> bool {
    let mut j = 0;
    a.iter().all(|&(lo, hi)| {
        while j < b.len() && b[j].1 + SUBSET_TOL_M < hi {
            j += 1;
        }
        b[j..].iter().take_while(|&&(p, _)| p - SUBSET_TOL_M <= lo).any(|&(_, q)| hi <= q + SUBSET_TOL_M)
    })
}

/// Tolerance of [`subset`], metres.
const SUBSET_TOL_M: f64 = 1e-6;

/// The free altitudes of the ground legs one aircraft's band searches sampled, kept from one
/// search to the next (the repairs search the same graph with a few nodes forbidden, and
/// their shortcuts try the same straight legs): between two nodes, with the corridor's
/// margin (the graph's edges and the legs kept) and with the shortcut's wider one.
#[derive(Default)]
pub struct BandLegs {
    edges: FxHashMap<(u32, u32), Leg>,
    wide: FxHashMap<(u32, u32), Leg>,
}

/// A route with an altitude profile: the graph nodes it passes and its waypoints (the
/// nodes' ground positions at altitudes within the gradients).
#[derive(Debug, Clone)]
pub struct BandRoute {
    pub nodes: Vec<u32>,
    pub waypoints: Vec<Vec3>,
}

/// The shortest route on the ground from `source` (at its own altitude) to `target` (at
/// its own) through `graph` that an aircraft within `field.slopes` can fly at some altitude
/// clear of the obstacles, or `None`.
/// Nodes in `forbidden` are not passed (a repair after a route's smoothing failed near them).
/// `legs` holds the edges sampled so far for this aircraft (same clearance), and gains the
/// ones this search samples. `to_go` is [`ground_to_go`] of `target`, the search's
/// heuristic (exact on the ground, so the search walks down the graph's shortest ground
/// routes and spreads only where the altitudes close them).
pub fn band_route(
    graph: &WaypointGraph,
    field: &BandField,
    source: u32,
    target: u32,
    forbidden: &FxHashSet<u32>,
    legs: &mut BandLegs,
    to_go: &[f64],
) -> Option<BandRoute> {
    let nodes = &graph.nodes;
    let ground = |a: u32, b: u32| (nodes[a as usize] - nodes[b as usize]).xy().norm();
    let (z0, zt) = (nodes[source as usize].z, nodes[target as usize].z);
    let margin = field.clearance + PROFILE_EXTRA_MARGIN_M;
    let all = legs;
    let legs = &mut all.edges;
    let mut labels = vec![Label { node: source, cost: 0.0, set: vec![(z0, z0)], parent: u32::MAX, dropped: false }];
    // Per node, its labels, and every altitude some label has reached it at.
    let mut at: Vec<Vec<u32>> = vec![Vec::new(); nodes.len()];
    let mut covered: Vec<Set> = vec![Vec::new(); nodes.len()];
    at[source as usize].push(0);
    let mut open = BinaryHeap::new();
    if !to_go[source as usize].is_finite() {
        return None;
    }
    open.push(Open { f: to_go[source as usize], label: 0 });
    let mut expanded = 0usize;
    let found = loop {
        let Some(Open { label, .. }) = open.pop() else { break None };
        let l = &labels[label as usize];
        if l.dropped {
            continue;
        }
        if l.node == target {
            break Some(label);
        }
        expanded += 1;
        if expanded > MAX_EXPANSIONS {
            break None;
        }
        let (u, cost, set, parent) = (l.node, l.cost, l.set.clone(), l.parent);
        let parent_node = if parent == u32::MAX { u32::MAX } else { labels[parent as usize].node };
        for (v, _) in graph.neighbors(u) {
            if v == parent_node || forbidden.contains(&v) || !to_go[v as usize].is_finite() {
                continue;
            }
            if parent_node != u32::MAX && reverses(nodes[parent_node as usize], nodes[u as usize], nodes[v as usize]) {
                continue;
            }
            let leg = legs.entry((u, v)).or_insert_with(|| field.leg(nodes[u as usize], nodes[v as usize], margin));
            let mut next = field.forward(&set, leg);
            if v == target {
                next = if altitudes::contains(&next, zt) { vec![(zt, zt)] } else { Vec::new() };
            }
            if next.is_empty() {
                continue;
            }
            let c = cost + ground(u, v);
            let here = &mut at[v as usize];
            if here.iter().any(|&o| labels[o as usize].cost <= c && subset(&next, &labels[o as usize].set)) {
                continue;
            }
            for &o in here.iter() {
                if labels[o as usize].cost >= c && subset(&labels[o as usize].set, &next) {
                    labels[o as usize].dropped = true;
                }
            }
            here.retain(|&o| !labels[o as usize].dropped);
            let reached = &mut covered[v as usize];
            if here.len() >= MAX_LABELS_PER_NODE {
                next = altitudes::minus(&next, reached, BAND_SLIVER_M);
                if next.is_empty() {
                    continue;
                }
            }
            *reached = altitudes::union(reached, &next);
            let id = labels.len() as u32;
            here.push(id);
            labels.push(Label { node: v, cost: c, set: next, parent: label, dropped: false });
            open.push(Open { f: c + to_go[v as usize], label: id });
        }
    };
    let mut chain = Vec::new();
    let mut cur = found?;
    while cur != u32::MAX {
        chain.push(labels[cur as usize].node);
        cur = labels[cur as usize].parent;
    }
    chain.reverse();
    shortcut_route(graph, field, &chain, all)
}

/// Largest change of ground course at one node of a band route, rad: a sharper corner
/// turns the track back on itself, which the aircraft flies only as a loop of its turn
/// radius (the search would use such zigzags between nearby nodes to gain run for a climb).
pub const MAX_CORNER_TURN_RAD: f64 = 2.0 * std::f64::consts::FRAC_PI_3;

/// Whether the ground course `a -> b -> c` turns by more than [`MAX_CORNER_TURN_RAD`] at `b`.
fn reverses(a: Vec3, b: Vec3, c: Vec3) -> bool {
    let (q1, q2) = ((b - a).xy(), (c - b).xy());
    let n = q1.norm() * q2.norm();
    n > 0.0 && q1.dot(&q2) < n * MAX_CORNER_TURN_RAD.cos()
}

/// Per node of `graph`, the length on the ground of its shortest route to `target` (infinite
/// where there is none): Dijkstra over the edges' ground lengths. A lower bound of every
/// band route's cost from there, and a consistent one ([`band_route`]'s heuristic).
pub fn ground_to_go(graph: &WaypointGraph, target: u32) -> Vec<f64> {
    let nodes = &graph.nodes;
    let mut dist = vec![f64::INFINITY; nodes.len()];
    let mut heap = BinaryHeap::new();
    dist[target as usize] = 0.0;
    heap.push(Open { f: 0.0, label: target });
    while let Some(Open { f, label: u }) = heap.pop() {
        if f > dist[u as usize] {
            continue;
        }
        for (v, _) in graph.reverse_neighbors(u) {
            let d = f + (nodes[u as usize] - nodes[v as usize]).xy().norm();
            if d < dist[v as usize] {
                dist[v as usize] = d;
                heap.push(Open { f: d, label: v });
            }
        }
    }
    dist
}

/// The band route through `chain` with its corners cut where a straight ground leg keeps
/// an altitude profile (and `SHORTCUT_EXTRA_CLEARANCES` of clearance more, for the turns
/// that cut inside the corners left), with the waypoints' altitudes.
fn shortcut_route(graph: &WaypointGraph, field: &BandField, chain: &[u32], cache: &mut BandLegs) -> Option<BandRoute> {
    let BandLegs { edges, wide: wide_legs } = cache;
    let p: Vec<Vec3> = chain.iter().map(|&n| graph.nodes[n as usize]).collect();
    let n = p.len();
    let (z0, zt) = (p[0].z, p[n - 1].z);
    let edge_margin = field.clearance + PROFILE_EXTRA_MARGIN_M;
    let wide = field.clearance * (1.0 + SHORTCUT_EXTRA_CLEARANCES) + PROFILE_EXTRA_MARGIN_M;
    // The search sampled every edge of the chain with the same margin.
    let raw: Vec<Leg> = (0..n - 1)
        .map(|k| {
            edges.entry((chain[k], chain[k + 1])).or_insert_with(|| field.leg(p[k], p[k + 1], edge_margin)).clone()
        })
        .collect();
    // Forward and backward sets at every node of the raw route.
    let mut fwd: Vec<Set> = vec![vec![(z0, z0)]];
    for leg in &raw {
        fwd.push(field.forward(fwd.last().expect("one per node"), leg));
    }
    let mut back = fwd.clone();
    back[n - 1] = vec![(zt, zt)];
    for j in (0..n - 1).rev() {
        back[j] = altitudes::meet(&field.backward(&back[j + 1], &raw[j]), &fwd[j]);
    }
    if back.iter().any(|s| s.is_empty()) {
        return None;
    }
    // Greedy farthest: from kept node i with its altitudes, the farthest later node whose
    // straight ground leg reaches altitudes from which the raw route goes on.
    let mut kept = vec![0usize];
    let mut legs: Vec<Leg> = Vec::new();
    let mut set = vec![(z0, z0)];
    let mut i = 0;
    while i + 1 < n {
        let mut best = (i + 1, altitudes::meet(&field.forward(&set, &raw[i]), &back[i + 1]));
        let mut blocked = 0;
        for j in i + 2..n.min(i + SHORTCUT_SPAN) {
            let leg = wide_legs.entry((chain[i], chain[j])).or_insert_with(|| field.leg(p[i], p[j], wide));
            let reach = altitudes::meet(&field.forward(&set, leg), &back[j]);
            if reach.is_empty() {
                blocked += 1;
                if blocked >= MAX_BLOCKED_LOOKAHEAD {
                    break;
                }
                continue;
            }
            blocked = 0;
            best = (j, reach);
        }
        let (j, reach) = best;
        if reach.is_empty() {
            return None;
        }
        kept.push(j);
        legs.push(if j == i + 1 {
            raw[i].clone()
        } else {
            edges.entry((chain[i], chain[j])).or_insert_with(|| field.leg(p[i], p[j], edge_margin)).clone()
        });
        set = reach;
        i = j;
    }
    ease_loops(field, &p, &back, &mut kept, &mut legs);
    let mut ground = vec![0.0];
    for w in kept.windows(2) {
        ground.push(ground.last().expect("start") + (p[w[1]] - p[w[0]]).xy().norm());
    }
    let z = field.altitudes(&legs, &ground, z0, zt)?;
    Some(BandRoute {
        nodes: kept.iter().map(|&k| chain[k]).collect(),
        waypoints: kept.iter().zip(&z).map(|(&k, &z)| Vec3::new(p[k].x, p[k].y, z)).collect(),
    })
}

/// Drops kept waypoints where the smoother would fly a loop ([`TransitionKind::Loop`]: a
/// corner whose neighbouring legs are shorter than its turn needs, as a route through a
/// dense field's Voronoi nodes has many), so that the corner merges with its neighbour
/// into one turn: of the loop's waypoint, the next one and the one before, the first whose
/// removal leaves a ground leg from which every later kept waypoint is still reached
/// within the gradients and `back` (the raw route's sets). `legs` follows `kept`.
fn ease_loops(field: &BandField, p: &[Vec3], back: &[Set], kept: &mut Vec<usize>, legs: &mut Vec<Leg>) {
    let Some((aircraft, course)) = &field.turns else { return };
    let margin = field.clearance + PROFILE_EXTRA_MARGIN_M;
    let z0 = p[0].z;
    // Every kept waypoint from the `from`-th on still reached through `legs` from `set` there.
    let reached = |mut set: Set, from: usize, kept: &[usize], legs: &[Leg]| {
        legs[from..].iter().zip(&kept[from + 1..]).all(|(leg, &k)| {
            set = altitudes::meet(&field.forward(&set, leg), &back[k]);
            !set.is_empty()
        })
    };
    for _ in 0..kept.len() {
        // The altitudes reached at each kept waypoint as the route stands (the prefix a
        // removal leaves unchanged).
        let mut at_kept = vec![vec![(z0, z0)]];
        for (leg, &k) in legs.iter().zip(&kept[1..]) {
            let next = altitudes::meet(&field.forward(at_kept.last().expect("the start"), leg), &back[k]);
            at_kept.push(next);
        }
        let w: Vec<Vec3> = kept.iter().map(|&k| p[k]).collect();
        let Ok(path) = smooth_geometry(&w, *course, aircraft) else { return };
        // Kept index of each waypoint the smoother kept (it drops ones under a metre apart).
        let mut at = Vec::with_capacity(path.waypoints.len());
        let mut next = 0;
        for q in &path.waypoints {
            let Some(off) = w[next..].iter().position(|v| v.x == q.x && v.y == q.y) else { return };
            next += off;
            at.push(next);
        }
        let loops = path.turns.iter().filter(|t| t.kind() == TransitionKind::Loop).map(|t| at[t.waypoint]);
        let mut eased = false;
        'turns: for m in loops.collect::<Vec<_>>() {
            for c in [m, m + 1, m.saturating_sub(1)] {
                if c == 0 || c + 1 >= kept.len() {
                    continue;
                }
                let leg = field.leg(p[kept[c - 1]], p[kept[c + 1]], margin);
                let mut k2 = kept.clone();
                k2.remove(c);
                let mut l2 = legs.clone();
                l2.splice(c - 1..=c, [leg]);
                if reached(at_kept[c - 1].clone(), c - 1, &k2, &l2) {
                    (*kept, *legs) = (k2, l2);
                    eased = true;
                    break 'turns;
                }
            }
        }
        if !eased {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// A leg's runs of open samples are one sample: the altitudes reached forward and
    /// backward through it are those through every sample of [`BAND_STEP_M`] one by one.
    #[test]
    fn a_run_of_open_samples_is_one_sample() {
        use crate::geometry::Obstacle;
        let spheres = vec![
            Obstacle::Sphere { center: Vec3::new(300.0, 5.0, 120.0), radius: 40.0 },
            Obstacle::Sphere { center: Vec3::new(700.0, -8.0, 60.0), radius: 30.0 },
        ];
        let obstacles = ObstacleIndex::new(spheres);
        let bounds = Bounds { min: Vec3::new(-1e4, -1e4, 0.0), max: Vec3::new(1e4, 1e4, 400.0) };
        let slopes = SlopeLimits { climb: 0.08, sink: 0.1 };
        let field = BandField { obstacles: &obstacles, bounds: &bounds, clearance: 15.0, slopes, turns: None };
        let (a, b) = (Vec3::new(0.0, 0.0, 100.0), Vec3::new(1000.0, 0.0, 100.0));
        let margin = 15.0 + PROFILE_EXTRA_MARGIN_M;
        let merged = field.leg(a, b, margin);
        let steps = (1000.0 / BAND_STEP_M).ceil() as usize;
        let near = obstacles.ground_leg(a, b, margin);
        let each: Leg = (1..=steps)
            .map(|k| {
                let t = k as f64 / steps as f64;
                let free =
                    altitudes::free_set(&obstacles, near.at(1000.0 * t), (1000.0 * t, 0.0), margin, (0.0, 400.0));
                (1000.0 / steps as f64, free)
            })
            .collect();
        assert!(merged.len() < each.len() / 2, "{} samples of {}", merged.len(), each.len());
        assert!((merged.iter().map(|l| l.0).sum::<f64>() - 1000.0).abs() < 1e-9);
        let close = |p: &Set, q: &Set| {
            p.len() == q.len() && p.iter().zip(q).all(|(x, y)| (x.0 - y.0).abs() < 1e-9 && (x.1 - y.1).abs() < 1e-9)
        };
        for z in [20.0, 100.0, 150.0, 200.0, 390.0] {
            let set = vec![(z, z)];
            let (f1, f2) = (field.forward(&set, &merged), field.forward(&set, &each));
            assert!(close(&f1, &f2), "forward from {z}: {f1:?} against {f2:?}");
            // Backward, the leg's start is not cut to the box (every caller meets it with
            // the altitudes reached there, inside it).
            let in_box = |s: &Set| altitudes::meet(s, &vec![(0.0, 400.0)]);
            let (b1, b2) = (in_box(&field.backward(&set, &merged)), in_box(&field.backward(&set, &each)));
            assert!(close(&b1, &b2), "backward from {z}: {b1:?} against {b2:?}");
        }
    }

    /// The heuristic is the graph's distance on the ground: on a flat graph, Dijkstra's on
    /// the edges' own lengths; and with heights, never more than any route's ground length.
    #[test]
    fn ground_to_go_is_the_ground_distance_through_the_graph() {
        let mut rng = StdRng::seed_from_u64(3);
        for round in 0..20 {
            let n = 40;
            let tall = round % 2 == 1;
            let nodes: Vec<Vec3> = (0..n)
                .map(|_| {
                    let z = if tall { rng.r#gen::<f64>() * 50.0 } else { 0.0 };
                    Vec3::new(rng.r#gen::<f64>() * 100.0, rng.r#gen::<f64>() * 100.0, z)
                })
                .collect();
            let edges: Vec<(u32, u32)> = (0..n as u32)
                .flat_map(|a| (a + 1..n as u32).map(move |b| (a, b)))
                .filter(|_| rng.r#gen::<f64>() < 0.1)
                .collect();
            let g = WaypointGraph::from_edges(nodes, &edges, vec![0], (n - 1) as u32);
            let h = ground_to_go(&g, g.target_node);
            assert_eq!(h[g.target_node as usize], 0.0);
            // Every edge: consistent (h(u) <= ground(u, v) + h(v)) and tight somewhere.
            for u in 0..n as u32 {
                let ground = |v: u32| (g.nodes[u as usize] - g.nodes[v as usize]).xy().norm();
                for (v, _) in g.neighbors(u) {
                    assert!(h[u as usize] <= ground(v) + h[v as usize] + 1e-9);
                }
                if u != g.target_node && h[u as usize].is_finite() {
                    let tight = g.neighbors(u).any(|(v, _)| (h[u as usize] - ground(v) - h[v as usize]).abs() < 1e-9);
                    assert!(tight, "node {u} has a next step on its shortest ground route");
                }
            }
            if !tall {
                let exact = crate::plan::search::kbest::distance_to_go(&g, g.target_node);
                for (a, b) in h.iter().zip(&exact.dist) {
                    assert!((a - b).abs() < 1e-9 || (a.is_infinite() && b.is_infinite()));
                }
            }
        }
    }

    /// A level route along two sides of a square whose nodes step sideways every 20 m (as
    /// a dense field's Voronoi nodes do): the smoother flies a loop at such corners. Eased,
    /// no loop is left and the ends stay; with a tower inside the square's corner, which
    /// the eased legs would cut, fewer loops are left and no kept leg passes the tower.
    #[test]
    fn ease_loops_merges_corners_whose_legs_are_too_short_for_the_turn() {
        let aircraft = Aircraft::default();
        let side = |k: usize| 6.0 * (k % 2) as f64;
        let mut p: Vec<Vec3> = (0..=15).map(|k| Vec3::new(20.0 * k as f64, side(k), 100.0)).collect();
        p.extend((1..=15).map(|k| Vec3::new(300.0 + side(k), 20.0 * k as f64, 100.0)));
        let loops = |kept: &[usize]| {
            let w: Vec<Vec3> = kept.iter().map(|&k| p[k]).collect();
            let path = smooth_geometry(&w, Some(Vec3::x()), &aircraft).expect("smooths");
            path.turns.iter().filter(|t| t.kind() == TransitionKind::Loop).count()
        };
        for tower in [false, true] {
            let obstacles = ObstacleIndex::new(if tower {
                vec![crate::geometry::Obstacle::Cylinder {
                    cx: 260.0,
                    cy: 40.0,
                    radius: 5.0,
                    base_z: 0.0,
                    top_z: 1000.0,
                }]
            } else {
                Vec::new()
            });
            let bounds = Bounds::UNBOUNDED;
            let turns = Some((aircraft, Some(Vec3::x())));
            let slopes = SlopeLimits::of(&aircraft);
            let field = BandField { obstacles: &obstacles, bounds: &bounds, clearance: 15.0, slopes, turns };
            let margin = field.clearance + PROFILE_EXTRA_MARGIN_M;
            let mut kept: Vec<usize> = (0..p.len()).collect();
            let mut legs: Vec<Leg> = p.windows(2).map(|w| field.leg(w[0], w[1], margin)).collect();
            assert!(legs.iter().flatten().all(|(_, free)| !free.is_empty()), "the raw route is clear");
            let before = loops(&kept);
            assert!(before > 10, "the zigzag makes loops: {before}");
            let back = vec![vec![(-1e9, 1e9)]; p.len()];
            ease_loops(&field, &p, &back, &mut kept, &mut legs);
            assert_eq!((kept[0], *kept.last().unwrap()), (0, p.len() - 1));
            assert_eq!(legs.len(), kept.len() - 1);
            for w in kept.windows(2) {
                let leg = field.leg(p[w[0]], p[w[1]], margin);
                assert!(leg.iter().all(|(_, free)| !free.is_empty()), "leg {w:?} passes the tower");
            }
            let after = loops(&kept);
            if tower {
                assert!(after < before && kept.len() > 3, "{after} loops of {before}, kept {kept:?}");
            } else {
                assert_eq!(after, 0, "kept {kept:?}");
            }
        }
    }

    /// Corners of more than [`MAX_CORNER_TURN_RAD`] are a reversal; gentler ones are not.
    #[test]
    fn a_corner_that_turns_back_reverses() {
        let (a, b) = (Vec3::zeros(), Vec3::new(10.0, 0.0, 0.0));
        let at = |deg: f64| {
            let t = deg.to_radians();
            b + Vec3::new(t.cos(), t.sin(), 0.0) * 10.0
        };
        assert!(!reverses(a, b, at(0.0)));
        assert!(!reverses(a, b, at(119.0)));
        assert!(!reverses(a, b, at(-119.0)));
        assert!(reverses(a, b, at(121.0)));
        assert!(reverses(a, b, at(-150.0)));
        assert!(reverses(a, b, at(180.0)));
        // Heights do not count: a climb straight on is no corner.
        assert!(!reverses(a, b, Vec3::new(20.0, 0.0, 50.0)));
        // Nor does a node above another (no ground course).
        assert!(!reverses(a, b, Vec3::new(10.0, 0.0, 30.0)));
    }

    /// The walk of [`subset`] against the definition, on sets of a few intervals.
    #[test]
    fn subset_walk_agrees_with_its_definition() {
        let by_definition = |a: &Set, b: &Set| {
            a.iter().all(|&(lo, hi)| b.iter().any(|&(p, q)| lo >= p - SUBSET_TOL_M && hi <= q + SUBSET_TOL_M))
        };
        // A small LCG: every pair of sorted disjoint sets on a 0..40 m grid.
        let mut seed = 7u64;
        let mut next = |m: u64| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 33) % m
        };
        let set = |next: &mut dyn FnMut(u64) -> u64| -> Set {
            let mut out = Vec::new();
            let mut z = next(5) as f64;
            for _ in 0..next(5) {
                let top = z + next(8) as f64;
                out.push((z, top));
                z = top + 1.0 + next(6) as f64;
            }
            out
        };
        let mut agreed = (0, 0);
        for _ in 0..5000 {
            let (a, b) = (set(&mut next), set(&mut next));
            let want = by_definition(&a, &b);
            assert_eq!(subset(&a, &b), want, "a {a:?} b {b:?}");
            if want { agreed.0 += 1 } else { agreed.1 += 1 }
        }
        assert!(agreed.0 > 100 && agreed.1 > 100, "both answers were tried: {agreed:?}");
        assert!(subset(&vec![(2.0, 3.0)], &vec![(0.0, 1.0), (2.0 - 1e-7, 3.0 + 1e-7)]));
        assert!(!subset(&vec![(0.5, 2.5)], &vec![(0.0, 1.0), (1.0, 3.0)]));
    }
}
