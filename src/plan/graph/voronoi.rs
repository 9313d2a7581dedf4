//! The 3D Voronoi diagram of the sites (obstacles, UAVs, target), bounded by the flyable box.
//!
//! Computed as the dual of the Delaunay tetrahedralisation: ours ([`super::delaunay`],
//! Bowyer-Watson on exact predicates), or, where that meets a degeneracy it will not guess
//! at, Qhull's lower hull of the sites lifted onto a paraboloid in 4D. Three traps shape
//! this module:
//!
//! * **Bounding.** Voronoi vertices outside the box cannot simply be dropped: in a sparse
//!   field whole cells are unbounded and the graph falls apart. The sites are mirrored
//!   across the six faces of the box, which makes every face a Voronoi face of the
//!   combined set; the diagram restricted to the box is then closed, and its edges along
//!   the faces keep sparse fields connected. (Sites deep inside a dense field are not
//!   mirrored: see [`MIRROR_DEPTH_SPACINGS`]. Sites outside the box are not mirrored
//!   either: their mirror would land inside it. Such a site's cell extends through the
//!   face and leaves a hole in the closed faces, so the planner, which builds the diagram
//!   in the flyable box inset by a margin, passes none: see
//!   [`super::voronoi_sites`].)
//! * **Co-spherical sites** (obstacles on a lattice, and the mirrors themselves). The
//!   insertion jitters its input far below any tolerance here, so a group of co-spherical
//!   sites becomes several tetrahedra with (nearly) one circumcentre; Qhull runs with its
//!   default facet merging and gives one merged cell. Either way, vertices that are
//!   numerically coincident are merged within [`MERGE_TOLERANCE_REL`].
//! * **Coplanar input** (every site at one altitude): the mirrors across the top and bottom
//!   faces lift the set out of its plane, so Qhull always sees a full-dimensional input.
//!
//! The lifting is done here with one uniform scale: the `qhull` crate's own Delaunay helper
//! scales each axis separately, which is not a similarity and changes the triangulation.

use crate::geometry::{Vec3, Vec3Ext};
use crate::scenario::Bounds;
use rustc_hash::FxHashMap;

/// Voronoi vertices closer than this fraction of the box diagonal are one vertex.
pub const MERGE_TOLERANCE_REL: f64 = 1e-7;
/// A vertex this far outside the box (relative to the diagonal) still counts as inside:
/// vertices on the faces are computed with rounding error.
pub const BOX_TOLERANCE_REL: f64 = 1e-9;
/// A site closer than this (relative) to a face is on it and is not mirrored across it.
const ON_FACE_REL: f64 = 1e-9;
/// Only sites within this many mean site spacings of a face are mirrored across it: a
/// site further in has neighbours all around, so its cell cannot reach the face, and the
/// far mirrors would only triple Qhull's work on large fields.
pub const MIRROR_DEPTH_SPACINGS: f64 = 4.0;
/// Lower-hull facets have a 4th normal component below this: steeper facets are the
/// vertical walls of the lifted hull, not Delaunay cells.
const LOWER_FACET_NORMAL: f64 = -1e-12;

#[derive(Debug, thiserror::Error)]
pub enum VoronoiError {
    #[error("Qhull failed on {sites} sites: {message}")]
    Qhull { sites: usize, message: String },
    #[error("need at least 2 distinct Voronoi sites, got {0}")]
    TooFewSites(usize),
}

/// The bounded diagram. `site_cells[i]` lists the vertices of site `i`'s cell (for the
/// original sites only).
#[derive(Debug, Clone, Default)]
pub struct Voronoi {
    pub vertices: Vec<Vec3>,
    pub edges: Vec<(u32, u32)>,
    pub site_cells: Vec<Vec<u32>>,
    /// Number of points given to Qhull (sites and their mirrors).
    pub qhull_points: usize,
    /// Milliseconds spent inside Qhull (0 unless the insertion met a degeneracy).
    pub qhull_ms: f64,
    /// Milliseconds of the whole Delaunay step (the insertion, or Qhull after it).
    pub delaunay_ms: f64,
}

/// Compute the Voronoi diagram of `sites` restricted to `bounds`.
pub fn bounded_voronoi(sites: &[Vec3], bounds: &Bounds) -> Result<Voronoi, VoronoiError> {
    voronoi_with(sites, bounds, Engine::Insertion)
}

/// Which tetrahedralisation computes the diagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Engine {
    /// [`super::delaunay`], and Qhull where it meets a degeneracy.
    Insertion,
    /// Qhull alone (to compare).
    #[cfg_attr(not(test), allow(dead_code))]
    Qhull,
}

fn voronoi_with(sites: &[Vec3], bounds: &Bounds, engine: Engine) -> Result<Voronoi, VoronoiError> {
    if sites.len() < 2 {
        return Err(VoronoiError::TooFewSites(sites.len()));
    }
    let diag = bounds.size().norm();
    let on_face = ON_FACE_REL * diag;
    let size = bounds.size();
    let spacing = (size.x * size.y * size.z / sites.len() as f64).cbrt();
    let depth = MIRROR_DEPTH_SPACINGS * spacing;

    // Originals first, so that point index < sites.len() means "an original site".
    let mut points: Vec<Vec3> = Vec::with_capacity(sites.len() * 7);
    points.extend_from_slice(sites);
    let outside = |s: Vec3| (0..3).any(|i| s[i] < bounds.min[i] - on_face || s[i] > bounds.max[i] + on_face);
    let mirrored: Vec<Vec3> = sites.iter().copied().filter(|&s| !outside(s)).collect();
    for axis in 0..3 {
        for (face, is_min) in [(bounds.min[axis], true), (bounds.max[axis], false)] {
            for &s in &mirrored {
                let d = if is_min { s[axis] - face } else { face - s[axis] };
                if d <= on_face || d > depth {
                    continue;
                }
                let mut m = s;
                m[axis] = 2.0 * face - m[axis];
                points.push(m);
            }
        }
    }

    let t0 = std::time::Instant::now();
    let inserted = match engine {
        Engine::Insertion => Some(super::delaunay::tetrahedralise(&points)),
        Engine::Qhull => None,
    };
    let (cells, qhull_ms) = match inserted {
        Some(Ok(t)) => (delaunay_cells(&t), 0.0),
        failed => {
            if let Some(Err(e)) = failed {
                tracing::debug!("{e}: Qhull instead");
            }
            let t1 = std::time::Instant::now();
            let cells = qhull_cells(&points, bounds)?;
            (cells, t1.elapsed().as_secs_f64() * 1e3)
        }
    };
    let delaunay_ms = t0.elapsed().as_secs_f64() * 1e3;
    let RawCells { vertices: raw_vertices, adjacent, incident } = cells;

    // Merge coincident vertices, keep those inside the box.
    let merge_tol = MERGE_TOLERANCE_REL * diag;
    let box_tol = BOX_TOLERANCE_REL * diag;
    let inside = |p: Vec3| (0..3).all(|i| p[i] >= bounds.min[i] - box_tol && p[i] <= bounds.max[i] + box_tol);
    let (rep, merged) = merge_points(&raw_vertices, merge_tol);
    let mut out_index = vec![u32::MAX; merged.len()];
    let mut vertices = Vec::new();
    for (i, p) in merged.iter().enumerate() {
        if inside(*p) {
            out_index[i] = vertices.len() as u32;
            // Clamp onto the box so later "inside" checks need no tolerance.
            vertices.push(p.sup(&bounds.min).inf(&bounds.max));
        }
    }
    let final_of = |raw: u32| out_index[rep[raw as usize] as usize];

    let mut edges: Vec<(u32, u32)> = adjacent
        .iter()
        .filter_map(|&(x, y)| {
            let (a, b) = (final_of(x), final_of(y));
            (a != u32::MAX && b != u32::MAX && a != b).then(|| (a.min(b), a.max(b)))
        })
        .collect();
    let mut site_cells: Vec<Vec<u32>> = vec![Vec::new(); sites.len()];
    for &(v, site) in &incident {
        let a = final_of(v);
        if a != u32::MAX && (site as usize) < sites.len() {
            site_cells[site as usize].push(a);
        }
    }
    edges.sort_unstable();
    edges.dedup();
    for cell in &mut site_cells {
        cell.sort_unstable();
        cell.dedup();
    }
    Ok(Voronoi { vertices, edges, site_cells, qhull_points: points.len(), qhull_ms, delaunay_ms })
}

/// The unbounded, unmerged diagram: one vertex per Delaunay cell, the pairs of adjacent
/// cells (a Voronoi edge each), and (vertex, point) for every point of each cell.
struct RawCells {
    vertices: Vec<Vec3>,
    adjacent: Vec<(u32, u32)>,
    incident: Vec<(u32, u32)>,
}

/// A tetrahedron this flat (six times its volume below this fraction of its longest edge
/// cubed) is a sliver of co-circular points the jitter tilted: its circumcentre lies
/// anywhere on the Voronoi edge of those points, so it is merged into its neighbour,
/// as Qhull merges such a cell, rather than splitting that edge with a vertex.
const SLIVER_REL: f64 = 1e-7;

fn delaunay_cells(t: &super::delaunay::Tetrahedralisation) -> RawCells {
    use super::delaunay::NONE;
    let n = t.tets.len();
    let centres: Vec<Vec3> = (0..n).map(|k| t.circumcentre(k)).collect();
    let finite = |k: usize| centres[k].iter().all(|x| x.is_finite());
    let sliver: Vec<bool> = t
        .tets
        .iter()
        .map(|v| {
            let [a, b, c, d] = v.map(|i| t.points[i as usize]);
            let l = [b - a, c - a, d - a, c - b, d - b, d - c].iter().map(|e| e.norm()).fold(0.0, f64::max);
            (b - a).dot(&(c - a).cross(&(d - a))).abs() < SLIVER_REL * l * l * l
        })
        .collect();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut k: u32) -> u32 {
        while parent[k as usize] != k {
            parent[k as usize] = parent[parent[k as usize] as usize];
            k = parent[k as usize];
        }
        k
    }
    for k in (0..n).filter(|&k| sliver[k]) {
        let nearest = t.neighbours[k]
            .iter()
            .filter(|&&m| m != NONE && finite(m as usize))
            .min_by(|&&x, &&y| {
                let d = |m: u32| (centres[m as usize] - centres[k]).norm();
                (sliver[x as usize], d(x)).partial_cmp(&(sliver[y as usize], d(y))).unwrap_or(std::cmp::Ordering::Equal)
            })
            .copied();
        if let Some(m) = nearest {
            let (a, b) = (find(&mut parent, k as u32), find(&mut parent, m));
            parent[a as usize] = b;
        }
    }
    // One vertex per class: a member that is not a sliver, if there is one.
    let mut class_vertex = vec![u32::MAX; n];
    let mut vertices = Vec::with_capacity(n);
    for pass in [false, true] {
        for k in 0..n {
            let r = find(&mut parent, k as u32) as usize;
            if class_vertex[r] == u32::MAX && finite(k) && (pass || !sliver[k]) {
                class_vertex[r] = vertices.len() as u32;
                vertices.push(centres[k]);
            }
        }
    }
    let index: Vec<u32> = (0..n).map(|k| class_vertex[find(&mut parent, k as u32) as usize]).collect();
    let mut adjacent = Vec::with_capacity(2 * n);
    let mut incident = Vec::with_capacity(4 * n);
    for (k, (v, nb)) in t.tets.iter().zip(&t.neighbours).enumerate() {
        if index[k] == u32::MAX {
            continue;
        }
        for &m in nb {
            if m != NONE && (m as usize) > k && index[m as usize] != u32::MAX && index[m as usize] != index[k] {
                adjacent.push((index[k], index[m as usize]));
            }
        }
        incident.extend(v.iter().map(|&p| (index[k], p)));
    }
    RawCells { vertices, adjacent, incident }
}

/// The same from Qhull: the lower hull of the points lifted onto a paraboloid in 4D.
fn qhull_cells(points: &[Vec3], bounds: &Bounds) -> Result<RawCells, VoronoiError> {
    // Lift with one uniform scale about the box centre.
    let diag = bounds.size().norm();
    let c = bounds.center();
    let scale = 0.5 * diag * 3.0;
    let mut coords = Vec::with_capacity(points.len() * 4);
    for p in points {
        let q = (*p - c) / scale;
        coords.extend_from_slice(&[q.x, q.y, q.z, q.norm_squared()]);
    }
    let qh = qhull::Qh::builder()
        .build_managed(4, coords)
        .map_err(|e| VoronoiError::Qhull { sites: points.len(), message: qhull_message(&e) })?;

    // One Voronoi vertex per lower facet.
    let mut facet_vertex: std::collections::HashMap<u32, u32> = std::collections::HashMap::new();
    let mut vertices: Vec<Vec3> = Vec::new();
    let mut facets = Vec::new();
    for f in qh.facets() {
        let Some(n) = f.normal() else { continue };
        if n[3] >= LOWER_FACET_NORMAL {
            continue;
        }
        // Hyperplane n.(q, w) + offset = 0 meets w = |q|^2 on the sphere centred at
        // -n[0..3] / (2 n[3]).
        let q = Vec3::new(n[0], n[1], n[2]) / (-2.0 * n[3]);
        let p = c + q * scale;
        if !p.is_finite() {
            continue;
        }
        facet_vertex.insert(f.id(), vertices.len() as u32);
        vertices.push(p);
        facets.push(f);
    }
    let mut adjacent = Vec::new();
    let mut incident = Vec::new();
    for (k, f) in facets.iter().enumerate() {
        if let Some(neigh) = f.neighbors() {
            for g in neigh.iter() {
                if let Some(&j) = facet_vertex.get(&g.id())
                    && (k as u32) < j
                {
                    adjacent.push((k as u32, j));
                }
            }
        }
        if let Some(vs) = f.vertices() {
            for v in vs.iter() {
                if let Some(idx) = v.index(&qh) {
                    incident.push((k as u32, idx as u32));
                }
            }
        }
    }
    Ok(RawCells { vertices, adjacent, incident })
}

fn qhull_message(e: &qhull::QhError) -> String {
    match &e.error_message {
        Some(m) => format!("{:?}: {}", e.kind, m.trim()),
        None => format!("{:?}", e.kind),
    }
}

/// Cluster points closer than `tol` (transitively) on a hash grid. Returns, for each input
/// point, the index of its cluster, and the cluster representatives (their means).
fn merge_points(points: &[Vec3], tol: f64) -> (Vec<u32>, Vec<Vec3>) {
    let key = |p: Vec3| ((p.x / tol).floor() as i64, (p.y / tol).floor() as i64, (p.z / tol).floor() as i64);
    let mut grid: FxHashMap<(i64, i64, i64), Vec<u32>> =
        FxHashMap::with_capacity_and_hasher(points.len(), Default::default());
    let mut parent: Vec<u32> = (0..points.len() as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            parent[i as usize] = parent[parent[i as usize] as usize];
            i = parent[i as usize];
        }
        i
    }
    for (i, &p) in points.iter().enumerate() {
        let (kx, ky, kz) = key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = grid.get(&(kx + dx, ky + dy, kz + dz)) {
                        for &j in list {
                            if points[j as usize].metric_distance(&p) <= tol {
                                let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
                                if a != b {
                                    parent[a.max(b) as usize] = a.min(b);
                                }
                            }
                        }
                    }
                }
            }
        }
        grid.entry((kx, ky, kz)).or_default().push(i as u32);
    }
    let mut cluster_of_root: FxHashMap<u32, u32> = Default::default();
    let mut sums: Vec<(Vec3, f64)> = Vec::new();
    let mut rep = vec![0u32; points.len()];
    for i in 0..points.len() {
        let r = find(&mut parent, i as u32);
        let c = *cluster_of_root.entry(r).or_insert_with(|| {
            sums.push((Vec3::zeros(), 0.0));
            (sums.len() - 1) as u32
        });
        rep[i] = c;
        sums[c as usize].0 += points[i];
        sums[c as usize].1 += 1.0;
    }
    (rep, sums.into_iter().map(|(s, n)| s / n).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same diagram from both engines: every vertex of one within 1e-6 of the box
    /// diagonal of a vertex of the other, and as many edges.
    fn same_diagram(sites: &[Vec3], bounds: &Bounds) {
        let a = voronoi_with(sites, bounds, Engine::Insertion).unwrap();
        let b = voronoi_with(sites, bounds, Engine::Qhull).unwrap();
        let tol = 1e-6 * bounds.size().norm();
        for (x, y, name) in [(&a, &b, "insertion"), (&b, &a, "Qhull")] {
            for p in &x.vertices {
                let d = y.vertices.iter().map(|q| q.metric_distance(p)).fold(f64::INFINITY, f64::min);
                assert!(d < tol, "{name} vertex {p:?} is {d:.2e} from the other's");
            }
        }
        assert_eq!(a.vertices.len(), b.vertices.len());
        assert_eq!(a.edges.len(), b.edges.len());
        assert!(a.qhull_ms == 0.0 && a.delaunay_ms > 0.0, "the insertion ran, not the fallback");
    }

    #[test]
    fn insertion_and_qhull_give_the_same_diagram() {
        let mut s = 99u64;
        let mut r = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let b = Bounds { min: Vec3::new(-500.0, -500.0, 60.0), max: Vec3::new(5500.0, 5500.0, 600.0) };
        let random: Vec<Vec3> =
            (0..150).map(|_| Vec3::new(r() * 6000.0 - 500.0, r() * 6000.0 - 500.0, 60.0 + r() * 540.0)).collect();
        same_diagram(&random, &b);
        // A lattice, co-spherical everywhere and coplanar with its mirrors.
        let lattice: Vec<Vec3> = (0..4)
            .flat_map(|i| (0..4).flat_map(move |j| (0..3).map(move |k| Vec3::new(i as f64, j as f64, k as f64))))
            .map(|c| Vec3::new(250.0 + 1200.0 * c.x, 250.0 + 1200.0 * c.y, 150.0 + 150.0 * c.z))
            .collect();
        same_diagram(&lattice, &b);
    }

    fn unit_box() -> Bounds {
        Bounds { min: Vec3::new(0.0, 0.0, 0.0), max: Vec3::new(10.0, 10.0, 10.0) }
    }

    #[test]
    fn single_pair_is_split_by_its_bisector() {
        let v = bounded_voronoi(&[Vec3::new(2.0, 5.0, 5.0), Vec3::new(8.0, 5.0, 5.0)], &unit_box()).unwrap();
        // The bisector plane x = 5 meets the box in a square: 4 corners on it, plus 8 box corners.
        let on_bisector = v.vertices.iter().filter(|p| (p.x - 5.0).abs() < 1e-9).count();
        assert_eq!(on_bisector, 4, "{:?}", v.vertices);
        assert_eq!(v.vertices.len(), 12);
        assert!(v.site_cells.iter().all(|c| c.len() == 8));
    }

    #[test]
    fn lattice_sites_give_no_duplicate_vertices() {
        let mut sites = Vec::new();
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    sites.push(Vec3::new(2.0 + 3.0 * i as f64, 2.0 + 3.0 * j as f64, 2.0 + 3.0 * k as f64));
                }
            }
        }
        let v = bounded_voronoi(&sites, &unit_box()).unwrap();
        for (i, a) in v.vertices.iter().enumerate() {
            for b in &v.vertices[i + 1..] {
                assert!(a.metric_distance(b) > 1e-6, "duplicate vertex {a:?}");
            }
        }
        // Cubic lattice: Voronoi vertices at cell corners 0.5, 3.5, 6.5, 9.5 (+ the box faces).
        assert!(v.vertices.iter().any(|p| p.metric_distance(&Vec3::new(3.5, 3.5, 3.5)) < 1e-6));
        assert!(v.edges.iter().all(|&(a, b)| v.vertices[a as usize].metric_distance(&v.vertices[b as usize]) > 1e-6));
    }

    #[test]
    fn sites_outside_the_box_are_not_mirrored() {
        let inside = [Vec3::new(3.0, 5.0, 5.0), Vec3::new(7.0, 5.0, 5.0)];
        let v = bounded_voronoi(&inside, &unit_box()).unwrap();
        // Two sites near every face except none: 2 originals + 6 mirrors each.
        assert_eq!(v.qhull_points, 2 + 2 * 6);
        let with_outside = [inside[0], inside[1], Vec3::new(5.0, 5.0, -2.0), Vec3::new(5.0, 12.0, 5.0)];
        let v = bounded_voronoi(&with_outside, &unit_box()).unwrap();
        assert_eq!(v.qhull_points, 4 + 2 * 6, "only the two inside sites are mirrored");
        assert!(v.vertices.iter().all(|p| unit_box().contains(*p)));
        // The site below the floor still shapes the diagram: its bisector with the
        // inside sites cuts the box, so its cell has vertices in it.
        assert!(!v.site_cells[2].is_empty());
    }

    #[test]
    fn coplanar_sites_work() {
        let sites: Vec<Vec3> =
            (0..12).map(|i| Vec3::new(1.0 + (i * 7 % 9) as f64, 1.0 + (i * 5 % 8) as f64, 5.0)).collect();
        let v = bounded_voronoi(&sites, &unit_box()).unwrap();
        assert!(!v.edges.is_empty());
        assert!(v.site_cells.iter().all(|c| !c.is_empty()));
    }

    #[test]
    fn every_vertex_is_equidistant_from_its_nearest_sites() {
        let sites: Vec<Vec3> = (0..30)
            .map(|i| {
                let f = i as f64;
                Vec3::new((f * 3.7) % 10.0, (f * 5.3 + 1.0) % 10.0, (f * 2.9 + 2.0) % 10.0)
            })
            .collect();
        let v = bounded_voronoi(&sites, &unit_box()).unwrap();
        for p in &v.vertices {
            let mut d: Vec<f64> = sites.iter().map(|s| s.metric_distance(p)).collect();
            d.sort_by(f64::total_cmp);
            // On a box face a vertex may be equidistant from fewer originals (mirrors count).
            let on_face = (0..3).any(|i| p[i] < 1e-9 || p[i] > 10.0 - 1e-9);
            if !on_face {
                assert!((d[3] - d[0]).abs() < 1e-6 * d[0].max(1.0), "{p:?}: {:?}", &d[..4]);
            }
        }
    }
}
