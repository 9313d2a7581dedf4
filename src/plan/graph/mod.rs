//! The waypoint graph: obstacle-free Voronoi edges, plus each UAV and the target joined to
//! the vertices of its own Voronoi cell (paper Sec. II.A).
//!
//! The planner's graph stage: this file builds the graph from the diagram of `voronoi`,
//! which is the dual of the tetrahedralisation of `delaunay` (Qhull where it meets a
//! degeneracy). May import: `geometry`, `scenario` and the lower rooms of `plan`
//! (`flyable`, for the envelope, the turn radius and the obstacle queries of its `field`),
//! `par`; never the search, the rendezvous or the pipeline above it.

pub mod delaunay;
pub mod voronoi;

use crate::geometry::{Obstacle, ObstacleIndex, Vec3};
use crate::par;
use crate::plan::flyable::envelope::SlopeLimits;
use crate::plan::flyable::field::line_is_clear;
use crate::plan::flyable::turn_radius::min_turn_radius;
use crate::scenario::{Bounds, Scenario};
use std::time::Instant;
use voronoi::{Voronoi, VoronoiError, bounded_voronoi};

/// A sphere larger than this many clearances may contribute surface points as sites (see
/// [`gap_sites`]); smaller ones are represented by their centre alone, which puts every
/// Voronoi face between two of them far enough from both.
pub const LARGE_OBSTACLE_CLEARANCES: f64 = 3.0;
/// The bisector of two sphere centres lies `|r_a - r_b| / 2` off the middle of their gap, so
/// it runs through the clearance zone of the larger sphere when the gap is below
/// `|r_a - r_b| + 2 c` (its edges are then blocked and the gap is lost to the graph). Such a
/// pair gets a surface site on each large sphere, facing the other, when the gap is also
/// passable (at least `2 c`). This is the slack above `2 c` in clearances: the face is moved
/// also when the bisector keeps less than half a clearance of room to spare. Wider gaps
/// already have their face in free space, and a surface site would only add nodes.
pub const GAP_SITE_SLACK_CLEARANCES: f64 = 1.0;
/// At most this many gap sites per sphere, toward the neighbours whose centre bisector is
/// deepest in the clearance zone: in a dense field (a third of the volume filled) nearly
/// every large sphere has several such neighbours, and sites for all of them would triple
/// the Qhull input for passages few paths use.
pub const MAX_GAP_SITES_PER_SPHERE: usize = 1;
/// A gap narrower than this many clearances cannot be flown through (every point in it is
/// closer than the clearance to one of the two spheres), so it gets no sites.
pub const PASSABLE_GAP_CLEARANCES: f64 = 2.0;
/// Surface sample spacing for cylinders, in clearances (and never below this share of the
/// radius, which bounds the sample count of huge obstacles).
const SAMPLE_SPACING_CLEARANCES: f64 = 4.0;
const SAMPLE_SPACING_MIN_RADIUS_SHARE: f64 = 1.0;
/// The Voronoi diagram is built in the flyable box inset by this many turn radii on every
/// face, the radius being the largest minimum turn radius of any UAV in a vertical plane
/// at its maximum airspeed (the largest radius any turn of any UAV can need). Without the
/// inset, the mirroring that bounds the diagram puts many waypoints exactly on the box
/// faces, and every turn there (arcs in inclined or vertical planes, loops, the
/// rendezvous stage's bumps) leaves the box. A loop at a waypoint reaches at most
/// `4 r` from it (its far circle's centre is at most `3 r` away), so 5 radii hold a loop
/// at the minimum radius in any plane with room to spare. See [`voronoi_box`].
pub const VORONOI_MARGIN_TURN_RADII: f64 = 5.0;
/// The inset never takes more than this share of the box's extent from each face of an
/// axis, so a thin box (a low ceiling) keeps half its extent for the diagram.
pub const VORONOI_MARGIN_MAX_SHARE: f64 = 0.25;
/// When none of a UAV's own cell vertices can be reached in a straight line (or none within
/// its climb limits), it is joined to this many of the nearest reachable graph vertices too.
const FALLBACK_CONNECTIONS: usize = 8;
/// Height bands of the Voronoi box in which a UAV or the target with climb limits gets a
/// link within its limits (see `build_graph`).
const LINK_BANDS: usize = 8;
/// Nearest vertices examined for such extra links.
const MAX_LINK_CHECKS: usize = 400;

#[derive(Debug, thiserror::Error)]
pub enum GraphError {
    #[error(transparent)]
    Voronoi(#[from] VoronoiError),
    #[error(
        "uav \"{0}\" cannot reach any waypoint: every straight segment from it passes closer than the clearance to an obstacle"
    )]
    UavIsolated(String),
    #[error(
        "the target cannot be reached from any waypoint: every straight segment to it passes closer than the clearance to an obstacle"
    )]
    TargetIsolated,
    #[error("uav \"{0}\" has no obstacle-free path to the target through the waypoint graph")]
    NoPath(String),
}

/// Counters a user can read to understand the graph.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraphStats {
    /// Voronoi sites: obstacle centres, surface sites, UAVs and the target.
    pub sites: usize,
    /// Surface sites among them (gap sites of spheres, samples of cylinders).
    pub surface_sites: usize,
    /// Nodes of the waypoint graph (Voronoi vertices, UAVs, target).
    pub nodes: usize,
    /// Undirected edges of the waypoint graph.
    pub edges: usize,
    pub qhull_points: usize,
    pub voronoi_vertices: usize,
    pub voronoi_edges: usize,
    pub edges_kept: usize,
    pub edges_blocked: usize,
}

/// An undirected weighted graph in compressed sparse row form.
#[derive(Debug, Clone)]
pub struct WaypointGraph {
    pub nodes: Vec<Vec3>,
    offsets: Vec<u32>,
    targets: Vec<u32>,
    /// Weight of each directed slot `u -> targets[slot]`, and of the reverse `targets[slot] -> u`.
    weights: Vec<f64>,
    rweights: Vec<f64>,
    /// The gradients the weights charge for ([`SlopeLimits::climb_cost`]); unlimited: the
    /// weights are the edges' lengths.
    pub climb: SlopeLimits,
    /// Node of each UAV, in scenario order.
    pub uav_nodes: Vec<u32>,
    pub target_node: u32,
    pub stats: GraphStats,
    /// Time inside Qhull (0 unless the Delaunay insertion met a degeneracy), ms.
    pub qhull_ms: f64,
    /// Time of the Delaunay step, ms.
    pub delaunay_ms: f64,
}

impl WaypointGraph {
    /// Build from an undirected edge list (each edge once).
    pub fn from_edges(nodes: Vec<Vec3>, edges: &[(u32, u32)], uav_nodes: Vec<u32>, target_node: u32) -> Self {
        let n = nodes.len();
        let mut degree = vec![0u32; n + 1];
        for &(a, b) in edges {
            degree[a as usize] += 1;
            degree[b as usize] += 1;
        }
        let mut offsets = vec![0u32; n + 1];
        for i in 0..n {
            offsets[i + 1] = offsets[i] + degree[i];
        }
        let mut fill = offsets.clone();
        let mut targets = vec![0u32; offsets[n] as usize];
        let mut weights = vec![0f64; offsets[n] as usize];
        for &(a, b) in edges {
            let w = nodes[a as usize].metric_distance(&nodes[b as usize]);
            for (u, v) in [(a, b), (b, a)] {
                let slot = fill[u as usize] as usize;
                targets[slot] = v;
                weights[slot] = w;
                fill[u as usize] += 1;
            }
        }
        WaypointGraph {
            nodes,
            offsets,
            targets,
            rweights: weights.clone(),
            weights,
            climb: SlopeLimits::UNLIMITED,
            uav_nodes,
            target_node,
            stats: GraphStats::default(),
            qhull_ms: 0.0,
            delaunay_ms: 0.0,
        }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    pub fn edge_count(&self) -> usize {
        self.targets.len() / 2
    }

    /// Neighbours `v` of `u` with the weights of `u -> v`.
    pub fn neighbors(&self, u: u32) -> impl Iterator<Item = (u32, f64)> + '_ {
        let (a, b) = (self.offsets[u as usize] as usize, self.offsets[u as usize + 1] as usize);
        self.targets[a..b].iter().copied().zip(self.weights[a..b].iter().copied())
    }

    /// Neighbours `v` of `u` with the weights of `v -> u` (for searches from the target).
    pub fn reverse_neighbors(&self, u: u32) -> impl Iterator<Item = (u32, f64)> + '_ {
        let (a, b) = (self.offsets[u as usize] as usize, self.offsets[u as usize + 1] as usize);
        self.targets[a..b].iter().copied().zip(self.rweights[a..b].iter().copied())
    }

    /// Weight of flying `a -> b` (its length, or its climb cost in a graph weighted by one).
    pub fn edge_cost(&self, a: u32, b: u32) -> f64 {
        self.climb.climb_cost(self.nodes[a as usize], self.nodes[b as usize])
    }

    /// Sum of the weights along `path` (its length when the graph charges no climb).
    pub fn path_length(&self, path: &[u32]) -> f64 {
        path.windows(2).map(|w| self.edge_cost(w[0], w[1])).sum()
    }

    /// Length in metres of `path`, whatever the weights.
    pub fn path_metres(&self, path: &[u32]) -> f64 {
        path.windows(2).map(|w| self.nodes[w[0] as usize].metric_distance(&self.nodes[w[1] as usize])).sum()
    }

    /// The same graph with every edge weighted by its climb cost within `climb`
    /// ([`SlopeLimits::climb_cost`]), per direction: routes are searched with the height
    /// change in the weight, not filtered by it (issue 23).
    pub fn with_climb_cost(&self, climb: SlopeLimits) -> WaypointGraph {
        let mut g = self.clone();
        g.climb = climb;
        for u in 0..self.len() {
            let (a, b) = (self.offsets[u] as usize, self.offsets[u + 1] as usize);
            for slot in a..b {
                let v = self.targets[slot];
                g.weights[slot] = g.edge_cost(u as u32, v);
                g.rweights[slot] = g.edge_cost(v, u as u32);
            }
        }
        g
    }
}

/// Sites of the Voronoi diagram built in `vbox` ([`voronoi_box`]): obstacle centres (and
/// surface points of large ones), then the UAVs, then the target. Returns the sites and
/// the index of the first UAV site.
///
/// Obstacle sites must lie strictly inside `vbox`: a site outside it would not be
/// mirrored, and its cell would punch a hole in the box faces the mirrors close (its
/// obstacle is still kept clear of by every edge and link). A UAV or the target in the
/// margin between `vbox` and the flyable box is represented by its nearest point of
/// `vbox` (on a face, which is its own mirror), so it has a cell of the closed diagram;
/// [`build_graph`] joins the true position to that cell's vertices.
pub fn voronoi_sites(scenario: &Scenario, vbox: &Bounds) -> (Vec<Vec3>, usize) {
    let clearance = scenario.max_clearance();
    let inside = |p: Vec3| (0..3).all(|i| p[i] > vbox.min[i] && p[i] < vbox.max[i]);
    let mut sites = Vec::new();
    for o in &scenario.obstacles {
        let c = o.center();
        if inside(c) {
            sites.push(c);
        }
        if matches!(o, Obstacle::Cylinder { .. }) {
            sites.extend(surface_samples(o, clearance).into_iter().filter(|&s| inside(s)));
        }
    }
    sites.extend(gap_sites(&scenario.obstacles, clearance).into_iter().filter(|&s| inside(s)));
    let first_uav = sites.len();
    let clamp = |p: Vec3| p.sup(&vbox.min).inf(&vbox.max);
    sites.extend(scenario.uavs.iter().map(|u| clamp(u.position)));
    sites.push(clamp(scenario.target));
    (sites, first_uav)
}

/// Surface sites of large spheres where a gap needs them: for every pair of spheres whose
/// gap is passable but narrower than `|r_a - r_b| + (2 + GAP_SITE_SLACK_CLEARANCES) c`, the point of
/// each large sphere (radius above [`LARGE_OBSTACLE_CLEARANCES`] clearances) facing the
/// other. The two facing points put the Voronoi face between the spheres in the middle of
/// their gap, as a power diagram of the spheres would, at one site per narrow gap instead of
/// a fixed surface density (issue 13: 13,183 nodes on a 200-sphere field before).
pub fn gap_sites(obstacles: &[Obstacle], clearance: f64) -> Vec<Vec3> {
    use rstar::primitives::GeomWithData;
    let spheres: Vec<(Vec3, f64)> = obstacles
        .iter()
        .filter_map(|o| match *o {
            Obstacle::Sphere { center, radius } => Some((center, radius)),
            Obstacle::Cylinder { .. } => None,
        })
        .collect();
    let large = LARGE_OBSTACLE_CLEARANCES * clearance;
    let max_r = spheres.iter().map(|s| s.1).fold(0.0, f64::max);
    if max_r <= large {
        return Vec::new();
    }
    let tree = rstar::RTree::bulk_load(
        spheres.iter().enumerate().map(|(i, s)| GeomWithData::new([s.0.x, s.0.y, s.0.z], i)).collect(),
    );
    let passable = PASSABLE_GAP_CLEARANCES * clearance;
    let narrow = passable + GAP_SITE_SLACK_CLEARANCES * clearance;
    let mut out = Vec::new();
    for (i, &(ca, ra)) in spheres.iter().enumerate() {
        if ra <= large {
            continue;
        }
        // A partner qualifies when gap < |ra - rb| + narrow; with rb <= max_r the centre
        // distance is below ra + rb + |ra - rb| + narrow <= 2 max(ra, max_r) + narrow.
        let reach = 2.0 * ra.max(max_r) + narrow;
        let mut best: Vec<(f64, Vec3)> = Vec::new();
        for n in tree.locate_within_distance([ca.x, ca.y, ca.z], reach * reach) {
            let j = n.data;
            if j == i {
                continue;
            }
            let (cb, rb) = spheres[j];
            let d = ca.metric_distance(&cb);
            let gap = d - ra - rb;
            let blocked_by = (ra - rb).abs() + narrow - gap;
            if gap >= passable && blocked_by > 0.0 {
                best.push((blocked_by, ca + (cb - ca) * (ra / d)));
            }
        }
        best.sort_by(|a, b| b.0.total_cmp(&a.0));
        out.extend(best.into_iter().take(MAX_GAP_SITES_PER_SPHERE).map(|b| b.1));
    }
    out
}

/// Points on the surface of a large obstacle (none for a small sphere): a fixed density,
/// used for cylinders (buildings), whose axis-long faces a centre site cannot represent.
pub fn surface_samples(o: &Obstacle, clearance: f64) -> Vec<Vec3> {
    let r = o.radius();
    let spacing = (SAMPLE_SPACING_CLEARANCES * clearance).max(SAMPLE_SPACING_MIN_RADIUS_SHARE * r).max(1e-6);
    match *o {
        Obstacle::Sphere { center, radius } => {
            if radius <= LARGE_OBSTACLE_CLEARANCES * clearance {
                return Vec::new();
            }
            // Fibonacci sphere: near-uniform with no clustering at the poles.
            let n = ((4.0 * std::f64::consts::PI * radius * radius) / (spacing * spacing)).ceil().clamp(12.0, 400.0)
                as usize;
            let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
            (0..n)
                .map(|i| {
                    let y = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                    let rho = (1.0 - y * y).sqrt();
                    let t = golden * i as f64;
                    center + Vec3::new(rho * t.cos(), rho * t.sin(), y) * radius
                })
                .collect()
        }
        Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
            let around = ((2.0 * std::f64::consts::PI * radius) / spacing).ceil().clamp(6.0, 64.0) as usize;
            let rings = (((top_z - base_z) / spacing).ceil() as usize).clamp(1, 64);
            let mut out = Vec::with_capacity(around * (rings + 1) + 1);
            for k in 0..=rings {
                let z = base_z + (top_z - base_z) * k as f64 / rings as f64;
                let phase = if k % 2 == 0 { 0.0 } else { std::f64::consts::PI / around as f64 };
                for j in 0..around {
                    let a = phase + 2.0 * std::f64::consts::PI * j as f64 / around as f64;
                    out.push(Vec3::new(cx + radius * a.cos(), cy + radius * a.sin(), z));
                }
            }
            out.push(Vec3::new(cx, cy, top_z));
            out
        }
    }
}

/// The largest minimum turn radius of any UAV of `scenario` in a vertical plane at its
/// maximum airspeed; infinite if some UAV cannot turn in a vertical plane at all.
pub fn largest_vertical_turn_radius(scenario: &Scenario) -> f64 {
    scenario
        .uavs
        .iter()
        .map(|u| {
            let a = &u.aircraft;
            min_turn_radius(a.max_airspeed_mps.max(a.airspeed_mps), a.max_load_factor, std::f64::consts::FRAC_PI_2)
                .unwrap_or(f64::INFINITY)
        })
        .fold(0.0, f64::max)
}

/// The box the Voronoi diagram is built in: the flyable box inset on each axis by
/// `min(VORONOI_MARGIN_TURN_RADII * r, VORONOI_MARGIN_MAX_SHARE * extent)`, with `r` from
/// [`largest_vertical_turn_radius`]. Waypoints then keep room for a turn (and a loop)
/// from every face. UAVs and the target may lie in the margin (they only have to be in
/// the flyable box): see [`voronoi_sites`]; they are joined to the graph by straight
/// segments, which stay in the (convex) flyable box.
pub fn voronoi_box(scenario: &Scenario) -> Bounds {
    let b = &scenario.bounds;
    let r = largest_vertical_turn_radius(scenario);
    let size = b.size();
    let margin = Vec3::from([0, 1, 2].map(|i| (VORONOI_MARGIN_TURN_RADII * r).min(VORONOI_MARGIN_MAX_SHARE * size[i])));
    b.inset(margin)
}

/// The edges of the diagram that keep `margin` from every obstacle, in the diagram's order,
/// and how many did not (checked on every core, in chunks of [`EDGE_CHUNK`]).
fn clear_edges(vor: &Voronoi, obstacles: &ObstacleIndex, margin: f64) -> (Vec<(u32, u32)>, usize) {
    let chunks: Vec<&[(u32, u32)]> = vor.edges.chunks(EDGE_CHUNK).collect();
    let clear =
        |&(a, b): &(u32, u32)| line_is_clear(obstacles, vor.vertices[a as usize], vor.vertices[b as usize], margin);
    let kept = par::par_map(&chunks, vor.edges.len() * EDGE_WORK, |chunk| {
        chunk.iter().copied().filter(|e| clear(e)).collect::<Vec<_>>()
    });
    let edges: Vec<(u32, u32)> = kept.into_iter().flatten().collect();
    let blocked = vor.edges.len() - edges.len();
    (edges, blocked)
}

/// Edges per job of [`clear_edges`].
const EDGE_CHUNK: usize = 2048;
/// Rough effort of one edge's check, in [`par::par_map`]'s units (graph nodes): a few
/// obstacle queries.
const EDGE_WORK: usize = 4;

/// How a UAV or the target is joined to the diagram's vertices: straight links that keep
/// the clearance, to the vertices of its own cell (or the nearest ones), and within climb
/// limits one per height band of the box.
struct Linker<'a> {
    obstacles: &'a ObstacleIndex,
    margin: f64,
    vbox: &'a Bounds,
    /// Degree of each diagram vertex in the kept edges (0: not part of the graph).
    degree: Vec<u32>,
    vertex_tree: rstar::RTree<rstar::primitives::GeomWithData<[f64; 3], u32>>,
}

impl Linker<'_> {
    /// The vertices `p` is linked to. `outward`: the link is flown from `p` to the vertex
    /// (a UAV) rather than into `p` (the target); `slopes` are the climb limits it must keep
    /// for someone to use it.
    fn connect(&self, p: Vec3, cell: &[u32], nodes: &[Vec3], slopes: &SlopeLimits, outward: bool) -> Vec<u32> {
        let (obstacles, margin, degree) = (self.obstacles, self.margin, &self.degree);
        let gentle = |v: u32| {
            let q = nodes[v as usize];
            if outward { slopes.allows(p, q) } else { slopes.allows(q, p) }
        };
        let mut direct: Vec<u32> = cell
            .iter()
            .copied()
            .filter(|&v| degree[v as usize] > 0 && line_is_clear(obstacles, p, nodes[v as usize], margin))
            .collect();
        if direct.is_empty() {
            // The own cell is walled off (e.g. by a large obstacle's surface sites): try the
            // nearest connected vertices instead.
            direct.extend(
                self.vertex_tree
                    .nearest_neighbor_iter(&[p.x, p.y, p.z])
                    .map(|n| n.data)
                    .filter(|&v| degree[v as usize] > 0)
                    .take(MAX_LINK_CHECKS)
                    .filter(|&v| line_is_clear(obstacles, p, nodes[v as usize], margin))
                    .take(FALLBACK_CONNECTIONS),
            );
        }
        if slopes.is_limited() {
            // Within climb limits the own cell may lead nowhere (a sparse field's diagram has
            // vertices on the top and bottom faces of the box joined only by vertical edges):
            // add, per height band of the box, the nearest vertex reachable within the limits.
            let (z0, z1) = (self.vbox.min.z, self.vbox.max.z);
            let band = |z: f64| {
                (((z - z0) / (z1 - z0).max(1e-9)) * LINK_BANDS as f64).clamp(0.0, LINK_BANDS as f64 - 1.0) as usize
            };
            let mut filled = [false; LINK_BANDS];
            for &v in &direct {
                if gentle(v) {
                    filled[band(nodes[v as usize].z)] = true;
                }
            }
            let mut add = Vec::new();
            for v in self.vertex_tree.nearest_neighbor_iter(&[p.x, p.y, p.z]).map(|n| n.data).take(MAX_LINK_CHECKS) {
                let b = band(nodes[v as usize].z);
                if filled[b] || degree[v as usize] == 0 || direct.contains(&v) || !gentle(v) {
                    continue;
                }
                if line_is_clear(obstacles, p, nodes[v as usize], margin) {
                    filled[b] = true;
                    add.push(v);
                    if filled.iter().all(|&f| f) {
                        break;
                    }
                }
            }
            direct.extend(add);
        }
        direct
    }
}

/// Build the waypoint graph of a scenario.
pub fn build_graph(scenario: &Scenario, obstacles: &ObstacleIndex) -> Result<WaypointGraph, GraphError> {
    let vbox = voronoi_box(scenario);
    let (sites, first_uav) = voronoi_sites(scenario, &vbox);
    let vor: Voronoi = bounded_voronoi(&sites, &vbox)?;
    let margin = scenario.max_clearance();

    let (mut edges, blocked) = clear_edges(&vor, obstacles, margin);
    let edges_kept = edges.len();

    let mut nodes = vor.vertices.clone();
    let n_vor = nodes.len() as u32;
    let mut degree = vec![0u32; nodes.len()];
    for &(a, b) in &edges {
        degree[a as usize] += 1;
        degree[b as usize] += 1;
    }
    let vertex_tree = rstar::RTree::bulk_load(
        nodes
            .iter()
            .enumerate()
            .map(|(i, q)| rstar::primitives::GeomWithData::new([q.x, q.y, q.z], i as u32))
            .collect(),
    );
    let linker = Linker { obstacles, margin, vbox: &vbox, degree, vertex_tree };

    let mut uav_nodes = Vec::with_capacity(scenario.uavs.len());
    let mut extra: Vec<(u32, u32)> = Vec::new();
    for (i, u) in scenario.uavs.iter().enumerate() {
        let slopes = crate::plan::flyable::envelope::ROUTE_SLOPES;
        let links = linker.connect(u.position, &vor.site_cells[first_uav + i], &nodes, &slopes, true);
        if links.is_empty() {
            return Err(GraphError::UavIsolated(u.id.clone()));
        }
        let id = nodes.len() as u32;
        nodes.push(u.position);
        extra.extend(links.into_iter().map(|v| (v, id)));
        uav_nodes.push(id);
    }
    // The target's links serve every UAV: keep the strictest limits of any.
    let strictest = scenario
        .uavs
        .iter()
        .map(|_| crate::plan::flyable::envelope::ROUTE_SLOPES)
        .fold(SlopeLimits::UNLIMITED, |a, b| SlopeLimits { climb: a.climb.min(b.climb), sink: a.sink.min(b.sink) });
    let target_links =
        linker.connect(scenario.target, &vor.site_cells[sites.len() - 1], &nodes[..n_vor as usize], &strictest, false);
    if target_links.is_empty() {
        return Err(GraphError::TargetIsolated);
    }
    let target_node = nodes.len() as u32;
    nodes.push(scenario.target);
    extra.extend(target_links.into_iter().map(|v| (v, target_node)));
    edges.extend(extra);

    let mut g = WaypointGraph::from_edges(nodes, &edges, uav_nodes, target_node);
    g.stats = GraphStats {
        sites: sites.len(),
        surface_sites: first_uav - scenario.obstacles.iter().filter(|o| inside_box(&vbox, o.center())).count(),
        nodes: g.len(),
        edges: g.edge_count(),
        qhull_points: vor.qhull_points,
        voronoi_vertices: vor.vertices.len(),
        voronoi_edges: vor.edges.len(),
        edges_kept,
        edges_blocked: blocked,
    };
    g.qhull_ms = vor.qhull_ms;
    g.delaunay_ms = vor.delaunay_ms;
    Ok(g)
}

fn inside_box(b: &Bounds, p: Vec3) -> bool {
    (0..3).all(|i| p[i] > b.min[i] && p[i] < b.max[i])
}

/// Wall time of a closure in milliseconds, with its result.
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64() * 1e3)
}
