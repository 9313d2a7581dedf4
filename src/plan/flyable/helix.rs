//! Helices where a route is too short for its height change (autopilot guidance;
//! `../shared/design/altitude.md` Sec. 4, the Dubins-airplane "high altitude" case of
//! Chitsaz & LaValle 2007 and Owen, Beard & McLain 2014).
//!
//! When no profile within the climb and sink gradients fits a route's ground track
//! ([`ProfileError`]), the aircraft circles to change height where there is room for a
//! circle: at its start (a *lead* helix from the UAV's position, tangent to its course,
//! back over the same ground point on the same course after `k` full turns) or at the
//! target (a *last* helix, entered over the target on the final course and left at the
//! target after `k` full turns). Either leaves the route's ground track as it is; only the
//! height the profile starts from (or ends at) moves by the helix's rise. `k` turns of
//! radius `R` change height by up to `k 2 pi R g` (`g` the gradient, at
//! [`HELIX_GRADIENT_SHARE`] of the limit); the fewest turns that give a profile win, on
//! either side of the course, the start first. The helix must keep the clearance and stay
//! in the box over all of its heights.
//!
//! A helix is flown as waypoints on its offset circle, like every arc of an autopilot
//! mission ([`crate::mission`]), each a little higher (or lower) than the last.

use super::altitudes::Set;
use super::envelope::{self, ProfileError, SlopeLimits};
use super::field::{BOUNDS_TOL_M, bounds_exit, segment_hit};
use super::profile::{Ground, fit_either_in, helix_room};
use super::smooth::SmoothedPath;
use crate::geometry::{Arc, ObstacleIndex, Segment, Vec3};
use crate::scenario::{Aircraft, Bounds};
use std::f64::consts::TAU;

/// A helix climbs or sinks at this share of the gradient limit times the ratio of its
/// waypoints' circle to its own ([`envelope::waypoint_circle_radius`]: ArduPlane flies a
/// circle of waypoints wider than they are), so that every line between its mission
/// waypoints is within the limit too; the share covers the chords being shorter than the
/// turn they stand for (20 m chords on a 60 m waypoint circle: 0.5 % shorter).
pub const HELIX_GRADIENT_SHARE: f64 = 0.98;
/// Most full turns of one helix.
pub const MAX_HELIX_TURNS: u32 = 12;
/// Beyond the height a profile fell short by, a helix adds this much, metres.
const HELIX_SPARE_M: f64 = 2.0;

/// Where a helix is flown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// From the UAV's position, before waypoint 0.
    Lead,
    /// After the last waypoint, ending at the target.
    Last,
}

/// The helix of `turns` full turns of `radius` about a centre beside `at` (left of
/// `course` when `ccw`), starting at `at` on `course` and rising `rise`.
fn helix_at(at: Vec3, course: Vec3, radius: f64, ccw: bool, turns: u32, rise: f64) -> Arc {
    let left = Vec3::new(-course.y, course.x, 0.0);
    let centre = if ccw { at + left * radius } else { at - left * radius };
    Arc::helix(centre, ccw, at, TAU * turns as f64, rise)
}

/// Tolerance of [`contains_near`], metres: the relaxed bands of [`helix_room`] are
/// computed on intervals where the profile's are on points, so their ends may differ by
/// rounding.
const ROOM_TOL_M: f64 = 1e-3;

/// Whether `z` is in `set` or within [`ROOM_TOL_M`] of it.
fn contains_near(set: &Set, z: f64) -> bool {
    set.iter().any(|&(a, b)| z >= a - ROOM_TOL_M && z <= b + ROOM_TOL_M)
}

/// Whether `h` keeps `clearance` from every obstacle and stays inside `bounds`.
fn helix_clear(h: &Arc, obstacles: &ObstacleIndex, clearance: f64, bounds: &Bounds) -> bool {
    let seg = Segment::from(*h);
    segment_hit(&seg, obstacles, clearance).is_none() && bounds_exit(&seg, bounds, BOUNDS_TOL_M).is_none()
}

/// The ground direction a path starts and ends on.
fn ends_course(path: &SmoothedPath) -> Option<(Vec3, Vec3)> {
    let flat = |t: Vec3| Vec3::new(t.x, t.y, 0.0).try_normalize(1e-9);
    let first = path.course.and_then(flat).or_else(|| path.segments.first()?.start_tangent().and_then(flat))?;
    let last = path.segments.last()?.end_tangent().and_then(flat)?;
    Some((first, last))
}

/// `path` (flat, without a profile: [`super::profile::fit_either`] failed on it with
/// `why`; `ground` is its ground track, [`super::profile::ground`]) with a lead or a last
/// helix and the profile that then fits, or [`ProfileError::NoHelix`] when no helix of up
/// to [`MAX_HELIX_TURNS`] turns fits at either place.
pub fn with_helix(
    ground: &Ground,
    path: &SmoothedPath,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
    why: ProfileError,
) -> Result<SmoothedPath, ProfileError> {
    let n = path.waypoints.len();
    let (z0, zt) = (path.waypoints[0].z, path.waypoints[n - 1].z);
    let dz = zt - z0;
    let radius = envelope::flat_turn_radius(aircraft, path.airspeed_mps).unwrap_or(0.0);
    let slope = SlopeLimits::at_airspeed(aircraft, path.airspeed_mps);
    let tas = envelope::planning_tas(aircraft, path.airspeed_mps);
    let inner = envelope::waypoint_circle_radius(radius, aircraft.l1_period_s, tas).unwrap_or(0.0);
    let gradient =
        HELIX_GRADIENT_SHARE * inner / radius.max(f64::MIN_POSITIVE) * if dz >= 0.0 { slope.climb } else { slope.sink };
    let give_up = |why: ProfileError| ProfileError::NoHelix {
        profile: Box::new(why),
        max_turns: MAX_HELIX_TURNS,
        radius_m: radius,
    };
    let (Some((first, last)), true) =
        (ends_course(path), path.flat && radius > 0.0 && gradient > 0.0 && dz.abs() > 0.0)
    else {
        return Err(give_up(why));
    };
    let per_turn = TAU * radius * gradient;
    // How much height the profile fell short by, when it says.
    let short = match &why {
        ProfileError::Unreachable { to_z, reached_z, .. } => Some((to_z - reached_z).abs() + HELIX_SPARE_M),
        _ => None,
    };
    // Sides that are still clear at the last turn count tried (a taller helix on the same
    // circle covers every height of a shorter one, so a blocked side stays blocked).
    let mut open = [[true; 2]; 2];
    // The heights a profile can leave a lead helix at or join a last one from.
    let room = helix_room(ground, path, aircraft);
    let has_room = |place: Place, rise: f64| match place {
        Place::Lead => contains_near(&room.lead, z0 + rise),
        Place::Last => contains_near(&room.last, zt - rise),
    };
    for turns in 1..=MAX_HELIX_TURNS {
        let most = (per_turn * turns as f64).min(dz.abs());
        let mut rises = vec![most];
        if let Some(s) = short.filter(|&s| s < most - 1.0 && s > per_turn * (turns - 1) as f64) {
            rises.push(s);
        }
        for (pi, place) in [Place::Lead, Place::Last].into_iter().enumerate() {
            for (si, ccw) in [true, false].into_iter().enumerate() {
                if !open[pi][si] {
                    continue;
                }
                for (ri, &r) in rises.iter().enumerate() {
                    let rise = r.copysign(dz);
                    let h = match place {
                        Place::Lead => helix_at(path.waypoints[0], first, radius, ccw, turns, rise),
                        Place::Last => {
                            let t = path.waypoints[n - 1];
                            helix_at(Vec3::new(t.x, t.y, zt - rise), last, radius, ccw, turns, rise)
                        }
                    };
                    if !helix_clear(&h, obstacles, clearance, bounds) {
                        if ri == 0 {
                            open[pi][si] = false;
                        }
                        break;
                    }
                    if !has_room(place, rise) {
                        continue;
                    }
                    let mut p = path.clone();
                    match place {
                        Place::Lead => {
                            p.waypoints[0].z = z0 + rise;
                            p.lead_helix = Some(h);
                        }
                        Place::Last => {
                            p.waypoints[n - 1].z = zt - rise;
                            p.last_helix = Some(h);
                        }
                    }
                    if let Ok(fitted) = fit_either_in(ground, &p, aircraft, obstacles, clearance, bounds) {
                        return Ok(fitted);
                    }
                }
            }
        }
        if open.iter().flatten().all(|o| !o) {
            break;
        }
    }
    Err(give_up(why))
}

/// `path` with `turns` more full circles where it changes height or, without a helix, a
/// level circle of `turns` turns (a loiter) at the UAV's start or else at the target,
/// every helix on `radius` (at least its own: a continuous parameter beside the count):
/// the rendezvous lengthens a path this way where its own turns cannot absorb the time
/// it must lose. `None` when no such circle keeps the clearance and the box.
pub fn with_circles(
    path: &SmoothedPath,
    turns: u32,
    radius: f64,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
) -> Option<SmoothedPath> {
    if !path.flat || turns == 0 {
        return None;
    }
    let (first, last) = ends_course(path)?;
    let fits = |p: &mut SmoothedPath| p.reassemble().is_ok() && p.check_field(obstacles, clearance, bounds).is_ok();
    let grown = |h: &Arc, course: Vec3| {
        let before = (h.sweep / TAU).round() as u32;
        helix_at(h.start, course, radius.max(h.radius), h.axis.z > 0.0, before + turns, h.rise)
    };
    // An existing helix turns more (the last one starts where it did and still ends at the
    // target).
    for (lead, course) in [(true, first), (false, last)] {
        let mut p = path.clone();
        let slot = if lead { &mut p.lead_helix } else { &mut p.last_helix };
        let Some(h) = *slot else { continue };
        *slot = Some(grown(&h, course));
        if fits(&mut p) {
            return Some(p);
        }
    }
    let n = path.waypoints.len();
    for place in [Place::Lead, Place::Last] {
        for ccw in [true, false] {
            let mut p = path.clone();
            match place {
                Place::Lead if p.lead_helix.is_none() => {
                    p.lead_helix = Some(helix_at(path.waypoints[0], first, radius, ccw, turns, 0.0))
                }
                Place::Last if p.last_helix.is_none() => {
                    p.last_helix = Some(helix_at(path.waypoints[n - 1], last, radius, ccw, turns, 0.0))
                }
                _ => continue,
            }
            if fits(&mut p) {
                return Some(p);
            }
        }
    }
    None
}

/// The smallest radius of a circle [`with_circles`] adds to `path`: its helix's, or the
/// envelope's turn radius.
pub fn circle_radius(path: &SmoothedPath, aircraft: &Aircraft) -> Option<f64> {
    match path.helices().next() {
        Some(h) => Some(h.radius),
        None => envelope::flat_turn_radius(aircraft, path.airspeed_mps).ok(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The room of a helix is a relaxation of every profile: no start or end height outside
    /// it has one (so skipping those heights leaves the helices [`with_helix`] finds as
    /// they were), and it is not the whole range either (it does skip heights).
    #[test]
    fn no_height_outside_the_room_has_a_profile() {
        use super::super::profile::ground;
        use super::super::smooth::smooth_geometry;
        use crate::geometry::Obstacle;
        use rand::{Rng, SeedableRng, rngs::StdRng};
        let a = Aircraft::default();
        let bounds = Bounds::UNBOUNDED;
        let mut rng = StdRng::seed_from_u64(23);
        let (mut inside, mut fitted, mut checked) = (0, 0, 0);
        for _ in 0..16 {
            let (z0, dz) = (400.0, rng.gen_range(150.0..300.0) * if rng.gen_bool(0.5) { 1.0 } else { -1.0 });
            let n = 5;
            let w: Vec<Vec3> = (0..n)
                .map(|k| {
                    let y = if k == 0 || k == n - 1 { 0.0 } else { rng.gen_range(-150.0..150.0) };
                    Vec3::new(400.0 * k as f64, y, z0 + dz * k as f64 / (n - 1) as f64)
                })
                .collect();
            let spheres = (0..40)
                .map(|_| Obstacle::Sphere {
                    center: Vec3::new(
                        rng.gen_range(0.0..1600.0),
                        rng.gen_range(-250.0..250.0),
                        rng.gen_range(0.0..800.0),
                    ),
                    radius: rng.gen_range(20.0..60.0),
                })
                .collect();
            let obstacles = ObstacleIndex::new(spheres);
            let path = smooth_geometry(&w, Some(Vec3::x()), &a).expect("smooths");
            let g = ground(&path, &obstacles, a.clearance_m, &bounds);
            let room = helix_room(&g, &path, &a);
            let zt = z0 + dz;
            for k in 0..=30 {
                let rise = dz * k as f64 / 30.0;
                for place in [Place::Lead, Place::Last] {
                    let mut p = path.clone();
                    let (z, set) = match place {
                        Place::Lead => (z0 + rise, &room.lead),
                        Place::Last => (zt - rise, &room.last),
                    };
                    match place {
                        Place::Lead => p.waypoints[0].z = z,
                        Place::Last => p.waypoints[n - 1].z = z,
                    }
                    let fits = fit_either_in(&g, &p, &a, &obstacles, a.clearance_m, &bounds).is_ok();
                    assert!(!fits || contains_near(set, z), "{place:?} at {z:.2} m fits outside its room {set:?}");
                    checked += 1;
                    inside += usize::from(contains_near(set, z));
                    fitted += usize::from(fits);
                }
            }
        }
        assert!(fitted > 0 && inside < checked, "{fitted} fitted, {inside} of {checked} heights in the room");
    }

    #[test]
    fn a_helix_returns_over_its_start_on_its_course_at_its_rise() {
        let course = Vec3::new(0.6, 0.8, 0.0);
        for ccw in [true, false] {
            let h = helix_at(Vec3::new(10.0, 20.0, 100.0), course, 120.0, ccw, 3, 150.0);
            assert!(h.end().metric_distance(&Vec3::new(10.0, 20.0, 250.0)) < 1e-9, "{:?}", h.end());
            let t0 = h.tangent_at(0.0);
            let t1 = h.tangent_at(h.length());
            for t in [t0, t1] {
                let g = Vec3::new(t.x, t.y, 0.0).normalize();
                assert!(g.metric_distance(&course) < 1e-9, "{t:?}");
                assert!((t.z / t.xy().norm() - 150.0 / (TAU * 3.0 * 120.0)).abs() < 1e-12);
            }
            assert!((h.length() - (TAU * 3.0 * 120.0).hypot(150.0)).abs() < 1e-9);
            assert!((h.gradient() - 150.0 / (TAU * 3.0 * 120.0)).abs() < 1e-15);
            let (lo, hi) = h.bounding_box();
            assert!((lo.z - 100.0).abs() < 1e-12 && (hi.z - 250.0).abs() < 1e-12);
            // Every sampled point on the vertical cylinder, at its share of the rise.
            let pts = h.sample_chord(0.05);
            for w in pts.windows(2) {
                assert!(w[1].z > w[0].z);
            }
            for p in pts {
                assert!(((p - h.center).xy().norm() - 120.0).abs() < 1e-9);
            }
        }
    }
}
