//! A route search that flies the aircraft's turns (autopilot guidance, dense 3-D fields).
//!
//! Where every route the band search ([`super::bands`]) finds through a dense field's
//! Voronoi nodes threads legs shorter than the autopilot's turns need (the smoother flies a
//! loop of the turn radius there, through the spheres beside the route), this search plans
//! the ground track itself from the aircraft's turns: a hybrid A* (Dolgov, Thrun, Montemerlo
//! & Diebel, "Path Planning for Autonomous Vehicles in Unknown Semi-structured Environments",
//! 2010) whose moves are a straight step and a left and right arc of [`TURN_STEP_RAD`] on
//! the turn radius (with [`RADIUS_SLACK`] in hand), from the UAV's position on its course.
//! Like a band label, a search state carries the set of altitudes the aircraft can be at
//! there within its gradients and clear of the obstacles ([`BandField::forward`]). The
//! goal is reached by one more turn toward the target and a straight line into it that
//! reaches the target's altitude (the Dubins CS path, tried from the states nearest the
//! target so far and those within [`FINAL_TRY_M`]).
//!
//! The route handed out is a polyline whose corners are the tangent points' meetings of
//! each run of arcs, [`CORNER_MAX_RAD`] at most per corner, so the smoother's turn at each
//! corner (on the turn radius, a little tighter than the search's) flies within a few
//! metres of the searched arcs and fits on the legs between.

use super::bands::{BandField, Leg, Open};
use crate::geometry::Vec3;
use crate::plan::flyable::altitudes::{self, Set};
use crate::plan::flyable::profile::PROFILE_EXTRA_MARGIN_M;
use rustc_hash::FxHashMap;
use std::collections::BinaryHeap;
use std::f64::consts::{PI, TAU};

/// Heading change of one arc move, rad (15 degrees).
pub const TURN_STEP_RAD: f64 = PI / 12.0;
/// The search's arcs are this share wider than the smoother's turn radius: the corners
/// then leave room on every leg for the smoother's turns (which are tighter, so they cut a
/// little inside the searched arcs: [`TURN_EXTRA_MARGIN_M`]).
pub const RADIUS_SLACK: f64 = 0.05;
/// Largest heading change at one corner of the route handed out, rad: the polyline's corner
/// is then within `R (1 / cos 7.5 deg - 1)`, 0.9 % of the radius, of the arc it stands for.
pub const CORNER_MAX_RAD: f64 = TURN_STEP_RAD;
/// Clearance the search keeps beyond the band field's (and the profile's margin): the
/// smoother's tighter turns and the polyline's corners stray this little from the arcs.
pub const TURN_EXTRA_MARGIN_M: f64 = 8.0;
/// Side of a cell of the search's closed set, metres (with the heading, one of the
/// `2 pi / TURN_STEP_RAD` headings the moves reach).
pub const CELL_M: f64 = 20.0;
/// Weight of the heuristic (the straight ground distance to the target): above 1 the search
/// is greedier, and a route at most this much longer than the shortest is accepted.
pub const HEURISTIC_WEIGHT: f64 = 1.3;
/// States expanded before the search gives up.
pub const MAX_TURN_EXPANSIONS: usize = 200_000;
/// Within this ground distance of the target every expanded state tries the final turn and
/// line, metres; farther, only a state nearer than every one before.
pub const FINAL_TRY_M: f64 = 600.0;
/// Altitude pieces narrower than this do not make a state worth expanding again, metres.
const SLIVER_M: f64 = 0.5;

/// One move of a route: a straight line (`turn` 0) or an arc (`turn` > 0 left, < 0 right,
/// its heading change in rad) of ground length `length` from a pose.
#[derive(Debug, Clone)]
struct Move {
    from: Pose,
    turn: f64,
    length: f64,
}

#[derive(Debug, Clone, Copy)]
struct Pose {
    x: f64,
    y: f64,
    /// Ground course, rad from east, counter-clockwise.
    heading: f64,
}

impl Pose {
    fn dir(&self) -> (f64, f64) {
        (self.heading.cos(), self.heading.sin())
    }

    /// Where the move `turn`, `length` (on circles of `radius`) from here ends, with its
    /// points every [`super::bands::BAND_STEP_M`] on the way (the end last).
    fn fly(&self, turn: f64, length: f64, radius: f64) -> (Pose, Vec<(f64, f64)>) {
        let steps = (length / super::bands::BAND_STEP_M).ceil().max(1.0) as usize;
        let at = |t: f64| -> Pose {
            let s = length * t;
            if turn == 0.0 {
                let (ux, uy) = self.dir();
                return Pose { x: self.x + ux * s, y: self.y + uy * s, heading: self.heading };
            }
            let side = turn.signum();
            let (ux, uy) = self.dir();
            // Centre to the left (side 1) or right (-1) of the course.
            let (cx, cy) = (self.x - side * uy * radius, self.y + side * ux * radius);
            let h = self.heading + side * s / radius;
            Pose { x: cx + side * h.sin() * radius, y: cy - side * h.cos() * radius, heading: h }
        };
        let pts = (1..=steps).map(|k| at(k as f64 / steps as f64)).map(|p| (p.x, p.y)).collect();
        (at(1.0), pts)
    }
}

/// The way a move turns: 1 left, -1 right, 0 straight (`f64::signum` says 1 for a
/// straight move's 0).
fn side(turn: f64) -> i32 {
    if turn > 0.0 {
        1
    } else if turn < 0.0 {
        -1
    } else {
        0
    }
}

/// A route the turn search found: its waypoints (the UAV's position, the corners, the
/// target) at altitudes within the gradients, and how many states the search expanded.
#[derive(Debug, Clone)]
pub struct TurnRoute {
    pub waypoints: Vec<Vec3>,
    pub expanded: usize,
}

struct State {
    pose: Pose,
    /// Heading index (moves change it by one).
    k: i32,
    cost: f64,
    set: Set,
    parent: u32,
    turn: f64,
}

/// The search in one field: the band field's obstacles, box and gradients, the turn
/// radius of the smoother's widest turns.
struct Search<'a> {
    field: &'a BandField<'a>,
    /// Radius of the searched arcs (the turn radius and [`RADIUS_SLACK`]).
    radius: f64,
    margin: f64,
    floor_ceil: (f64, f64),
}

impl Search<'_> {
    /// The free altitudes at `pts` (a move from `a` whose points all lie within `spread` of
    /// the chord to its last point).
    fn leg(&self, a: (f64, f64), pts: &[(f64, f64)], spread: f64) -> Option<Leg> {
        let b = *pts.last()?;
        let bounds = self.field.bounds;
        let inside =
            |&(x, y): &(f64, f64)| x >= bounds.min.x && x <= bounds.max.x && y >= bounds.min.y && y <= bounds.max.y;
        if !pts.iter().all(inside) {
            return None;
        }
        let (av, bv) = (Vec3::new(a.0, a.1, 0.0), Vec3::new(b.0, b.1, 0.0));
        let near = self.field.obstacles.ground_leg(av, bv, self.margin + spread);
        let len = (bv - av).norm();
        let (ux, uy) = if len > 0.0 { ((b.0 - a.0) / len, (b.1 - a.1) / len) } else { (0.0, 0.0) };
        let mut prev = a;
        let leg = pts
            .iter()
            .map(|&(x, y)| {
                let ds = (x - prev.0).hypot(y - prev.1);
                prev = (x, y);
                let d = ((x - a.0) * ux + (y - a.1) * uy).clamp(0.0, len);
                let obstacles = self.field.obstacles;
                (ds, altitudes::free_set(obstacles, near.at(d), (x, y), self.margin, self.floor_ceil))
            })
            .collect();
        Some(leg)
    }

    /// The altitudes reached flying `turn`, `length` from `pose` at `set`, with the move's end
    /// and its free altitudes.
    fn step(&self, pose: &Pose, set: &Set, turn: f64, length: f64) -> Option<(Pose, Set, Leg)> {
        let (end, pts) = pose.fly(turn, length, self.radius);
        // An arc's points are at most its sagitta from its chord.
        let spread = if turn == 0.0 { 0.0 } else { self.radius * (1.0 - (turn.abs() / 2.0).cos()) };
        let leg = self.leg((pose.x, pose.y), &pts, spread)?;
        let next = self.field.forward(set, &leg);
        (!next.is_empty()).then_some((end, next, leg))
    }

    /// The final turn toward `target` from `pose` and the line into it (the CS Dubins path
    /// on the side the target is on), as moves, if the target is outside the turn circle.
    fn final_moves(&self, pose: &Pose, target: (f64, f64)) -> Option<Vec<(f64, f64)>> {
        let r = self.radius;
        let (ux, uy) = pose.dir();
        let (dx, dy) = (target.0 - pose.x, target.1 - pose.y);
        let cross = ux * dy - uy * dx;
        let ahead = ux * dx + uy * dy;
        if cross.abs() < 1e-9 * (dx.hypot(dy) + 1.0) && ahead > 0.0 {
            return Some(vec![(0.0, dx.hypot(dy))]);
        }
        let side = if cross >= 0.0 { 1.0 } else { -1.0 };
        let (cx, cy) = (pose.x - side * uy * r, pose.y + side * ux * r);
        let (tx, ty) = (target.0 - cx, target.1 - cy);
        let dist = tx.hypot(ty);
        if dist <= r * (1.0 + 1e-9) {
            return None;
        }
        // The tangent point: the course there points at the target.
        let beta = ty.atan2(tx);
        let gamma = (r / dist).acos();
        let phi = beta - side * gamma;
        let phi0 = (pose.y - cy).atan2(pose.x - cx);
        let sweep = (side * (phi - phi0)).rem_euclid(TAU);
        let (qx, qy) = (cx + r * phi.cos(), cy + r * phi.sin());
        let line = (target.0 - qx).hypot(target.1 - qy);
        Some(vec![(side * sweep, r * sweep), (0.0, line)])
    }

    /// The final moves from state `s` checked: the altitudes reach the target's.
    fn finish(&self, s: &State, target: Vec3) -> Option<Vec<(f64, f64, Leg)>> {
        let moves = self.final_moves(&s.pose, (target.x, target.y))?;
        let (mut pose, mut set) = (s.pose, s.set.clone());
        let mut out = Vec::new();
        for (turn, length) in moves {
            if length < 1e-9 {
                continue;
            }
            let (end, next, leg) = self.step(&pose, &set, turn, length)?;
            out.push((turn, length, leg));
            (pose, set) = (end, next);
        }
        altitudes::contains(&set, target.z).then_some(out)
    }
}

/// The shortest-found route from `start` on ground course `course` to `target` whose
/// ground track is lines and arcs of `turn_radius` (with [`RADIUS_SLACK`]) and which the
/// aircraft can fly within `field`'s gradients clear of its obstacles (the band field's
/// clearance, [`PROFILE_EXTRA_MARGIN_M`] and [`TURN_EXTRA_MARGIN_M`]); `None` if the search
/// finds none within [`MAX_TURN_EXPANSIONS`].
pub fn turn_route(field: &BandField, turn_radius: f64, start: Vec3, course: Vec3, target: Vec3) -> Option<TurnRoute> {
    let (f, c) = (field.bounds.min.z, field.bounds.max.z);
    let search = Search {
        field,
        radius: turn_radius * (1.0 + RADIUS_SLACK),
        margin: field.clearance + PROFILE_EXTRA_MARGIN_M + TURN_EXTRA_MARGIN_M,
        floor_ceil: (if f.is_finite() { f } else { -1e9 }, if c.is_finite() { c } else { 1e9 }),
    };
    let step_len = search.radius * TURN_STEP_RAD;
    let headings = (TAU / TURN_STEP_RAD).round() as i32;
    let h = |p: &Pose| (target.x - p.x).hypot(target.y - p.y);
    // The run the height change to the target's still needs, at the gradients.
    let climb_run = |set: &Set| {
        let near = altitudes::nearest(set, target.z);
        let dz = target.z - near;
        if dz > 0.0 { dz / field.slopes.climb } else { -dz / field.slopes.sink }
    };
    let estimate = |p: &Pose, set: &Set| h(p).max(climb_run(set));
    let start_pose = Pose { x: start.x, y: start.y, heading: course.y.atan2(course.x) };
    let mut states =
        vec![State { pose: start_pose, k: 0, cost: 0.0, set: vec![(start.z, start.z)], parent: u32::MAX, turn: 0.0 }];
    let mut covered: FxHashMap<(i64, i64, i32), Set> = FxHashMap::default();
    let mut open = BinaryHeap::new();
    open.push(Open { f: HEURISTIC_WEIGHT * estimate(&start_pose, &states[0].set), label: 0 });
    let mut nearest = f64::INFINITY;
    let mut expanded = 0usize;
    let (end, last) = loop {
        let Open { label: id, .. } = open.pop()?;
        expanded += 1;
        if expanded > MAX_TURN_EXPANSIONS {
            return None;
        }
        let s = &states[id as usize];
        let to_go = h(&s.pose);
        if to_go < FINAL_TRY_M || to_go < nearest {
            nearest = nearest.min(to_go);
            if let Some(last) = search.finish(s, target) {
                break (id, last);
            }
        }
        let (pose, k, cost, set) = (s.pose, s.k, s.cost, s.set.clone());
        for turn in [0.0, TURN_STEP_RAD, -TURN_STEP_RAD] {
            let Some((next_pose, next, _)) = search.step(&pose, &set, turn, step_len) else { continue };
            let nk = (k + side(turn)).rem_euclid(headings);
            let cell = ((next_pose.x / CELL_M).floor() as i64, (next_pose.y / CELL_M).floor() as i64, nk);
            let seen = covered.entry(cell).or_default();
            let fresh = altitudes::minus(&next, seen, SLIVER_M);
            if fresh.is_empty() {
                continue;
            }
            *seen = altitudes::union(seen, &next);
            let nid = states.len() as u32;
            let c = cost + step_len;
            states.push(State { pose: next_pose, k: nk, cost: c, set: next, parent: id, turn });
            open.push(Open { f: c + HEURISTIC_WEIGHT * estimate(&next_pose, &states[nid as usize].set), label: nid });
        }
    };
    // The moves from the start, then the final ones.
    let mut chain = Vec::new();
    let mut cur = end;
    while states[cur as usize].parent != u32::MAX {
        chain.push(cur);
        cur = states[cur as usize].parent;
    }
    chain.reverse();
    let mut moves: Vec<Move> = chain
        .iter()
        .map(|&id| {
            let s = &states[id as usize];
            Move { from: states[s.parent as usize].pose, turn: s.turn, length: step_len }
        })
        .collect();
    let mut pose = states[end as usize].pose;
    for (turn, length, _) in &last {
        moves.push(Move { from: pose, turn: *turn, length: *length });
        pose = pose.fly(*turn, *length, search.radius).0;
    }
    let waypoints = corners(&search, &moves, start, target)?;
    Some(TurnRoute { waypoints, expanded })
}

/// The route's waypoints from its moves: the UAV's position, per run of arcs turning one
/// way the meeting of the tangents of each piece of at most [`CORNER_MAX_RAD`], the target;
/// at altitudes the aircraft can fly them at (forward from the start's, backward from the
/// target's, toward the straight ramp between).
fn corners(search: &Search, moves: &[Move], start: Vec3, target: Vec3) -> Option<Vec<Vec3>> {
    // Runs of arcs the same way, as (first move, last move + 1).
    let mut runs = Vec::new();
    let mut i = 0;
    while i < moves.len() {
        if moves[i].turn == 0.0 {
            i += 1;
            continue;
        }
        let j = (i..moves.len()).find(|&j| side(moves[j].turn) != side(moves[i].turn)).unwrap_or(moves.len());
        runs.push((i, j));
        i = j;
    }
    // Each run cut into pieces of at most CORNER_MAX_RAD: (pose at the piece's start,
    // heading change, ground distance from the start there).
    let mut pieces = Vec::new();
    let mut s_at = vec![0.0];
    for m in moves {
        s_at.push(s_at.last().expect("the start") + m.length);
    }
    for (i, j) in runs {
        let total: f64 = moves[i..j].iter().map(|m| m.turn).sum();
        let n = (total.abs() / CORNER_MAX_RAD - 1e-9).ceil().max(1.0) as usize;
        let each = total / n as f64;
        let length = moves[i..j].iter().map(|m| m.length).sum::<f64>() / n as f64;
        let mut pose = moves[i].from;
        for p in 0..n {
            pieces.push((pose, each, s_at[i] + length * (p as f64 + 0.5)));
            pose = pose.fly(each, length, search.radius).0;
        }
    }
    let total = s_at.last().copied().unwrap_or(0.0).max(f64::MIN_POSITIVE);
    // Altitudes: the sets along the moves, forward and backward.
    let mut legs = Vec::with_capacity(moves.len());
    let mut fwd: Vec<Set> = vec![vec![(start.z, start.z)]];
    for m in moves {
        let (_, next, leg) = search.step(&m.from, fwd.last().expect("the start"), m.turn, m.length)?;
        legs.push(leg);
        fwd.push(next);
    }
    let n = fwd.len();
    let mut back = fwd.clone();
    back[n - 1] = vec![(target.z, target.z)];
    for j in (0..n - 1).rev() {
        let b = altitudes::meet(&search.field.backward(&back[j + 1], &legs[j]), &fwd[j]);
        back[j] = if b.is_empty() { fwd[j].clone() } else { b };
    }
    let mut z = vec![start.z];
    for j in 1..n {
        let reach = altitudes::meet(&search.field.forward(&vec![(z[j - 1], z[j - 1])], &legs[j - 1]), &back[j]);
        let want = start.z + (target.z - start.z) * s_at[j] / total;
        z.push(altitudes::nearest(if reach.is_empty() { &back[j] } else { &reach }, want));
    }
    let z_at = |s: f64| {
        let j = s_at.partition_point(|&v| v < s).clamp(1, n - 1);
        let t = ((s - s_at[j - 1]) / (s_at[j] - s_at[j - 1]).max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
        z[j - 1] + (z[j] - z[j - 1]) * t
    };
    let mut out = vec![start];
    for (pose, turn, s) in pieces {
        let t = search.radius * (turn.abs() / 2.0).tan();
        let (ux, uy) = pose.dir();
        out.push(Vec3::new(pose.x + ux * t, pose.y + uy * t, z_at(s)));
    }
    out.push(target);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ObstacleIndex;
    use crate::plan::flyable::envelope::SlopeLimits;
    use crate::scenario::{Aircraft, Bounds};
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// The final turn and line end on the target, on the course into it, from any pose
    /// with the target outside its turn circle.
    #[test]
    fn the_final_turn_and_line_end_on_the_target() {
        let obstacles = ObstacleIndex::new(Vec::new());
        let aircraft = Aircraft::default();
        let field = BandField {
            obstacles: &obstacles,
            bounds: &Bounds::UNBOUNDED,
            clearance: 15.0,
            slopes: SlopeLimits::of(&aircraft),
            turns: None,
        };
        let search = Search { field: &field, radius: 150.0, margin: 20.0, floor_ceil: (-1e9, 1e9) };
        let mut rng = StdRng::seed_from_u64(5);
        let mut tried = 0;
        for _ in 0..500 {
            let pose = Pose {
                x: rng.gen_range(-500.0..500.0),
                y: rng.gen_range(-500.0..500.0),
                heading: rng.gen_range(-PI..PI),
            };
            let target = (rng.gen_range(-800.0..800.0), rng.gen_range(-800.0..800.0));
            let Some(moves) = search.final_moves(&pose, target) else { continue };
            tried += 1;
            let mut p = pose;
            for &(turn, length) in &moves {
                p = p.fly(turn, length, search.radius).0;
            }
            assert!((p.x - target.0).hypot(p.y - target.1) < 1e-6, "{pose:?} to {target:?}: ends at {p:?}");
            let last = moves.last().unwrap();
            assert_eq!(last.0, 0.0, "a line last");
        }
        assert!(tried > 400, "{tried}");
    }
}
