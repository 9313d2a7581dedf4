//! The climb and sink limits of an aircraft as path gradients, in one place for every stage
//! that must respect them (graph search, shortcutting, smoothing, validation).
//!
//! An autopilot in AUTO (ArduPlane's TECS) climbs at most `TECS_CLMB_MAX` and sinks at most
//! `TECS_SINK_MAX` m/s; a leg steeper than that is flown below its line and the aircraft
//! reaches the next waypoint late and low. The plan keeps a share of the limit in hand
//! ([`CLIMB_LIMIT_SHARE`]) for the energy controller's own corrections (wind, speed changes).

use crate::geometry::Vec3;
use crate::scenario::{Aircraft, Guidance};

/// Share of the aircraft's climb and sink rates a planned leg may ask for.
pub const CLIMB_LIMIT_SHARE: f64 = 0.8;

/// Slack on a gradient test, so a leg exactly at the limit (up to rounding) passes.
const GRADIENT_TOL: f64 = 1e-9;

/// Largest gradients (rise over horizontal run) a leg may have, up and down.
///
/// `climb = CLIMB_LIMIT_SHARE * max_climb_mps / airspeed_mps`, `sink` likewise with
/// `max_sink_mps`. The vertical speed over airspeed is the sine of the flight-path angle,
/// and rise over run its tangent, which is larger: a leg within the gradient climbs at most
/// `CLIMB_LIMIT_SHARE * max_climb_mps` at the nominal airspeed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlopeLimits {
    pub climb: f64,
    pub sink: f64,
}

impl SlopeLimits {
    /// No limit: the paper's point-mass model climbs at any angle.
    pub const UNLIMITED: SlopeLimits = SlopeLimits { climb: f64::INFINITY, sink: f64::INFINITY };

    /// The limits of `a` at its nominal airspeed; unlimited for `guidance = "paper"`.
    pub fn of(a: &Aircraft) -> SlopeLimits {
        Self::at_airspeed(a, a.airspeed_mps)
    }

    /// The limits of `a` flown at `airspeed_mps` (faster flight turns the same climb rate
    /// into a shallower gradient).
    pub fn at_airspeed(a: &Aircraft, airspeed_mps: f64) -> SlopeLimits {
        match a.guidance {
            Guidance::Paper => Self::UNLIMITED,
            Guidance::Autopilot => {
                let v = airspeed_mps.max(f64::MIN_POSITIVE);
                SlopeLimits {
                    climb: (CLIMB_LIMIT_SHARE * a.max_climb_mps / v).max(0.0),
                    sink: (CLIMB_LIMIT_SHARE * a.max_sink_mps / v).max(0.0),
                }
            }
        }
    }

    pub fn is_limited(&self) -> bool {
        self.climb.is_finite() || self.sink.is_finite()
    }

    /// Whether the straight leg `from -> to` (flown in that direction) is within the limits:
    /// its rise is at most `climb` times its horizontal length, its drop at most `sink` times.
    pub fn allows(&self, from: Vec3, to: Vec3) -> bool {
        let dz = to.z - from.z;
        let run = (to.x - from.x).hypot(to.y - from.y);
        let limit = if dz >= 0.0 { self.climb } else { self.sink };
        !limit.is_finite() || dz.abs() <= limit * run + GRADIENT_TOL * run.max(1.0)
    }
}

impl std::fmt::Display for SlopeLimits {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "climb gradient {:.3}, sink gradient {:.3}", self.climb, self.sink)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn autopilot_limits_and_paper_none() {
        let a = Aircraft { airspeed_mps: 20.0, max_climb_mps: 5.0, max_sink_mps: 2.5, ..Aircraft::default() };
        let s = SlopeLimits::of(&a);
        assert!((s.climb - 0.2).abs() < 1e-12 && (s.sink - 0.1).abs() < 1e-12);
        assert!(s.allows(Vec3::zeros(), Vec3::new(100.0, 0.0, 20.0)));
        assert!(!s.allows(Vec3::zeros(), Vec3::new(100.0, 0.0, 21.0)));
        assert!(!s.allows(Vec3::zeros(), Vec3::new(100.0, 0.0, -11.0)));
        assert!(!s.allows(Vec3::zeros(), Vec3::new(0.0, 0.0, 1.0)), "a vertical leg");
        let p = SlopeLimits::of(&Aircraft { guidance: Guidance::Paper, ..a });
        assert!(!p.is_limited() && p.allows(Vec3::zeros(), Vec3::new(0.0, 0.0, 100.0)));
    }
}
