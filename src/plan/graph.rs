//! The waypoint graph: obstacle-free Voronoi edges, plus each UAV and the target joined to
//! the vertices of its own Voronoi cell (paper Sec. II.A).

use super::turn_radius::min_turn_radius;
use super::voronoi::{Voronoi, VoronoiError, bounded_voronoi};
use crate::geometry::{Obstacle, ObstacleIndex, Vec3};
use crate::scenario::{Bounds, Scenario};
use std::time::Instant;

/// A sphere larger than this many clearances also contributes surface points as sites, so
/// that Voronoi edges run between obstacles rather than through them.
pub const LARGE_OBSTACLE_CLEARANCES: f64 = 3.0;
/// Surface sample spacing for large obstacles, in clearances (and never below this share of
/// the radius, which bounds the sample count of huge obstacles).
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
/// When none of a UAV's own cell vertices can be reached in a straight line, it is joined
/// to this many of the nearest reachable graph vertices instead.
const FALLBACK_CONNECTIONS: usize = 8;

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
    #[error(
        "uav \"{uav}\" has no obstacle-free path to the target whose every leg climbs or descends at most {gradient:.3} (its autopilot's climb and sink limits at its airspeed, with room left for level turns): raise max_climb_mps / max_sink_mps, lower the airspeed, or move the UAV or the target"
    )]
    NoPathWithinClimb { uav: String, gradient: f64 },
}

/// Counters a user can read to understand the graph.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct GraphStats {
    pub sites: usize,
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
    weights: Vec<f64>,
    /// Node of each UAV, in scenario order.
    pub uav_nodes: Vec<u32>,
    pub target_node: u32,
    pub stats: GraphStats,
    pub qhull_ms: f64,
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
            weights,
            uav_nodes,
            target_node,
            stats: GraphStats::default(),
            qhull_ms: 0.0,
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

    /// Neighbours of `u` with edge weights.
    pub fn neighbors(&self, u: u32) -> impl Iterator<Item = (u32, f64)> + '_ {
        let (a, b) = (self.offsets[u as usize] as usize, self.offsets[u as usize + 1] as usize);
        self.targets[a..b].iter().copied().zip(self.weights[a..b].iter().copied())
    }

    /// The same graph without the edges `keep` refuses (called with the two ends).
    pub fn filtered(&self, keep: impl Fn(Vec3, Vec3) -> bool) -> WaypointGraph {
        let mut edges = Vec::with_capacity(self.edge_count());
        for u in 0..self.nodes.len() as u32 {
            for (v, _) in self.neighbors(u) {
                if u < v && keep(self.nodes[u as usize], self.nodes[v as usize]) {
                    edges.push((u, v));
                }
            }
        }
        let mut g = WaypointGraph::from_edges(self.nodes.clone(), &edges, self.uav_nodes.clone(), self.target_node);
        g.stats = self.stats.clone();
        g.qhull_ms = self.qhull_ms;
        g
    }

    pub fn path_length(&self, path: &[u32]) -> f64 {
        path.windows(2).map(|w| self.nodes[w[0] as usize].metric_distance(&self.nodes[w[1] as usize])).sum()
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
        for s in surface_samples(o, clearance) {
            if inside(s) {
                sites.push(s);
            }
        }
    }
    let first_uav = sites.len();
    let clamp = |p: Vec3| p.sup(&vbox.min).inf(&vbox.max);
    sites.extend(scenario.uavs.iter().map(|u| clamp(u.position)));
    sites.push(clamp(scenario.target));
    (sites, first_uav)
}

/// Points on the surface of a large obstacle (none for a small sphere).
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

/// Build the waypoint graph of a scenario.
pub fn build_graph(scenario: &Scenario, obstacles: &ObstacleIndex) -> Result<WaypointGraph, GraphError> {
    let vbox = voronoi_box(scenario);
    let (sites, first_uav) = voronoi_sites(scenario, &vbox);
    let vor: Voronoi = bounded_voronoi(&sites, &vbox)?;
    let margin = scenario.max_clearance();

    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(vor.edges.len());
    let mut blocked = 0;
    for &(a, b) in &vor.edges {
        if obstacles.segment_is_clear(vor.vertices[a as usize], vor.vertices[b as usize], margin) {
            edges.push((a, b));
        } else {
            blocked += 1;
        }
    }
    let edges_kept = edges.len();

    let mut nodes = vor.vertices.clone();
    let n_vor = nodes.len() as u32;
    let mut degree = vec![0u32; nodes.len()];
    for &(a, b) in &edges {
        degree[a as usize] += 1;
        degree[b as usize] += 1;
    }
    let connect = |p: Vec3, cell: &[u32], nodes: &[Vec3]| -> Vec<u32> {
        let direct: Vec<u32> = cell
            .iter()
            .copied()
            .filter(|&v| degree[v as usize] > 0 && obstacles.segment_is_clear(p, nodes[v as usize], margin))
            .collect();
        if !direct.is_empty() {
            return direct;
        }
        // The own cell is walled off (e.g. by a large obstacle's surface sites): try the
        // nearest connected vertices instead.
        let mut by_dist: Vec<u32> = (0..n_vor).filter(|&v| degree[v as usize] > 0).collect();
        by_dist
            .sort_by(|&a, &b| p.metric_distance(&nodes[a as usize]).total_cmp(&p.metric_distance(&nodes[b as usize])));
        by_dist
            .into_iter()
            .filter(|&v| obstacles.segment_is_clear(p, nodes[v as usize], margin))
            .take(FALLBACK_CONNECTIONS)
            .collect()
    };

    let mut uav_nodes = Vec::with_capacity(scenario.uavs.len());
    let mut extra: Vec<(u32, u32)> = Vec::new();
    for (i, u) in scenario.uavs.iter().enumerate() {
        let links = connect(u.position, &vor.site_cells[first_uav + i], &nodes);
        if links.is_empty() {
            return Err(GraphError::UavIsolated(u.id.clone()));
        }
        let id = nodes.len() as u32;
        nodes.push(u.position);
        extra.extend(links.into_iter().map(|v| (v, id)));
        uav_nodes.push(id);
    }
    let target_links = connect(scenario.target, &vor.site_cells[sites.len() - 1], &nodes[..n_vor as usize]);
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
        qhull_points: vor.qhull_points,
        voronoi_vertices: vor.vertices.len(),
        voronoi_edges: vor.edges.len(),
        edges_kept,
        edges_blocked: blocked,
    };
    g.qhull_ms = vor.qhull_ms;
    Ok(g)
}

/// Wall time of a closure in milliseconds, with its result.
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64() * 1e3)
}
