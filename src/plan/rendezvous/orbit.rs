//! Lengthening a route by orbits along it: where a dense field leaves a path no room to
//! lengthen on its own turns, nor for circles at its start or target ([`super::lengthen`]),
//! full circles flown at some place along the route where the field has room for them.
//!
//! An orbit is a circle of waypoints ([`ORBIT_CORNERS`] corners of `2 pi / ORBIT_CORNERS`
//! each, on a circle [`ORBIT_RADIUS_SLACK`] wider than the turn radius) tangent to one of the
//! route's legs, entered and left on the leg's course: the smoother flies each corner as a
//! simple turn, the profile gives it its heights, and the usual checks hold (it is a route
//! like any other). Its length is near the circle of waypoints' (`2 pi` times the turn
//! radius and [`ORBIT_RADIUS_SLACK`]; the smoother's straight pieces between the corners' turns make up the slack): a whole
//! number of orbits brings the path into the airspeeds that arrive on time, and the
//! airspeed closes the rest.

use super::lengthen::{BISECTION_ITERATIONS, MATCH_TOL_M};
use crate::geometry::{Arc, ObstacleIndex, Segment, Vec3};
use crate::plan::flyable::envelope::flat_turn_radius;
use crate::plan::flyable::field::{BOUNDS_TOL_M, Field, bounds_exit, segment_hit};
use crate::plan::flyable::fit::smooth_path;
use crate::plan::flyable::profile::PROFILE_EXTRA_MARGIN_M;
use crate::plan::flyable::smooth::SmoothedPath;
use crate::plan::flyable::validate::validate_path;
use crate::scenario::{Aircraft, Bounds};
use std::f64::consts::TAU;

/// Corners of one orbit.
pub const ORBIT_CORNERS: usize = 24;
/// The orbit's circle of waypoints is this share wider than the widest turn radius, so
/// every corner's turn fits on the legs between them.
pub const ORBIT_RADIUS_SLACK: f64 = 0.05;
/// Ground distance between the places along a leg an orbit is tried at, metres.
pub const ORBIT_PLACE_STEP_M: f64 = 40.0;
/// Clearance an orbit's level circle keeps beyond the aircraft's, before the route with it
/// is smoothed and checked (the profile may fly it at other heights), metres.
pub const ORBIT_EXTRA_MARGIN_M: f64 = PROFILE_EXTRA_MARGIN_M + 5.0;

/// One place an orbit fits: after waypoint `leg` of the route, at ground distance `at` along
/// that leg, circling left (`ccw`) or right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitPlace {
    pub leg: usize,
    pub at: f64,
    pub ccw: bool,
}

/// The places along `route` (the UAV's position first, the target last; entered on
/// `course`) where `orbits` level circles of `radius` (the widest turn radius, before
/// [`ORBIT_RADIUS_SLACK`]) at the route's height keep `clearance` (and
/// [`ORBIT_EXTRA_MARGIN_M`]) and stay inside `bounds`, leaving the route's own corners their
/// turns, in route order.
pub fn orbit_places(
    route: &[Vec3],
    course: Option<Vec3>,
    radius: f64,
    orbits: u32,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
) -> Vec<OrbitPlace> {
    let rs = radius * (1.0 + ORBIT_RADIUS_SLACK);
    let own = rs * (std::f64::consts::PI / ORBIT_CORNERS as f64).tan();
    let mut out = Vec::new();
    for leg in 0..route.len().saturating_sub(1) {
        let (a, b) = (route[leg], route[leg + 1]);
        let len = (b - a).xy().norm();
        if len < 1e-9 {
            continue;
        }
        let u = Vec3::new((b.x - a.x) / len, (b.y - a.y) / len, 0.0);
        let before = if leg == 0 { course } else { Some(route[leg] - route[leg - 1]) };
        let after = route.get(leg + 2).map(|&c| c - b);
        let room = |d: Option<Vec3>| d.map_or(0.0, |d| tangent(d, u, rs));
        // The UAV's own turn onto the first leg may be a loop: a diameter of room.
        let first_turn = |d: Option<Vec3>| if room(d) > 1e-6 { 2.0 * rs } else { 0.0 };
        let from = if leg == 0 { first_turn(before) } else { room(before) } + own;
        let to = len - if leg + 2 == route.len() { 0.0 } else { room(after) } - own;
        let mut at = from;
        while at <= to {
            let p = a + (b - a) * (at / len);
            for ccw in [true, false] {
                let left = Vec3::new(-u.y, u.x, 0.0);
                let centre = if ccw { p + left * rs } else { p - left * rs };
                let circle = Segment::from(Arc::helix(centre, ccw, p, TAU * orbits as f64, 0.0));
                if segment_hit(&circle, obstacles, clearance + ORBIT_EXTRA_MARGIN_M).is_none()
                    && bounds_exit(&circle, bounds, BOUNDS_TOL_M).is_none()
                {
                    out.push(OrbitPlace { leg, at, ccw });
                }
            }
            at += ORBIT_PLACE_STEP_M;
        }
    }
    out
}

/// The length of leg a corner between ground directions `d` (in) and `u` (out, unit) takes
/// on each side at radius `r`.
fn tangent(d: Vec3, u: Vec3, r: f64) -> f64 {
    let d = Vec3::new(d.x, d.y, 0.0);
    let n = d.norm();
    if n < 1e-9 {
        return 0.0;
    }
    let turn = (d.dot(&u) / n).clamp(-1.0, 1.0).acos();
    if turn > std::f64::consts::FRAC_PI_2 * 1.9 { f64::INFINITY } else { r * (turn / 2.0).tan() }
}

/// `route` with `orbits` circles of waypoints at `place` ([`orbit_places`]), for turns of
/// `radius` (before [`ORBIT_RADIUS_SLACK`]), at the route's height there.
pub fn with_orbits(route: &[Vec3], place: OrbitPlace, radius: f64, orbits: u32) -> Vec<Vec3> {
    let rs = radius * (1.0 + ORBIT_RADIUS_SLACK);
    let (a, b) = (route[place.leg], route[place.leg + 1]);
    let len = (b - a).xy().norm();
    let p = a + (b - a) * (place.at / len);
    let u = Vec3::new((b.x - a.x) / len, (b.y - a.y) / len, 0.0);
    let left = Vec3::new(-u.y, u.x, 0.0);
    let side = if place.ccw { 1.0 } else { -1.0 };
    let centre = p + left * (side * rs);
    let phi0 = (p.y - centre.y).atan2(p.x - centre.x);
    let step = TAU / ORBIT_CORNERS as f64;
    let corner_r = rs / (step / 2.0).cos();
    let mut out: Vec<Vec3> = route[..=place.leg].to_vec();
    for _ in 0..orbits {
        for k in 0..ORBIT_CORNERS {
            let phi = phi0 + side * (k as f64 + 0.5) * step;
            out.push(Vec3::new(centre.x + corner_r * phi.cos(), centre.y + corner_r * phi.sin(), p.z));
        }
    }
    out.extend_from_slice(&route[place.leg + 1..]);
    out
}

/// Numbers of orbits tried for the common time ([`orbit_match`]), one after another.
pub const MAX_ORBITS: u32 = 12;
/// Places along a route at which orbits are smoothed and tried, per number of orbits.
pub const MAX_ORBIT_PLACES: usize = 8;

/// Common time where the route `waypoints` has no room to be lengthened on its own turns
/// nor by circles at its ends (a dense field): the fewest orbits at a place with room along
/// it ([`orbit_places`]) from which an airspeed within `vmin..` the maximum arrives at
/// exactly `t` (`t v - L(v)` within `0..MATCH_TOL_M`, on the airspeed as the continuous
/// parameter: the turns' radii, so the length, grow smoothly with it), with the route and
/// the path smoothed at that airspeed; `None` where no place has room or no airspeed matches.
pub fn orbit_match(
    waypoints: &[Vec3],
    course: Option<Vec3>,
    a: &Aircraft,
    t: f64,
    vmin: f64,
    field: Field,
) -> Option<(Vec<Vec3>, SmoothedPath)> {
    let vmax = a.max_airspeed_mps;
    let widest = flat_turn_radius(a, vmax.max(vmin)).ok()?;
    let (start, target) = (*waypoints.first()?, *waypoints.last()?);
    let smooth_at = |w: &[Vec3], v: f64| {
        let at = Aircraft { airspeed_mps: v, ..*a };
        let p = smooth_path(w, course, &at, field.obstacles, field.bounds).ok()?;
        validate_path(&p, start, target, &at, field.obstacles, field.bounds).is_empty().then_some(p)
    };
    let g = |p: &SmoothedPath| t * p.airspeed_mps - p.length;
    for n in 1..=MAX_ORBITS {
        let places = orbit_places(waypoints, course, widest, n, field.obstacles, a.clearance_m, field.bounds);
        let stride = places.len().div_ceil(MAX_ORBIT_PLACES).max(1);
        let mut short = false;
        for place in places.into_iter().step_by(stride) {
            let w = with_orbits(waypoints, place, widest, n);
            let (Some(slow), Some(fast)) = (smooth_at(&w, vmin), smooth_at(&w, vmax)) else { continue };
            if g(&slow) > 0.0 {
                // Too short even at the slowest: more orbits.
                short = true;
                break;
            }
            if g(&fast) < 0.0 {
                // Too long even at the fastest: fewer orbits would be too short.
                return None;
            }
            let (mut lo, mut hi) = ((vmin, slow), (vmax, fast));
            for _ in 0..BISECTION_ITERATIONS {
                if g(&hi.1) <= 0.5 * MATCH_TOL_M || hi.0 - lo.0 < 1e-12 {
                    break;
                }
                let mid = 0.5 * (lo.0 + hi.0);
                let Some(p) = smooth_at(&w, mid) else { break };
                if g(&p) >= 0.0 { hi = (mid, p) } else { lo = (mid, p) }
            }
            if (0.0..=0.5 * MATCH_TOL_M).contains(&g(&hi.1)) {
                return Some((w, hi.1));
            }
        }
        if !short {
            return None;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Obstacle;

    /// A level route past a tower: the orbits go where the tower leaves room, the route
    /// with them smooths and validates, and it is longer by about the circle of waypoints'
    /// `2 pi r (1 + slack)` per orbit.
    #[test]
    fn an_orbit_goes_where_there_is_room_and_adds_a_circle() {
        let aircraft = Aircraft { guidance: crate::scenario::Guidance::Autopilot, ..Aircraft::default() };
        let r = flat_turn_radius(&aircraft, aircraft.airspeed_mps).unwrap();
        let route = vec![Vec3::new(0.0, 0.0, 100.0), Vec3::new(3000.0, 0.0, 100.0)];
        // On the far side of the left circles tangent to the route near x = 900 m.
        let rs = r * (1.0 + ORBIT_RADIUS_SLACK);
        let tower = Obstacle::Cylinder { cx: 900.0, cy: 2.0 * rs, radius: 40.0, base_z: 0.0, top_z: 500.0 };
        let obstacles = ObstacleIndex::new(vec![tower]);
        let bounds = Bounds::UNBOUNDED;
        let plain = smooth_path(&route, Some(Vec3::x()), &aircraft, &obstacles, &bounds).unwrap();
        for orbits in [1, 2] {
            let places = orbit_places(&route, Some(Vec3::x()), r, orbits, &obstacles, 15.0, &bounds);
            assert!(!places.is_empty());
            // The left circles near the tower are refused, the right ones there are not.
            let near = |p: &OrbitPlace| (p.at - 900.0).abs() < 100.0;
            assert!(places.iter().any(|p| near(p) && !p.ccw));
            assert!(!places.iter().any(|p| near(p) && p.ccw));
            for place in places.iter().step_by(7) {
                let w = with_orbits(&route, *place, r, orbits);
                let path = smooth_path(&w, Some(Vec3::x()), &aircraft, &obstacles, &bounds).unwrap();
                assert!(validate_path(&path, route[0], route[1], &aircraft, &obstacles, &bounds).is_empty());
                let added = path.length - plain.length;
                let circle = TAU * rs * orbits as f64;
                assert!((added - circle).abs() < 0.03 * circle, "{place:?}: {added:.1} m for {circle:.1}");
            }
        }
    }
}
