//! How close two aircraft of a plan come at the same moment (issue 20): each mission's
//! polyline flown on its planned times (the flight model's completion time of every
//! vertex for an autopilot, the chords at the mission airspeed for the paper's model), and
//! over every pair the smallest 3-D distance, with the pair, the moment and their height
//! difference then.
//!
//! A pair's tracks are resampled on one clock every [`SEPARATION_STEP_S`] over the time both
//! fly; between two ticks both aircraft move straight at constant speed, so the closest
//! approach of a pair in a tick is the minimum of a quadratic, found exactly. The same
//! measure serves a flight's telemetry (`fly`'s report): each aircraft's positions on its
//! own clock from the common start, until it passed the target.
//!
//! May import: `geometry` only.

use crate::geometry::Vec3;

/// Clock step of the resampled tracks, seconds: at 25 m/s a 6 m chord, whose sagitta on
/// the tightest turn an autopilot plan flies (40 m) is 0.1 m.
pub const SEPARATION_STEP_S: f64 = 0.25;

/// One aircraft's planned flight: polyline points and the time each is reached (seconds
/// after the start, non-decreasing, one per point).
#[derive(Debug, Clone, Copy)]
pub struct Track<'a> {
    pub points: &'a [Vec3],
    pub times_s: &'a [f64],
}

impl Track<'_> {
    /// Where the aircraft is at `t` (the first point before its start, the last after its end).
    pub fn position_at(&self, t: f64) -> Vec3 {
        let (p, ts) = (self.points, self.times_s);
        let Some(&last) = p.last() else { return Vec3::zeros() };
        if ts.len() != p.len() || t <= ts[0] {
            return p[0];
        }
        if t >= ts[ts.len() - 1] {
            return last;
        }
        // First time after t: the point before it is at or before t.
        let k = ts.partition_point(|&x| x <= t);
        let (t0, t1) = (ts[k - 1], ts[k]);
        let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
        p[k - 1] + (p[k] - p[k - 1]) * f
    }

    fn end_s(&self) -> f64 {
        self.times_s.last().copied().unwrap_or(0.0)
    }
}

/// The closest two aircraft come: tracks `a < b`, their 3-D distance, when, and how far
/// apart in height they are then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    pub a: usize,
    pub b: usize,
    pub distance_m: f64,
    pub time_s: f64,
    pub vertical_m: f64,
}

/// The closest approach over every pair of `tracks`, each pair over the time both are
/// flying (from the later start to the earlier end: a plan's tracks all run from 0 to the
/// arrival; telemetry's end where each aircraft arrived); `None` for fewer than two tracks
/// or no pair flying at the same time.
pub fn closest_approach(tracks: &[Track]) -> Option<Closest> {
    let mut best: Option<Closest> = None;
    for a in 0..tracks.len() {
        for b in a + 1..tracks.len() {
            let (ta, tb) = (&tracks[a], &tracks[b]);
            let (Some(&sa), Some(&sb)) = (ta.times_s.first(), tb.times_s.first()) else { continue };
            let (lo, hi) = (sa.max(sb), ta.end_s().min(tb.end_s()));
            if hi < lo
                || hi.is_nan()
                || lo.is_nan()
                || ta.points.len() != ta.times_s.len()
                || tb.points.len() != tb.times_s.len()
            {
                continue;
            }
            let ticks = ((hi - lo) / SEPARATION_STEP_S).ceil().max(1.0) as usize;
            let dt = (hi - lo) / ticks as f64;
            let at = |k: usize| lo + dt * k as f64;
            let mut d0 = tb.position_at(at(0)) - ta.position_at(at(0));
            for k in 0..ticks {
                let d1 = tb.position_at(at(k + 1)) - ta.position_at(at(k + 1));
                // |d0 + (d1 - d0) s|^2 over s in [0, 1].
                let v = d1 - d0;
                let vv = v.norm_squared();
                let s = if vv > 0.0 { (-d0.dot(&v) / vv).clamp(0.0, 1.0) } else { 0.0 };
                let d = d0 + v * s;
                let dist = d.norm();
                if best.is_none_or(|c| dist < c.distance_m) {
                    best = Some(Closest { a, b, distance_m: dist, time_s: at(k) + dt * s, vertical_m: d.z.abs() });
                }
                d0 = d1;
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(from: Vec3, to: Vec3, t_end: f64, n: usize) -> (Vec<Vec3>, Vec<f64>) {
        let points = (0..=n).map(|k| from + (to - from) * (k as f64 / n as f64)).collect();
        let times = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
        (points, times)
    }

    /// Two aircraft crossing: the exact closest approach between ticks, not the nearest
    /// tick's; and the common arrival at one point is a distance of 0 at the arrival.
    #[test]
    fn crossing_and_meeting_aircraft() {
        // A flies east along y = 0, B north along x = 7.3 at 10 m above, both at 10 m/s;
        // A passes x = 7.3 at 50.73 s, B passes y = 0 at 50.0 s.
        let (pa, ta) = line(Vec3::new(-500.0, 0.0, 100.0), Vec3::new(500.0, 0.0, 100.0), 100.0, 3);
        let (pb, tb) = line(Vec3::new(7.3, -500.0, 110.0), Vec3::new(7.3, 500.0, 110.0), 100.0, 7);
        let c = closest_approach(&[Track { points: &pa, times_s: &ta }, Track { points: &pb, times_s: &tb }]).unwrap();
        // Relative position (7.3 - x_a, y_b, 10) with x_a = -500 + 10 t, y_b = -500 + 10 t:
        // the horizontal part (507.3 - 10 t, 10 t - 500) is smallest at t = 50.365 s, 5.16 m.
        let t: f64 = 50.365;
        let h = (507.3 - 10.0 * t).hypot(10.0 * t - 500.0);
        assert!((c.time_s - t).abs() < 1e-6, "{c:?}");
        assert!((c.distance_m - h.hypot(10.0)).abs() < 1e-6, "{c:?}");
        assert!((c.vertical_m - 10.0).abs() < 1e-9);
        assert_eq!((c.a, c.b), (0, 1));
        // Three aircraft to one point at one moment: 0 m at the arrival, between two of them.
        let target = Vec3::new(0.0, 0.0, 100.0);
        let legs: Vec<(Vec<Vec3>, Vec<f64>)> =
            [Vec3::new(-900.0, 0.0, 100.0), Vec3::new(0.0, 700.0, 160.0), Vec3::new(600.0, -600.0, 80.0)]
                .iter()
                .map(|&s| line(s, target, 120.0, 5))
                .collect();
        let tracks: Vec<Track> = legs.iter().map(|(p, t)| Track { points: p, times_s: t }).collect();
        let c = closest_approach(&tracks).unwrap();
        assert!(c.distance_m < 1e-9 && (c.time_s - 120.0).abs() < 1e-9, "{c:?}");
        assert!(closest_approach(&tracks[..1]).is_none());
    }

    /// Outside its times a track holds its ends; a pair is measured only while both fly.
    #[test]
    fn positions_hold_outside_the_track() {
        let (p, t) = line(Vec3::zeros(), Vec3::new(100.0, 0.0, 0.0), 10.0, 4);
        let tr = Track { points: &p, times_s: &t };
        assert_eq!(tr.position_at(-1.0), p[0]);
        assert_eq!(tr.position_at(11.0), p[4]);
        assert!((tr.position_at(3.75) - Vec3::new(37.5, 0.0, 0.0)).norm() < 1e-9);
        assert!((tr.position_at(5.0) - Vec3::new(50.0, 0.0, 0.0)).norm() < 1e-9);
        // B passes A's end point at 20 s, after A's track ended at 10 s: not measured there;
        // while both fly (from 5 s, B's start, to 10 s) B is at least 50 m behind.
        let (pb, mut tb) = line(Vec3::new(-100.0, 0.0, 0.0), Vec3::new(200.0, 0.0, 0.0), 30.0, 3);
        tb.iter_mut().for_each(|t| *t += 5.0);
        let c = closest_approach(&[tr, Track { points: &pb, times_s: &tb }]).unwrap();
        assert!((c.time_s - 5.0).abs() < 1e-9 && (c.distance_m - 150.0).abs() < 1e-9, "{c:?}");
        let (pc, mut tc) = line(Vec3::zeros(), Vec3::x(), 1.0, 1);
        tc.iter_mut().for_each(|t| *t += 50.0);
        assert!(closest_approach(&[tr, Track { points: &pc, times_s: &tc }]).is_none(), "never both flying");
    }
}
