//! The separation between the aircraft while they fly (issue 20, in part): from each
//! aircraft's latest position report, on its own clock from the common start, the distance
//! of every pair whose reports are at most [`MAX_REPORT_SKEW_S`] apart; a pair closer than
//! the threshold is told once (a warning) until it is apart again by
//! [`SEPARATION_HYSTERESIS_M`] more. Sans-IO: the follow loop feeds it and sends what it says.
//!
//! May import: `geometry`.

use crate::geometry::Vec3;

/// Largest difference between two aircraft's report times (plan seconds) for their distance
/// to count: at 25 m/s each, a second is at most 50 m of closing.
pub const MAX_REPORT_SKEW_S: f64 = 1.0;
/// A pair told closer than the threshold is told again only once it was this much further
/// apart than the threshold in between, metres.
pub const SEPARATION_HYSTERESIS_M: f64 = 10.0;

/// The watch over `n` aircraft.
#[derive(Debug, Clone)]
pub struct SeparationWatch {
    threshold_m: f64,
    /// Per pair `(a, b)`, `a < b`, at `a * n + b`: told closer, not apart again since.
    close: Vec<bool>,
    /// Per aircraft, the distance to the nearest other one at the latest update.
    nearest: Vec<Option<f64>>,
    n: usize,
}

/// A pair closer than the threshold, as the watch tells it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TooClose {
    pub a: usize,
    pub b: usize,
    pub distance_m: f64,
    pub vertical_m: f64,
    /// The later of the two reports, plan seconds.
    pub at_s: f64,
}

impl SeparationWatch {
    pub fn new(n: usize, threshold_m: f64) -> SeparationWatch {
        SeparationWatch { threshold_m, close: vec![false; n * n], nearest: vec![None; n], n }
    }

    /// The latest report of each aircraft still flying (plan time, ENU position; `None` for
    /// one without a report, or done): the pairs newly closer than the threshold.
    pub fn update(&mut self, latest: &[Option<(f64, Vec3)>]) -> Vec<TooClose> {
        let mut told = Vec::new();
        self.nearest.iter_mut().for_each(|x| *x = None);
        for a in 0..self.n.min(latest.len()) {
            for b in a + 1..self.n.min(latest.len()) {
                let (Some((ta, pa)), Some((tb, pb))) = (latest[a], latest[b]) else { continue };
                if (ta - tb).abs() > MAX_REPORT_SKEW_S {
                    continue;
                }
                let d = pb - pa;
                let dist = d.norm();
                for i in [a, b] {
                    self.nearest[i] = Some(self.nearest[i].map_or(dist, |x: f64| x.min(dist)));
                }
                let close = &mut self.close[a * self.n + b];
                if dist < self.threshold_m && !*close {
                    *close = true;
                    told.push(TooClose { a, b, distance_m: dist, vertical_m: d.z.abs(), at_s: ta.max(tb) });
                } else if dist > self.threshold_m + SEPARATION_HYSTERESIS_M {
                    *close = false;
                }
            }
        }
        told
    }

    /// Aircraft `i`'s distance to the nearest other one at the latest update.
    pub fn nearest(&self, i: usize) -> Option<f64> {
        self.nearest.get(i).copied().flatten()
    }

    pub fn threshold_m(&self) -> f64 {
        self.threshold_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two aircraft closing, passing and opening: told once below the threshold, not again
    /// while they stay close or open by less than the hysteresis, again after; reports too
    /// far apart in time do not count; the third aircraft's nearest is the closer of the two.
    #[test]
    fn a_pair_is_told_once_per_approach() {
        let mut w = SeparationWatch::new(3, 60.0);
        let far = Vec3::new(0.0, 1000.0, 100.0);
        let at = |x: f64| Some((10.0, Vec3::new(x, 0.0, 100.0)));
        let b = Some((10.2, Vec3::new(0.0, 0.0, 120.0)));
        assert!(w.update(&[at(200.0), b, Some((10.0, far))]).is_empty());
        assert_eq!(w.nearest(0), Some(200.0f64.hypot(20.0)));
        let told = w.update(&[at(50.0), b, Some((10.0, far))]);
        assert_eq!(told.len(), 1);
        let t = told[0];
        assert_eq!((t.a, t.b), (0, 1));
        assert!((t.distance_m - 50.0f64.hypot(20.0)).abs() < 1e-9 && (t.vertical_m - 20.0).abs() < 1e-9);
        assert!((t.at_s - 10.2).abs() < 1e-12);
        // Still close, then open by less than the hysteresis: not told again.
        assert!(w.update(&[at(10.0), b, Some((10.0, far))]).is_empty());
        assert!(w.update(&[at(65.0), b, Some((10.0, far))]).is_empty());
        assert!(w.update(&[at(40.0), b, Some((10.0, far))]).is_empty());
        // Apart by more, then close again: told again.
        assert!(w.update(&[at(100.0), b, Some((10.0, far))]).is_empty());
        assert_eq!(w.update(&[at(30.0), b, Some((10.0, far))]).len(), 1);
        // Reports 1.5 s apart, or an aircraft done: no distance.
        let mut w = SeparationWatch::new(3, 60.0);
        assert!(w.update(&[at(0.0), Some((11.5, Vec3::new(0.0, 0.0, 100.0))), None]).is_empty());
        assert_eq!((w.nearest(0), w.nearest(2)), (None, None));
    }
}
