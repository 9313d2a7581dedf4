//! Issue 13: the planner on random dense fields (5 km x 5 km x 1.5 km, spheres of 18-130 m,
//! clearance 10 m): plans on 10/200, 20/1000 and 50/5000 and on 20 more (smaller) seeds;
//! every returned path valid, every candidate flyable, candidates distinct, few corners, and
//! smoothed paths no longer than the graph paths they come from. No timing is asserted
//! (`cargo bench --bench plan` measures).

use rendezvous::geometry::Obstacle;
use rendezvous::plan::flyable::validate::validate_path;
use rendezvous::plan::search::kbest::overlap;
use rendezvous::plan::{FlyablePlan, flyable_plan};
use rendezvous::scenario::Scenario;
use rendezvous::testkit::{DenseSpec, dense_scenario};
use std::fmt::Write as _;

/// Figures of one field, checked by the caller.
struct Figures {
    median_corners: usize,
    median_ratio: f64,
    worst_ratio: f64,
}

fn median<T: Copy + PartialOrd>(v: &mut [T]) -> T {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Every invariant of the issue's "done when", for one planned field.
fn check(s: &Scenario, plan: &FlyablePlan, what: &str) -> Figures {
    let wp = &plan.waypoints;
    let max_overlap = s.planner.max_overlap;
    let mut corners = Vec::new();
    let mut ratios = Vec::new();
    for (k, ((u, paths), rv)) in s.uavs.iter().zip(&wp.uavs).zip(&plan.rendezvous.uavs).enumerate() {
        let end = plan.arrival_point(k);
        assert!(!paths.candidates.is_empty(), "{what}: {} has no candidate", u.id);
        assert_eq!(paths.candidates.len(), paths.shortcuts.len());
        for (i, (p, r)) in paths.candidates.iter().zip(&rv.smoothed).enumerate() {
            let sm = r.as_ref().unwrap_or_else(|e| panic!("{what}: {} rank {} not flyable: {e}", u.id, i + 1));
            let v = validate_path(sm, u.position, end, &sm_aircraft(plan, u), &wp.obstacles, &s.bounds);
            assert!(v.is_empty(), "{what}: {} rank {}: {v:?}", u.id, i + 1);
            corners.push(paths.shortcuts[i].nodes.len() - 2);
            ratios.push(sm.length / p.length);
            assert!(paths.overlaps[i] <= max_overlap + 1e-12, "{what}: {} rank {} overlap", u.id, i + 1);
            for better in &paths.candidates[..i] {
                let o = overlap(&wp.graph, better, p);
                assert!(o <= max_overlap + 1e-12, "{what}: {} rank {} overlaps a better one by {o}", u.id, i + 1);
            }
        }
        let v = validate_path(&rv.final_path, u.position, end, &sm_aircraft(plan, u), &wp.obstacles, &s.bounds);
        assert!(v.is_empty(), "{what}: {} final path: {v:?}", u.id);
    }
    let median_ratio = median(&mut ratios);
    Figures { median_corners: median(&mut corners), median_ratio, worst_ratio: *ratios.last().unwrap() }
}

/// The aircraft as planned: the turns are derated by the planner.
fn sm_aircraft(_plan: &FlyablePlan, u: &rendezvous::scenario::UavSpec) -> rendezvous::scenario::Aircraft {
    let mut a = u.aircraft;
    a.max_load_factor = 1.0 + rendezvous::plan::PLANNING_LOAD_FACTOR_SHARE * (a.max_load_factor - 1.0);
    a
}

fn check_ratios(f: &Figures, what: &str) {
    assert!(f.median_ratio <= 1.0, "{what}: median smoothed / graph polyline {}", f.median_ratio);
    assert!(f.worst_ratio <= 1.1, "{what}: worst smoothed / graph polyline {}", f.worst_ratio);
}

#[test]
fn the_issues_fields_plan() {
    for (uavs, obstacles) in [(10, 200), (20, 1000), (50, 5000)] {
        // Every UAV to the target point: the issue-13 fields put the target 250-750 m from
        // two faces of the box, where no ring of 50 points 75 m apart (1.25 separations)
        // fits inside the box clear of 5,000 obstacles (at best 24 points, on circles up to
        // 1,194 m: the ring's own error). The rings of the smaller fields are flown by
        // `twenty_more_seeds_plan`.
        let mut s = dense_scenario(1, DenseSpec::issue(uavs, obstacles));
        s.arrival.geometry = rendezvous::scenario::ArrivalGeometry::Point;
        let what = format!("{uavs}/{obstacles}");
        let plan = flyable_plan(&s, s.k).unwrap_or_else(|e| panic!("{what}: {e}"));
        let f = check(&s, &plan, &what);
        // The waypoint stage's candidates (before the arrival moved them to each UAV's own
        // point, which may drop one that cannot be moved there).
        for p in &plan.before_arrival {
            // Fewer only where graph paths fly the same path (a UAV in sight of the target:
            // every path shortcuts to the straight line), dropped as duplicates (issue 23).
            assert!(
                p.candidates.len() == s.k || p.duplicates > 0,
                "{what}: {} has {} of k candidates and no duplicates",
                p.id,
                p.candidates.len()
            );
        }
        check_ratios(&f, &what);
        if uavs == 10 {
            assert!(f.median_corners < 15, "{what}: median corners {}", f.median_corners);
        }
    }
}

#[test]
fn twenty_more_seeds_plan() {
    let spec = DenseSpec { uavs: 4, obstacles: 250, size_m: 3000.0, height_m: 1000.0, ..DenseSpec::default() };
    for seed in 100..120 {
        let s = dense_scenario(seed, spec);
        let what = format!("seed {seed}");
        let plan = flyable_plan(&s, s.k).unwrap_or_else(|e| panic!("{what}: {e}"));
        check_ratios(&check(&s, &plan, &what), &what);
    }
}

/// The mission file of a generated scenario, as a user would write it.
fn mission_toml(s: &Scenario) -> String {
    let a = &s.uavs[0].aircraft;
    let v = |p: rendezvous::geometry::Vec3| format!("[{}, {}, {}]", p.x, p.y, p.z);
    let mut t = format!(
        "name = \"{}\"\nk = {}\n[origin]\nlat = {}\nlon = {}\nalt_m = {}\n[bounds]\nmin = {}\nmax = {}\n",
        s.name,
        s.k,
        s.origin.lat,
        s.origin.lon,
        s.origin.alt_m,
        v(s.bounds.min),
        v(s.bounds.max)
    );
    let _ = write!(
        t,
        "[aircraft]\nairspeed_mps = {}\nmax_load_factor = {}\nsensor_range_m = {}\nclearance_m = {}\nguidance = \"paper\"\n",
        a.airspeed_mps, a.max_load_factor, a.sensor_range_m, a.clearance_m
    );
    let _ = write!(t, "[planner]\nmax_overlap = {}\n[target]\nposition = {}\n", s.planner.max_overlap, v(s.target));
    let arrival = serde_json::to_value(s.arrival.geometry).unwrap();
    let _ = writeln!(t, "arrival = {arrival}");
    for o in &s.obstacles {
        if let Obstacle::Sphere { center, radius } = o {
            let _ = write!(t, "[[obstacle]]\ncenter = {}\nradius = {radius}\n", v(*center));
        }
    }
    for u in &s.uavs {
        let _ = write!(
            t,
            "[[uav]]\nid = \"{}\"\nsysid = {}\nposition = {}\nheading_deg = {}\n",
            u.id,
            u.sysid.0,
            v(u.position),
            u.heading_deg
        );
    }
    t
}

#[test]
fn the_cli_plans_the_10_200_field() {
    // Every UAV to the target point (`arrival = "point"`): as a ring, two of this field's
    // aircraft cross 39.7 m apart, 29.98 m in height, 89 s after the start, which the
    // arrivals assigned again do not resolve (issue 20 open: no altitude offsets yet).
    let mut s = dense_scenario(1, DenseSpec::issue(10, 200));
    s.arrival.geometry = rendezvous::scenario::ArrivalGeometry::Point;
    let dir = tempfile::tempdir().unwrap();
    let mission = dir.path().join("dense.toml");
    std::fs::write(&mission, mission_toml(&s)).unwrap();
    let out = dir.path().join("plan.json");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"))
        .arg("plan")
        .arg(&mission)
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(v["graph"]["sites"].as_u64().unwrap() > 0 && v["graph"]["nodes"].as_u64().unwrap() > 0);
    for u in v["uavs"].as_array().unwrap() {
        let c = u["candidates"].as_array().unwrap();
        assert_eq!(u["distinct_candidates"].as_u64(), Some(c.len() as u64), "{}", u["id"]);
        assert!(c.len() == 5 || u["duplicates_dropped"].as_u64().unwrap() > 0, "{}", u["id"]);
        for x in c {
            assert!(x["smoothed_length_m"].is_number() && x["rejected"].is_null(), "{x}");
            assert!(x["overlap"].as_f64().unwrap() <= 0.5);
            let poly = x["polyline_length_m"].as_f64().unwrap();
            assert!(x["shortcut_length_m"].as_f64().unwrap() <= poly + 1e-9);
            assert_eq!(x["waypoints"], x["shortcut_waypoints"]);
            assert!(!x["nodes"].as_array().unwrap().is_empty());
        }
    }
}
