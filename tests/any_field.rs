//! Issue 23, "Done when": on generated fields of every family (`rendezvous::testkit`), the
//! default envelope (`guidance = "autopilot"`) plans every field that `guidance = "paper"`
//! plans, or fails with an error naming the UAV and a physical reason
//! ([`is_named_physical_failure`]); every plan passes the planner's own `validate_path`
//! and this file's independent check of what is flown ([`check_flown`]: gradients of lines
//! and of climbing arcs, arcs about the vertical, ground-track continuity, clearance
//! sampled every 2 m, the box); and per family
//! the median `arrival_time_s / LB` is at most 1.03 and the worst at most 1.10
//! ([`lower_bound_s`]).
//!
//! Both guidances plan as `rendezvous plan` does (`plandoc::plan_scenario`: `flyable_plan`,
//! then `plan_with_missions`, called one after the other here to keep the paths when the
//! mission stage fails). The test prints a table per family (`cargo test --release --test any_field -- --nocapture`),
//! then asserts the contract. For debugging, `ANY_FIELD_FAMILY=city` (or `city,climb`)
//! and `ANY_FIELD_SEEDS=0..5` (or `3` or `1,4,7`) plan only those fields; a field prints
//! as a mission file with `cargo run --release --features test-util --example gen_field
//! -- city 7`.

#[path = "common/segments.rs"]
mod segments;

use rendezvous::geometry::{Obstacle, Segment, Vec3};
use rendezvous::plan::apmodel::eas2tas;
use rendezvous::plan::flyable::envelope::SlopeLimits;
use rendezvous::plan::flyable::fit::smooth_path;
use rendezvous::plan::flyable::validate::validate_path;
use rendezvous::plan::{FlyablePlan, flyable_plan};
use rendezvous::plandoc::{PlanDocError, plan_with_missions};
use rendezvous::scenario::{Aircraft, Bounds, Guidance, Scenario, course_vector};
use rendezvous::testkit::{Family, family_field};
use std::fmt::Write as _;
use std::time::Instant;

/// The fields of the contract: per family, seeds `0..n` (at least 100 fields in all; the
/// counts keep the whole test well under 3 minutes in release on 2 cores).
const SEEDS: [(Family, u64); 7] = [
    (Family::Paper, 40),
    (Family::D200, 20),
    (Family::D1000, 8),
    (Family::D5000, 6),
    (Family::City, 30),
    (Family::Climb, 15),
    (Family::Descend, 15),
];

/// Largest median and worst `arrival_time_s / LB` of a family's default plans.
const MEDIAN_RATIO: f64 = 1.03;
const WORST_RATIO: f64 = 1.10;

/// Spacing of the clearance and box samples along every flown segment, metres.
const SAMPLE_M: f64 = 2.0;
/// Joints: largest gap between a segment's end and the next one's start, metres, and
/// largest change of (ground-track) direction, radians.
const JOINT_GAP_M: f64 = 1e-3;
const JOINT_ANGLE_RAD: f64 = 1e-3;
/// Relative slack on a line's gradient.
const GRADIENT_SLACK: f64 = 1e-6;
/// Slack on clearance and on the box, metres.
const DISTANCE_SLACK_M: f64 = 1e-6;

/// Whether a default-guidance failure is one the contract accepts: the error names a UAV
/// of the field and a physical reason with its numbers (issue 23: "a target that cannot be
/// reached within the climb limit inside the box, with the numbers"). Until the planner
/// has a typed variant for it, read from the text: it says "cannot", names a UAV id of
/// the field (as a whole word), carries a number other than the id, and speaks of the
/// climb or descent (climb, sink, descen-, gradient). A timing failure ("cannot arrive
/// at ... s") is not physical: issue 23 item 2 says time matching must never fail.
fn is_named_physical_failure(error: &str, s: &Scenario) -> bool {
    let lower = error.to_lowercase();
    let names_uav = s.uavs.iter().any(|u| has_word(error, &u.id));
    let number = error
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '_'))
        .any(|t| t.trim_end_matches('.').parse::<f64>().is_ok_and(f64::is_finite));
    let physical = ["climb", "sink", "descen", "gradient"].iter().any(|w| lower.contains(w));
    names_uav && number && physical && lower.contains("cannot") && !lower.contains("cannot arrive")
}

/// Whether `word` occurs in `text` with no letter, digit or `_` on either side.
fn has_word(text: &str, word: &str) -> bool {
    let part = |c: Option<char>| c.is_some_and(|c| c.is_alphanumeric() || c == '_');
    text.match_indices(word)
        .any(|(i, _)| !part(text[..i].chars().last()) && !part(text[i + word.len()..].chars().next()))
}

/// LB, the lower bound of the common arrival time (issue 23 item 3), computed here apart
/// from the plan's own `lower_bound_s`: the largest over UAVs of the time of that UAV's
/// shortest candidate (every kept route, smoothed here at its `max_airspeed_mps`) flown at
/// that equivalent airspeed over the ground, each segment at the true airspeed of its mean
/// height (`eas2tas` of the origin's altitude plus the height: an autopilot holds the
/// equivalent airspeed, so it flies faster over the ground up high, and no faster low).
fn lower_bound_s(plan: &FlyablePlan) -> f64 {
    let origin = plan.planned.origin.alt_m;
    plan.waypoints
        .uavs
        .iter()
        .zip(&plan.planned.uavs)
        .map(|(paths, u)| {
            let v = u.aircraft.max_airspeed_mps;
            let a = Aircraft { airspeed_mps: v, ..u.aircraft };
            paths
                .routes
                .iter()
                .filter_map(|w| {
                    smooth_path(w, Some(u.course()), &a, &plan.waypoints.obstacles, &plan.planned.bounds).ok()
                })
                .map(|p| {
                    p.segments
                        .iter()
                        .map(|seg| {
                            let (s, e) = (segments::point(seg, 0.0), segments::point(seg, segments::length(seg)));
                            seg.length() / (v * eas2tas(origin + 0.5 * (s.z + e.z)))
                        })
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

/// Distance from `p` to an obstacle's solid (0 inside), computed here.
fn distance(o: &Obstacle, p: Vec3) -> f64 {
    match *o {
        Obstacle::Sphere { center, radius } => ((p - center).norm() - radius).max(0.0),
        Obstacle::Cylinder { cx, cy, radius, base_z, top_z } => {
            let radial = ((p.x - cx).hypot(p.y - cy) - radius).max(0.0);
            let vertical = (base_z - p.z).max(p.z - top_z).max(0.0);
            radial.hypot(vertical)
        }
    }
}

/// The obstacles by square cell of the ground: each in every cell its footprint, grown by
/// the clearance, touches; an obstacle closer than the clearance to a point is in the
/// point's cell.
struct Grid {
    cell: f64,
    min: (f64, f64),
    cols: usize,
    rows: usize,
    cells: Vec<Vec<usize>>,
}

impl Grid {
    fn new(obstacles: &[Obstacle], grow: f64) -> Grid {
        let cell = 100.0;
        let foot = |o: &Obstacle| match *o {
            Obstacle::Sphere { center, radius } => (center.x, center.y, radius + grow),
            Obstacle::Cylinder { cx, cy, radius, .. } => (cx, cy, radius + grow),
        };
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (x, y, r) in obstacles.iter().map(foot) {
            (x0, y0, x1, y1) = (x0.min(x - r), y0.min(y - r), x1.max(x + r), y1.max(y + r));
        }
        if obstacles.is_empty() {
            (x0, y0, x1, y1) = (0.0, 0.0, 0.0, 0.0);
        }
        let cols = ((x1 - x0) / cell).floor() as usize + 1;
        let rows = ((y1 - y0) / cell).floor() as usize + 1;
        let mut g = Grid { cell, min: (x0, y0), cols, rows, cells: vec![Vec::new(); cols * rows] };
        for (j, (x, y, r)) in obstacles.iter().map(foot).enumerate() {
            let (c0, r0) = g.index(x - r, y - r).expect("inside the grid");
            let (c1, r1) = g.index(x + r, y + r).expect("inside the grid");
            for row in r0..=r1 {
                for col in c0..=c1 {
                    g.cells[row * cols + col].push(j);
                }
            }
        }
        g
    }

    fn index(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.min.0) / self.cell).floor();
        let r = ((y - self.min.1) / self.cell).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then_some((c as usize, r as usize))
    }

    fn near(&self, p: Vec3) -> &[usize] {
        self.index(p.x, p.y).map_or(&[], |(c, r)| &self.cells[r * self.cols + c])
    }
}

/// Unit direction of flight at the start (`at_end` false) or end of a segment.
fn tangent(seg: &Segment, at_end: bool) -> Option<Vec3> {
    match *seg {
        Segment::Line { start, end } => (end - start).try_normalize(1e-12),
        Segment::Arc { center, axis, start, sweep_rad, rise_m, .. } => {
            let t = if at_end { sweep_rad } else { 0.0 };
            let e1 = start - center;
            let e2 = axis.into_inner().cross(&e1);
            (e2 * t.cos() - e1 * t.sin() + Vec3::new(0.0, 0.0, rise_m / sweep_rad)).try_normalize(1e-12)
        }
    }
}

/// Angle between two directions; on the ground track (horizontal parts) when `ground`.
fn angle(a: Vec3, b: Vec3, ground: bool) -> f64 {
    let (a, b) = if ground { (Vec3::new(a.x, a.y, 0.0), Vec3::new(b.x, b.y, 0.0)) } else { (a, b) };
    a.cross(&b).norm().atan2(a.dot(&b))
}

fn inside(b: &Bounds, p: Vec3) -> bool {
    (0..3).all(|i| p[i] >= b.min[i] - DISTANCE_SLACK_M && p[i] <= b.max[i] + DISTANCE_SLACK_M)
}

/// What is wrong with the flown paths of `plan`, checked independently of the planner
/// (only the gradient limit is read from the library, `SlopeLimits::at_airspeed` of the
/// planning scenario's aircraft at the flown airspeed, and checked to be within the
/// aircraft's climb and sink rates over its planning true airspeed): (a) every line of an
/// autopilot plan within the gradient limit; (b) every arc of an autopilot plan level;
/// (c) the path starts at the UAV along its course, ends at its arrival point, and is continuous
/// in position and in direction (the ground track's for autopilot plans, whose lines climb
/// between level arcs); (d) every sample, every [`SAMPLE_M`], at least the clearance from
/// every obstacle; (e) every sample inside the box. Then the planner's own
/// `validate_path`.
fn check_flown(plan: &FlyablePlan) -> Vec<String> {
    let s = &plan.planned;
    let grid = Grid::new(&s.obstacles, s.max_clearance() + 1.0);
    let mut bad = Vec::new();
    for (i, (u, r)) in s.uavs.iter().zip(&plan.rendezvous.uavs).enumerate() {
        let mut out: Vec<String> = Vec::new();
        let a = &u.aircraft;
        // Its own arrival point (the target for a `point` arrival; issue 20).
        let arrival = plan.arrival_point(i);
        let autopilot = a.guidance == Guidance::Autopilot;
        let segs: Vec<Segment> = r.final_path.segments.iter().copied().filter(|g| g.length() > 1e-9).collect();
        if autopilot {
            let v = r.airspeed_mps * a.tas_factor;
            let limits = SlopeLimits::at_airspeed(a, r.airspeed_mps);
            if limits.climb > a.max_climb_mps / v * (1.0 + GRADIENT_SLACK)
                || limits.sink > a.max_sink_mps / v * (1.0 + GRADIENT_SLACK)
            {
                out.push(format!("the library's gradient limits {limits} exceed the rates over {v:.3} m/s"));
            }
            for (i, g) in segs.iter().enumerate() {
                match *g {
                    Segment::Line { start, end } => {
                        let run = (end.x - start.x).hypot(end.y - start.y);
                        let rise = end.z - start.z;
                        let limit = if rise >= 0.0 { limits.climb } else { limits.sink };
                        if rise.abs() > limit * run * (1.0 + GRADIENT_SLACK) {
                            out.push(format!(
                                "line {i}: rise {rise:.2} m over {run:.2} m, gradient {:.4} > {limit:.4}",
                                rise.abs() / run
                            ));
                        }
                    }
                    Segment::Arc { axis, radius_m, sweep_rad, rise_m, .. } => {
                        if axis.x.hypot(axis.y) > 1e-6 {
                            out.push(format!("arc {i} does not turn about the vertical: axis {:?}", axis.into_inner()));
                        }
                        // A helix: its rise over its turn's run.
                        let run = radius_m * sweep_rad;
                        let limit = if rise_m >= 0.0 { limits.climb } else { limits.sink };
                        if rise_m.abs() > limit * run * (1.0 + GRADIENT_SLACK) {
                            out.push(format!(
                                "helix {i}: rise {rise_m:.2} m over {run:.2} m, gradient {:.4} > {limit:.4}",
                                rise_m.abs() / run
                            ));
                        }
                    }
                }
            }
        }
        match (segs.first(), segs.last()) {
            (Some(first), Some(last)) => {
                if (first.start() - u.position).norm() > JOINT_GAP_M {
                    out.push(format!("starts {:.3e} m from the UAV", (first.start() - u.position).norm()));
                }
                if (last.end() - arrival).norm() > JOINT_GAP_M {
                    out.push(format!("ends {:.3e} m from its arrival point", (last.end() - arrival).norm()));
                }
                let off = tangent(first, false).map_or(f64::NAN, |t| angle(t, course_vector(u.heading_deg), true));
                if off.is_nan() || off > JOINT_ANGLE_RAD {
                    out.push(format!("starts {off:.3e} rad off the UAV's course"));
                }
            }
            _ => out.push("no segments".into()),
        }
        for (i, w) in segs.windows(2).enumerate() {
            let gap = (w[0].end() - w[1].start()).norm();
            if gap > JOINT_GAP_M {
                out.push(format!("gap of {gap:.3e} m after segment {i}"));
            }
            let turn = match (tangent(&w[0], true), tangent(&w[1], false)) {
                (Some(t0), Some(t1)) => angle(t0, t1, autopilot),
                _ => f64::NAN,
            };
            if turn.is_nan() || turn > JOINT_ANGLE_RAD {
                out.push(format!("direction changes by {turn:.3e} rad after segment {i}"));
            }
        }
        let margin = a.clearance_m - DISTANCE_SLACK_M;
        let mut closest: Option<(f64, usize, usize)> = None;
        let mut outside: Option<(usize, Vec3)> = None;
        for (i, g) in segs.iter().enumerate() {
            let n = (g.length() / SAMPLE_M).ceil().max(1.0) as usize;
            for k in 0..=n {
                let p = segments::point(g, segments::length(g) * k as f64 / n as f64);
                if outside.is_none() && !inside(&s.bounds, p) {
                    outside = Some((i, p));
                }
                for &j in grid.near(p) {
                    let d = distance(&s.obstacles[j], p);
                    if d < margin && closest.is_none_or(|(c, ..)| d < c) {
                        closest = Some((d, j, i));
                    }
                }
            }
        }
        if let Some((d, j, i)) = closest {
            out.push(format!("segment {i} passes {d:.3} m from obstacle {j} (clearance {} m)", a.clearance_m));
        }
        if let Some((i, p)) = outside {
            out.push(format!("segment {i} leaves the box at [{:.1}, {:.1}, {:.1}]", p.x, p.y, p.z));
        }
        let v = validate_path(&r.final_path, u.position, arrival, a, &plan.waypoints.obstacles, &s.bounds);
        out.extend(v.iter().map(|x| format!("validate_path: {x}")));
        bad.extend(out.into_iter().map(|m| format!("{}: {m}", u.id)));
    }
    bad
}

/// One field planned with both guidances.
struct Outcome {
    name: String,
    paper: Result<(), String>,
    /// Default guidance: the error of `plan_scenario`, if any.
    default: Result<(), String>,
    /// Default guidance: `arrival_time_s / LB` of its paths, when it has them (also when
    /// the mission stage then fails).
    ratio: Option<f64>,
    named_physical: bool,
    /// The independent check's and `validate_path`'s findings on every plan's paths.
    violations: Vec<String>,
    seconds: f64,
}

/// `plan_scenario`'s two steps on `s` (`flyable_plan`, then the missions and the plan
/// document), so that the paths are at hand also when the mission stage fails: the paths,
/// if any, and the error, if any; a panic becomes an error.
fn plan(s: &Scenario) -> (Option<FlyablePlan>, Result<f64, String>) {
    let run = || -> (Option<FlyablePlan>, Result<f64, String>) {
        match flyable_plan(s, s.k) {
            Err(e) => (None, Err(PlanDocError::from(e).to_string())),
            Ok(mut p) => {
                let doc = plan_with_missions(s, &mut p)
                    .map(|(d, _)| d.arrival_time_s.unwrap_or(f64::NAN))
                    .map_err(|e| e.to_string());
                (Some(p), doc)
            }
        }
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p.downcast_ref::<String>().map(String::as_str).or(p.downcast_ref::<&str>().copied());
            (None, Err(format!("the planner panicked: {}", msg.unwrap_or("?"))))
        }
    }
}

fn run_field(family: Family, seed: u64) -> Outcome {
    let t0 = Instant::now();
    // Issue 23's contract is the routing to the target: every UAV to the one point (the
    // arrival geometries of issue 20 are `tests/arrive_apart.rs`'s).
    let mut s = family_field(family, seed);
    s.arrival.geometry = rendezvous::scenario::ArrivalGeometry::Point;
    let mut paper_s = s.clone();
    for u in &mut paper_s.uavs {
        u.aircraft.guidance = Guidance::Paper;
    }
    let mut violations = Vec::new();
    let (paper_plan, paper) = plan(&paper_s);
    if let Some(p) = &paper_plan {
        violations.extend(check_flown(p).into_iter().map(|v| format!("paper: {v}")));
    }
    let (default_plan, default) = plan(&s);
    let ratio = default_plan.as_ref().map(|p| {
        violations.extend(check_flown(p).into_iter().map(|v| format!("default: {v}")));
        // The plan's one arrival (the missions' flight model) when the missions were made,
        // else the paths' own time.
        let t = default.as_ref().copied().unwrap_or(p.rendezvous.arrival_time_s);
        t / lower_bound_s(p)
    });
    let default = default.map(|_| ());
    let named_physical = default.as_ref().err().is_some_and(|e| is_named_physical_failure(e, &s));
    Outcome {
        name: s.name,
        paper: paper.map(|_| ()),
        default,
        ratio,
        named_physical,
        violations,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// `ANY_FIELD_FAMILY` and `ANY_FIELD_SEEDS`, or the fixed list.
fn fields() -> Vec<(Family, Vec<u64>)> {
    let families: Vec<Family> = match std::env::var("ANY_FIELD_FAMILY") {
        Ok(v) => v.split(',').map(|f| f.trim().parse().unwrap_or_else(|e| panic!("ANY_FIELD_FAMILY: {e}"))).collect(),
        Err(_) => SEEDS.iter().map(|&(f, _)| f).collect(),
    };
    let seeds = std::env::var("ANY_FIELD_SEEDS").ok().map(|v| parse_seeds(&v));
    families
        .into_iter()
        .map(|f| {
            let n = SEEDS.iter().find(|&&(g, _)| g == f).map_or(0, |&(_, n)| n);
            (f, seeds.clone().unwrap_or_else(|| (0..n).collect()))
        })
        .collect()
}

/// `0..5`, `3` or `1,4,7`.
fn parse_seeds(v: &str) -> Vec<u64> {
    let num = |t: &str| {
        t.trim().parse::<u64>().unwrap_or_else(|_| panic!("ANY_FIELD_SEEDS: \"{t}\" is not a seed (0..5, 3 or 1,4,7)"))
    };
    match v.split_once("..") {
        Some((a, b)) => (num(a)..num(b)).collect(),
        None => v.split(',').map(num).collect(),
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// The family's row of the table, with the contract's breaches appended to `breaches`.
/// Families on which issue 23's planning contract (every paper-plannable field plans, or
/// fails for a named physical reason) is asserted: all of them. The independent geometry
/// check is asserted on every family.
const PLANNING_ASSERTED: &[Family] =
    &[Family::Paper, Family::D200, Family::D1000, Family::D5000, Family::City, Family::Climb, Family::Descend];
/// Families whose `arrival_time_s / LB` bounds are asserted (the others are printed): those
/// of [`PLANNING_ASSERTED`].
const RATIO_ASSERTED: &[Family] = PLANNING_ASSERTED;

fn row(family: Family, outcomes: &[Outcome], breaches: &mut Vec<String>, open: &mut Vec<String>) -> String {
    let plannable: Vec<&Outcome> = outcomes.iter().filter(|o| o.paper.is_ok()).collect();
    let ok = plannable.iter().filter(|o| o.default.is_ok()).count();
    let named = plannable.iter().filter(|o| o.named_physical).count();
    let routed = outcomes.iter().filter(|o| o.ratio.is_some()).count();
    let mut ratios: Vec<f64> = outcomes.iter().filter_map(|o| o.ratio).collect();
    let checked = outcomes.iter().filter(|o| !o.violations.is_empty()).count();
    let rate = if plannable.is_empty() { f64::NAN } else { (ok + named) as f64 / plannable.len() as f64 };
    let med = median(&mut ratios);
    let worst = ratios.last().copied().unwrap_or(f64::NAN);
    let planning = if PLANNING_ASSERTED.contains(&family) { &mut *breaches } else { &mut *open };
    for o in &plannable {
        if let Err(e) = &o.default
            && !o.named_physical
        {
            planning.push(format!("{}: paper plans, default fails: {e}", o.name));
        }
    }
    for o in outcomes {
        for v in &o.violations {
            breaches.push(format!("{}: {v}", o.name));
        }
    }
    if plannable.is_empty() && !outcomes.is_empty() {
        breaches.push(format!("{family}: no field is paper-plannable, the family proves nothing"));
    }
    let timing = if RATIO_ASSERTED.contains(&family) { &mut *breaches } else { &mut *open };
    if !ratios.is_empty() && (med > MEDIAN_RATIO || worst > WORST_RATIO) {
        timing.push(format!(
            "{family}: arrival_time_s / LB median {med:.3} (<= {MEDIAN_RATIO}), worst {worst:.3} (<= {WORST_RATIO})"
        ));
    }
    let secs: f64 = outcomes.iter().map(|o| o.seconds).sum();
    format!(
        "{:<8} {:>6} {:>9} {:>7} {:>11} {:>6} {:>7.1}% {:>10} {:>8.3} {:>8.3} {:>7.1}",
        family.name(),
        outcomes.len(),
        plannable.len(),
        routed,
        ok,
        named,
        100.0 * rate,
        checked,
        med,
        worst,
        secs
    )
}

#[test]
fn the_default_envelope_plans_what_the_paper_plans_on_time() {
    let mut table = format!(
        "{:<8} {:>6} {:>9} {:>7} {:>11} {:>6} {:>8} {:>10} {:>8} {:>8} {:>7}\n",
        "family",
        "fields",
        "paper ok",
        "routed",
        "default ok",
        "named",
        "rate",
        "bad plans",
        "med T/LB",
        "max T/LB",
        "secs"
    );
    let mut details = String::new();
    let mut breaches = Vec::new();
    let mut open = Vec::new();
    for (family, seeds) in fields() {
        let outcomes: Vec<Outcome> = seeds.iter().map(|&seed| run_field(family, seed)).collect();
        let _ = writeln!(table, "{}", row(family, &outcomes, &mut breaches, &mut open));
        for o in &outcomes {
            let paper = o.paper.as_ref().err().map_or("ok".to_string(), |e| format!("FAILS: {}", clip(e)));
            let ratio = o.ratio.map_or(String::new(), |r| format!(" (paths: T/LB {r:.3})"));
            let default = match &o.default {
                Ok(()) => format!("ok{ratio}"),
                Err(e) => format!("{}{ratio}: {}", if o.named_physical { "named" } else { "FAILS" }, clip(e)),
            };
            let _ = writeln!(details, "{:<12} paper {paper}\n{:<12} default {default}", o.name, "");
            for v in o.violations.iter().take(6) {
                let _ = writeln!(details, "{:<12}   {}", "", clip(v));
            }
        }
    }
    println!("{details}\n{table}");
    println!(
        "(paper ok: fields guidance = \"paper\" plans; routed: fields the default guidance gives paths (flyable_plan), whatever the mission stage then says; default ok / named: of the paper ok, planned with the default guidance (plan_scenario) / failed with a named physical reason; rate: (ok + named) / paper ok; bad plans: fields with paths, of either guidance, failing the independent check or validate_path; T/LB: arrival_time_s / LB over the routed fields)"
    );
    if !open.is_empty() {
        println!(
            "\nNOT MET yet (issue 23 open; measured, not asserted: {} cases):\n{}",
            open.len(),
            open.iter().map(|x| clip(x)).collect::<Vec<_>>().join("\n")
        );
    }
    assert!(
        breaches.is_empty(),
        "{} breaches of issue 23's contract:\n{}\n\n{table}",
        breaches.len(),
        breaches.join("\n")
    );
}

/// An error message cut to one readable line.
fn clip(s: &str) -> String {
    let one = s.replace('\n', " / ");
    if one.chars().count() > 240 { format!("{}...", one.chars().take(240).collect::<String>()) } else { one }
}

#[test]
fn the_contract_covers_at_least_100_fields() {
    assert!(SEEDS.iter().map(|&(_, n)| n).sum::<u64>() >= 100);
    assert_eq!(SEEDS.len(), Family::ALL.len(), "every family has seeds");
}

#[test]
fn the_physical_failure_predicate() {
    let s = family_field(Family::Climb, 0);
    let yes = "UAV uav2 cannot reach the target: it needs 215.0 m of climb over 800.0 m, the climb gradient is 0.19";
    assert!(is_named_physical_failure(yes, &s));
    for no in [
        "UAV uav2: no path through the waypoint graph within its climb gradient 0.152, sink gradient 0.152",
        "no feasible rendezvous: UAV uav1 cannot arrive at 122.200 s or any later candidate time (climb)",
        "UAV uav9 cannot climb 215.0 m over 800.0 m",
        "UAV uav2 cannot climb the ridge",
        "uav \"uav1\": matching the arrival time needs 21.431 m/s, below its lowest allowed airspeed 21.560 m/s",
    ] {
        assert!(!is_named_physical_failure(no, &s), "{no}");
    }
    assert!(has_word("uav1: x", "uav1") && !has_word("uav10: x", "uav1") && !has_word("xuav1", "uav1"));
    assert_eq!(parse_seeds("2..5"), vec![2, 3, 4]);
    assert_eq!(parse_seeds("1, 4,7"), vec![1, 4, 7]);
}

/// The independent check finds each kind of fault, on an autopilot plan of the repository's
/// paper mission spoilt one way at a time (an obstacle the planner never saw, so only this
/// file's check can find it, among them).
#[test]
fn the_independent_check_finds_what_is_wrong() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/missions/paper-3uav.toml")).expect("the mission");
    let s = Scenario::parse(&text, "paper-3uav.toml").expect("valid");
    let good = flyable_plan(&s, s.k).expect("the paper mission plans with the default envelope");
    assert_eq!(check_flown(&good), Vec::<String>::new());
    let spoilt = |f: &dyn Fn(&mut FlyablePlan), expect: &str| {
        let mut p = good.clone();
        f(&mut p);
        let found = check_flown(&p);
        assert!(found.iter().any(|m| m.contains(expect) && !m.contains("validate_path")), "{expect}: {found:?}");
    };
    let line = good.rendezvous.uavs[0]
        .final_path
        .segments
        .iter()
        .position(|g| matches!(g, Segment::Line { start, end } if (end - start).norm() > 100.0))
        .expect("a long line");
    let arc = good.rendezvous.uavs[0]
        .final_path
        .segments
        .iter()
        .position(|g| matches!(g, Segment::Arc { .. }))
        .expect("an arc");
    spoilt(
        &|p| {
            if let Segment::Line { start, end } = &mut segs(p)[line] {
                end.z += 0.5 * (*end - *start).norm();
            }
        },
        "gradient",
    );
    spoilt(
        &|p| {
            if let Segment::Arc { axis, .. } = &mut segs(p)[arc] {
                *axis = rendezvous::geometry::UnitVec3::new_normalize(Vec3::new(0.01, 0.0, 1.0));
            }
        },
        "does not turn about the vertical",
    );
    spoilt(
        &|p| {
            if let Segment::Line { start, .. } = &mut segs(p)[line] {
                start.x += 0.01;
            }
        },
        "gap of",
    );
    spoilt(
        &|p| {
            if let Segment::Line { start, end } = segs(p)[line] {
                let side = (end - start).cross(&Vec3::z()).normalize();
                let center = (start + end) * 0.5 + side * (s.uavs[0].aircraft.clearance_m + 0.5);
                p.planned.obstacles.push(Obstacle::Sphere { center, radius: 1.0 });
            }
        },
        "passes",
    );
    spoilt(&|p| p.planned.bounds.max.x = p.planned.target.x - 1.0, "leaves the box");
    spoilt(&|p| p.planned.uavs[0].heading_deg += 1.0, "off the UAV's course");
}

/// The first UAV's flown segments of `p`.
fn segs(p: &mut FlyablePlan) -> &mut Vec<Segment> {
    &mut p.rendezvous.uavs[0].final_path.segments
}
