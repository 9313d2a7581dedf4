//! Vectors in local ENU metres (x east, y north, z up): nalgebra's, under the crate's names.
//!
//! The planner uses nalgebra's own operations throughout (`dot(&b)`, `cross(&b)`, `norm()`,
//! `metric_distance(&b)`, `try_normalize`, `lerp`, `inf`/`sup`, [`Unit`], [`Rotation3`]) so
//! that the maths reads like the rest of the Rust geometry ecosystem (parry, rapier). Only
//! the few domain operations nalgebra has no name for live here, in [`Vec3Ext`].
//! `Vector3<f64>` is `Copy` and stack-allocated, and serialises as `[x, y, z]`, which is
//! the plan JSON's point format.

pub use nalgebra::{Rotation3, Unit, Vector3};

/// A point or displacement in local ENU metres.
pub type Vec3 = Vector3<f64>;
/// A direction: a unit vector by construction (arc axes, turn-plane normals).
pub type UnitVec3 = Unit<Vec3>;

/// A vector shorter than this has no direction (`try_normalize` and `Unit::try_new` return
/// `None`): any length a computation can produce short of underflow still has one, so a
/// caller must decide what a degenerate direction means instead of silently getting NaN.
pub const DIRECTION_MIN_NORM: f64 = 1e-300;

/// Domain operations nalgebra has no name for.
pub trait Vec3Ext {
    /// The projection onto the horizontal plane (z dropped).
    fn horizontal(&self) -> Vec3;
    /// Every component finite (no NaN, no infinity).
    fn is_finite(&self) -> bool;
}

impl Vec3Ext for Vec3 {
    fn horizontal(&self) -> Vec3 {
        Vec3::new(self.x, self.y, 0.0)
    }
    fn is_finite(&self) -> bool {
        self.iter().all(|c| c.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_is_right_handed() {
        assert_eq!(Vec3::x().cross(&Vec3::y()), Vec3::z());
        assert_eq!(Vec3::y().cross(&Vec3::z()), Vec3::x());
    }

    #[test]
    fn zero_has_no_direction() {
        assert!(Vec3::zeros().try_normalize(DIRECTION_MIN_NORM).is_none());
        assert!(Unit::try_new(Vec3::zeros(), DIRECTION_MIN_NORM).is_none());
        assert!((Vec3::new(3.0, 4.0, 0.0).normalize().norm() - 1.0).abs() < 1e-15);
    }

    /// The plan JSON's point format: a bare `[x, y, z]` array, both ways.
    #[test]
    fn serialises_as_a_plain_array() {
        let v = Vec3::new(1.5, -2.0, 300.25);
        assert_eq!(serde_json::to_string(&v).unwrap(), "[1.5,-2.0,300.25]");
        assert_eq!(serde_json::from_str::<Vec3>("[1.5, -2.0, 300.25]").unwrap(), v);
        let u = Unit::new_normalize(Vec3::new(0.0, 0.0, 2.0));
        assert_eq!(serde_json::to_string(&u).unwrap(), "[0.0,0.0,1.0]");
    }

    #[test]
    fn domain_helpers() {
        let v = Vec3::new(3.0, 4.0, 12.0);
        assert_eq!(v.horizontal(), Vec3::new(3.0, 4.0, 0.0));
        assert!(v.is_finite());
        assert!(!Vec3::new(0.0, f64::NAN, 0.0).is_finite());
        assert!(!Vec3::new(f64::INFINITY, 0.0, 0.0).is_finite());
    }
}
