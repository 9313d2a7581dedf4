//! Arrival geometry (issue 20): where each UAV arrives, so that no two arrive at one point.
//!
//! * `ring`: points on a circle round the target at its altitude, neighbours at least
//!   [`RING_SPACING_SHARE`] more than `separation_m` apart, the circle never tighter than
//!   the orbit every aircraft can loiter on afterwards ([`ORBIT_TURN_RADII`] of its widest
//!   turn) and grown ([`RING_GROWTH`]) until enough points are free: a grid of
//!   [`RING_GRID_PER_SPACING`] points per spacing, the free ones picked going round. A
//!   `tangent` arrival flies through its point along the circle, counter-clockwise seen
//!   from above (the course of the after-arrival orbit); an `inbound` one towards the
//!   target. Each point has an entry [`ENTRY_TURN_RADII`] (else [`SHORT_ENTRY_TURN_RADII`])
//!   turn radii before it on that course, so every route ends on one straight leg flown on
//!   the arrival course.
//! * `stack`: the target's ground point, at altitudes [`STACK_MARGIN_M`] more than
//!   `vertical_separation_m` apart, centred on the target's (shifted to fit the box), each
//!   on a level final leg.
//! * `point`: the target itself for everyone (the paper's case).
//!
//! Which UAV takes which point is an assignment over the points that makes the longest
//! flight shortest (a bottleneck assignment, then the least total among those: Hungarian
//! method), on each UAV's best route with its end moved to the point; for a ring over a few
//! rotations of the grid too. The route of every candidate is then rewritten to end at its
//! UAV's point ([`rewrite`]): from its last vertex that sees the entry in the clear, the
//! entry, then the point. Points a conflict took from a UAV ([`Avoid`]) are not assigned.
//!
//! Part of the pipeline (`plan`): may import `geometry`, `scenario` and the rooms of `plan`.

use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::envelope::{self, SlopeLimits};
use crate::plan::flyable::field::leg_is_clear;
use crate::plan::flyable::turn_radius::min_turn_radius;
use crate::scenario::{Aircraft, ArrivalCourse, ArrivalGeometry, ArrivalSettings, Bounds, Scenario};
use std::f64::consts::TAU;

/// Least ring radius, in widest turn radii of any UAV (at its fastest airspeed): the orbit
/// after the arrival (NAV_LOITER_UNLIM round the target on the ring) is one every aircraft
/// can hold.
pub const ORBIT_TURN_RADII: f64 = 1.0;
/// Length of the straight final leg into a ring point, in the UAV's widest turn radii: the
/// turn onto the arrival course and the autopilot's settling on the line fit before it.
pub const ENTRY_TURN_RADII: f64 = 2.0;
/// Rotations of the ring tried over one spacing of its points (at most; fewer for many
/// UAVs, at least [`MIN_RING_ROTATIONS`]), for the assignment.
pub const RING_ROTATIONS: usize = 36;
/// Grid points round the ring per least spacing of its points: where obstacles or the box
/// take some points, the others need not be evenly spaced.
pub const RING_GRID_PER_SPACING: usize = 4;
/// Least rotations of the ring tried.
pub const MIN_RING_ROTATIONS: usize = 4;
/// Share above `separation_m` that neighbouring ring points are spaced: the aircraft fly
/// into them at different airspeeds, so on the last seconds of their final legs a faster
/// one closes on the one ahead of it.
pub const RING_SPACING_SHARE: f64 = 0.25;
/// Route vertices (counted back from the one before the target) whose legs to a point's
/// entry the assignment's cost tries.
const TAIL_VERTICES: usize = 4;

/// A point a UAV must not be assigned (after a conflict there): none within
/// [`AVOID_RADIUS_SHARE`] of `separation_m` of `point`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Avoid {
    pub uav: usize,
    pub point: Vec3,
}

/// What a plan's arrivals are assigned again under after conflicts (`plandoc::apart`):
/// points some UAVs must not take, candidates some must not fly.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Constraints {
    pub avoid: Vec<Avoid>,
    /// (UAV, index of the candidate in the waypoint stage's list) not to fly; a UAV keeps
    /// its last candidate whatever this says.
    pub dropped: Vec<(usize, usize)>,
}

/// Share of `separation_m` round an avoided point where no point is assigned to its UAV.
pub const AVOID_RADIUS_SHARE: f64 = 0.5;

/// One UAV's arrival.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    /// Where it arrives at the common time.
    pub point: Vec3,
    /// The start of its straight final leg (`None`: no course is asked, the route goes
    /// into the point from wherever it comes).
    pub entry: Option<Vec3>,
}

impl Slot {
    /// Its arrival course (unit, level) where one is asked.
    pub fn course(&self) -> Option<Vec3> {
        self.entry.map(|e| {
            let d = self.point - e;
            Vec3::new(d.x, d.y, 0.0).normalize()
        })
    }
}

/// Every UAV's arrival (in the scenario's UAV order) and the geometry it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrivals {
    pub geometry: ArrivalGeometry,
    pub course: ArrivalCourse,
    pub slots: Vec<Slot>,
    /// The ring's radius (a ring of two or more UAVs).
    pub ring_radius_m: Option<f64>,
}

impl Arrivals {
    /// Everyone at `target` (the `point` geometry, or a single UAV).
    pub fn point(settings: &ArrivalSettings, target: Vec3, n: usize) -> Arrivals {
        Arrivals {
            geometry: settings.geometry,
            course: settings.course,
            slots: vec![Slot { point: target, entry: None }; n],
            ring_radius_m: None,
        }
    }

    /// Whether every UAV arrives at the target itself.
    pub fn is_point(&self) -> bool {
        self.ring_radius_m.is_none() && self.slots.windows(2).all(|w| w[0].point == w[1].point)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArrivalError {
    #[error(
        "no ring of {n} arrival points {separation_m} m apart fits around the target: on every circle up to {radius_m:.1} m and every rotation of it, fewer points than UAVs are clear of the obstacles by the clearance and inside the box with a final leg of {entry_m:.0} m (at best {free} points)"
    )]
    RingBlocked { n: usize, separation_m: f64, radius_m: f64, entry_m: f64, free: usize },
    #[error(
        "a stack of {n} arrival altitudes {vertical_m} m apart needs {needed_m:.1} m of height over the target, the box leaves {room_m:.1} m ({low:.1} to {high:.1} m)"
    )]
    StackTooTall { n: usize, vertical_m: f64, needed_m: f64, room_m: f64, low: f64, high: f64 },
    #[error(
        "the stack's arrival altitude {z:.1} m over the target is closer than the clearance to obstacle {obstacle}"
    )]
    StackBlocked { z: f64, obstacle: usize },
    #[error(
        "UAV {uav}: no candidate route reaches its arrival point {point:?} (the final leg from {entry:?}) in the clear"
    )]
    Unreachable { uav: String, point: [f64; 3], entry: [f64; 3] },
}

/// The widest turn radius of `a` (at its fastest airspeed).
pub fn widest_turn_radius(a: &Aircraft) -> f64 {
    let v = a.max_airspeed_mps.max(a.airspeed_mps);
    let r = if envelope::is_flat(a) { envelope::flat_turn_radius(a, v).ok() } else { None };
    r.or_else(|| min_turn_radius(v, a.max_load_factor, 0.0).ok()).unwrap_or(0.0)
}

/// Radius of a ring of `n` points [`RING_SPACING_SHARE`] more than `separation_m` apart
/// (chord of neighbours), at least `orbit_m`.
pub fn ring_radius(n: usize, separation_m: f64, orbit_m: f64) -> f64 {
    let chord = separation_m * (1.0 + RING_SPACING_SHARE);
    let spaced = if n >= 2 { chord / (2.0 * (std::f64::consts::PI / n as f64).sin()) } else { 0.0 };
    spaced.max(orbit_m)
}

/// The field the arrivals are checked in.
#[derive(Debug, Clone, Copy)]
pub struct ArrivalField<'a> {
    pub obstacles: &'a ObstacleIndex,
    pub bounds: &'a Bounds,
    pub clearance: f64,
}

impl ArrivalField<'_> {
    fn clear(&self, a: Vec3, b: Vec3) -> bool {
        leg_is_clear(a, b, self.obstacles, self.clearance, self.bounds, &SlopeLimits::UNLIMITED)
    }
    fn free(&self, p: Vec3) -> bool {
        self.bounds.contains(p) && self.obstacles.point_violation(p, self.clearance).is_none()
    }
}

/// Each UAV's arrival for `scenario`, given each UAV's best route (start first, target
/// last) for the assignment.
pub fn arrivals(
    scenario: &Scenario,
    best: &[&[Vec3]],
    field: ArrivalField,
    avoid: &[Avoid],
) -> Result<Arrivals, ArrivalError> {
    let n = scenario.uavs.len();
    let settings = &scenario.arrival;
    if n < 2 || settings.geometry == ArrivalGeometry::Point {
        return Ok(Arrivals::point(settings, scenario.target, n));
    }
    match settings.geometry {
        ArrivalGeometry::Ring => ring(scenario, best, field, avoid),
        ArrivalGeometry::Stack => stack(scenario, best, field, avoid),
        ArrivalGeometry::Point => unreachable!("handled above"),
    }
}

/// Estimated time of UAV `u` on `route` (target last) moved to end at `slot`: the route
/// up to one of its last vertices, a leg to the entry (charged a turn onto the arrival
/// course) and the final leg, at its fastest airspeed, with the run its height change
/// needs at its gradients; infinite where no such leg is clear.
fn cost(scenario: &Scenario, u: usize, route: &[Vec3], slot: &Slot, field: ArrivalField, avoid: &[Avoid]) -> f64 {
    let near = AVOID_RADIUS_SHARE * scenario.arrival.separation_m;
    if avoid.iter().any(|a| a.uav == u && a.point.metric_distance(&slot.point) < near) {
        return f64::INFINITY;
    }
    let u = &scenario.uavs[u].aircraft;
    let m = route.len() - 1;
    let r = widest_turn_radius(u);
    let slopes = envelope::SlopeLimits::at_airspeed(u, u.max_airspeed_mps.max(u.airspeed_mps));
    let to = slot.entry.unwrap_or(slot.point);
    let mut prefix = vec![0.0; m];
    for j in 1..m {
        prefix[j] = prefix[j - 1] + route[j - 1].metric_distance(&route[j]);
    }
    let course = slot.course();
    let mut best = f64::INFINITY;
    for j in (m.saturating_sub(TAIL_VERTICES)..m).rev() {
        let w = route[j];
        let (run, dz) = ((to - w).xy().norm(), to.z - w.z);
        let climb = slopes.limit_for(dz);
        let needed = if climb.is_finite() && climb > 0.0 { dz.abs() / climb } else { 0.0 };
        let mut len = prefix[j] + run.max(needed).hypot(dz);
        if let (Some(c), Some(e)) = (course, slot.entry) {
            let d = Vec3::new(e.x - w.x, e.y - w.y, 0.0);
            let turn = if d.norm() > 1e-9 { d.normalize().dot(&c).clamp(-1.0, 1.0).acos() } else { 0.0 };
            len += r * turn + e.metric_distance(&slot.point);
        }
        if len < best && field.clear(w, to) {
            best = len;
        }
    }
    best / u.max_airspeed_mps.max(u.airspeed_mps)
}

/// The ring: on circles from the least radius out ([`RING_GROWTH`]), with final legs of
/// [`ENTRY_TURN_RADII`] then [`SHORT_ENTRY_TURN_RADII`] turn radii, as many points as fit
/// `separation_m` apart (evenly spaced), every rotation tried; the first circle and leg
/// with a free point for every UAV, and of its assignments the one whose longest flight is
/// shortest.
fn ring(scenario: &Scenario, best: &[&[Vec3]], field: ArrivalField, avoid: &[Avoid]) -> Result<Arrivals, ArrivalError> {
    let (n, s) = (scenario.uavs.len(), &scenario.arrival);
    let widest = scenario.uavs.iter().map(|u| widest_turn_radius(&u.aircraft)).fold(0.0, f64::max);
    let least = ring_radius(n, s.separation_m, ORBIT_TURN_RADII * widest);
    let mut most_free = 0;
    for entry_m in [ENTRY_TURN_RADII * widest, SHORT_ENTRY_TURN_RADII * widest] {
        for growth in RING_GROWTH {
            let radius = least * growth;
            let (found, free) = ring_at(scenario, best, field, radius, entry_m, avoid);
            most_free = most_free.max(free);
            if let Some(slots) = found {
                return Ok(Arrivals { geometry: s.geometry, course: s.course, slots, ring_radius_m: Some(radius) });
            }
        }
    }
    let (radius_m, entry_m) = (least * RING_GROWTH[RING_GROWTH.len() - 1], SHORT_ENTRY_TURN_RADII * widest);
    Err(ArrivalError::RingBlocked { n, separation_m: s.separation_m, radius_m, entry_m, free: most_free })
}

/// Radii of the ring tried, as multiples of the least ([`ring_radius`]).
pub const RING_GROWTH: [f64; 4] = [1.0, 1.25, 1.6, 2.0];
/// The shorter final leg tried where no ring has room for [`ENTRY_TURN_RADII`], in turn
/// radii.
pub const SHORT_ENTRY_TURN_RADII: f64 = 1.25;

/// The ring of `radius` with final legs `entry_m` long: its best assignment, if one puts
/// every UAV on a free point, and the most free points of any rotation.
fn ring_at(
    scenario: &Scenario,
    best: &[&[Vec3]],
    field: ArrivalField,
    radius: f64,
    entry_m: f64,
    avoid: &[Avoid],
) -> (Option<Vec<Slot>>, usize) {
    let (n, s, t) = (scenario.uavs.len(), &scenario.arrival, scenario.target);
    // The least angle between two points, and a grid of RING_GRID_SHARE of it round the
    // circle: each rotation picks, going round, every free grid point at least that angle
    // after the last one picked (and before the first).
    let chord = s.separation_m * (1.0 + RING_SPACING_SHARE);
    let step = 2.0 * (chord / (2.0 * radius)).min(1.0).asin();
    let per_step = RING_GRID_PER_SPACING;
    let grid = ((TAU / step).floor() as usize).max(n) * per_step;
    let at = |i: usize| {
        let a = TAU * i as f64 / grid as f64;
        let radial = Vec3::new(a.cos(), a.sin(), 0.0);
        let point = t + radial * radius;
        let course = match s.course {
            ArrivalCourse::Tangent => Vec3::new(-a.sin(), a.cos(), 0.0),
            ArrivalCourse::Inbound => -radial,
        };
        Slot { point, entry: Some(point - course * entry_m) }
    };
    let slots: Vec<Slot> = (0..grid).map(at).collect();
    let open: Vec<bool> = slots
        .iter()
        .map(|x| field.free(x.point) && x.entry.is_some_and(|e| field.free(e) && field.clear(e, x.point)))
        .collect();
    // Grid steps a pick must be past the last (the angle of `step`, rounded up).
    let apart = ((step / (TAU / grid as f64)) - 1e-9).ceil() as usize;
    let rotations = (RING_ROTATIONS * 3 / (grid / per_step)).clamp(MIN_RING_ROTATIONS, RING_ROTATIONS).min(apart);
    let mut found: Option<(Score, Vec<Slot>)> = None;
    let mut most_free = 0;
    for k in 0..rotations {
        let first = k * apart / rotations;
        let mut picked: Vec<usize> = Vec::new();
        for i in first..first + grid {
            let fits =
                picked.last().is_none_or(|&l| i - l >= apart) && picked.first().is_none_or(|&f| f + grid - i >= apart);
            if open[i % grid] && fits {
                picked.push(i);
            }
        }
        let picked: Vec<usize> = picked.into_iter().map(|i| i % grid).collect();
        let m = picked.len();
        most_free = most_free.max(m);
        if m < n {
            continue;
        }
        // UAVs by points; the rows past the UAVs are points left empty (cost 0).
        let costs: Vec<Vec<f64>> = (0..m)
            .map(|u| {
                picked
                    .iter()
                    .map(|&j| if u < n { cost(scenario, u, best[u], &slots[j], field, avoid) } else { 0.0 })
                    .collect()
            })
            .collect();
        if let Some((score, order)) = assign(&costs)
            && found.as_ref().is_none_or(|(f, _)| score < *f)
        {
            found = Some((score, order[..n].iter().map(|&j| slots[picked[j]]).collect()));
        }
    }
    (found.map(|(_, slots)| slots), most_free)
}

/// The stack: `n` levels [`STACK_MARGIN_M`] more than `vertical_separation_m` apart,
/// centred on the target's altitude, shifted into the box (with the clearance below and
/// above), assigned like the ring's points; each UAV's final leg is level at its height,
/// [`ENTRY_TURN_RADII`] turn radii long on the course its best route comes in on (where
/// that leg is clear), so that over the target the levels are flown.
fn stack(
    scenario: &Scenario,
    best: &[&[Vec3]],
    field: ArrivalField,
    avoid: &[Avoid],
) -> Result<Arrivals, ArrivalError> {
    let (n, s, t) = (scenario.uavs.len(), &scenario.arrival, scenario.target);
    let spacing = s.vertical_separation_m + STACK_MARGIN_M;
    let needed_m = spacing * (n - 1) as f64;
    let (low, high) = (field.bounds.min.z + field.clearance, field.bounds.max.z - field.clearance);
    if needed_m > high - low {
        let room_m = (high - low).max(0.0);
        return Err(ArrivalError::StackTooTall { n, vertical_m: spacing, needed_m, room_m, low, high });
    }
    let bottom = (t.z - needed_m / 2.0).clamp(low, high - needed_m);
    let levels: Vec<Vec3> = (0..n).map(|i| Vec3::new(t.x, t.y, bottom + spacing * i as f64)).collect();
    for &p in &levels {
        if let Some((obstacle, _)) = field.obstacles.point_violation(p, field.clearance) {
            return Err(ArrivalError::StackBlocked { z: p.z, obstacle });
        }
    }
    let entry_of = |u: usize, p: Vec3| -> Option<Vec3> {
        let route = best[u];
        let from = route[route.len().saturating_sub(2)];
        let d = Vec3::new(p.x - from.x, p.y - from.y, 0.0);
        let lead =
            ENTRY_TURN_RADII * widest_turn_radius(&scenario.uavs[u].aircraft) + STACK_LEG_SEPARATIONS * s.separation_m;
        let e = p - d.try_normalize(1e-9)? * lead.min(d.norm());
        (field.free(e) && field.clear(e, p)).then_some(e)
    };
    let slot = |u: usize, p: Vec3| Slot { point: p, entry: entry_of(u, p) };
    let costs: Vec<Vec<f64>> = (0..n)
        .map(|u| (0..n).map(|j| cost(scenario, u, best[u], &slot(u, levels[j]), field, avoid)).collect())
        .collect();
    // Every level is reachable by some leg: an unreachable one is the rewrite's error.
    let order = assign(&costs).map(|(_, o)| o).unwrap_or_else(|| (0..n).collect());
    Ok(Arrivals {
        geometry: s.geometry,
        course: s.course,
        slots: order.iter().enumerate().map(|(u, &j)| slot(u, levels[j])).collect(),
        ring_radius_m: None,
    })
}

/// A stack's levels are this much more than `vertical_separation_m` apart, metres, so the
/// spacing is met after rounding and the autopilot's height keeping.
pub const STACK_MARGIN_M: f64 = 4.0;
/// A stack's level final leg is this many `separation_m` longer than a ring's: two
/// aircraft coming in from near one course are horizontally close for a while before the
/// target, and must be on their levels by then.
pub const STACK_LEG_SEPARATIONS: f64 = 4.0;

/// An assignment's quality: its longest time, then its total (smaller is better).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
struct Score(f64, f64);

/// The assignment of rows (UAVs) to columns (points) whose largest cost is least, and
/// among those the least total: per row its column, with its score; `None` where every
/// assignment has an infinite cost.
fn assign(costs: &[Vec<f64>]) -> Option<(Score, Vec<usize>)> {
    let n = costs.len();
    let mut levels: Vec<f64> = costs.iter().flatten().copied().filter(|c| c.is_finite()).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    // The least level under which a perfect matching exists (binary search).
    let fits = |cap: f64| matching(costs, cap).is_some();
    let (mut lo, mut hi) = (0usize, levels.len());
    if hi == 0 || !fits(levels[hi - 1]) {
        return None;
    }
    while lo < hi {
        let mid = (lo + hi) / 2;
        if fits(levels[mid]) { hi = mid } else { lo = mid + 1 }
    }
    let cap = levels[lo];
    let capped: Vec<Vec<f64>> =
        costs.iter().map(|r| r.iter().map(|&c| if c <= cap { c } else { f64::INFINITY }).collect()).collect();
    let order = hungarian(&capped).or_else(|| matching(costs, cap))?;
    let total = (0..n).map(|i| costs[i][order[i]]).sum();
    Some((Score(cap, total), order))
}

/// A perfect matching using only costs at most `cap` (Kuhn's augmenting paths).
fn matching(costs: &[Vec<f64>], cap: f64) -> Option<Vec<usize>> {
    let n = costs.len();
    let mut col_of_row = vec![usize::MAX; n];
    let mut row_of_col = vec![usize::MAX; n];
    fn augment(
        r: usize,
        costs: &[Vec<f64>],
        cap: f64,
        seen: &mut [bool],
        row_of_col: &mut [usize],
        col_of_row: &mut [usize],
    ) -> bool {
        for c in 0..costs.len() {
            if costs[r][c] <= cap && !seen[c] {
                seen[c] = true;
                if row_of_col[c] == usize::MAX || augment(row_of_col[c], costs, cap, seen, row_of_col, col_of_row) {
                    row_of_col[c] = r;
                    col_of_row[r] = c;
                    return true;
                }
            }
        }
        false
    }
    for r in 0..n {
        let mut seen = vec![false; n];
        if !augment(r, costs, cap, &mut seen, &mut row_of_col, &mut col_of_row) {
            return None;
        }
    }
    Some(col_of_row)
}

/// The least-total assignment (Hungarian method with potentials, O(n^3)); `None` where
/// every assignment uses an infinite cost.
fn hungarian(costs: &[Vec<f64>]) -> Option<Vec<usize>> {
    let n = costs.len();
    // Infinite costs as a large finite one, so the potentials stay finite.
    let big = 1.0 + costs.iter().flatten().copied().filter(|c| c.is_finite()).fold(0.0, |a: f64, c| a + c.abs());
    let c = |i: usize, j: usize| if costs[i][j].is_finite() { costs[i][j] } else { big * (n as f64 + 1.0) };
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    let (mut p, mut way) = (vec![0usize; n + 1], vec![0usize; n + 1]);
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let (i0, mut delta, mut j1) = (p[j0], f64::INFINITY, 0);
            for j in 1..=n {
                if !used[j] {
                    let cur = c(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut order = vec![0; n];
    for j in 1..=n {
        order[p[j] - 1] = j - 1;
    }
    (0..n).all(|i| costs[i][order[i]].is_finite()).then_some(order)
}

/// `route` (start first, target last) moved to end at `slot`: up to its last vertex from
/// which the leg to the slot's entry (or point) is clear, then the entry and the point;
/// `None` where no vertex has such a leg or the final leg is not clear. A route already
/// ending at the point without a course comes back as it is.
pub fn rewrite(route: &[Vec3], slot: &Slot, field: ArrivalField) -> Option<Vec<Vec3>> {
    let last = *route.last()?;
    if slot.entry.is_none() && last == slot.point {
        return Some(route.to_vec());
    }
    let to = slot.entry.unwrap_or(slot.point);
    if slot.entry.is_some_and(|e| !field.clear(e, slot.point)) {
        return None;
    }
    let j = (0..route.len() - 1).rev().find(|&j| field.clear(route[j], to))?;
    let mut out = route[..=j].to_vec();
    out.extend(slot.entry);
    out.push(slot.point);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bottleneck_assignment_makes_the_longest_shortest() {
        // The diagonal's longest is 100; row 2 on column 0 (9), rows 0 and 1 on columns 1
        // and 2 (5 each) make the longest 9.
        let c = vec![vec![1.0, 5.0, 10.0], vec![10.0, 1.0, 5.0], vec![9.0, 50.0, 100.0]];
        let (score, order) = assign(&c).unwrap();
        assert_eq!(score.0, 9.0);
        assert_eq!(order, vec![1, 2, 0]);
        assert_eq!(score.1, 19.0);
        let inf = f64::INFINITY;
        assert!(assign(&[vec![inf, 1.0], vec![inf, 2.0]]).is_none());
    }

    #[test]
    fn the_hungarian_method_finds_the_least_total() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for _ in 0..200 {
            let n = rng.gen_range(1..6);
            let c: Vec<Vec<f64>> = (0..n).map(|_| (0..n).map(|_| rng.gen_range(0.0..10.0)).collect()).collect();
            let order = hungarian(&c).unwrap();
            let total: f64 = (0..n).map(|i| c[i][order[i]]).sum();
            // Against every permutation.
            let mut perm: Vec<usize> = (0..n).collect();
            let mut best = f64::INFINITY;
            permutations(&mut perm, 0, &mut |p| best = best.min((0..n).map(|i| c[i][p[i]]).sum()));
            assert!((total - best).abs() < 1e-9, "{total} vs {best}");
        }
    }

    fn permutations(p: &mut Vec<usize>, k: usize, f: &mut dyn FnMut(&[usize])) {
        if k == p.len() {
            return f(p);
        }
        for i in k..p.len() {
            p.swap(k, i);
            permutations(p, k + 1, f);
            p.swap(k, i);
        }
    }

    #[test]
    fn ring_points_are_spaced_by_the_separation() {
        for n in 2..40 {
            let r = ring_radius(n, 60.0, 0.0);
            let chord = 2.0 * r * (std::f64::consts::PI / n as f64).sin();
            assert!((chord - 75.0).abs() < 1e-9, "{n}: {chord}");
        }
        assert_eq!(ring_radius(3, 60.0, 200.0), 200.0);
    }
}
