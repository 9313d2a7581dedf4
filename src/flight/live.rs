//! The mission as it stands in the air: each UAV's state predicted to the common start.
//!
//! The aircraft keep flying while the plan is made and uploaded, so the plan starts where
//! each one *will be* at the start moment: its last position advanced along its velocity
//! for the lead time (on its own clock, which runs faster than the wall clock in SITL).

use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::scenario::Scenario;

/// Below this ground speed the velocity says nothing about the course.
pub const MIN_COURSE_SPEED_MPS: f64 = 2.0;

/// What telemetry says of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveFix {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_amsl_m: f64,
    /// North, east, down, m/s.
    pub vel_ned_mps: [f64; 3],
    /// Heading from the autopilot, if it reports one.
    pub heading_deg: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LiveError {
    #[error(
        "uav \"{uav}\" will be at [{x:.1}, {y:.1}, {z:.1}] (ENU) at the start, outside the mission bounds",
        x = at.x, y = at.y, z = at.z
    )]
    OutOfBounds { uav: String, at: Vec3 },
    #[error(
        "uav \"{uav}\" will be {distance_m:.1} m from obstacle[{obstacle}] at the start, closer than its clearance"
    )]
    TooClose { uav: String, obstacle: usize, distance_m: f64 },
}

/// Where a UAV will be after `ahead_s` seconds of straight flight, and its course.
pub fn predict(enu: &EnuFrame, fix: &LiveFix, ahead_s: f64) -> (Vec3, Option<f64>) {
    let p = enu.to_enu(Geodetic::new(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m));
    let [n, e, d] = fix.vel_ned_mps;
    let v = Vec3::new(e, n, -d);
    let course = if n.hypot(e) >= MIN_COURSE_SPEED_MPS {
        Some(e.atan2(n).to_degrees().rem_euclid(360.0))
    } else {
        fix.heading_deg
    };
    (p + v * ahead_s, course)
}

/// A copy of `scenario` with the given UAVs moved to their predicted start states
/// (`None` keeps the file's position and heading), checked against bounds and obstacles.
pub fn live_scenario(scenario: &Scenario, starts: &[Option<(Vec3, Option<f64>)>]) -> Result<Scenario, LiveError> {
    let mut s = scenario.clone();
    for (u, start) in s.uavs.iter_mut().zip(starts) {
        let Some((p, course)) = *start else { continue };
        if !scenario.bounds.contains(p) {
            return Err(LiveError::OutOfBounds { uav: u.id.clone(), at: p });
        }
        for (i, o) in scenario.obstacles.iter().enumerate() {
            let d = o.distance_to_point(p);
            if d < u.aircraft.clearance_m {
                return Err(LiveError::TooClose { uav: u.id.clone(), obstacle: i, distance_m: d });
            }
        }
        u.position = p;
        if let Some(c) = course {
            u.heading_deg = c;
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_follows_the_velocity() {
        let enu = EnuFrame::new(Geodetic::new(22.3, 87.3, 50.0));
        let g = enu.to_geodetic(Vec3::new(100.0, 200.0, 150.0));
        let fix = LiveFix {
            lat_deg: g.lat,
            lon_deg: g.lon,
            alt_amsl_m: g.alt,
            vel_ned_mps: [10.0, 10.0, -1.0],
            heading_deg: None,
        };
        let (p, course) = predict(&enu, &fix, 10.0);
        assert!(p.metric_distance(&Vec3::new(200.0, 300.0, 160.0)) < 1e-3, "{p:?}");
        assert!((course.unwrap() - 45.0).abs() < 1e-9);
        let slow = LiveFix { vel_ned_mps: [0.1, 0.0, 0.0], heading_deg: Some(270.0), ..fix };
        assert_eq!(predict(&enu, &slow, 1.0).1, Some(270.0));
    }
}
