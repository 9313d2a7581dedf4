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
//!   the arrival course. Where no circle at the target's altitude has room, the ring is
//!   split into tiers ([`ring_levels`], up to [`MAX_RING_TIERS`]) `vertical_separation_m`
//!   apart in height, each a smaller circle; a conflict near the arrival spreads the ring
//!   ([`Constraints::ring_spread`]).
//! * `stack`: the target's ground point, at altitudes [`STACK_MARGIN_M`] more than
//!   `vertical_separation_m` apart, centred on the target's (shifted to fit the box, and
//!   up or down off an obstacle), each on a level final leg.
//! * `point`: the target itself for everyone (the paper's case).
//!
//! Which UAV takes which point is an assignment over the points that makes the longest
//! flight shortest (`plan::assign`: a bottleneck assignment, then the least total among
//! those), on each UAV's best route with its end moved to the point; for a ring over a few
//! rotations of the grid too. The route of every candidate is then rewritten to end at its
//! UAV's point ([`rewrites`], tried by `plan::approach`): from its last vertex that sees
//! the entry in the clear (or one a little earlier), the entry, then the point. Points a
//! conflict or an unflyable approach took from a UAV ([`Avoid`]) are not assigned.
//!
//! Part of the pipeline (`plan`): may import `geometry`, `scenario` and the rooms of `plan`.

use super::assign::{Score, assign};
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
/// points some UAVs must not take, candidates some must not fly, a ring spread wider.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Constraints {
    pub avoid: Vec<Avoid>,
    /// (UAV, index of the candidate in the waypoint stage's list) not to fly; a UAV keeps
    /// its last candidate whatever this says.
    pub dropped: Vec<(usize, usize)>,
    /// Times the ring is spread: its points [`RING_SPREAD`] further apart (the circle as
    /// much wider) on odd steps, one tier of altitude more on even ones (neighbours further
    /// apart, or apart in height, on the last legs where the aircraft converge).
    pub ring_spread: u32,
}

impl Constraints {
    /// The spacing of the ring's points as a multiple of its least.
    pub fn ring_scale(&self) -> f64 {
        RING_SPREAD.powi(self.ring_spread.div_ceil(2) as i32)
    }
    /// The fewest tiers the ring is split into.
    pub fn min_tiers(&self) -> usize {
        1 + (self.ring_spread / 2) as usize
    }
}

/// Growth of the spacing of the ring's points per spreading step
/// ([`Constraints::ring_spread`]).
pub const RING_SPREAD: f64 = 1.3;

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
    /// The altitudes of a ring split into tiers ([`ring_levels`]); empty for one circle at
    /// the target's altitude.
    pub ring_levels_m: Vec<f64>,
}

impl Arrivals {
    /// Everyone at `target` (the `point` geometry, or a single UAV).
    pub fn point(settings: &ArrivalSettings, target: Vec3, n: usize) -> Arrivals {
        Arrivals {
            geometry: settings.geometry,
            course: settings.course,
            slots: vec![Slot { point: target, entry: None }; n],
            ring_radius_m: None,
            ring_levels_m: Vec::new(),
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
        "no ring of {n} arrival points {separation_m} m apart fits around the target: on every circle up to {radius_m:.1} m (in up to {tiers} tiers of altitude) and every rotation of it, fewer points than UAVs are clear of the obstacles by the clearance and inside the box with a final leg of {entry_m:.0} m (at best {free} points)"
    )]
    RingBlocked { n: usize, separation_m: f64, radius_m: f64, tiers: usize, entry_m: f64, free: usize },
    #[error(
        "a stack of {n} arrival altitudes {vertical_m} m apart needs {needed_m:.1} m of height over the target, the box leaves {room_m:.1} m ({low:.1} to {high:.1} m)"
    )]
    StackTooTall { n: usize, vertical_m: f64, needed_m: f64, room_m: f64, low: f64, high: f64 },
    #[error(
        "the stack's arrival altitude {z:.1} m over the target is closer than the clearance to obstacle {obstacle}, and so is one level of the stack at every height the box leaves"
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
    constraints: &Constraints,
) -> Result<Arrivals, ArrivalError> {
    let n = scenario.uavs.len();
    let settings = &scenario.arrival;
    if n < 2 || settings.geometry == ArrivalGeometry::Point {
        return Ok(Arrivals::point(settings, scenario.target, n));
    }
    match settings.geometry {
        ArrivalGeometry::Ring => ring(scenario, best, field, constraints),
        ArrivalGeometry::Stack => stack(scenario, best, field, &constraints.avoid),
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
/// shortest. Where no circle at the target's altitude has room (many UAVs, a target near
/// the box's side or among obstacles), the ring is split into tiers ([`ring_levels`]):
/// two, three... circles `vertical_separation_m` (and [`STACK_MARGIN_M`]) apart in height,
/// each holding its share of the UAVs on a smaller circle.
fn ring(
    scenario: &Scenario,
    best: &[&[Vec3]],
    field: ArrivalField,
    constraints: &Constraints,
) -> Result<Arrivals, ArrivalError> {
    let (n, s) = (scenario.uavs.len(), &scenario.arrival);
    let avoid = constraints.avoid.as_slice();
    let widest = scenario.uavs.iter().map(|u| widest_turn_radius(&u.aircraft)).fold(0.0, f64::max);
    let mut most_free = 0;
    // Spread: the points further apart (and the circle as much wider as that needs).
    let spacing_m = s.separation_m * constraints.ring_scale();
    let mut tried = (1, ring_radius(n, spacing_m, ORBIT_TURN_RADII * widest));
    let fewest = constraints.min_tiers().min(n);
    for tiers in fewest..=n.min(MAX_RING_TIERS).max(fewest) {
        let Some(levels) = ring_levels(scenario.target.z, tiers, s, field) else { break };
        let least = ring_radius(n.div_ceil(tiers), spacing_m, ORBIT_TURN_RADII * widest);
        tried = (tiers, least * RING_GROWTH[RING_GROWTH.len() - 1]);
        for entry_m in [ENTRY_TURN_RADII * widest, SHORT_ENTRY_TURN_RADII * widest] {
            for growth in RING_GROWTH {
                let radius = least * growth;
                let (found, free) =
                    ring_at(scenario, best, field, RingShape { radius, spacing_m, entry_m, levels: &levels }, avoid);
                most_free = most_free.max(free);
                if let Some(slots) = found {
                    return Ok(Arrivals {
                        geometry: s.geometry,
                        course: s.course,
                        slots,
                        ring_radius_m: Some(radius),
                        ring_levels_m: if tiers > 1 { levels } else { Vec::new() },
                    });
                }
            }
        }
    }
    let entry_m = SHORT_ENTRY_TURN_RADII * widest;
    Err(ArrivalError::RingBlocked {
        n,
        separation_m: s.separation_m,
        radius_m: tried.1,
        tiers: tried.0,
        entry_m,
        free: most_free,
    })
}

/// Most tiers a ring is split into.
pub const MAX_RING_TIERS: usize = 4;

/// The altitudes of a ring of `tiers` circles: [`STACK_MARGIN_M`] more than
/// `vertical_separation_m` apart, centred on `target_z`, shifted into the box (with the
/// clearance below and above); `None` where they do not fit. One tier is the target's
/// altitude itself.
pub fn ring_levels(target_z: f64, tiers: usize, s: &ArrivalSettings, field: ArrivalField) -> Option<Vec<f64>> {
    if tiers <= 1 {
        return Some(vec![target_z]);
    }
    let spacing = s.vertical_separation_m + STACK_MARGIN_M;
    let needed = spacing * (tiers - 1) as f64;
    let (low, high) = (field.bounds.min.z + field.clearance, field.bounds.max.z - field.clearance);
    if needed > high - low {
        return None;
    }
    let bottom = (target_z - needed / 2.0).clamp(low, high - needed);
    Some((0..tiers).map(|i| bottom + spacing * i as f64).collect())
}

/// One ring tried: its radius, the spacing of its points (`separation_m`, or more where
/// it is spread), its final legs' length, its tiers' altitudes.
#[derive(Debug, Clone, Copy)]
struct RingShape<'a> {
    radius: f64,
    spacing_m: f64,
    entry_m: f64,
    levels: &'a [f64],
}

/// Radii of the ring tried, as multiples of the least ([`ring_radius`]).
pub const RING_GROWTH: [f64; 4] = [1.0, 1.25, 1.6, 2.0];
/// The shorter final leg tried where no ring has room for [`ENTRY_TURN_RADII`], in turn
/// radii.
pub const SHORT_ENTRY_TURN_RADII: f64 = 1.25;

/// The ring `shape`: its best assignment, if one puts every UAV on a free point, and the
/// most free points of any rotation. Each tier's points are offset by half a spacing from
/// the tier below's.
fn ring_at(
    scenario: &Scenario,
    best: &[&[Vec3]],
    field: ArrivalField,
    shape: RingShape,
    avoid: &[Avoid],
) -> (Option<Vec<Slot>>, usize) {
    let (n, s, t) = (scenario.uavs.len(), &scenario.arrival, scenario.target);
    let RingShape { radius, spacing_m, entry_m, levels } = shape;
    // The least angle between two points, and a grid of RING_GRID_PER_SPACING per it round
    // the circle: each rotation picks, going round, every free grid point at least that
    // angle after the last one picked (and before the first).
    let chord = spacing_m * (1.0 + RING_SPACING_SHARE);
    let step = 2.0 * (chord / (2.0 * radius)).min(1.0).asin();
    let per_step = RING_GRID_PER_SPACING;
    let per_tier = n.div_ceil(levels.len());
    let grid = ((TAU / step).floor() as usize).max(per_tier) * per_step;
    let at = |i: usize, z: f64| {
        let a = TAU * i as f64 / grid as f64;
        let radial = Vec3::new(a.cos(), a.sin(), 0.0);
        let point = Vec3::new(t.x, t.y, z) + radial * radius;
        let course = match s.course {
            ArrivalCourse::Tangent => Vec3::new(-a.sin(), a.cos(), 0.0),
            ArrivalCourse::Inbound => -radial,
        };
        Slot { point, entry: Some(point - course * entry_m) }
    };
    let slots: Vec<Vec<Slot>> = levels.iter().map(|&z| (0..grid).map(|i| at(i, z)).collect()).collect();
    let open: Vec<Vec<bool>> = slots
        .iter()
        .map(|tier| {
            tier.iter()
                .map(|x| field.free(x.point) && x.entry.is_some_and(|e| field.free(e) && field.clear(e, x.point)))
                .collect()
        })
        .collect();
    // Grid steps a pick must be past the last (the angle of `step`, rounded up).
    let apart = ((step / (TAU / grid as f64)) - 1e-9).ceil() as usize;
    let rotations = (RING_ROTATIONS * 3 / (grid / per_step)).clamp(MIN_RING_ROTATIONS, RING_ROTATIONS).min(apart);
    let mut found: Option<(Score, Vec<Slot>)> = None;
    let mut most_free = 0;
    for k in 0..rotations {
        let mut picked: Vec<Slot> = Vec::new();
        for (tier, open) in open.iter().enumerate() {
            let first = k * apart / rotations + tier * apart / 2;
            let mut ids: Vec<usize> = Vec::new();
            for i in first..first + grid {
                let fits =
                    ids.last().is_none_or(|&l| i - l >= apart) && ids.first().is_none_or(|&f| f + grid - i >= apart);
                if open[i % grid] && fits {
                    ids.push(i);
                }
            }
            picked.extend(ids.into_iter().map(|i| slots[tier][i % grid]));
        }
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
                    .map(|slot| if u < n { cost(scenario, u, best[u], slot, field, avoid) } else { 0.0 })
                    .collect()
            })
            .collect();
        if let Some((score, order)) = assign(&costs)
            && found.as_ref().is_none_or(|(f, _)| score < *f)
        {
            found = Some((score, order[..n].iter().map(|&j| picked[j]).collect()));
        }
    }
    (found.map(|(_, slots)| slots), most_free)
}

/// The stack: `n` levels [`STACK_MARGIN_M`] more than `vertical_separation_m` apart,
/// centred on the target's altitude, shifted into the box (with the clearance below and
/// above) and, where an obstacle takes a level, up or down until none does; assigned like the ring's points; each UAV's final leg is level at its height,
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
    // Centred on the target's altitude; where an obstacle takes a level, the stack moved
    // up or down by half a spacing at a time (nearest first) until every level is free.
    let centred = (t.z - needed_m / 2.0).clamp(low, high - needed_m);
    let at = |bottom: f64| -> Vec<Vec3> { (0..n).map(|i| Vec3::new(t.x, t.y, bottom + spacing * i as f64)).collect() };
    let blocked = |levels: &[Vec3]| {
        levels.iter().find_map(|&p| field.obstacles.point_violation(p, field.clearance).map(|(o, _)| (p.z, o)))
    };
    let shifts = ((high - low - needed_m) / (spacing / 2.0)).ceil() as usize;
    let levels = (0..=2 * shifts)
        .map(|k| {
            let d = (k.div_ceil(2)) as f64 * spacing / 2.0;
            centred + if k % 2 == 1 { d } else { -d }
        })
        .filter(|b| (low..=high - needed_m).contains(b))
        .map(at)
        .find(|l| blocked(l).is_none());
    let Some(levels) = levels else {
        let (z, obstacle) = blocked(&at(centred)).expect("the centred stack is blocked");
        return Err(ArrivalError::StackBlocked { z, obstacle });
    };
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
    // No assignment on the estimate (its legs are tried from a route's last few vertices
    // only): the levels in order, and the rewrite, which tries every vertex, says which UAV
    // cannot reach its level.
    let order = assign(&costs).map(|(_, o)| o).unwrap_or_else(|| (0..n).collect());
    Ok(Arrivals {
        geometry: s.geometry,
        course: s.course,
        slots: order.iter().enumerate().map(|(u, &j)| slot(u, levels[j])).collect(),
        ring_radius_m: None,
        ring_levels_m: Vec::new(),
    })
}

/// A stack's levels are this much more than `vertical_separation_m` apart, metres, so the
/// spacing is met after rounding and the autopilot's height keeping.
pub const STACK_MARGIN_M: f64 = 4.0;
/// A stack's level final leg is this many `separation_m` longer than a ring's: two
/// aircraft coming in from near one course are horizontally close for a while before the
/// target, and must be on their levels by then.
pub const STACK_LEG_SEPARATIONS: f64 = 4.0;

/// Ways of moving `route` (start first, target last) to end at `slot`, best first: up to
/// one of its last vertices from which the leg to the slot's entry (or point) is clear,
/// then the entry and the point; the latest such vertex first, then
/// [`REWRITE_TRIES`]` - 1` earlier ones (a straight cut past more of the route, whose
/// corners may be smoothed clear where the first's are not). None where no vertex has such a leg or the final leg is not
/// clear. A route already ending at the point without a course comes back as it is.
pub fn rewrites(route: &[Vec3], slot: &Slot, field: ArrivalField) -> Vec<Vec<Vec3>> {
    let Some(&last) = route.last() else { return Vec::new() };
    if slot.entry.is_none() && last == slot.point {
        return vec![route.to_vec()];
    }
    let to = slot.entry.unwrap_or(slot.point);
    if slot.entry.is_some_and(|e| !field.clear(e, slot.point)) {
        return Vec::new();
    }
    (0..route.len() - 1)
        .rev()
        .filter(|&j| field.clear(route[j], to))
        .take(REWRITE_TRIES)
        .map(|j| {
            let mut out = route[..=j].to_vec();
            out.extend(slot.entry);
            out.push(slot.point);
            out
        })
        .collect()
}

/// Most ways of moving one route to its arrival tried ([`rewrites`]).
pub const REWRITE_TRIES: usize = 3;

#[cfg(test)]
mod tests {
    use super::*;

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
