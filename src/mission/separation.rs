//! How close two aircraft of a plan come at the same moment (issue 20): each mission's
//! polyline flown on its planned times (the flight model's completion time of every
//! vertex for an autopilot, the chords at the mission airspeed for the paper's model), and
//! over every pair the smallest 3-D distance, with the pair, the moment and their height
//! difference then.
//!
//! Over the time both of a pair fly, between two instants at which either turns (a vertex
//! of its track) both move straight at constant speed, so the closest approach there is
//! the minimum of a quadratic: the measure is exact for the tracks as given. The same
//! measure serves a flight's telemetry (`fly`'s report): each aircraft's positions on its
//! own clock from the common start, until it passed the target.
//!
//! May import: `geometry` only.

use crate::geometry::Vec3;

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
        self.on_leg(ts.partition_point(|&x| x <= t) - 1, t)
    }

    /// The position at `t` on leg `k` (point `k` to `k + 1`, `t` within its times).
    fn on_leg(&self, k: usize, t: f64) -> Vec3 {
        let (p, ts) = (self.points, self.times_s);
        let (t0, t1) = (ts[k], ts[k + 1]);
        let f = if t1 > t0 { ((t - t0) / (t1 - t0)).clamp(0.0, 1.0) } else { 1.0 };
        p[k] + (p[k + 1] - p[k]) * f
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
    closest_within(tracks, f64::INFINITY)
}

/// [`closest_approach`] over the moments only at which the pair is less than `vertical_m`
/// apart in height: the closest two aircraft come that are not separated vertically (a
/// conflict where that is under the horizontal separation; `plandoc::apart`). Exact as
/// [`closest_approach`] is: between two instants the height difference changes linearly,
/// so the moments it is under `vertical_m` are one interval of each step.
pub fn closest_within(tracks: &[Track], vertical_m: f64) -> Option<Closest> {
    let valid = |t: &Track| !t.times_s.is_empty() && t.points.len() == t.times_s.len();
    let spans: Vec<Option<(f64, f64)>> =
        tracks.iter().map(|t| valid(t).then(|| (t.times_s[0], t.end_s())).filter(|(a, b)| a <= b)).collect();
    // Each track's fastest leg: a pair cannot close faster than the sum, so while it is
    // further apart than the best so far it skips the time it cannot close that in.
    let fastest: Vec<f64> = tracks
        .iter()
        .map(|t| {
            let v = t.points.windows(2).zip(t.times_s.windows(2)).map(|(p, s)| {
                let (d, dt) = (p[0].metric_distance(&p[1]), s[1] - s[0]);
                if dt > 0.0 {
                    d / dt
                } else if d > 0.0 {
                    f64::INFINITY
                } else {
                    0.0
                }
            });
            v.fold(0.0, f64::max)
        })
        .collect();
    let mut best: Option<Closest> = None;
    let mut instants = Vec::new();
    for a in 0..tracks.len() {
        for b in a + 1..tracks.len() {
            let (Some((sa, ea)), Some((sb, eb))) = (spans[a], spans[b]) else { continue };
            let (lo, hi) = (sa.max(sb), ea.min(eb));
            if hi < lo {
                continue;
            }
            pair_instants(tracks[a].times_s, tracks[b].times_s, lo, hi, &mut instants);
            let closing = fastest[a] + fastest[b];
            let (mut wa, mut wb) = (Walk::default(), Walk::default());
            let mut rel = |t: f64| wb.at(&tracks[b], t) - wa.at(&tracks[a], t);
            let mut j = 0;
            let mut d0 = rel(instants[0]);
            while j + 1 < instants.len() {
                let (t0, t1) = (instants[j], instants[j + 1]);
                let far = d0.norm() - best.map_or(f64::INFINITY, |c| c.distance_m);
                if far > 0.0 && closing.is_finite() && closing > 0.0 && t0 + far / closing > t1 {
                    // Not within the best before t0 + far / closing: on from the last instant
                    // before that.
                    let until = t0 + far / closing;
                    let k = j + 1 + instants[j + 1..].partition_point(|&t| t <= until).saturating_sub(1);
                    if k > j + 1 {
                        j = k;
                        d0 = rel(instants[j]);
                        continue;
                    }
                }
                let d1 = rel(t1);
                // Both move straight between two instants: |d0 + (d1 - d0) s|^2 over the part
                // of [0, 1] where the height difference is under `vertical_m`.
                let v = d1 - d0;
                if let Some((lo_s, hi_s)) = under(d0.z, v.z, vertical_m) {
                    let vv = v.norm_squared();
                    let s = if vv > 0.0 { (-d0.dot(&v) / vv).clamp(lo_s, hi_s) } else { lo_s };
                    let d = d0 + v * s;
                    let dist = d.norm();
                    if best.is_none_or(|c| dist < c.distance_m) {
                        let time_s = t0 + (t1 - t0) * s;
                        best = Some(Closest { a, b, distance_m: dist, time_s, vertical_m: d.z.abs() });
                    }
                }
                (j, d0) = (j + 1, d1);
            }
        }
    }
    best
}

/// The part of `[0, 1]` where `|z0 + vz s| < limit` (all of it for an infinite limit),
/// `None` where there is none.
fn under(z0: f64, vz: f64, limit: f64) -> Option<(f64, f64)> {
    if limit.is_infinite() {
        return Some((0.0, 1.0));
    }
    let (lo, hi) = if vz == 0.0 {
        if z0.abs() < limit { (0.0, 1.0) } else { return None }
    } else {
        let (p, q) = ((-limit - z0) / vz, (limit - z0) / vz);
        (p.min(q).max(0.0), p.max(q).min(1.0))
    };
    (lo < hi || (lo == hi && (z0 + vz * lo).abs() < limit)).then_some((lo, hi))
}

/// The instants at which either of two tracks (their times `ta`, `tb`) turns, within
/// `lo..=hi`, with both ends, sorted: between two of them both move straight.
fn pair_instants(ta: &[f64], tb: &[f64], lo: f64, hi: f64, out: &mut Vec<f64>) {
    out.clear();
    out.push(lo);
    let inside = |s: &[f64]| {
        let from = s.partition_point(|&t| t <= lo);
        let to = s.partition_point(|&t| t < hi);
        from.min(to)..to
    };
    let (ra, rb) = (inside(ta), inside(tb));
    let (mut i, mut k) = (ra.start, rb.start);
    while i < ra.end || k < rb.end {
        let take_a = k >= rb.end || (i < ra.end && ta[i] <= tb[k]);
        out.push(if take_a { ta[i] } else { tb[k] });
        if take_a {
            i += 1;
        } else {
            k += 1;
        }
    }
    out.push(hi);
}

/// A cursor on a track for times that only grow: [`Track::position_at`] without the search.
#[derive(Default)]
struct Walk(usize);

impl Walk {
    fn at(&mut self, tr: &Track, t: f64) -> Vec3 {
        let ts = tr.times_s;
        while self.0 + 1 < ts.len() && ts[self.0 + 1] <= t {
            self.0 += 1;
        }
        if t <= ts[0] {
            tr.points[0]
        } else if self.0 + 1 >= ts.len() {
            tr.points[ts.len() - 1]
        } else {
            tr.on_leg(self.0, t)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(from: Vec3, to: Vec3, t_end: f64, n: usize) -> (Vec<Vec3>, Vec<f64>) {
        let points = (0..=n).map(|k| from + (to - from) * (k as f64 / n as f64)).collect();
        let times = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
        (points, times)
    }

    /// Two aircraft crossing: the exact closest approach between their tracks' vertices,
    /// not the nearest vertex's; and the common arrival at one point is a distance of 0 at
    /// the arrival.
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

    /// Random flights (a few legs each, starting and ending at different times) against
    /// the distance sampled every 5 ms: the same closest approach (to what 5 ms of flight
    /// can miss), the time a pair cannot close in skipped.
    #[test]
    fn random_flights_agree_with_a_fine_sampling() {
        let mut seed = 11u64;
        let mut r = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for round in 0..40 {
            let n = 2 + round % 4;
            let flights: Vec<(Vec<Vec3>, Vec<f64>)> = (0..n)
                .map(|_| {
                    let mut t = 20.0 * r();
                    let mut p = Vec3::new(600.0 * r(), 600.0 * r(), 100.0 + 50.0 * r());
                    let (mut points, mut times) = (vec![p], vec![t]);
                    for _ in 0..1 + (r() * 5.0) as usize {
                        let dt = 5.0 + 20.0 * r();
                        let heading = std::f64::consts::TAU * r();
                        p += Vec3::new(heading.cos(), heading.sin(), 0.2 * (r() - 0.5)) * (15.0 + 10.0 * r()) * dt;
                        t += dt;
                        points.push(p);
                        times.push(t);
                    }
                    (points, times)
                })
                .collect();
            let tracks: Vec<Track> = flights.iter().map(|(p, t)| Track { points: p, times_s: t }).collect();
            // Sampled: the closest of all, and of the moments under 10 m apart in height.
            let (mut fine, mut fine_within) = (f64::INFINITY, f64::INFINITY);
            for a in 0..n {
                for b in a + 1..n {
                    let lo = tracks[a].times_s[0].max(tracks[b].times_s[0]);
                    let hi = tracks[a].end_s().min(tracks[b].end_s());
                    let mut t = lo;
                    while t <= hi {
                        let d = tracks[a].position_at(t) - tracks[b].position_at(t);
                        fine = fine.min(d.norm());
                        if d.z.abs() < 10.0 {
                            fine_within = fine_within.min(d.norm());
                        }
                        t += 0.005;
                    }
                }
            }
            match closest_within(&tracks, 10.0) {
                Some(c) => assert!(
                    c.distance_m <= fine_within + 1e-9
                        && fine_within - c.distance_m < 0.25
                        && c.vertical_m <= 10.0 + 1e-9,
                    "round {round}: within 10 m in height {c:?}, sampled {fine_within}"
                ),
                None => assert!(fine_within.is_infinite(), "round {round}: none within, sampled {fine_within}"),
            }
            match closest_approach(&tracks) {
                Some(c) => {
                    let there = (tracks[c.a].position_at(c.time_s) - tracks[c.b].position_at(c.time_s)).norm();
                    assert!(
                        c.distance_m <= fine + 1e-9 && fine - c.distance_m < 0.25,
                        "round {round}: {c:?}, sampled {fine}"
                    );
                    assert!((there - c.distance_m).abs() < 1e-6, "round {round}: {c:?} is {there} there");
                }
                None => assert!(fine.is_infinite(), "round {round}: none, sampled {fine}"),
            }
        }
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
