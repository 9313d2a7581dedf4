//! Room to fly in a generated field: the free space kept around UAVs and targets so that a
//! fixed-wing aircraft flying level turns can leave its start and reach the target, and
//! the turn radius that space is sized by.

use crate::geometry::{Obstacle, Vec3};
use crate::plan::PLANNING_LOAD_FACTOR_SHARE;
use crate::plan::apmodel::planning_tas_factor;
use crate::plan::flyable::envelope::{SlopeLimits, flat_turn_radius};
use crate::scenario::{Aircraft, Bounds, Guidance};

/// A vertical cylinder of free space (a level disc when `z_lo == z_hi`): no obstacle comes
/// closer to it than a margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeCylinder {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
    pub z_lo: f64,
    pub z_hi: f64,
}

impl FreeCylinder {
    /// The level disc of `radius` centred at `p`: where a level turn from `p` flies.
    pub fn disc(p: Vec3, radius: f64) -> FreeCylinder {
        FreeCylinder { x: p.x, y: p.y, radius, z_lo: p.z, z_hi: p.z }
    }

    /// The column of `radius` around `p` from its altitude to `z_other` (either way): where
    /// a climbing or descending helix from `p` to that altitude flies.
    pub fn column(p: Vec3, z_other: f64, radius: f64) -> FreeCylinder {
        FreeCylinder { x: p.x, y: p.y, radius, z_lo: p.z.min(z_other), z_hi: p.z.max(z_other) }
    }

    /// Euclidean distance from this cylinder to the obstacle's solid (0 when they meet).
    pub fn distance(&self, o: &Obstacle) -> f64 {
        let gap = |lo: f64, hi: f64| {
            if hi < self.z_lo {
                self.z_lo - hi
            } else if lo > self.z_hi {
                lo - self.z_hi
            } else {
                0.0
            }
        };
        match *o {
            Obstacle::Sphere { center, radius } => {
                let radial = ((center.x - self.x).hypot(center.y - self.y) - self.radius).max(0.0);
                (radial.hypot(gap(center.z, center.z)) - radius).max(0.0)
            }
            Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
                let radial = ((cx - self.x).hypot(cy - self.y) - self.radius - radius).max(0.0);
                radial.hypot(gap(base_z, top_z))
            }
        }
    }

    /// Whether `o` stays more than `margin` away.
    pub fn keeps_clear_of(&self, o: &Obstacle, margin: f64) -> bool {
        self.distance(o) > margin
    }
}

/// Aircraft `a` as an autopilot plan sizes it in a box whose ceiling is `ceiling_z` above
/// an origin at `origin_alt_m` AMSL: its load factor derated
/// ([`PLANNING_LOAD_FACTOR_SHARE`]) and its true airspeed that of the ceiling, as
/// [`crate::plan::derate_turns`] does.
fn as_planned(a: &Aircraft, origin_alt_m: f64, ceiling_z: f64) -> Aircraft {
    let tas_factor = planning_tas_factor(origin_alt_m, ceiling_z);
    let max_load_factor = 1.0 + PLANNING_LOAD_FACTOR_SHARE * (a.max_load_factor - 1.0);
    Aircraft { guidance: Guidance::Autopilot, tas_factor, max_load_factor, ..*a }
}

/// The level-turn radius of aircraft `a` at its maximum airspeed under autopilot guidance,
/// at the true airspeed of the top of a box whose ceiling is `ceiling_z` above an origin at
/// `origin_alt_m` AMSL: the widest turn it flies there (`plan::flyable::envelope`).
pub fn turn_radius_m(a: &Aircraft, origin_alt_m: f64, ceiling_z: f64) -> f64 {
    flat_turn_radius(&as_planned(a, origin_alt_m, ceiling_z), a.max_airspeed_mps)
        .expect("a generated aircraft's load factor exceeds 1")
}

/// The climb and sink gradients of aircraft `a` under autopilot guidance at its maximum
/// airspeed at the ceiling (the shallowest it has in that box).
pub fn gradient_limits(a: &Aircraft, origin_alt_m: f64, ceiling_z: f64) -> SlopeLimits {
    SlopeLimits::at_airspeed(&as_planned(a, origin_alt_m, ceiling_z), a.max_airspeed_mps)
}

/// Horizontal distance from `p` to the nearest side face of `b` (negative outside).
pub fn side_room(b: &Bounds, p: Vec3) -> f64 {
    (p.x - b.min.x).min(b.max.x - p.x).min(p.y - b.min.y).min(b.max.y - p.y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_distances() {
        let c = FreeCylinder { x: 0.0, y: 0.0, radius: 100.0, z_lo: 50.0, z_hi: 150.0 };
        let s = |x: f64, z: f64, r: f64| Obstacle::Sphere { center: Vec3::new(x, 0.0, z), radius: r };
        assert!((c.distance(&s(150.0, 100.0, 10.0)) - 40.0).abs() < 1e-12);
        assert!((c.distance(&s(50.0, 200.0, 10.0)) - 40.0).abs() < 1e-12);
        assert!((c.distance(&s(130.0, 190.0, 10.0)) - 40.0).abs() < 1e-12, "a corner: 30-40-50");
        assert_eq!(c.distance(&s(0.0, 100.0, 10.0)), 0.0);
        let b = |x: f64, base_z: f64, top_z: f64| Obstacle::Cylinder { cx: x, cy: 0.0, radius: 20.0, base_z, top_z };
        assert!((c.distance(&b(150.0, 0.0, 300.0)) - 30.0).abs() < 1e-12);
        assert!((c.distance(&b(0.0, 0.0, 20.0)) - 30.0).abs() < 1e-12, "a low building under the disc");
        assert!((c.distance(&b(150.0, 0.0, 10.0)) - 50.0).abs() < 1e-12);
        let d = FreeCylinder::disc(Vec3::new(0.0, 0.0, 100.0), 100.0);
        assert!((d.distance(&b(0.0, 0.0, 80.0)) - 20.0).abs() < 1e-12);
    }

    #[test]
    fn the_default_aircraft_turns_on_about_130_m() {
        let a = Aircraft { max_airspeed_mps: 20.0, ..Aircraft::default() };
        let r = turn_radius_m(&a, 50.0, 600.0);
        assert!((130.0..150.0).contains(&r), "{r}");
        let fast = turn_radius_m(&Aircraft { max_airspeed_mps: 24.0, ..a }, 50.0, 600.0);
        assert!((fast / r - 1.2).abs() < 1e-9, "{fast}");
        let g = gradient_limits(&a, 50.0, 600.0);
        assert!((0.18..0.2).contains(&g.climb) && g.sink == g.climb, "{g}");
    }

    #[test]
    fn a_column_spans_both_altitudes() {
        let c = FreeCylinder::column(Vec3::new(1.0, 2.0, 300.0), 100.0, 50.0);
        assert_eq!((c.z_lo, c.z_hi, c.radius), (100.0, 300.0, 50.0));
        let b = Bounds { min: Vec3::new(0.0, 0.0, 0.0), max: Vec3::new(100.0, 50.0, 10.0) };
        assert_eq!(side_room(&b, Vec3::new(10.0, 20.0, 5.0)), 10.0);
        assert_eq!(side_room(&b, Vec3::new(10.0, 60.0, 5.0)), -10.0);
    }
}
