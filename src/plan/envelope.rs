//! The flight envelope of `guidance = "autopilot"`: what ArduPlane in AUTO tracks.
//!
//! ArduPlane flies a waypoint polyline with its L1 law (turns in the horizontal plane,
//! bank-limited) and TECS (climb and sink rates limited by `TECS_CLMB_MAX`,
//! `TECS_SINK_MAX`). A plan for it therefore turns only on level arcs, on a radius the L1
//! law can hold, and changes altitude only on straight lines whose gradient TECS flies
//! with margin. These are the one place those limits are computed: the graph search,
//! the smoothing, the lengthening and [`super::validate`] all use them.

use super::turn_radius::{TurnRadiusError, min_turn_radius};
use crate::geometry::G;
use crate::scenario::{Aircraft, Guidance};

/// Share of `TECS_CLMB_MAX` / `TECS_SINK_MAX` a planned gradient uses: TECS reaches its
/// limit only after the pitch loop settles, and a climb flown at the limit lags its
/// schedule (sitl/README.md, "planner's facts"), so a fifth is kept in hand.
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

/// Whether the plan's turns are level (autopilot guidance) rather than in inclined planes.
pub fn is_flat(a: &Aircraft) -> bool {
    a.guidance == Guidance::Autopilot
}

/// True airspeed a plan flown at equivalent airspeed `eas_mps` is sized for.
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

/// The steepest gradients (rise over horizontal run) a planned line may have.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlopeLimits {
    /// Up, positive.
    pub climb: f64,
    /// Down, positive.
    pub sink: f64,
}

impl SlopeLimits {
    /// No limit (the paper's model climbs on any inclined plane).
    pub const UNLIMITED: SlopeLimits = SlopeLimits { climb: f64::INFINITY, sink: f64::INFINITY };
    /// At the aircraft's planned airspeed (`airspeed_mps`, true airspeed via `tas_factor`):
    /// a climb rate `c` at speed `V` is a flight-path angle `asin(c / V)`.
    pub fn of(a: &Aircraft) -> SlopeLimits {
        Self::at(a, a.airspeed_mps)
    }
    /// As [`SlopeLimits::of`] at equivalent airspeed `eas_mps`.
    pub fn at(a: &Aircraft, eas_mps: f64) -> SlopeLimits {
        let v = planning_tas(a, eas_mps).max(f64::MIN_POSITIVE);
        let grad = |rate: f64| {
            let s = (CLIMB_LIMIT_SHARE * rate.max(0.0) / v).min(1.0);
            if s >= 1.0 { f64::INFINITY } else { s / (1.0 - s * s).sqrt() }
        };
        SlopeLimits { climb: grad(a.max_climb_mps), sink: grad(a.max_sink_mps) }
    }
    /// Whether a rise `dz` over horizontal run `run` is within the limits.
    pub fn allows(&self, run: f64, dz: f64) -> bool {
        let lim = if dz >= 0.0 { self.climb } else { self.sink };
        dz.abs() <= lim * run.max(0.0) * (1.0 + GRADIENT_REL_TOL) + GRADIENT_ABS_TOL_M
    }
    /// The limit in the direction of `dz`.
    pub fn limit_for(&self, dz: f64) -> f64 {
        if dz >= 0.0 { self.climb } else { self.sink }
    }
}

/// Slack on a gradient check: rounding of the line ends, relative and metres.
pub const GRADIENT_REL_TOL: f64 = 1e-9;
pub const GRADIENT_ABS_TOL_M: f64 = 1e-6;

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn gradients_follow_the_climb_rate_at_true_airspeed() {
        let a = Aircraft { max_climb_mps: 5.0, max_sink_mps: 2.5, tas_factor: 1.0, ..Aircraft::default() };
        let s = SlopeLimits::at(&a, 20.0);
        let up = (0.8f64 * 5.0 / 20.0).asin().tan();
        assert!((s.climb - up).abs() < 1e-12 && s.sink < s.climb);
        assert!(s.allows(100.0, 100.0 * up) && !s.allows(100.0, 100.0 * up + 0.01));
        assert!(s.allows(100.0, -100.0 * s.sink) && !s.allows(100.0, -100.0 * s.sink - 0.01));
        assert!(!s.allows(0.0, 1.0));
    }
}
