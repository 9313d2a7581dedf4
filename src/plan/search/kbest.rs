//! k best loopless paths (Yen's algorithm, paper Sec. II.B).
//!
//! All UAVs share the target, so one Dijkstra from the target gives every node its exact
//! distance to go. That is an exact A* heuristic for every spur search of every UAV
//! (removing nodes and edges only lengthens distances, so it stays admissible and
//! consistent), and each spur search walks almost straight down the remaining best path
//! instead of flooding the graph. The first path of each UAV needs no search at all: it is
//! read off the shortest-path tree.

use crate::plan::graph::WaypointGraph;
use rustc_hash::{FxHashMap, FxHashSet};
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

/// A forbidden corner: the node sequence `a -> b -> c` (a pair of edges through `b`). `a` is
/// [`NO_NODE`] for the first edge of a path from its source `b`.
pub type Corner3 = [u32; 3];
/// Stands for "no previous node" in a [`Corner3`].
pub const NO_NODE: u32 = u32::MAX;

/// What a search may use, per UAV: directed edges passing `allowed`, no forbidden corner,
/// and edge weights multiplied by `penalty` (1 where absent; the diversity search's).
#[derive(Clone, Copy)]
pub struct Rules<'a> {
    pub allowed: &'a dyn Fn(u32, u32) -> bool,
    pub forbidden: &'a FxHashSet<Corner3>,
    pub penalty: Option<&'a FxHashMap<(u32, u32), f64>>,
}

fn edge_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// A path through the waypoint graph.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphPath {
    pub nodes: Vec<u32>,
    pub length: f64,
}

/// Shortest distances from every node to `target`, and the next hop towards it.
#[derive(Debug, Clone)]
pub struct DistanceToGo {
    pub dist: Vec<f64>,
    pub next: Vec<u32>,
}

#[derive(Clone, Copy, PartialEq)]
struct Entry {
    key: f64,
    node: u32,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.key.total_cmp(&self.key).then_with(|| o.node.cmp(&self.node))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Dijkstra from `target` over the whole graph.
pub fn distance_to_go(g: &WaypointGraph, target: u32) -> DistanceToGo {
    distance_to_go_with(g, target, &|_, _| true)
}

/// Dijkstra from `target` over the edges `u -> v` (flown from `u` to `v`) with
/// `allowed(u, v)`: the exact distance to go of a UAV whose edges are filtered (e.g. by its
/// climb limits), so its A* searches walk straight down instead of flooding the graph.
pub fn distance_to_go_with(g: &WaypointGraph, target: u32, allowed: &dyn Fn(u32, u32) -> bool) -> DistanceToGo {
    let n = g.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut next = vec![u32::MAX; n];
    let mut heap = BinaryHeap::new();
    dist[target as usize] = 0.0;
    heap.push(Entry { key: 0.0, node: target });
    while let Some(Entry { key, node }) = heap.pop() {
        if key > dist[node as usize] {
            continue;
        }
        for (v, w) in g.reverse_neighbors(node) {
            let nd = key + w;
            if nd < dist[v as usize] && allowed(v, node) {
                dist[v as usize] = nd;
                next[v as usize] = node;
                heap.push(Entry { key: nd, node: v });
            }
        }
    }
    DistanceToGo { dist, next }
}

/// Reusable A* scratch space; generation stamps avoid clearing O(n) arrays per search.
struct Search {
    g_score: Vec<f64>,
    parent: Vec<u32>,
    seen: Vec<u32>,
    closed: Vec<u32>,
    banned: Vec<u32>,
    generation: u32,
    heap: BinaryHeap<Entry>,
}

impl Search {
    fn new(n: usize) -> Self {
        Search {
            g_score: vec![0.0; n],
            parent: vec![u32::MAX; n],
            seen: vec![0; n],
            closed: vec![0; n],
            banned: vec![0; n],
            generation: 0,
            heap: BinaryHeap::new(),
        }
    }

    /// Shortest path `from -> to` avoiding nodes banned in this generation and the given
    /// directed edges; `h` is the distance-to-go heuristic.
    #[allow(clippy::too_many_arguments)]
    fn astar(
        &mut self,
        g: &WaypointGraph,
        h: &[f64],
        from: u32,
        to: u32,
        from_parent: u32,
        banned_edges: &[(u32, u32)],
        rules: &Rules,
    ) -> Option<GraphPath> {
        let gen_ = self.generation;
        self.heap.clear();
        self.g_score[from as usize] = 0.0;
        self.seen[from as usize] = gen_;
        self.parent[from as usize] = u32::MAX;
        self.heap.push(Entry { key: h[from as usize], node: from });
        while let Some(Entry { node, .. }) = self.heap.pop() {
            if self.closed[node as usize] == gen_ {
                continue;
            }
            self.closed[node as usize] = gen_;
            if node == to {
                let mut nodes = vec![to];
                let mut cur = to;
                while self.parent[cur as usize] != u32::MAX {
                    cur = self.parent[cur as usize];
                    nodes.push(cur);
                }
                nodes.reverse();
                return Some(GraphPath { length: self.g_score[to as usize], nodes });
            }
            let gu = self.g_score[node as usize];
            // Forbidden corners are checked against the node's parent in the search tree: a
            // node-labelled search, so a corner forbidden after one parent can hide a path
            // through another (the repair then searches again with the next corner).
            let pred = if node == from { from_parent } else { self.parent[node as usize] };
            let pred = if pred == u32::MAX { NO_NODE } else { pred };
            for (v, w) in g.neighbors(node) {
                if self.banned[v as usize] == gen_ || self.closed[v as usize] == gen_ || !h[v as usize].is_finite() {
                    continue;
                }
                if banned_edges.iter().any(|&(a, b)| a == node && b == v) || !(rules.allowed)(node, v) {
                    continue;
                }
                if !rules.forbidden.is_empty() && rules.forbidden.contains(&[pred, node, v]) {
                    continue;
                }
                let w = match rules.penalty {
                    Some(p) => w * p.get(&edge_key(node, v)).copied().unwrap_or(1.0),
                    None => w,
                };
                let nv = gu + w;
                if self.seen[v as usize] != gen_ || nv < self.g_score[v as usize] {
                    self.seen[v as usize] = gen_;
                    self.g_score[v as usize] = nv;
                    self.parent[v as usize] = node;
                    self.heap.push(Entry { key: nv + h[v as usize], node: v });
                }
            }
        }
        None
    }

    fn next_generation(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.seen.fill(0);
            self.closed.fill(0);
            self.banned.fill(0);
            self.generation = 1;
        }
    }
}

#[derive(Clone)]
struct Candidate(GraphPath);
impl PartialEq for Candidate {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Candidate {}
impl Ord for Candidate {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on length; ties broken by node sequence so results are deterministic.
        o.0.length.total_cmp(&self.0.length).then_with(|| o.0.nodes.cmp(&self.0.nodes))
    }
}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Up to `k` shortest loopless paths from `source` to the target of `dtg`, by
/// non-decreasing length. Empty if the target is unreachable.
pub fn k_shortest_paths(g: &WaypointGraph, dtg: &DistanceToGo, source: u32, target: u32, k: usize) -> Vec<GraphPath> {
    k_shortest_paths_with(g, dtg, source, target, k, &|_, _| true)
}

/// [`k_shortest_paths`] using only the directed edges `u -> v` (flown from `u` to `v`) for
/// which `allowed(u, v)` holds: the per-UAV filter of edges shared by UAVs with different
/// limits (e.g. the climb gradient of [`crate::plan::flyable::envelope::SlopeLimits`]). `dtg` is computed
/// on the whole graph; removing edges only lengthens distances, so it stays an admissible
/// and consistent A* heuristic.
pub fn k_shortest_paths_with(
    g: &WaypointGraph,
    dtg: &DistanceToGo,
    source: u32,
    target: u32,
    k: usize,
    allowed: &dyn Fn(u32, u32) -> bool,
) -> Vec<GraphPath> {
    let none = FxHashSet::default();
    k_shortest_paths_rules(g, dtg, source, target, k, &Rules { allowed, forbidden: &none, penalty: None })
}

/// Whether `nodes` keeps `rules` (allowed edges, no forbidden corner).
pub fn keeps_rules(nodes: &[u32], rules: &Rules) -> bool {
    nodes.windows(2).all(|w| (rules.allowed)(w[0], w[1]))
        && (rules.forbidden.is_empty()
            || (0..nodes.len().saturating_sub(1)).all(|i| {
                let a = if i == 0 { NO_NODE } else { nodes[i - 1] };
                !rules.forbidden.contains(&[a, nodes[i], nodes[i + 1]])
            }))
}

/// [`k_shortest_paths_with`] under full [`Rules`] (penalties are ignored: Yen ranks by
/// true length). Paths are checked against the forbidden corners as a whole, since the
/// spur searches check them only along their own search tree.
pub fn k_shortest_paths_rules(
    g: &WaypointGraph,
    dtg: &DistanceToGo,
    source: u32,
    target: u32,
    k: usize,
    rules: &Rules,
) -> Vec<GraphPath> {
    let rules = &Rules { penalty: None, ..*rules };
    let allowed = rules.allowed;
    let mut found: Vec<GraphPath> = Vec::with_capacity(k);
    if k == 0 || !dtg.dist[source as usize].is_finite() {
        return found;
    }
    let mut search = Search::new(g.len());
    // First path: straight down the shortest-path tree, unless an edge of it is not allowed.
    let mut first = vec![source];
    while *first.last().unwrap() != target {
        first.push(dtg.next[*first.last().unwrap() as usize]);
    }
    if first.windows(2).all(|w| allowed(w[0], w[1])) && keeps_rules(&first, rules) {
        found.push(GraphPath { length: g.path_length(&first), nodes: first });
    } else {
        search.next_generation();
        match search.astar(g, &dtg.dist, source, target, NO_NODE, &[], rules) {
            Some(p) => found.push(p),
            None => return found,
        }
    }

    let mut heap: BinaryHeap<Candidate> = BinaryHeap::new();
    let mut queued: HashSet<Vec<u32>> = HashSet::new();
    queued.insert(found[0].nodes.clone());
    let mut banned_edges: Vec<(u32, u32)> = Vec::new();

    // Lawler's refinement: a path's spurs before the node where it left its parent were
    // already searched from the parent, so each path records where to start.
    let mut deviation: Vec<usize> = vec![0];
    let mut heap_dev: std::collections::HashMap<Vec<u32>, usize> = std::collections::HashMap::new();
    while found.len() < k {
        let prev = found.last().unwrap().nodes.clone();
        let start = *deviation.last().unwrap();
        for i in start..prev.len() - 1 {
            let spur = prev[i];
            let root = &prev[..=i];
            banned_edges.clear();
            for p in &found {
                if p.nodes.len() > i + 1 && &p.nodes[..=i] == root {
                    banned_edges.push((p.nodes[i], p.nodes[i + 1]));
                }
            }
            search.next_generation();
            let generation = search.generation;
            for &r in &root[..i] {
                search.banned[r as usize] = generation;
            }
            let spur_parent = if i == 0 { NO_NODE } else { root[i - 1] };
            let Some(tail) = search.astar(g, &dtg.dist, spur, target, spur_parent, &banned_edges, rules) else {
                continue;
            };
            let mut nodes = root[..i].to_vec();
            nodes.extend_from_slice(&tail.nodes);
            if keeps_rules(&nodes, rules) && queued.insert(nodes.clone()) {
                let length = g.path_length(&nodes);
                heap_dev.insert(nodes.clone(), i);
                heap.push(Candidate(GraphPath { nodes, length }));
            }
        }
        match heap.pop() {
            Some(Candidate(p)) => {
                deviation.push(heap_dev.remove(&p.nodes).unwrap_or(0));
                found.push(p);
            }
            None => break,
        }
    }
    found
}

/// Yen paths examined per wanted candidate before the diversity search takes over: in a
/// dense graph the next thousands of Yen paths are the first one with a detour round one
/// Voronoi cell, so the cap keeps Yen for the sparse graphs where it finds real alternatives.
pub const YEN_PATHS_PER_CANDIDATE: usize = 2;
/// Each time a path is found, the weights of its edges are multiplied by this factor, so the
/// next search prefers other edges wherever a detour costs less than the factor.
pub const OVERLAP_PENALTY_FACTOR: f64 = 3.0;
/// Penalised searches per wanted candidate before giving up (the graph has no more distinct
/// paths, or they are all much longer).
pub const PENALTY_ROUNDS_PER_CANDIDATE: usize = 3;

/// Shared length of the undirected edges of `a` and `b` over the length of the shorter one,
/// in `[0, 1]`.
pub fn overlap(g: &WaypointGraph, a: &GraphPath, b: &GraphPath) -> f64 {
    let edges: HashSet<(u32, u32)> = a.nodes.windows(2).map(|w| edge_key(w[0], w[1])).collect();
    let shared: f64 =
        b.nodes.windows(2).filter(|w| edges.contains(&edge_key(w[0], w[1]))).map(|w| g.edge_cost(w[0], w[1])).sum();
    let shorter = a.length.min(b.length);
    if shorter > 0.0 { (shared / shorter).clamp(0.0, 1.0) } else { 1.0 }
}

/// A candidate of [`distinct_paths`] with its largest overlap with a better (shorter) one.
#[derive(Debug, Clone, PartialEq)]
pub struct DistinctPath {
    pub path: GraphPath,
    pub overlap: f64,
}

/// Up to `k` paths `source -> target` under `rules`, no two of which overlap by more than
/// `max_overlap` ([`overlap`]), by non-decreasing length, the shortest path first.
///
/// First the Yen paths (up to [`YEN_PATHS_PER_CANDIDATE`] per candidate) are taken in order
/// whenever they overlap no accepted one by more than `max_overlap`; if that leaves fewer
/// than `k`, penalised searches follow: every path found multiplies the weights of its edges
/// by [`OVERLAP_PENALTY_FACTOR`], the next shortest path under those weights is accepted if
/// it is distinct enough (judged on true lengths), and so on, for at most
/// [`PENALTY_ROUNDS_PER_CANDIDATE`] searches per candidate.
pub fn distinct_paths(
    g: &WaypointGraph,
    dtg: &DistanceToGo,
    source: u32,
    target: u32,
    k: usize,
    max_overlap: f64,
    rules: &Rules,
) -> Vec<DistinctPath> {
    let mut accepted: Vec<GraphPath> = Vec::with_capacity(k);
    if k == 0 {
        return Vec::new();
    }
    let yen = k_shortest_paths_rules(g, dtg, source, target, k * YEN_PATHS_PER_CANDIDATE, rules);
    let mut penalty: FxHashMap<(u32, u32), f64> = Default::default();
    let mut seen: HashSet<Vec<u32>> = HashSet::new();
    let mut consider = |p: GraphPath, accepted: &mut Vec<GraphPath>, penalty: &mut FxHashMap<(u32, u32), f64>| {
        for w in p.nodes.windows(2) {
            *penalty.entry(edge_key(w[0], w[1])).or_insert(1.0) *= OVERLAP_PENALTY_FACTOR;
        }
        if accepted.len() < k
            && seen.insert(p.nodes.clone())
            && accepted.iter().all(|a| overlap(g, a, &p) <= max_overlap)
        {
            accepted.push(p);
        }
    };
    for p in yen {
        if accepted.len() >= k {
            break;
        }
        consider(p, &mut accepted, &mut penalty);
    }
    if accepted.len() < k && !accepted.is_empty() {
        let mut search = Search::new(g.len());
        for _ in 0..k * PENALTY_ROUNDS_PER_CANDIDATE {
            if accepted.len() >= k {
                break;
            }
            search.next_generation();
            let found = {
                let weighted = Rules { penalty: Some(&penalty), ..*rules };
                search.astar(g, &dtg.dist, source, target, NO_NODE, &[], &weighted)
            };
            let Some(p) = found else { break };
            if !keeps_rules(&p.nodes, rules) {
                // A corner forbidden after another parent: penalise and look again.
                let nodes = p.nodes;
                for w in nodes.windows(2) {
                    *penalty.entry(edge_key(w[0], w[1])).or_insert(1.0) *= OVERLAP_PENALTY_FACTOR;
                }
                continue;
            }
            let p = GraphPath { length: g.path_length(&p.nodes), nodes: p.nodes };
            consider(p, &mut accepted, &mut penalty);
        }
    }
    accepted.sort_by(|a, b| a.length.total_cmp(&b.length).then_with(|| a.nodes.cmp(&b.nodes)));
    (0..accepted.len())
        .map(|i| DistinctPath {
            overlap: accepted[..i].iter().map(|b| overlap(g, b, &accepted[i])).fold(0.0, f64::max),
            path: accepted[i].clone(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec3;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn random_graph(rng: &mut StdRng, n: usize, p: f64) -> WaypointGraph {
        let nodes: Vec<Vec3> = (0..n)
            .map(|_| Vec3::new(rng.r#gen::<f64>() * 10.0, rng.r#gen::<f64>() * 10.0, rng.r#gen::<f64>()))
            .collect();
        let mut edges = Vec::new();
        for a in 0..n as u32 {
            for b in a + 1..n as u32 {
                if rng.r#gen::<f64>() < p {
                    edges.push((a, b));
                }
            }
        }
        WaypointGraph::from_edges(nodes, &edges, vec![0], (n - 1) as u32)
    }

    fn all_simple_paths(g: &WaypointGraph, from: u32, to: u32) -> Vec<GraphPath> {
        fn dfs(g: &WaypointGraph, cur: u32, to: u32, stack: &mut Vec<u32>, out: &mut Vec<GraphPath>) {
            if cur == to {
                out.push(GraphPath { length: g.path_length(stack), nodes: stack.clone() });
                return;
            }
            for (v, _) in g.neighbors(cur) {
                if !stack.contains(&v) {
                    stack.push(v);
                    dfs(g, v, to, stack, out);
                    stack.pop();
                }
            }
        }
        let mut out = Vec::new();
        dfs(g, from, to, &mut vec![from], &mut out);
        out.sort_by(|a, b| a.length.total_cmp(&b.length));
        out
    }

    #[test]
    fn yen_equals_brute_force_on_random_graphs() {
        let mut rng = StdRng::seed_from_u64(7);
        for trial in 0..200 {
            let n = rng.gen_range(3..9);
            let p = rng.gen_range(0.2..0.7);
            let g = random_graph(&mut rng, n, p);
            let target = (n - 1) as u32;
            let k = rng.gen_range(1..12);
            let dtg = distance_to_go(&g, target);
            let yen = k_shortest_paths(&g, &dtg, 0, target, k);
            let brute = all_simple_paths(&g, 0, target);
            assert_eq!(yen.len(), brute.len().min(k), "trial {trial}");
            for (a, b) in yen.iter().zip(&brute) {
                assert!((a.length - b.length).abs() < 1e-9, "trial {trial}: {} vs {}", a.length, b.length);
            }
            let distinct: HashSet<_> = yen.iter().map(|p| p.nodes.clone()).collect();
            assert_eq!(distinct.len(), yen.len());
            for p in &yen {
                let uniq: HashSet<_> = p.nodes.iter().collect();
                assert_eq!(uniq.len(), p.nodes.len(), "loop in {:?}", p.nodes);
                assert!(brute.iter().any(|b| b.nodes == p.nodes));
            }
        }
    }

    #[test]
    fn unreachable_target_gives_no_path() {
        let nodes = vec![Vec3::zeros(), Vec3::x(), Vec3::y()];
        let g = WaypointGraph::from_edges(nodes, &[(0, 1)], vec![0], 2);
        let dtg = distance_to_go(&g, 2);
        assert!(k_shortest_paths(&g, &dtg, 0, 2, 3).is_empty());
    }
}
