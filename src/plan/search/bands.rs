//! A route search that knows the aircraft changes height slowly (autopilot guidance).
//!
//! The graph's nodes stand for their ground positions only; a search label carries the set
//! of altitudes the aircraft can be at there, having flown the route so far within its
//! climb and sink gradients through the free altitudes the obstacles leave along the
//! ground track ([`crate::plan::flyable::altitudes::free_set`]). An edge that no altitude of the set can fly is not
//! taken; the target is reached when its altitude is in the set. Labels whose altitudes are
//! a subset of a cheaper label's at the same node are dropped (dominance), so the search is
//! a multi-label A* on ground length with the ground distance to the target as heuristic.
//!
//! The k-best search ([`super::kbest`]) ranks routes by their climb-costed weight; where none
//! of its candidates has an altitude profile (dense 3-D fields, where the Voronoi graph
//! threads between obstacles at every height), this search finds a route that has one.

use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::altitudes::{self, Set};
use crate::plan::flyable::envelope::SlopeLimits;
use crate::plan::flyable::profile::PROFILE_EXTRA_MARGIN_M;
use crate::plan::graph::WaypointGraph;
use crate::plan::search::shortcut::{MAX_BLOCKED_LOOKAHEAD, SHORTCUT_EXTRA_CLEARANCES};
use crate::scenario::Bounds;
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
/// the previous sample and the free set there.
type Leg = Vec<(f64, Set)>;

/// What a band search works in.
pub struct BandField<'a> {
    pub obstacles: &'a ObstacleIndex,
    pub bounds: &'a Bounds,
    pub clearance: f64,
    /// The gradients of the search ([`BAND_GRADIENT_SHARE`] of the aircraft's).
    pub slopes: SlopeLimits,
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
        (1..=steps)
            .map(|k| {
                let t = k as f64 / steps as f64;
                let (x, y) = (a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t);
                (ds, altitudes::free_set(self.obstacles, near.at(len * t), (x, y), margin, self.floor_ceil()))
            })
            .collect()
    }

    /// The altitudes reachable at the end of `leg` from `set` at its start (empty: none).
    fn forward(&self, set: &Set, leg: &Leg) -> Set {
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

    /// The altitudes at the start of `leg` from which `set` at its end is reachable.
    fn backward(&self, set: &Set, leg: &Leg) -> Set {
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

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    label: u32,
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

/// Whether every altitude of `a` is in `b`.
fn subset(a: &Set, b: &Set) -> bool {
    a.iter().all(|&(lo, hi)| b.iter().any(|&(p, q)| lo >= p - 1e-6 && hi <= q + 1e-6))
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
pub fn band_route(
    graph: &WaypointGraph,
    field: &BandField,
    source: u32,
    target: u32,
    forbidden: &FxHashSet<u32>,
) -> Option<BandRoute> {
    let nodes = &graph.nodes;
    let ground = |a: u32, b: u32| (nodes[a as usize] - nodes[b as usize]).xy().norm();
    let (z0, zt) = (nodes[source as usize].z, nodes[target as usize].z);
    let margin = field.clearance + PROFILE_EXTRA_MARGIN_M;
    let mut legs: FxHashMap<(u32, u32), Leg> = FxHashMap::default();
    let mut labels = vec![Label { node: source, cost: 0.0, set: vec![(z0, z0)], parent: u32::MAX, dropped: false }];
    let mut at: FxHashMap<u32, Vec<u32>> = FxHashMap::default();
    // Per node, every altitude some label has reached it at.
    let mut covered: FxHashMap<u32, Set> = FxHashMap::default();
    at.entry(source).or_default().push(0);
    let mut open = BinaryHeap::new();
    open.push(Open { f: ground(source, target), label: 0 });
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
            if v == parent_node || forbidden.contains(&v) {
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
            let here = at.entry(v).or_default();
            if here.iter().any(|&o| labels[o as usize].cost <= c && subset(&next, &labels[o as usize].set)) {
                continue;
            }
            for &o in here.iter() {
                if labels[o as usize].cost >= c && subset(&labels[o as usize].set, &next) {
                    labels[o as usize].dropped = true;
                }
            }
            here.retain(|&o| !labels[o as usize].dropped);
            let reached = covered.entry(v).or_default();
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
            open.push(Open { f: c + ground(v, target), label: id });
        }
    };
    let mut chain = Vec::new();
    let mut cur = found?;
    while cur != u32::MAX {
        chain.push(labels[cur as usize].node);
        cur = labels[cur as usize].parent;
    }
    chain.reverse();
    shortcut_route(graph, field, &chain)
}

/// The band route through `chain` with its corners cut where a straight ground leg keeps
/// an altitude profile (and `SHORTCUT_EXTRA_CLEARANCES` of clearance more, for the turns
/// that cut inside the corners left), with the waypoints' altitudes.
fn shortcut_route(graph: &WaypointGraph, field: &BandField, chain: &[u32]) -> Option<BandRoute> {
    let p: Vec<Vec3> = chain.iter().map(|&n| graph.nodes[n as usize]).collect();
    let n = p.len();
    let (z0, zt) = (p[0].z, p[n - 1].z);
    let edge_margin = field.clearance + PROFILE_EXTRA_MARGIN_M;
    let wide = field.clearance * (1.0 + SHORTCUT_EXTRA_CLEARANCES) + PROFILE_EXTRA_MARGIN_M;
    let raw: Vec<Leg> = p.windows(2).map(|w| field.leg(w[0], w[1], edge_margin)).collect();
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
        let mut best = (i + 1, raw[i].clone(), altitudes::meet(&field.forward(&set, &raw[i]), &back[i + 1]));
        let mut blocked = 0;
        for j in i + 2..n.min(i + SHORTCUT_SPAN) {
            let leg = field.leg(p[i], p[j], wide);
            let reach = altitudes::meet(&field.forward(&set, &leg), &back[j]);
            if reach.is_empty() {
                blocked += 1;
                if blocked >= MAX_BLOCKED_LOOKAHEAD {
                    break;
                }
                continue;
            }
            blocked = 0;
            best = (j, field.leg(p[i], p[j], edge_margin), reach);
        }
        let (j, leg, reach) = best;
        if reach.is_empty() {
            return None;
        }
        kept.push(j);
        legs.push(leg);
        set = reach;
        i = j;
    }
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
