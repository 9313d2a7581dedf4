//! Minimum turn radius of a fixed-wing aircraft in a plane inclined to the horizontal
//! (spec Sec. 1, the paper's Eq. 1).
//!
//! The radius grows with the plane's inclination because at the lowest point of the
//! circle gravity opposes the centripetal direction; Eq. 1 is that worst point.

use crate::geometry::{G, Vec3};

/// The smallest denominator `sqrt(eta^2 + sin^2 - 1) - sin` (in units of g) accepted as a
/// turn: below it the radius exceeds a million times `va^2/g`, i.e. the plane is steeper
/// than the aircraft can practically turn in.
pub const MIN_TURN_ACCEL_G: f64 = 1e-6;

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TurnRadiusError {
    #[error("max_load_factor {0} must exceed 1: with lift at most the weight no turn is possible")]
    LoadFactor(f64),
    #[error("airspeed {0} m/s must be positive and finite")]
    Airspeed(f64),
    #[error(
        "a plane inclined at {theta_deg:.3} deg is steeper than an aircraft with max_load_factor {eta} can turn in"
    )]
    TooSteep { theta_deg: f64, eta: f64 },
}

/// Eq. (1): `r = va^2 / (g (sqrt(eta^2 + sin^2(theta) - 1) - sin(theta)))`, theta in rad.
pub fn min_turn_radius(airspeed_mps: f64, max_load_factor: f64, theta: f64) -> Result<f64, TurnRadiusError> {
    if max_load_factor.is_nan() || max_load_factor <= 1.0 || !max_load_factor.is_finite() {
        return Err(TurnRadiusError::LoadFactor(max_load_factor));
    }
    if airspeed_mps.is_nan() || airspeed_mps <= 0.0 || !airspeed_mps.is_finite() {
        return Err(TurnRadiusError::Airspeed(airspeed_mps));
    }
    let s = theta.clamp(0.0, std::f64::consts::FRAC_PI_2).sin();
    let denom = (max_load_factor * max_load_factor + s * s - 1.0).sqrt() - s;
    let r = airspeed_mps * airspeed_mps / (G * denom);
    if denom < MIN_TURN_ACCEL_G || !r.is_finite() {
        return Err(TurnRadiusError::TooSteep { theta_deg: theta.to_degrees(), eta: max_load_factor });
    }
    Ok(r)
}

/// Inclination of the plane with normal `normal` to the horizontal, in `[0, pi/2]` rad;
/// the sign of the normal is irrelevant.
pub fn plane_inclination(normal: Vec3) -> f64 {
    normal.normalize().z.abs().min(1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_table_va20_eta2() {
        for (deg, want) in [(0.0, 23.549337), (30.0, 31.309035), (90.0, 40.788649)] {
            let r = min_turn_radius(20.0, 2.0, f64::to_radians(deg)).unwrap();
            assert!((r - want).abs() < 1e-6, "{deg}: {r}");
        }
    }

    #[test]
    fn radius_grows_with_inclination() {
        let mut last = 0.0;
        for i in 0..=90 {
            let r = min_turn_radius(25.0, 1.5, f64::to_radians(i as f64)).unwrap();
            assert!(r > last);
            last = r;
        }
    }

    #[test]
    fn typed_errors() {
        assert_eq!(min_turn_radius(20.0, 1.0, 0.0), Err(TurnRadiusError::LoadFactor(1.0)));
        assert!(matches!(min_turn_radius(20.0, 0.5, 0.3), Err(TurnRadiusError::LoadFactor(_))));
        assert!(matches!(min_turn_radius(0.0, 2.0, 0.3), Err(TurnRadiusError::Airspeed(_))));
        assert!(matches!(
            min_turn_radius(20.0, 1.0 + 1e-7, std::f64::consts::FRAC_PI_2),
            Err(TurnRadiusError::TooSteep { .. })
        ));
        assert!(min_turn_radius(20.0, 1.0 + 1e-7, 0.0).is_ok());
    }

    #[test]
    fn inclination_of_normals() {
        assert_eq!(plane_inclination(Vec3::z()), 0.0);
        assert!((plane_inclination(-Vec3::z())).abs() < 1e-15);
        assert!((plane_inclination(Vec3::x()) - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }
}
