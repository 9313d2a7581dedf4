//! k best loopless paths (Yen's algorithm, paper Sec. II.B).
//!
//! All UAVs share the target, so one Dijkstra from the target gives every node its exact
//! distance to go. That is an exact A* heuristic for every spur search of every UAV
//! (removing nodes and edges only lengthens distances, so it stays admissible and
//! consistent), and each spur search walks almost straight down the remaining best path
//! instead of flooding the graph. The first path of each UAV needs no search at all: it is
//! read off the shortest-path tree.

use super::graph::WaypointGraph;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashSet};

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
        for (v, w) in g.neighbors(node) {
            let nd = key + w;
            if nd < dist[v as usize] {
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
    fn astar(
        &mut self,
        g: &WaypointGraph,
        h: &[f64],
        from: u32,
        to: u32,
        banned_edges: &[(u32, u32)],
        allowed: &dyn Fn(u32, u32) -> bool,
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
            for (v, w) in g.neighbors(node) {
                if self.banned[v as usize] == gen_ || self.closed[v as usize] == gen_ || !h[v as usize].is_finite() {
                    continue;
                }
                if banned_edges.iter().any(|&(a, b)| a == node && b == v) || !allowed(node, v) {
                    continue;
                }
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
/// limits (e.g. the climb gradient of [`super::envelope::SlopeLimits`]). `dtg` is computed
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
    if first.windows(2).all(|w| allowed(w[0], w[1])) {
        found.push(GraphPath { length: g.path_length(&first), nodes: first });
    } else {
        search.next_generation();
        match search.astar(g, &dtg.dist, source, target, &[], allowed) {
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
            let Some(tail) = search.astar(g, &dtg.dist, spur, target, &banned_edges, allowed) else { continue };
            let mut nodes = root[..i].to_vec();
            nodes.extend_from_slice(&tail.nodes);
            if queued.insert(nodes.clone()) {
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
