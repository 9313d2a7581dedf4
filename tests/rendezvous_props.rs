//! Rendezvous on synthetic candidate sets: exact equal lengths (or times), valid paths,
//! the paper's candidate rule and lengthening order.

use proptest::prelude::*;
use rendezvous::geometry::{Obstacle, ObstacleIndex, Vec3};
use rendezvous::plan::flyable::fit::smooth_path;
use rendezvous::plan::flyable::transitions::TransitionKind;
use rendezvous::plan::flyable::validate::validate_path;
use rendezvous::plan::rendezvous::lengthen::{Phase, StepAction, lengthen};
use rendezvous::plan::rendezvous::{RendezvousError, UavCandidates, match_lengths};
use rendezvous::scenario::{Aircraft, Bounds, RendezvousMode};

fn aircraft(v: f64) -> Aircraft {
    Aircraft {
        airspeed_mps: v,
        min_airspeed_mps: v * 0.7,
        max_airspeed_mps: v * 1.3,
        max_load_factor: 2.5,
        sensor_range_m: 40.0,
        clearance_m: 10.0,
        acceptance_radius_m: 5.0,
        guidance: rendezvous::scenario::Guidance::Paper,
        ..Aircraft::default()
    }
}

const TARGET: Vec3 = Vec3::new(0.0, 0.0, 300.0);

/// A UAV at `start` with `k` random waypoint paths to the target (each a jittered
/// version of the straight line, with `n` intermediate waypoints).
fn uav(i: usize, start: Vec3, heading: f64, jitter: &[Vec<(f64, f64, f64)>], v: f64) -> UavCandidates {
    let candidates = jitter
        .iter()
        .map(|j| {
            let mut w = vec![start];
            let n = j.len();
            for (s, &(a, b, c)) in j.iter().enumerate() {
                let t = (s + 1) as f64 / (n + 1) as f64;
                w.push(start.lerp(&TARGET, t) + Vec3::new(a, b, c * 0.2));
            }
            w.push(TARGET);
            w
        })
        .collect();
    UavCandidates {
        id: format!("uav{i}"),
        position: start,
        course: Some(Vec3::new(heading.sin(), heading.cos(), 0.0)),
        aircraft: aircraft(v),
        candidates,
    }
}

fn jitter() -> impl Strategy<Value = Vec<Vec<(f64, f64, f64)>>> {
    prop::collection::vec(prop::collection::vec((-400.0..400.0f64, -400.0..400.0f64, -400.0..400.0f64), 1..6), 1..6)
}

fn scenario() -> impl Strategy<Value = Vec<UavCandidates>> {
    prop::collection::vec(((-3000.0..3000.0f64, -3000.0..3000.0f64, 100.0..500.0f64), 0.0..6.3f64, jitter()), 2..=10)
        .prop_map(|v| {
            v.into_iter().enumerate().map(|(i, ((x, y, z), h, j))| uav(i, Vec3::new(x, y, z), h, &j, 20.0)).collect()
        })
}

fn no_obstacles() -> ObstacleIndex {
    ObstacleIndex::new(Vec::new())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn equal_length_is_exact_and_follows_the_paper(uavs in scenario()) {
        let obstacles = no_obstacles();
        let plan = match_lengths(&uavs, RendezvousMode::EqualLength, &obstacles, &Bounds::UNBOUNDED).unwrap();
        prop_assert!(plan.raised.is_none());
        let l_ref = plan.reference_length_m;
        // L_ref = max over UAVs of the shortest smoothed candidate.
        let shortest: Vec<f64> = plan
            .uavs
            .iter()
            .map(|u| u.smoothed.iter().flatten().map(|p| p.length).fold(f64::INFINITY, f64::min))
            .collect();
        prop_assert!((shortest.iter().cloned().fold(0.0, f64::max) - l_ref).abs() < 1e-6);
        for (u, spec) in plan.uavs.iter().zip(&uavs) {
            prop_assert!((u.final_length_m() - l_ref).abs() < 1e-3, "{} vs {l_ref}", u.final_length_m());
            let v = validate_path(&u.final_path, spec.position, TARGET, &spec.aircraft, &obstacles, &Bounds::UNBOUNDED);
            prop_assert!(v.is_empty(), "{v:?}");
            // The paper's rule: the longest candidate not above the reference.
            let want = u
                .smoothed
                .iter()
                .enumerate()
                .filter_map(|(i, p)| p.as_ref().ok().map(|p| (i, p.length)))
                .filter(|&(_, l)| l <= l_ref + 1e-6)
                .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
                .unwrap();
            prop_assert_eq!(u.chosen_rank, want.0 + 1);
            // Lengthening phases in the paper's order.
            prop_assert!(u.steps.windows(2).all(|s| s[0].phase <= s[1].phase), "{:?}", u.steps);
            prop_assert!(u.steps.iter().all(|s| s.gain_m >= -1e-9));
        }
    }

    #[test]
    fn common_time_arrivals_agree(uavs in scenario()) {
        let obstacles = no_obstacles();
        let plan = match_lengths(&uavs, RendezvousMode::CommonTime, &obstacles, &Bounds::UNBOUNDED).unwrap();
        let eq = plan.other_mode_arrival_time_s.unwrap();
        prop_assert!(plan.arrival_time_s <= eq + 1e-6, "common time {} later than equal length {eq}", plan.arrival_time_s);
        for (u, spec) in plan.uavs.iter().zip(&uavs) {
            prop_assert!((u.arrival_time_s() - plan.arrival_time_s).abs() < 1e-3);
            let a = &spec.aircraft;
            prop_assert!(u.airspeed_mps >= a.min_airspeed_mps - 1e-9 && u.airspeed_mps <= a.max_airspeed_mps + 1e-9);
            let v = validate_path(&u.final_path, spec.position, TARGET, a, &obstacles, &Bounds::UNBOUNDED);
            prop_assert!(v.is_empty(), "{v:?}");
        }
    }

    /// Lengthening one path to any longer length is exact and valid.
    #[test]
    fn lengthen_any_amount(j in jitter(), extra in 0.0..3000.0f64, h in 0.0..6.3f64) {
        let u = uav(0, Vec3::new(-2000.0, 1500.0, 200.0), h, &j, 20.0);
        let obstacles = no_obstacles();
        let p = smooth_path(&u.candidates[0], u.course, &u.aircraft, &obstacles, &Bounds::UNBOUNDED).unwrap();
        let (q, steps) = lengthen(&p, p.length + extra, &u.aircraft, &obstacles, &Bounds::UNBOUNDED).unwrap();
        prop_assert!((q.length - p.length - extra).abs() < 1e-6);
        prop_assert!(steps.windows(2).all(|s| s[0].phase <= s[1].phase));
        let v = validate_path(&q, u.position, TARGET, &u.aircraft, &obstacles, &Bounds::UNBOUNDED);
        prop_assert!(v.is_empty(), "{v:?}");
    }
}

/// Gamma2 turns are lowered first; loops get revolutions next; nothing overshoots.
#[test]
fn paper_order_gamma2_then_loops() {
    // A sharp corner with a short segment 2 (gamma2 by 7c) and a reversal (loop).
    let a = aircraft(20.0);
    let w = [
        Vec3::new(0.0, 0.0, 200.0),
        Vec3::new(1000.0, 0.0, 200.0),
        Vec3::new(970.0, 15.0, 200.0),
        Vec3::new(970.0, 1000.0, 200.0),
        Vec3::new(2000.0, 1000.0, 200.0),
        Vec3::new(500.0, 1000.0, 200.0),
    ];
    let obstacles = no_obstacles();
    let p = smooth_path(&w, Some(Vec3::x()), &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
    let kinds: Vec<TransitionKind> = p.turns.iter().map(|t| t.kind()).collect();
    assert!(kinds.contains(&TransitionKind::Loop) && kinds.contains(&TransitionKind::Gamma2), "{kinds:?}");
    for extra in [1.0, 50.0, 400.0, 2500.0] {
        let (q, steps) = lengthen(&p, p.length + extra, &a, &obstacles, &Bounds::UNBOUNDED).unwrap();
        assert!((q.length - p.length - extra).abs() < 1e-6);
        assert!(steps.windows(2).all(|s| s[0].phase <= s[1].phase), "{steps:?}");
        if extra > 2.0 * std::f64::consts::PI * 60.0 {
            assert!(steps.iter().any(|s| matches!(s.action, StepAction::AddRevolutions { .. })), "{steps:?}");
        }
        assert_eq!(steps[0].phase, Phase::LowerGamma2, "{steps:?}");
        assert_eq!(steps[0].kind, TransitionKind::Gamma2);
    }
}

/// A candidate that needs lengthening but whose only options hit obstacles is skipped,
/// and with nothing else the reference is raised or the error says why.
#[test]
fn straight_path_in_a_tube_cannot_be_lengthened() {
    let a = aircraft(20.0);
    let mut obstacles = Vec::new();
    for i in 0..60 {
        let x = -3000.0 + i as f64 * 50.0;
        for (y, z) in [(45.0, 300.0), (-45.0, 300.0), (0.0, 345.0), (0.0, 255.0)] {
            obstacles.push(Obstacle::Sphere { center: Vec3::new(x, y, z), radius: 20.0 });
        }
    }
    let obstacles = ObstacleIndex::new(obstacles);
    let boxed = UavCandidates {
        id: "boxed".into(),
        position: Vec3::new(-3000.0, 0.0, 300.0),
        course: Some(Vec3::x()),
        aircraft: a,
        candidates: vec![vec![Vec3::new(-3000.0, 0.0, 300.0), TARGET]],
    };
    let far = UavCandidates {
        id: "far".into(),
        position: Vec3::new(0.0, 5000.0, 300.0),
        course: Some(-Vec3::y()),
        aircraft: a,
        candidates: vec![vec![Vec3::new(0.0, 5000.0, 300.0), TARGET]],
    };
    let err = match_lengths(&[boxed, far], RendezvousMode::EqualLength, &obstacles, &Bounds::UNBOUNDED).unwrap_err();
    assert!(matches!(err, RendezvousError::Infeasible { ref uav, .. } if uav == "boxed"), "{err}");
}

#[test]
fn inconsistent_limits_are_typed() {
    let mut u = uav(0, Vec3::new(1000.0, 0.0, 300.0), 0.0, &[vec![(0.0, 0.0, 0.0)]], 20.0);
    u.aircraft.min_airspeed_mps = 30.0;
    let err = match_lengths(&[u], RendezvousMode::CommonTime, &no_obstacles(), &Bounds::UNBOUNDED).unwrap_err();
    assert!(matches!(err, RendezvousError::InconsistentLimits { .. }), "{err}");
}

/// Over many random scenarios every lengthening device is exercised.
#[test]
fn every_lengthening_device_occurs() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut seen = std::collections::BTreeMap::new();
    for _ in 0..150 {
        let uavs = scenario().new_tree(&mut runner).unwrap().current();
        let plan = match_lengths(&uavs, RendezvousMode::EqualLength, &no_obstacles(), &Bounds::UNBOUNDED).unwrap();
        for u in &plan.uavs {
            for s in &u.steps {
                let name = match s.action {
                    StepAction::LowerGamma { .. } => format!("{:?}/lower {}", s.phase, s.kind.name()),
                    StepAction::AddRevolutions { .. } => format!("{:?}/revolutions", s.phase),
                    StepAction::ConvertToLoop { from } => format!("{:?}/{} to loop", s.phase, from.name()),
                    StepAction::EnlargeLoop { .. } => format!("{:?}/enlarge loop", s.phase),
                    StepAction::Bump { .. } => format!("{:?}/bump", s.phase),
                    StepAction::Circles { .. } => format!("{:?}/circles", s.phase),
                };
                *seen.entry(name).or_insert(0) += 1;
            }
        }
    }
    println!("{seen:#?}");
    for want in ["LowerGamma2/lower gamma2", "AddRevolutions/revolutions", "Close/lower gamma1"] {
        assert!(seen.contains_key(want), "{want} never occurred: {seen:?}");
    }
}

/// The missions of `missions/`, both modes: exact match, every path valid.
#[test]
fn missions_rendezvous_exactly() {
    use rendezvous::plan::flyable_plan;
    use rendezvous::scenario::Scenario;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("missions");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).collect();
    files.retain(|p| p.extension().is_some_and(|e| e == "toml"));
    files.sort();
    assert!(!files.is_empty());
    for f in files {
        let mut s = Scenario::load(&f).unwrap();
        for mode in [RendezvousMode::EqualLength, RendezvousMode::CommonTime] {
            s.rendezvous = mode;
            if mode == RendezvousMode::CommonTime {
                for u in &mut s.uavs {
                    u.aircraft.min_airspeed_mps = u.aircraft.airspeed_mps * 0.75;
                    u.aircraft.max_airspeed_mps = u.aircraft.airspeed_mps * 1.25;
                }
            }
            let plan = flyable_plan(&s, s.k).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            let rv = &plan.rendezvous;
            let obstacles = &plan.waypoints.obstacles;
            for (k, (u, spec)) in rv.uavs.iter().zip(&s.uavs).enumerate() {
                match mode {
                    RendezvousMode::EqualLength => {
                        assert!((u.final_length_m() - rv.reference_length_m).abs() < 1e-3, "{}", f.display());
                        // The paper's rule: the longest candidate not above the reference.
                        let best = u
                            .smoothed
                            .iter()
                            .enumerate()
                            .filter_map(|(i, p)| p.as_ref().ok().map(|p| (i, p.length)))
                            .filter(|&(_, l)| l <= rv.reference_length_m + 1e-6)
                            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
                            .unwrap();
                        assert_eq!(u.chosen_rank, best.0 + 1, "{}", f.display());
                    }
                    RendezvousMode::CommonTime => {
                        assert!((u.arrival_time_s() - rv.arrival_time_s).abs() < 1e-3, "{}", f.display())
                    }
                }
                let end = plan.arrival_point(k);
                let v = validate_path(&u.final_path, spec.position, end, &spec.aircraft, obstacles, &s.bounds);
                assert!(v.is_empty(), "{}: {v:?}", f.display());
                assert!(u.steps.windows(2).all(|w| w[0].phase <= w[1].phase));
            }
            if mode == RendezvousMode::CommonTime {
                assert!(rv.arrival_time_s <= rv.other_mode_arrival_time_s.unwrap() + 1e-6);
            }
        }
    }
}

/// `rendezvous plan --json`: Tables 5 and 6 on stdout, the new JSON fields in the file.
#[test]
fn cli_plan_reports_smoothing_and_rendezvous() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("plan.json");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"))
        .arg("plan")
        .arg(root.join("missions/paper-3uav.toml"))
        .arg("--json")
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let stdout = String::from_utf8_lossy(&st.stdout);
    for want in ["smoothed path lengths", "rendezvous (common_time)", "common arrival after start", "plane"] {
        assert!(stdout.contains(want), "{want}: {stdout}");
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // One arrival time (the missions'), its lower bound and their ratio (time-optimal: near 1).
    let t = v["arrival_time_s"].as_f64().unwrap();
    let lb = v["lower_bound_s"].as_f64().unwrap();
    assert!(v.get("mission_arrival_time_s").is_none());
    assert!((v["arrival_over_lower_bound"].as_f64().unwrap() - t / lb).abs() < 1e-9 && t / lb < 1.05, "{t} {lb}");
    for u in v["uavs"].as_array().unwrap() {
        let items = u["mission_items"].as_array().unwrap();
        assert!((items.last().unwrap()["planned_time_s"].as_f64().unwrap_or(t) - t).abs() < 1.0);
        assert!(u["chosen_rank"].as_u64().unwrap() >= 1 && u["airspeed_mps"].is_number());
        let segs = u["segments"].as_array().unwrap();
        assert!(segs.iter().all(|s| s["type"] == "line" || s["type"] == "arc"));
        let arc = segs.iter().find(|s| s["type"] == "arc").unwrap();
        for key in ["center", "axis", "radius_m", "start", "sweep_rad"] {
            assert!(!arc[key].is_null(), "arc.{key}");
        }
        for t in u["transitions"].as_array().unwrap() {
            assert!(["simple", "gamma1", "gamma2", "loop"].contains(&t["type"].as_str().unwrap()));
            for key in ["gamma", "extra_loops", "radius_m", "plane_inclination_deg"] {
                assert!(t[key].is_number(), "transition.{key}");
            }
        }
        for c in u["candidates"].as_array().unwrap() {
            assert!(c["smoothed_length_m"].is_number() || c["rejected"].is_string());
        }
    }
    // The document reads back.
    rendezvous::plandoc::doc::PlanDoc::load(&out).unwrap();
}

fn tube(x0: f64, x1: f64) -> ObstacleIndex {
    let mut obstacles = Vec::new();
    let mut x = x0;
    while x <= x1 {
        for (y, z) in [(45.0, 300.0), (-45.0, 300.0), (0.0, 345.0), (0.0, 255.0)] {
            obstacles.push(Obstacle::Sphere { center: Vec3::new(x, y, z), radius: 20.0 });
        }
        x += 50.0;
    }
    ObstacleIndex::new(obstacles)
}

/// A UAV whose path runs in a tube can only be lengthened by a loop at its start, at
/// least 4 pi r: a smaller deficit raises the reference to exactly that, and says so.
#[test]
fn reference_is_raised_to_the_smallest_reachable_length() {
    let a = aircraft(20.0);
    let obstacles = tube(-3000.0, -50.0);
    let start = Vec3::new(-3100.0, 0.0, 300.0);
    let boxed = UavCandidates {
        id: "boxed".into(),
        position: start,
        course: Some(Vec3::x()),
        aircraft: a,
        candidates: vec![
            vec![start, TARGET],
            vec![start, Vec3::new(-3100.0, 1500.0, 300.0), Vec3::new(0.0, 1500.0, 300.0), TARGET],
        ],
    };
    let b0 = Vec3::new(0.0, 3200.0, 300.0);
    let free = UavCandidates {
        id: "free".into(),
        position: b0,
        course: Some(-Vec3::y()),
        aircraft: a,
        candidates: vec![vec![b0, TARGET]],
    };
    let plan = match_lengths(&[boxed, free], RendezvousMode::EqualLength, &obstacles, &Bounds::UNBOUNDED).unwrap();
    let raised = plan.raised.as_ref().expect("reference must be raised");
    assert!((raised.from_time_s - 160.0).abs() < 1e-9, "{raised:?}");
    let r = rendezvous::plan::flyable::turn_radius::min_turn_radius(20.0, a.max_load_factor, 0.0).unwrap();
    let want = 3100.0 + 4.0 * std::f64::consts::PI * r;
    assert!((plan.reference_length_m - want).abs() < 1e-6, "{} vs {want}", plan.reference_length_m);
    assert_eq!(plan.uavs[0].chosen_rank, 1);
    for u in &plan.uavs {
        assert!((u.final_length_m() - want).abs() < 1e-3);
    }
    assert!(raised.reason.contains("boxed"), "{}", raised.reason);
}
