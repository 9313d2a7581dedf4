//! 3-D Delaunay tetrahedralisation by Bowyer-Watson insertion, on exact predicates.
//!
//! Qhull computes the same triangulation as a 4-D convex hull of the lifted points, a
//! general-dimension algorithm that spends about 30 us per point here (0.5 s for the 17,000
//! points of a 50-UAV / 5000-obstacle field). Insertion in spatial order with a walking
//! point location, and Shewchuk's adaptive-precision `orient3d` / `insphere` (the `robust`
//! crate), does the same in a few microseconds per point.
//!
//! Degeneracy is the hard part of Delaunay code. The planner's sites are full of it: the
//! mirrors of two sites across a box face make an isosceles trapezoid, four co-circular,
//! coplanar points, and lattice fields are co-spherical. The input is therefore moved by a
//! deterministic jitter of [`JITTER_REL`] of its extent, far below any tolerance of the
//! planner, which breaks exact degeneracy (a sliver the jitter creates has its circumcentre
//! on the Voronoi edge of the degenerate set, so the diagram is not changed, only an edge
//! split). Whatever degeneracy survives is detected, not guessed at: a new tetrahedron
//! that is not strictly positively oriented, or a point location that does not end, is
//! [`Degenerate`], and the caller falls back to Qhull.
//!
//! The outer tetrahedron is finite (its corners `SUPER_SCALE` extents away), so the
//! tetrahedra near the convex hull of the input can differ from the true Delaunay ones;
//! the planner's sites are surrounded by their mirrors, and such tetrahedra lie outside
//! the flyable box, whose Voronoi vertices are dropped anyway.

use crate::geometry::Vec3;
use robust::{Coord3D, insphere, orient3d};
use rustc_hash::FxHashMap;

/// Jitter applied to the input, relative to the diagonal of its bounding box.
pub const JITTER_REL: f64 = 1e-12;
/// Corners of the outer tetrahedron, in diagonals of the input's bounding box.
const SUPER_SCALE: f64 = 1e4;
/// A point location longer than this many steps per tetrahedron is a cycle (degeneracy).
const MAX_WALK_PER_TET: usize = 4;
/// No neighbour (a face on the outer tetrahedron) or a dead slot.
pub const NONE: u32 = u32::MAX;

/// The triangulation failed on degenerate input; use another method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("degenerate input for the Delaunay insertion (point {point})")]
pub struct Degenerate {
    pub point: usize,
}

/// The Delaunay tetrahedra of the input points (indices into them), each positively
/// oriented (`orient3d` > 0 on the jittered points), with its neighbour across the face
/// opposite each vertex ([`NONE`] on the convex hull).
#[derive(Debug, Clone, Default)]
pub struct Tetrahedralisation {
    pub tets: Vec<[u32; 4]>,
    pub neighbours: Vec<[u32; 4]>,
    /// The jittered points the tetrahedra were computed on (circumcentres are computed on
    /// these, so that they agree with the predicates).
    pub points: Vec<Vec3>,
}

impl Tetrahedralisation {
    /// Circumcentre of tetrahedron `t` (not finite for a numerically flat one).
    pub fn circumcentre(&self, t: usize) -> Vec3 {
        let [a, b, c, d] = self.tets[t].map(|i| self.points[i as usize]);
        circumcentre(a, b, c, d)
    }
}

/// Centre of the sphere through four points.
pub fn circumcentre(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> Vec3 {
    let (b, c, d) = (b - a, c - a, d - a);
    let (cd, db, bc) = (c.cross(&d), d.cross(&b), b.cross(&c));
    let det = 2.0 * b.dot(&cd);
    a + (cd * b.norm_squared() + db * c.norm_squared() + bc * d.norm_squared()) / det
}

type EdgeMap = FxHashMap<u64, (u32, u8)>;

fn coord(p: Vec3) -> Coord3D<f64> {
    Coord3D { x: p.x, y: p.y, z: p.z }
}

/// A small deterministic generator (the jitter and the walk's face order).
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Interleaved bits of three 21-bit coordinates: points close in space are close in order.
fn morton(x: u32, y: u32, z: u32) -> u64 {
    fn spread(v: u32) -> u64 {
        let mut x = v as u64 & 0x1f_ffff;
        x = (x | x << 32) & 0x1f_0000_0000_ffff;
        x = (x | x << 16) & 0x1f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    }
    spread(x) | spread(y) << 1 | spread(z) << 2
}

struct Builder {
    pts: Vec<Coord3D<f64>>,
    tets: Vec<[u32; 4]>,
    nb: Vec<[u32; 4]>,
    /// Per tetrahedron: the insertion that last visited it, and whether it was in conflict.
    mark: Vec<(u32, bool)>,
    free: Vec<u32>,
    rng: u64,
}

impl Builder {
    fn orient(&self, v: [u32; 4]) -> f64 {
        let p = |i: u32| self.pts[i as usize];
        orient3d(p(v[0]), p(v[1]), p(v[2]), p(v[3]))
    }

    fn in_sphere(&self, t: u32, q: Coord3D<f64>) -> bool {
        let v = self.tets[t as usize];
        let p = |i: u32| self.pts[i as usize];
        insphere(p(v[0]), p(v[1]), p(v[2]), p(v[3]), q) > 0.0
    }

    fn alloc(&mut self, v: [u32; 4]) -> u32 {
        match self.free.pop() {
            Some(t) => {
                self.tets[t as usize] = v;
                self.nb[t as usize] = [NONE; 4];
                self.mark[t as usize] = (u32::MAX, false);
                t
            }
            None => {
                self.tets.push(v);
                self.nb.push([NONE; 4]);
                self.mark.push((u32::MAX, false));
                (self.tets.len() - 1) as u32
            }
        }
    }

    /// The tetrahedron containing `q` (in its closure), walking from `start`.
    fn locate(&mut self, start: u32, q: Coord3D<f64>, point: usize) -> Result<u32, Degenerate> {
        let mut t = start;
        let limit = MAX_WALK_PER_TET * self.tets.len() + 64;
        for _ in 0..limit {
            let v = self.tets[t as usize];
            let rot = (splitmix(&mut self.rng) & 3) as usize;
            let mut next = None;
            for k in 0..4 {
                let i = (k + rot) & 3;
                let mut f = [v[0], v[1], v[2], v[3]].map(|j| self.pts[j as usize]);
                f[i] = q;
                if orient3d(f[0], f[1], f[2], f[3]) < 0.0 {
                    next = Some(self.nb[t as usize][i]);
                    break;
                }
            }
            match next {
                None => return Ok(t),
                Some(NONE) => return Err(Degenerate { point }),
                Some(n) => t = n,
            }
        }
        Err(Degenerate { point })
    }

    /// Insert point `p` (an index into `pts`); returns a live tetrahedron to walk from next.
    #[allow(clippy::too_many_arguments)]
    fn insert(
        &mut self,
        p: u32,
        start: u32,
        stamp: u32,
        stack: &mut Vec<u32>,
        cavity: &mut Vec<u32>,
        boundary: &mut Vec<(u32, u8, u32)>,
        edges: &mut EdgeMap,
    ) -> Result<u32, Degenerate> {
        let q = self.pts[p as usize];
        let t0 = self.locate(start, q, p as usize)?;
        if !self.in_sphere(t0, q) {
            // On a vertex of its tetrahedron: a duplicate point, which has no cell.
            return Ok(t0);
        }
        stack.clear();
        cavity.clear();
        boundary.clear();
        stack.push(t0);
        self.mark[t0 as usize] = (stamp, true);
        while let Some(t) = stack.pop() {
            cavity.push(t);
            for i in 0..4u8 {
                let n = self.nb[t as usize][i as usize];
                if n == NONE {
                    boundary.push((t, i, NONE));
                    continue;
                }
                let (s, inside) = self.mark[n as usize];
                if s == stamp {
                    if !inside {
                        boundary.push((t, i, n));
                    }
                    continue;
                }
                let inside = self.in_sphere(n, q);
                self.mark[n as usize] = (stamp, inside);
                if inside {
                    stack.push(n);
                } else {
                    boundary.push((t, i, n));
                }
            }
        }
        // The cavity's slots are freed only once the new tetrahedra are linked: a slot
        // reused meanwhile would make an outside neighbour's pointer to it ambiguous.
        edges.clear();
        let mut last = NONE;
        for &(t, i, n) in boundary.iter() {
            let mut v = self.tets[t as usize];
            v[i as usize] = p;
            if self.orient(v) <= 0.0 {
                return Err(Degenerate { point: p as usize });
            }
            let nt = self.alloc(v);
            self.nb[nt as usize][i as usize] = n;
            if n != NONE {
                let back = &mut self.nb[n as usize];
                if let Some(j) = back.iter().position(|&x| x == t) {
                    back[j] = nt;
                }
            }
            for j in 0..4u8 {
                if j == i {
                    continue;
                }
                // The face opposite v[j] holds p and the two other vertices of the old face.
                let (mut a, mut b) = (NONE, NONE);
                for (k, &x) in v.iter().enumerate() {
                    if k as u8 != i && k as u8 != j {
                        if a == NONE {
                            a = x;
                        } else {
                            b = x;
                        }
                    }
                }
                let key = (a.min(b) as u64) << 32 | a.max(b) as u64;
                match edges.remove(&key) {
                    Some((other, f)) => {
                        self.nb[nt as usize][j as usize] = other;
                        self.nb[other as usize][f as usize] = nt;
                    }
                    None => {
                        edges.insert(key, (nt, j));
                    }
                }
            }
            last = nt;
        }
        if !edges.is_empty() {
            return Err(Degenerate { point: p as usize });
        }
        self.free.extend(cavity.iter().copied());
        Ok(last)
    }
}

/// The Delaunay tetrahedralisation of `points` (duplicates get no tetrahedron).
pub fn tetrahedralise(points: &[Vec3]) -> Result<Tetrahedralisation, Degenerate> {
    let n = points.len();
    if n < 4 {
        return Err(Degenerate { point: 0 });
    }
    let (mut lo, mut hi) = (points[0], points[0]);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let diag = (hi - lo).norm().max(1e-9);
    let mut rng = 0x5EED_u64;
    let mut unit = || (splitmix(&mut rng) >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    let jittered: Vec<Vec3> =
        points.iter().map(|p| p + Vec3::new(unit(), unit(), unit()) * (2.0 * JITTER_REL * diag)).collect();

    // Insertion order: along a Morton curve over the bounding box.
    let cell = (hi - lo) / ((1u32 << 21) - 1) as f64;
    let q =
        |x: f64, l: f64, c: f64| if c > 0.0 { ((x - l) / c).clamp(0.0, ((1u32 << 21) - 1) as f64) as u32 } else { 0 };
    let mut order: Vec<(u64, u32)> = jittered
        .iter()
        .enumerate()
        .map(|(i, p)| (morton(q(p.x, lo.x, cell.x), q(p.y, lo.y, cell.y), q(p.z, lo.z, cell.z)), i as u32))
        .collect();
    order.sort_unstable();

    let centre = (lo + hi) * 0.5;
    let s = SUPER_SCALE * diag;
    let corners =
        [Vec3::new(1.0, 1.0, 1.0), Vec3::new(1.0, -1.0, -1.0), Vec3::new(-1.0, 1.0, -1.0), Vec3::new(-1.0, -1.0, 1.0)];
    let mut pts: Vec<Coord3D<f64>> = jittered.iter().map(|&p| coord(p)).collect();
    pts.extend(corners.iter().map(|&c| coord(centre + c * s)));
    let mut b = Builder { pts, tets: Vec::new(), nb: Vec::new(), mark: Vec::new(), free: Vec::new(), rng: 0xC0FFEE };
    let n32 = n as u32;
    let mut sup = [n32, n32 + 1, n32 + 2, n32 + 3];
    if b.orient(sup) < 0.0 {
        sup.swap(0, 1);
    }
    b.tets.reserve(7 * n);
    let mut last = b.alloc(sup);
    let (mut stack, mut cavity, mut boundary) = (Vec::new(), Vec::new(), Vec::new());
    let mut edges = EdgeMap::default();
    for (stamp, &(_, i)) in order.iter().enumerate() {
        last = b.insert(i, last, stamp as u32, &mut stack, &mut cavity, &mut boundary, &mut edges)?;
    }

    // The finite tetrahedra, renumbered.
    let mut dead = vec![false; b.tets.len()];
    for &t in &b.free {
        dead[t as usize] = true;
    }
    let mut index = vec![NONE; b.tets.len()];
    let mut out = Tetrahedralisation { points: jittered, ..Default::default() };
    for (t, v) in b.tets.iter().enumerate() {
        if !dead[t] && v.iter().all(|&x| x < n32) {
            index[t] = out.tets.len() as u32;
            out.tets.push(*v);
        }
    }
    for (t, nb) in b.nb.iter().enumerate() {
        if index[t] != NONE {
            out.neighbours.push(nb.map(|x| if x == NONE { NONE } else { index[x as usize] }));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || (splitmix(&mut s) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Every tetrahedron positive, neighbours symmetric, and no point strictly inside any
    /// circumsphere (checked exactly on the jittered points).
    fn check_delaunay(t: &Tetrahedralisation) {
        let c = |i: u32| coord(t.points[i as usize]);
        for (k, v) in t.tets.iter().enumerate() {
            assert!(orient3d(c(v[0]), c(v[1]), c(v[2]), c(v[3])) > 0.0, "tet {k} not positive");
            for (i, &n) in t.neighbours[k].iter().enumerate() {
                if n == NONE {
                    continue;
                }
                let back = t.neighbours[n as usize];
                assert!(back.contains(&(k as u32)), "neighbours of {k} and {n} not symmetric");
                // They share the face opposite v[i].
                let face: Vec<u32> = (0..4).filter(|&j| j != i).map(|j| v[j]).collect();
                assert!(face.iter().all(|x| t.tets[n as usize].contains(x)), "tets {k}, {n} share no face");
            }
            for p in 0..t.points.len() as u32 {
                if !v.contains(&p) {
                    assert!(insphere(c(v[0]), c(v[1]), c(v[2]), c(v[3]), c(p)) <= 0.0, "point {p} inside tet {k}");
                }
            }
        }
    }

    /// The volume of the tetrahedra is the volume of the convex hull (a cube's, here).
    fn volume(t: &Tetrahedralisation) -> f64 {
        t.tets
            .iter()
            .map(|v| {
                let [a, b, c, d] = v.map(|i| t.points[i as usize]);
                (b - a).dot(&(c - a).cross(&(d - a))).abs() / 6.0
            })
            .sum()
    }

    #[test]
    fn random_points_give_a_delaunay_tetrahedralisation() {
        let mut r = lcg(7);
        let pts: Vec<Vec3> = (0..300).map(|_| Vec3::new(r(), r(), r()) * 100.0).collect();
        let t = tetrahedralise(&pts).unwrap();
        check_delaunay(&t);
        assert!(t.tets.len() > 300 * 5, "{} tets", t.tets.len());
    }

    #[test]
    fn a_lattice_co_spherical_everywhere_is_triangulated_and_fills_its_hull() {
        let mut pts = Vec::new();
        for x in 0..6 {
            for y in 0..6 {
                for z in 0..6 {
                    pts.push(Vec3::new(x as f64, y as f64, z as f64) * 10.0);
                }
            }
        }
        let t = tetrahedralise(&pts).unwrap();
        check_delaunay(&t);
        // Every unit cube is filled: the hull's volume (50^3), to the jitter.
        assert!((volume(&t) - 125_000.0).abs() < 1e-3, "volume {}", volume(&t));
        // Every circumcentre is a cube's centre, or (a sliver the jitter made of four
        // co-circular points of a square) on the Voronoi edge through that square: at
        // least two of its coordinates are a cube centre's.
        let mut centres = 0;
        for k in 0..t.tets.len() {
            let c = t.circumcentre(k);
            let on = [c.x, c.y, c.z].iter().filter(|a| ((*a / 10.0).rem_euclid(1.0) - 0.5).abs() < 1e-4).count();
            assert!(on >= 2, "circumcentre {c:?}");
            centres += usize::from(on == 3);
        }
        assert!(centres > t.tets.len() / 2, "{centres} of {} at cube centres", t.tets.len());
    }

    #[test]
    fn mirrored_coplanar_points_and_duplicates_are_handled() {
        // Sites on one plane with their mirrors across two parallel planes (co-circular
        // trapezoids everywhere), and every point twice (the jitter tells the two apart:
        // both are vertices, a degenerate cell between them).
        let mut r = lcg(11);
        let mut pts = Vec::new();
        for _ in 0..60 {
            let (x, y) = (r() * 100.0, r() * 100.0);
            for z in [50.0, -50.0, 150.0] {
                pts.push(Vec3::new(x, y, z));
                pts.push(Vec3::new(x, y, z));
            }
        }
        let t = tetrahedralise(&pts).unwrap();
        check_delaunay(&t);
        let used: std::collections::HashSet<u32> = t.tets.iter().flatten().copied().collect();
        assert_eq!(used.len(), 360, "every point is a vertex");
    }

    #[test]
    fn circumcentre_is_equidistant() {
        let (a, b, c, d) =
            (Vec3::new(0.0, 0.0, 0.0), Vec3::new(3.0, 0.0, 0.0), Vec3::new(0.0, 4.0, 0.0), Vec3::new(0.0, 0.0, 5.0));
        let o = circumcentre(a, b, c, d);
        let r = (o - a).norm();
        for p in [b, c, d] {
            assert!(((o - p).norm() - r).abs() < 1e-12);
        }
    }
}
