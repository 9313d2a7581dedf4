//! A waypoint route made a flyable path, checked: the smoothing ([`smooth_geometry`]), the
//! repair of corners whose turn fails ([`fix_corners`]), for autopilot guidance the
//! altitude profile ([`fit_either`]) with a helix where the track is too short for it
//! ([`with_helix`]), then the gradients, the clearance and the box; where a turn's arcs,
//! which cut inside the corners the corridor was sampled on, lose clearance, the corridor
//! narrowed along them and the profile again ([`Ground::keep_clear_along`]).

use super::helix::with_helix;
use super::profile::{Ground, fit_either, fit_either_in, ground};
use super::smooth::{SmoothError, SmoothedPath, check_line_gradients, fix_corners, smooth_geometry};
use crate::geometry::{ObstacleIndex, Segment, Vec3};
use crate::scenario::{Aircraft, Bounds};

/// Smooth a waypoint path (UAV position first, target last) and check its clearance and
/// that it stays inside `bounds`. For autopilot guidance the waypoints' altitudes are the
/// route's, which the profile replaces (the UAV's and the target's stay): the route's
/// own gradients may be anything.
pub fn smooth_path(
    waypoints: &[Vec3],
    course: Option<Vec3>,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    bounds: &Bounds,
) -> Result<SmoothedPath, SmoothError> {
    let clearance = aircraft.clearance_m;
    let mut path = smooth_geometry(waypoints, course, aircraft)?;
    // A corner whose turn loses clearance or leaves the box tries other transitions first.
    fix_corners(&mut path, obstacles, clearance, bounds);
    let field = if path.flat {
        let mut track = ground(&path, obstacles, clearance, bounds);
        let (mut fitted, mut field) = fit_flat(&track, &path, aircraft, obstacles, clearance, bounds)?;
        // A piece that strays from the polyline the corridor was sampled on (a turn's arcs)
        // and loses clearance there: the corridor narrowed along it, and the profile again.
        for _ in 0..MAX_CORRIDOR_REPAIRS {
            let Err(SmoothError::Clearance { segment, .. }) = field else { break };
            let helix = fitted.helices().any(|h| Segment::from(*h) == fitted.segments[segment]);
            if helix || !track.keep_clear_along(&fitted.segments[segment], obstacles, clearance, bounds) {
                break;
            }
            match fit_flat(&track, &path, aircraft, obstacles, clearance, bounds) {
                Ok(next) => (fitted, field) = next,
                // No profile keeps that piece clear: the last failure stands.
                Err(_) => break,
            }
        }
        path = fitted;
        field
    } else {
        path.check_field(obstacles, clearance, bounds)
    };
    check_line_gradients(&path)?;
    field?;
    Ok(path)
}

/// Repairs of the corridor per path ([`Ground::keep_clear_along`]), each after a piece
/// lost clearance.
pub const MAX_CORRIDOR_REPAIRS: usize = 4;

/// The profile of flat `path` on `track` (with a helix where the track is too short for
/// the height change), and its clearance and box check.
fn fit_flat(
    track: &Ground,
    path: &SmoothedPath,
    aircraft: &Aircraft,
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
) -> Result<(SmoothedPath, Result<(), SmoothError>), SmoothError> {
    let mut path = match fit_either_in(track, path, aircraft, obstacles, clearance, bounds) {
        Ok(p) => p,
        Err(why) => with_helix(track, path, aircraft, obstacles, clearance, bounds, why)?,
    };
    // The turns now fly at other heights: one more repair, and the profile again for
    // the turns it changed.
    let mut field = path.check_field(obstacles, clearance, bounds);
    if field.is_err() && fix_corners(&mut path, obstacles, clearance, bounds) {
        path = fit_either(&path, aircraft, obstacles, clearance, bounds)?;
        field = path.check_field(obstacles, clearance, bounds);
    }
    Ok((path, field))
}

/// A route as [`smooth_path`] smoothed it, with the waypoints, course and aircraft it was
/// smoothed for: what a later stage may take in place of smoothing the same waypoints again for the
/// same course and aircraft.
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothing {
    pub waypoints: Vec<Vec3>,
    pub course: Option<Vec3>,
    pub aircraft: Aircraft,
    pub path: SmoothedPath,
}
