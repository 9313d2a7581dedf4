//! Issue 20, "Done when" (planning): on generated fields of every family of the planner
//! (`rendezvous::testkit`, at least 100 in all), the `ring` and `stack` arrivals plan
//! wherever the `point` arrival does, and every such plan
//!
//! * keeps every pair of aircraft `separation_m` apart (or `vertical_separation_m` apart in
//!   height) at every moment, checked here on the missions' polylines at their planned
//!   times (the flight model's), sampled every [`SAMPLE_S`] with the closest approach
//!   between samples (independently of the planner's own measure, `plandoc::apart`);
//! * arrives together: every mission at the one arrival time, within 1 ms;
//! * puts each UAV on its own point: on one circle round the target at its altitude (a
//!   ring; or on tiers of it `vertical_separation_m` apart in height, where the plan says
//!   it split the ring), over the target (a stack).
//!
//! Not met yet, and so measured and printed, not asserted (issue 20 is open): a common
//! arrival within 2% of the `point` plan's everywhere, and a plan on every field of the
//! families not in [`RING_ASSERTED`] (for the ring) and [`STACK_ASSERTED`] (the stack).
//!
//! `cargo test --release --test arrive_apart -- --nocapture` prints a table per family.
//! `ARRIVE_FAMILY=city` and `ARRIVE_SEEDS=0..5` plan only those fields.

#[path = "common/segments.rs"]
mod segments;

use rendezvous::geometry::{Segment, Vec3};
use rendezvous::mission::build::UavMission;
use rendezvous::plandoc::{Planned, plan_scenario};
use rendezvous::scenario::{ArrivalGeometry, Scenario};
use rendezvous::testkit::{Family, family_field};
use std::fmt::Write as _;

/// Per family, seeds `0..n` (102 fields).
const SEEDS: [(Family, u64); 7] = [
    (Family::Paper, 30),
    (Family::D200, 15),
    (Family::D1000, 5),
    (Family::D5000, 3),
    (Family::City, 25),
    (Family::Climb, 12),
    (Family::Descend, 12),
];
/// Time step of the independent separation check, seconds.
const SAMPLE_S: f64 = 0.05;
/// Largest share the common arrival time of a ring or stack plan may differ from the
/// `point` plan's.
const TIME_SHARE: f64 = 0.02;
/// Equal arrival times, seconds.
const SPREAD_S: f64 = 1e-3;
/// Slack on distances, metres (between two samples each track is taken straight and
/// uniform, and the pair's closest approach there is what is compared).
const SLACK_M: f64 = 0.01;

/// Positions every [`SAMPLE_S`] from 0 to `t_end` of a path flown at constant speed so
/// that it ends at `t_end`.
fn sample_segments(segs: &[Segment], t_end: f64) -> Vec<Vec3> {
    let total: f64 = segs.iter().map(segments::length).sum();
    let steps = (t_end / SAMPLE_S).ceil() as usize;
    let mut out = Vec::with_capacity(steps + 1);
    let (mut k, mut before) = (0, 0.0);
    for i in 0..=steps {
        let s = total * (i as f64 * SAMPLE_S / t_end).min(1.0);
        while k + 1 < segs.len() && before + segments::length(&segs[k]) < s {
            before += segments::length(&segs[k]);
            k += 1;
        }
        out.push(segments::point(&segs[k], s - before));
    }
    out
}

/// Positions every [`SAMPLE_S`] of a mission polyline at its vertex times.
fn sample_polyline(m: &UavMission, t_end: f64) -> Vec<Vec3> {
    let (p, ts) = (&m.polyline, &m.vertex_times_s);
    let steps = (t_end / SAMPLE_S).ceil() as usize;
    let mut k = 0;
    (0..=steps)
        .map(|i| {
            let t = (i as f64 * SAMPLE_S).min(t_end);
            while k + 2 < ts.len() && ts[k + 1] < t {
                k += 1;
            }
            let f = if ts[k + 1] > ts[k] { ((t - ts[k]) / (ts[k + 1] - ts[k])).clamp(0.0, 1.0) } else { 1.0 };
            p[k] + (p[k + 1] - p[k]) * f
        })
        .collect()
}

/// The closest approach of two sampled tracks between consecutive samples (straight and
/// uniform between them): 3-D distance and height difference there, and the time.
fn closest(a: &[Vec3], b: &[Vec3]) -> (f64, f64, f64) {
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for i in 0..a.len().min(b.len()).saturating_sub(1) {
        let (d0, d1) = (a[i] - b[i], a[i + 1] - b[i + 1]);
        let dd = d1 - d0;
        let u = if dd.norm_squared() > 0.0 { (-d0.dot(&dd) / dd.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
        let d = d0 + dd * u;
        if d.norm() < best.0 {
            best = (d.norm(), d.z.abs(), (i as f64 + u) * SAMPLE_S);
        }
    }
    best
}

/// Every breach of the separation contract between the tracks of `names`.
fn separation_breaches(s: &Scenario, what: &str, names: &[String], tracks: &[Vec<Vec3>]) -> Vec<String> {
    let (sep, vsep) = (s.arrival.separation_m, s.arrival.vertical_separation_m);
    let mut out = Vec::new();
    for i in 0..tracks.len() {
        for j in i + 1..tracks.len() {
            let (d, dz, t) = closest(&tracks[i], &tracks[j]);
            // Apart, or apart in height (the closest point's height difference is what
            // matters only when it is the whole approach: check both at the closest).
            if d < sep - SLACK_M && dz < vsep - SLACK_M {
                out.push(format!(
                    "{what}: {} and {} {d:.1} m apart ({dz:.1} m in height) at {t:.2} s",
                    names[i], names[j]
                ));
            }
        }
    }
    out
}

struct Outcome {
    name: String,
    point: Result<f64, String>,
    ring: Result<f64, String>,
    stack: Result<f64, String>,
    min_ring: f64,
    min_stack: f64,
    breaches: Vec<String>,
    /// Plans of the families not yet asserted that fail (issue 20 open: measured).
    open: Vec<String>,
}

/// Families on which every field the `point` arrival plans must plan as a ring / a stack.
/// The others (for the ring, the dense fields of 20 and 50 UAVs; for the stack, the dense
/// ones and a city's streets) are measured and printed: issue 20 is open there.
const RING_ASSERTED: &[Family] = &[Family::Paper, Family::D200, Family::City, Family::Climb, Family::Descend];
const STACK_ASSERTED: &[Family] = &[Family::Paper, Family::Climb, Family::Descend];

fn with(s: &Scenario, g: ArrivalGeometry) -> Scenario {
    let mut s = s.clone();
    s.arrival.geometry = g;
    s
}

/// The checks of one ring or stack plan: `Ok(arrival)` or the error, breaches appended.
fn check(s: &Scenario, p: &Planned, breaches: &mut Vec<String>) -> f64 {
    let g = s.arrival.geometry;
    let what = format!("{} {g:?}", s.name);
    let t = p.doc.arrival_time_s.expect("missions were built");
    let names: Vec<String> = s.uavs.iter().map(|u| u.id.clone()).collect();
    for (m, u) in p.missions.iter().zip(&names) {
        if (m.arrival_time_s - t).abs() > SPREAD_S {
            breaches.push(format!("{what}: {u}'s mission arrives at {:.4} s, not {t:.4} s", m.arrival_time_s));
        }
    }
    // Every UAV on its own point.
    let ends: Vec<Vec3> = p.missions.iter().map(|m| *m.polyline.last().unwrap()).collect();
    let target = s.target;
    for (i, e) in ends.iter().enumerate() {
        match g {
            ArrivalGeometry::Ring => {
                // One circle at the target's altitude, or tiers of it apart in height.
                let levels = p.doc.arrival.as_ref().map(|a| a.ring_levels_m.clone()).unwrap_or_default();
                let tiers = if levels.is_empty() { vec![target.z] } else { levels };
                let apart = tiers.windows(2).all(|w| w[1] - w[0] >= s.arrival.vertical_separation_m);
                let r0 = (ends[0] - target).xy().norm();
                let r = (e - target).xy().norm();
                if !apart || (r - r0).abs() > 0.5 || tiers.iter().all(|z| (e.z - z).abs() > 0.5) {
                    breaches.push(format!("{what}: {} ends at {e:?}, off the ring ({r:.1} m, not {r0:.1})", names[i]));
                }
            }
            ArrivalGeometry::Stack | ArrivalGeometry::Point => {
                if (e - target).xy().norm() > 0.5 {
                    breaches.push(format!("{what}: {} ends at {e:?}, not over the target", names[i]));
                }
            }
        }
    }
    let mission_tracks: Vec<Vec<Vec3>> = p.missions.iter().map(|m| sample_polyline(m, t)).collect();
    breaches.extend(separation_breaches(s, &format!("{what} (missions)"), &names, &mission_tracks));
    // The final segments flown at constant speed (not the plan's times for an autopilot:
    // its turns and climbs are flown on the flight model's): printed where they disagree.
    let segment_tracks: Vec<Vec<Vec3>> =
        p.plan.rendezvous.uavs.iter().map(|u| sample_segments(&u.final_path.segments, t)).collect();
    for b in separation_breaches(s, &format!("{what} (final segments at constant speed)"), &names, &segment_tracks) {
        println!("note: {b}");
    }
    t
}

fn smallest(p: &Planned) -> f64 {
    p.doc.separation.as_ref().map_or(f64::INFINITY, |s| s.min_m)
}

fn run_field(family: Family, seed: u64) -> Outcome {
    let s = family_field(family, seed);
    let mut breaches = Vec::new();
    let plan = |g| plan_scenario(&with(&s, g), s.k).map_err(|e| e.to_string());
    let point = plan(ArrivalGeometry::Point).map(|p| p.doc.arrival_time_s.unwrap_or(f64::NAN));
    let mut late = Vec::new();
    let mut min_ring = f64::NAN;
    let mut min_stack = f64::NAN;
    let mut one = |g: ArrivalGeometry, min: &mut f64| -> Result<f64, String> {
        let p = plan(g)?;
        *min = smallest(&p);
        let t = check(&with(&s, g), &p, &mut breaches);
        if let Ok(tp) = point
            && (t - tp).abs() > TIME_SHARE * tp
        {
            late.push(format!("{} {g:?}: arrives at {t:.2} s, the point plan at {tp:.2} s", s.name));
        }
        Ok(t)
    };
    let ring = one(ArrivalGeometry::Ring, &mut min_ring);
    let stack = one(ArrivalGeometry::Stack, &mut min_stack);
    let mut open = late;
    if point.is_ok() {
        for (g, r, asserted) in [("ring", &ring, RING_ASSERTED), ("stack", &stack, STACK_ASSERTED)] {
            if let Err(e) = r {
                let to = if asserted.contains(&family) { &mut breaches } else { &mut open };
                to.push(format!("{}: the point arrival plans, {g} fails: {e}", s.name));
            }
        }
    }
    Outcome { name: s.name, point, ring, stack, min_ring, min_stack, breaches, open }
}

fn parse_seeds(v: &str) -> Vec<u64> {
    let num = |t: &str| t.trim().parse::<u64>().unwrap_or_else(|_| panic!("ARRIVE_SEEDS: \"{t}\" is not a seed"));
    match v.split_once("..") {
        Some((a, b)) => (num(a)..num(b)).collect(),
        None => v.split(',').map(num).collect(),
    }
}

#[test]
fn ring_and_stack_arrivals_keep_the_aircraft_apart() {
    let only: Option<Vec<String>> =
        std::env::var("ARRIVE_FAMILY").ok().map(|v| v.split(',').map(String::from).collect());
    let seeds = std::env::var("ARRIVE_SEEDS").ok().map(|v| parse_seeds(&v));
    let mut table = format!(
        "{:<8} {:>6} {:>8} {:>7} {:>8} {:>12} {:>12}\n",
        "family", "fields", "point", "ring", "stack", "min ring m", "min stack m"
    );
    let mut breaches = Vec::new();
    let mut open = Vec::new();
    let mut details = String::new();
    let mut total = 0;
    for (family, n) in SEEDS {
        if only.as_ref().is_some_and(|o| !o.iter().any(|f| f == family.name())) {
            continue;
        }
        let list = seeds.clone().unwrap_or_else(|| (0..n).collect());
        let outcomes: Vec<Outcome> = list.iter().map(|&seed| run_field(family, seed)).collect();
        total += outcomes.len();
        let ok = |f: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
        let least =
            |f: &dyn Fn(&Outcome) -> f64| outcomes.iter().map(f).filter(|x| !x.is_nan()).fold(f64::INFINITY, f64::min);
        let _ = writeln!(
            table,
            "{:<8} {:>6} {:>8} {:>7} {:>8} {:>12.1} {:>12.1}",
            family.name(),
            outcomes.len(),
            ok(&|o| o.point.is_ok()),
            ok(&|o| o.ring.is_ok()),
            ok(&|o| o.stack.is_ok()),
            least(&|o| o.min_ring),
            least(&|o| o.min_stack),
        );
        for o in outcomes {
            let show = |r: &Result<f64, String>| match r {
                Ok(t) => format!("{t:.2} s"),
                Err(e) => format!("FAILS: {}", e.chars().take(200).collect::<String>()),
            };
            let _ = writeln!(
                details,
                "{:<12} point {} / ring {} (min {:.1} m) / stack {} (min {:.1} m)",
                o.name,
                show(&o.point),
                show(&o.ring),
                o.min_ring,
                show(&o.stack),
                o.min_stack
            );
            breaches.extend(o.breaches);
            open.extend(o.open);
        }
    }
    println!("{details}\n{table}");
    if !open.is_empty() {
        println!("\nNOT MET yet (issue 20 open; measured, not asserted: {} cases):\n{}", open.len(), open.join("\n"));
    }
    if only.is_none() && seeds.is_none() {
        assert!(total >= 100, "the contract covers {total} fields, fewer than 100");
    }
    assert!(breaches.is_empty(), "{} breaches:\n{}\n\n{table}", breaches.len(), breaches.join("\n"));
}
