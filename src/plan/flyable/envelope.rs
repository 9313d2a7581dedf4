//! The climb and sink limits of an aircraft as path gradients, in one place for every stage
//! that must respect them (graph search, shortcutting, smoothing, validation).
//!
//! An autopilot in AUTO (ArduPlane's TECS) climbs at most `TECS_CLMB_MAX` and sinks at most
//! `TECS_SINK_MAX` m/s; a leg steeper than that is flown below its line and the aircraft
//! reaches the next waypoint late and low. The plan keeps a share of the limit in hand
//! ([`CLIMB_LIMIT_SHARE`]) for the energy controller's own corrections (wind, speed changes).

use super::turn_radius::{TurnRadiusError, min_turn_radius};
use crate::geometry::{G, Vec3};
use crate::scenario::{Aircraft, Guidance};

/// Share of the aircraft's climb and sink rates a planned leg may ask for.
pub const CLIMB_LIMIT_SHARE: f64 = 0.8;
/// Share of `ROLL_LIMIT_DEG` a planned turn uses: the L1 law needs bank in hand to
/// correct the track on a curve.
pub const BANK_LIMIT_SHARE: f64 = 0.8;
/// Smallest flown radius a circle of waypoints is planned on, per `NAVL1_PERIOD` x true
/// airspeed. ArduPlane cannot fly a circle of waypoints tighter than about `0.24 P V`
/// and on a circle of radius `R` settles outside it at `sqrt(R^2 + (0.26 P V)^2)`; at
/// `0.38 P V` the waypoints go on `0.28 P V`, where the offset model holds within 3 %
/// (measured on the 4.5.6 SITL binary, sitl/README.md).
pub const L1_MIN_RADIUS_PER_PV: f64 = 0.38;
/// Offset of the circle ArduPlane flies on a circle of waypoints, per NAVL1_PERIOD x true
/// airspeed (flown radius `sqrt(R^2 + (k P V)^2)`, within 3 % for `R > P V / 4`; the
/// mission puts an arc's waypoints inside it, [`crate::mission`]).
pub const L1_CIRCLE_OFFSET_PER_PV: f64 = 0.26;

/// The radius the waypoints of a flown circle of `flown_m` go on at true airspeed
/// `tas_mps` with NAVL1_PERIOD `period_s` (`None`: tighter than ArduPlane flies).
pub fn waypoint_circle_radius(flown_m: f64, period_s: f64, tas_mps: f64) -> Option<f64> {
    let off = L1_CIRCLE_OFFSET_PER_PV * period_s * tas_mps;
    let r2 = flown_m * flown_m - off * off;
    (r2 > 0.0).then(|| r2.sqrt())
}

/// Whether the plan's turns are level (autopilot guidance) rather than in inclined planes:
/// ArduPlane's L1 law turns in the horizontal plane, and TECS changes height on the legs.
pub fn is_flat(a: &Aircraft) -> bool {
    a.guidance == Guidance::Autopilot
}

/// True airspeed a plan flown at equivalent airspeed `eas_mps` is sized for (ArduPlane holds
/// EAS, so it flies faster, turns wider and climbs shallower up high).
pub fn planning_tas(a: &Aircraft, eas_mps: f64) -> f64 {
    eas_mps * a.tas_factor
}

/// The radius of every level turn of an autopilot plan at equivalent airspeed `eas_mps`:
/// the largest of the load-factor bound, the bank bound (at [`BANK_LIMIT_SHARE`] of
/// `max_bank_deg`) and the L1 bound ([`L1_MIN_RADIUS_PER_PV`]), all at true airspeed.
pub fn flat_turn_radius(a: &Aircraft, eas_mps: f64) -> Result<f64, TurnRadiusError> {
    let v = planning_tas(a, eas_mps);
    let load = min_turn_radius(v, a.max_load_factor, 0.0)?;
    let bank = (BANK_LIMIT_SHARE * a.max_bank_deg).to_radians();
    let by_bank = if bank > 0.0 && bank < std::f64::consts::FRAC_PI_2 { v * v / (G * bank.tan()) } else { 0.0 };
    let by_l1 = L1_MIN_RADIUS_PER_PV * a.l1_period_s * v;
    Ok(load.max(by_bank).max(by_l1))
}

/// The gradients a route may have: any. Routes and altitudes are planned apart (issue 23):
/// in a 3-D Voronoi graph most edges are steep, so a gradient filter on them disconnects
/// the graph; the route's ground track gets its altitudes afterwards
/// ([`super::profile`]), within the climb and sink gradients.
pub const ROUTE_SLOPES: SlopeLimits = SlopeLimits::UNLIMITED;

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
                let v = planning_tas(a, airspeed_mps).max(f64::MIN_POSITIVE);
                SlopeLimits {
                    climb: (CLIMB_LIMIT_SHARE * a.max_climb_mps / v).max(0.0),
                    sink: (CLIMB_LIMIT_SHARE * a.max_sink_mps / v).max(0.0),
                }
            }
        }
    }

    /// Both gradients times `share` (a stricter limit, for legs that must leave run free).
    pub fn scaled(&self, share: f64) -> SlopeLimits {
        SlopeLimits { climb: self.climb * share, sink: self.sink * share }
    }

    /// The limit in the direction of a rise `dz`.
    pub fn limit_for(&self, dz: f64) -> f64 {
        if dz >= 0.0 { self.climb } else { self.sink }
    }

    /// Whether a rise `dz` over horizontal run `run` is within the limits.
    pub fn allows_rise(&self, run: f64, dz: f64) -> bool {
        let limit = self.limit_for(dz);
        !limit.is_finite() || dz.abs() <= limit * run.max(0.0) + GRADIENT_TOL * run.max(1.0)
    }

    pub fn is_limited(&self) -> bool {
        self.climb.is_finite() || self.sink.is_finite()
    }

    /// What flying `from -> to` costs within these gradients, metres: its length when it is
    /// within them, else the length of the shortest flight that changes height as much
    /// (`|dz| sqrt(1 + g^2) / g` at the limit `g`: the run a helix would have to add).
    pub fn climb_cost(&self, from: Vec3, to: Vec3) -> f64 {
        let d = to - from;
        let length = d.norm();
        let g = self.limit_for(d.z);
        if !g.is_finite() || g <= 0.0 {
            return length;
        }
        length.max(d.z.abs() * (1.0 + g * g).sqrt() / g)
    }

    /// Whether the straight leg `from -> to` (flown in that direction) is within the limits:
    /// its rise is at most `climb` times its horizontal length, its drop at most `sink` times.
    pub fn allows(&self, from: Vec3, to: Vec3) -> bool {
        // sqrt, not hypot: this runs on every edge relaxation of the searches.
        let (dx, dy) = (to.x - from.x, to.y - from.y);
        self.allows_rise((dx * dx + dy * dy).sqrt(), to.z - from.z)
    }
}

impl std::fmt::Display for SlopeLimits {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "climb gradient {:.3}, sink gradient {:.3}", self.climb, self.sink)
    }
}

/// Why a ground track has no altitude profile within the gradients.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// The target's altitude is out of reach at the end of the track.
    #[error(
        "{verb} {need_m:.1} m from {from_z:.1} m to the target's {to_z:.1} m needs {needed_run_m:.0} m of straight run at gradient {gradient:.3}; the route's {track_m:.0} m ground track has {run_m:.0} m of run for the climb (its lines, and its turns' arcs) and reaches at most {reached_z:.1} m"
    )]
    Unreachable {
        verb: &'static str,
        need_m: f64,
        from_z: f64,
        to_z: f64,
        needed_run_m: f64,
        gradient: f64,
        track_m: f64,
        run_m: f64,
        reached_z: f64,
        /// Ground distance along the track of the last point where the bands still meet.
        at_s: f64,
    },
    /// The free altitudes of the corridor narrow out of reach.
    #[error(
        "at {at_s:.0} m along the ground track, ({x:.1}, {y:.1}), the free altitudes are {free} and within its gradients the aircraft can only be at {reach} there"
    )]
    Pinched { at_s: f64, x: f64, y: f64, free: String, reach: String },
    /// Neither profile nor helix: no helix of up to `max_turns` turns keeps the clearance
    /// and the box at the UAV's start or at the target.
    #[error(
        "{profile}; and no helix of up to {max_turns} turns of radius {radius_m:.0} m has room (clearance and box) at the UAV's start or at the target"
    )]
    NoHelix { profile: Box<ProfileError>, max_turns: u32, radius_m: f64 },
}

impl ProfileError {
    /// Where on the ground the profile failed, when it says (a pinch).
    pub fn ground_point(&self) -> Option<nalgebra::Vector2<f64>> {
        match self {
            ProfileError::Pinched { x, y, .. } => Some(nalgebra::Vector2::new(*x, *y)),
            ProfileError::NoHelix { profile, .. } => profile.ground_point(),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_helix_says_its_profile_once() {
        // The inner reason is in the message, not also a `source()` (an error chain
        // printed with `{:#}` would repeat it).
        let pinch = ProfileError::Pinched { at_s: 2181.0, x: 1.0, y: 2.0, free: "a".into(), reach: "b".into() };
        let e = ProfileError::NoHelix { profile: Box::new(pinch), max_turns: 12, radius_m: 142.0 };
        assert!(std::error::Error::source(&e).is_none());
        assert_eq!(e.to_string().matches("at 2181 m along").count(), 1, "{e}");
    }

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
        // Up high the same climb rate is a shallower gradient at the higher true airspeed.
        let high = SlopeLimits::of(&Aircraft { tas_factor: 1.25, ..a });
        assert!((high.climb - 0.16).abs() < 1e-12 && high.allows_rise(100.0, 16.0) && !high.allows_rise(100.0, 16.1));
    }

    #[test]
    fn the_l1_bound_dominates_at_default_settings() {
        let a = Aircraft { tas_factor: 1.03, ..Aircraft::default() };
        let r = flat_turn_radius(&a, 20.0).unwrap();
        assert!((r - 0.38 * 17.0 * 20.6).abs() < 1e-9, "{r}");
        // A short period and a low bank limit: the bank bound.
        let b = Aircraft { l1_period_s: 5.0, max_bank_deg: 20.0, ..a };
        let v: f64 = 20.6;
        assert!((flat_turn_radius(&b, 20.0).unwrap() - v * v / (G * 16f64.to_radians().tan())).abs() < 1e-9);
    }
}
