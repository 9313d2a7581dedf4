//! Line-of-sight shortcutting: a waypoint path from the graph search zigzags from Voronoi
//! vertex to Voronoi vertex; dropping every waypoint whose neighbours see each other leaves
//! the corners the obstacles need and no more (issue 13: about 50 corners over 6 km before,
//! each a turn that lengthens the flown path).
//!
//! Greedy farthest-visible: from the current waypoint, the next kept one is the farthest
//! later waypoint in sight, where "in sight" means the straight leg keeps the clearance
//! (plus [`SHORTCUT_EXTRA_CLEARANCES`]) from every obstacle, stays in the flyable box and is
//! within the aircraft's climb and sink gradients.

use crate::geometry::{ObstacleIndex, Vec3};
use crate::plan::flyable::envelope::SlopeLimits;
use crate::plan::flyable::field::leg_is_clear;
use crate::scenario::Bounds;

/// A shortcut leg keeps this many clearances beyond the clearance itself: the turns that
/// smoothing puts at the remaining corners cut inside them, towards the obstacles that
/// ended the leg, and the extra room lets most of them keep the clearance.
pub const SHORTCUT_EXTRA_CLEARANCES: f64 = 1.0;
/// The forward scan from a waypoint stops after this many consecutive later waypoints out of
/// sight (the farthest visible one found so far is kept): sight lines in a dense field end
/// within a few waypoints, and a full scan would cost O(n^2) leg checks per path.
pub const MAX_BLOCKED_LOOKAHEAD: usize = 12;

/// Indices of the waypoints of `waypoints` the shortcut path keeps (always the first and
/// the last). `clearance` is the aircraft's; legs keep
/// `clearance * (1 + SHORTCUT_EXTRA_CLEARANCES)`. A leg of the input path that is itself not
/// in sight (e.g. steeper than `slopes`) is kept as it is.
pub fn shortcut(
    waypoints: &[Vec3],
    obstacles: &ObstacleIndex,
    clearance: f64,
    bounds: &Bounds,
    slopes: &SlopeLimits,
) -> Vec<usize> {
    let n = waypoints.len();
    let mut kept = Vec::with_capacity(n.min(32));
    if n == 0 {
        return kept;
    }
    let margin = clearance * (1.0 + SHORTCUT_EXTRA_CLEARANCES);
    let mut i = 0;
    kept.push(0);
    while i + 1 < n {
        let mut next = i + 1;
        let mut blocked = 0;
        for j in i + 2..n {
            if leg_is_clear(waypoints[i], waypoints[j], obstacles, margin, bounds, slopes) {
                next = j;
                blocked = 0;
            } else {
                blocked += 1;
                if blocked >= MAX_BLOCKED_LOOKAHEAD {
                    break;
                }
            }
        }
        kept.push(next);
        i = next;
    }
    kept
}

/// Polyline length of `waypoints`.
pub fn polyline_length(waypoints: &[Vec3]) -> f64 {
    waypoints.windows(2).map(|w| w[0].metric_distance(&w[1])).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Obstacle;

    #[test]
    fn zigzag_in_open_space_becomes_one_leg() {
        let w: Vec<Vec3> =
            (0..10).map(|i| Vec3::new(100.0 * i as f64, if i % 2 == 0 { 0.0 } else { 30.0 }, 200.0)).collect();
        let idx = ObstacleIndex::new(vec![]);
        assert_eq!(shortcut(&w, &idx, 10.0, &Bounds::UNBOUNDED, &SlopeLimits::UNLIMITED), vec![0, 9]);
    }

    #[test]
    fn an_obstacle_keeps_its_corner() {
        let w = [Vec3::new(0.0, 0.0, 0.0), Vec3::new(500.0, 200.0, 0.0), Vec3::new(1000.0, 0.0, 0.0)];
        let idx = ObstacleIndex::new(vec![Obstacle::Sphere { center: Vec3::new(500.0, 0.0, 0.0), radius: 50.0 }]);
        assert_eq!(shortcut(&w, &idx, 10.0, &Bounds::UNBOUNDED, &SlopeLimits::UNLIMITED), vec![0, 1, 2]);
    }

    #[test]
    fn a_too_steep_shortcut_is_not_taken() {
        let w = [Vec3::new(0.0, 0.0, 0.0), Vec3::new(500.0, 0.0, 0.0), Vec3::new(600.0, 0.0, 100.0)];
        let idx = ObstacleIndex::new(vec![]);
        let s = SlopeLimits { climb: 0.15, sink: 0.15 };
        // 0 -> 2 rises 100 m over 600 m (0.167): too steep; the input legs are kept.
        assert_eq!(shortcut(&w, &idx, 10.0, &Bounds::UNBOUNDED, &s), vec![0, 1, 2]);
        let s = SlopeLimits { climb: 0.2, sink: 0.2 };
        assert_eq!(shortcut(&w, &idx, 10.0, &Bounds::UNBOUNDED, &s), vec![0, 2]);
    }
}
