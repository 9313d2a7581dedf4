//! Arrival at the target from position samples: the closest approach, interpolated between
//! samples, on the vehicle's own clock.
//!
//! MISSION_ITEM_REACHED is not a time measurement: ArduPlane counts a waypoint reached up
//! to its acceptance radius before it, and the message is only as precise as the telemetry
//! rate. The closest approach of the straight motion between two consecutive position
//! samples is exact for an aircraft flying straight through the target, whatever the rate.

use crate::geometry::Vec3;

/// One position sample: ENU metres at vehicle time `t_s` (seconds since its boot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    pub p: Vec3,
}

/// The closest approach so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    pub t_s: f64,
    pub distance_m: f64,
}

/// Follows one aircraft's samples and keeps its closest approach to a point.
#[derive(Debug, Clone)]
pub struct ClosestApproach {
    target: Vec3,
    last: Option<Sample>,
    best: Option<Approach>,
}

impl ClosestApproach {
    pub fn new(target: Vec3) -> Self {
        ClosestApproach { target, last: None, best: None }
    }

    pub fn best(&self) -> Option<Approach> {
        self.best
    }

    /// Feed a sample (samples out of time order are ignored).
    pub fn push(&mut self, s: Sample) {
        let candidate = match self.last {
            Some(a) if s.t_s > a.t_s => {
                // Minimise |a.p + (s.p - a.p) u - target| over u in [0, 1].
                let d = s.p - a.p;
                let u = if d.norm_squared() > 0.0 {
                    ((self.target - a.p).dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let p = a.p + d * u;
                Approach { t_s: a.t_s + (s.t_s - a.t_s) * u, distance_m: p.metric_distance(&self.target) }
            }
            Some(a) if s.t_s <= a.t_s => return,
            _ => Approach { t_s: s.t_s, distance_m: s.p.metric_distance(&self.target) },
        };
        if self.best.is_none_or(|b| candidate.distance_m < b.distance_m) {
            self.best = Some(candidate);
        }
        self.last = Some(s);
    }

    /// The aircraft has passed: it is now further than `margin_m` beyond its closest approach.
    pub fn passed(&self, margin_m: f64) -> bool {
        match (self.best, self.last) {
            (Some(b), Some(l)) => l.p.metric_distance(&self.target) > b.distance_m + margin_m,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_coarse_samples() {
        let mut c = ClosestApproach::new(Vec3::new(100.0, 3.0, 0.0));
        // 20 m/s along x, samples every 1.3 s: the target is passed between two of them.
        for k in 0..12 {
            let t = 1.3 * k as f64;
            c.push(Sample { t_s: t, p: Vec3::new(20.0 * t, 0.0, 0.0) });
        }
        let b = c.best().unwrap();
        assert!((b.t_s - 5.0).abs() < 1e-9, "{b:?}");
        assert!((b.distance_m - 3.0).abs() < 1e-9);
        assert!(c.passed(10.0));
    }

    #[test]
    fn ignores_samples_from_the_past() {
        let mut c = ClosestApproach::new(Vec3::zeros());
        c.push(Sample { t_s: 2.0, p: Vec3::new(10.0, 0.0, 0.0) });
        c.push(Sample { t_s: 1.0, p: Vec3::zeros() });
        assert_eq!(c.best().unwrap().distance_m, 10.0);
    }
}
