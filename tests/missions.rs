//! Mission items and exports: discretisation bounds, common planned arrival, item layout,
//! WPL round trip, QGroundControl fields, and a snapshot of the paper mission's items.

use proptest::prelude::*;
use rendezvous::geometry::Path;
use rendezvous::geometry::frames::{EnuFrame, Geodetic, e7_to_deg};
use rendezvous::mission::MissionItem;
use rendezvous::mission::build::build_missions;
use rendezvous::mission::discretise::{DiscretiseError, DiscretiseOptions, discretise, max_deviation};
use rendezvous::mission::items::{cmd, frame};
use rendezvous::plan::flyable_plan;
use rendezvous::plandoc::doc::PlanDoc;
use rendezvous::plandoc::export::{Format, render, wpl};
use rendezvous::scenario::{AfterArrival, AltitudeFrame, Guidance, Scenario};
use rendezvous::testkit::{FieldSpec, random_scenario};

fn mission(name: &str) -> Scenario {
    Scenario::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("missions").join(name)).unwrap()
}

/// Plan a scenario all the way to the JSON document with mission items.
fn plan_doc(s: &Scenario) -> PlanDoc {
    let plan = flyable_plan(s, s.k).unwrap();
    let missions = build_missions(s, &rendezvous::plandoc::mission_inputs(s, &plan, &[])).unwrap();
    let mut doc = rendezvous::plandoc::plan_doc(s, &plan);
    rendezvous::plandoc::attach_missions(&mut doc, &missions);
    doc
}

fn check_items(s: &Scenario, doc: &PlanDoc) {
    let enu = EnuFrame::new(Geodetic::new(s.origin.lat, s.origin.lon, s.origin.alt_m));
    let mut arrivals = Vec::new();
    let ends = &doc.arrival.as_ref().expect("the arrival geometry").points;
    for (k, u) in doc.uavs.iter().enumerate() {
        let it = &u.mission_items;
        assert!(it.len() >= 4, "{}", u.id);
        for (i, x) in it.iter().enumerate() {
            assert_eq!(x.seq as usize, i);
        }
        assert_eq!(it[0].command, cmd::NAV_WAYPOINT);
        assert_eq!(it[0].frame, frame::GLOBAL, "item 0 is home, absolute");
        assert_eq!(it[1].command, cmd::DO_CHANGE_SPEED);
        assert!((it[1].param2 as f64 - u.mission_airspeed_mps.unwrap()).abs() < 1e-3);
        let nav: Vec<&MissionItem> = it[2..it.len() - 1].iter().collect();
        assert!(nav.iter().all(|x| x.command == cmd::NAV_WAYPOINT));
        let last = nav.last().unwrap();
        let home_alt = it[0].z as f64;
        let alt = |x: &MissionItem| match s.altitude_frame {
            AltitudeFrame::Relative => {
                assert_eq!(x.frame, frame::GLOBAL_RELATIVE_ALT_INT);
                x.z as f64 + home_alt
            }
            AltitudeFrame::Amsl => {
                assert_eq!(x.frame, frame::GLOBAL_INT);
                x.z as f64
            }
        };
        let p = enu.to_enu(Geodetic::new(e7_to_deg(last.x), e7_to_deg(last.y), alt(last)));
        assert!(p.metric_distance(&ends[k]) < 0.05, "{}: last waypoint {p:?} is not its arrival point", u.id);
        let after = it.last().unwrap();
        match s.after_arrival {
            AfterArrival::Loiter => assert_eq!(after.command, cmd::NAV_LOITER_UNLIM),
            AfterArrival::Rtl => assert_eq!(after.command, cmd::NAV_RETURN_TO_LAUNCH),
        }
        // Planned times grow along the mission. The paper's aircraft fly the chords at the
        // mission airspeed; an autopilot's times are the flight model's, which flies at
        // true airspeed (a few percent above the equivalent one commanded).
        let paper = s.uav(&u.id).unwrap().aircraft.guidance == Guidance::Paper;
        let v = u.mission_airspeed_mps.unwrap();
        let mut t = 0.0;
        let mut prev = u.segments[0].start();
        let mut last_t = 0.0;
        for x in &nav {
            let q = enu.to_enu(Geodetic::new(e7_to_deg(x.x), e7_to_deg(x.y), alt(x)));
            let chord = q.metric_distance(&prev);
            let planned = x.planned_time_s.unwrap();
            if paper {
                t += chord / v;
                assert!((planned - t).abs() < 0.01, "{}: item {} planned {planned} vs {t}", u.id, x.seq);
            } else {
                let tas = v * rendezvous::plan::apmodel::eas2tas(s.origin.alt_m + q.z);
                assert!(planned > last_t, "{}: item {} planned {planned} after {last_t}", u.id, x.seq);
                t += chord / tas;
            }
            last_t = planned;
            prev = q;
        }
        if !paper {
            // ArduPlane completes a waypoint a turn distance early, and flies corners wider.
            assert!((last_t - t).abs() < 0.1 * t, "{}: model arrival {last_t} vs chords at TAS {t}", u.id);
        }
        arrivals.push(last.planned_time_s.unwrap());
    }
    let (lo, hi) = arrivals.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &t| (a.min(t), b.max(t)));
    assert!(hi - lo < 0.010, "planned arrival times differ by {:.4} s: {arrivals:?}", hi - lo);
}

#[test]
fn shipped_missions_have_common_planned_arrival() {
    for name in ["paper-3uav.toml", "buildings-3uav.toml", "large-10uav.toml"] {
        let s = mission(name);
        check_items(&s, &plan_doc(&s));
    }
}

#[test]
fn amsl_and_rtl_options() {
    let mut s = mission("paper-3uav.toml");
    s.altitude_frame = AltitudeFrame::Amsl;
    s.after_arrival = AfterArrival::Rtl;
    check_items(&s, &plan_doc(&s));
}

#[test]
fn random_fields_have_common_planned_arrival() {
    let mut planned = 0;
    for seed in 0..8 {
        let s = random_scenario(
            seed,
            FieldSpec { uavs: 2 + (seed as usize % 5), obstacles: 30, size_m: 3000.0, ..FieldSpec::default() },
        );
        let Ok(plan) = flyable_plan(&s, s.k) else { continue };
        planned += 1;
        let missions = build_missions(&s, &rendezvous::plandoc::mission_inputs(&s, &plan, &[])).unwrap();
        let mut doc = rendezvous::plandoc::plan_doc(&s, &plan);
        rendezvous::plandoc::attach_missions(&mut doc, &missions);
        check_items(&s, &doc);
    }
    assert!(planned >= 6, "only {planned} of 8 random fields planned");
}

#[test]
fn wpl_parses_back_to_the_same_items() {
    let s = mission("paper-3uav.toml");
    let doc = plan_doc(&s);
    for u in &doc.uavs {
        let text = render(&doc, Format::Wpl, &[u]).unwrap();
        let back = wpl::parse(&text).unwrap();
        assert_eq!(back.len(), u.mission_items.len());
        for (a, b) in back.iter().zip(&u.mission_items) {
            assert!(a.same_on_vehicle(b), "{a:?}\n{b:?}");
        }
    }
    assert!(wpl::parse("QGC WPL 110\n0\t1\t0\n").is_err());
    assert!(wpl::parse("hello").is_err());
}

#[test]
fn qgc_plan_has_the_fields_qgroundcontrol_requires() {
    let s = mission("paper-3uav.toml");
    let doc = plan_doc(&s);
    let u = &doc.uavs[0];
    let v: serde_json::Value = serde_json::from_str(&render(&doc, Format::Qgc, &[u]).unwrap()).unwrap();
    assert_eq!(v["fileType"], "Plan");
    assert_eq!(v["version"], 1);
    assert!(v["groundStation"].is_string());
    let m = &v["mission"];
    assert_eq!(m["version"], 2);
    for k in ["firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "globalPlanAltitudeMode"] {
        assert!(m[k].is_number(), "mission.{k}");
    }
    assert_eq!(m["plannedHomePosition"].as_array().unwrap().len(), 3);
    let items = m["items"].as_array().unwrap();
    assert_eq!(items.len(), u.mission_items.len() - 1, "home is not an item in a .plan");
    for (i, it) in items.iter().enumerate() {
        assert_eq!(it["type"], "SimpleItem");
        assert_eq!(it["doJumpId"], i + 1);
        assert_eq!(it["params"].as_array().unwrap().len(), 7);
        assert!(it["autoContinue"].is_boolean() && it["command"].is_number() && it["frame"].is_number());
    }
    assert_eq!(v["geoFence"]["version"], 2);
    assert_eq!(v["rallyPoints"]["version"], 2);
}

#[test]
fn geojson_and_svg_describe_the_plan() {
    let s = mission("buildings-3uav.toml");
    let doc = plan_doc(&s);
    let all: Vec<_> = doc.uavs.iter().collect();
    let g: serde_json::Value = serde_json::from_str(&render(&doc, Format::Geojson, &all).unwrap()).unwrap();
    let feats = g["features"].as_array().unwrap();
    let kinds = |k: &str| feats.iter().filter(|f| f["properties"]["kind"] == k).count();
    assert_eq!(kinds("path"), 3);
    assert_eq!(kinds("obstacle"), s.obstacles.len());
    assert_eq!(kinds("target"), 1);
    let line = feats.iter().find(|f| f["properties"]["kind"] == "path").unwrap();
    assert_eq!(line["geometry"]["coordinates"][0].as_array().unwrap().len(), 3, "with altitude");
    let svg = render(&doc, Format::Svg, &all).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    for u in &doc.uavs {
        assert!(svg.contains(&u.id));
    }
    assert!(svg.contains("legend") && svg.contains(" m</text>"), "legend and scale");
}

/// Snapshot of the paper mission's items (floats compared to their wire precision), kept in
/// the repository. `RENDEZVOUS_UPDATE_FIXTURES=1 cargo test --release --test missions`
/// rewrites it after an intended change (as the plan fixtures); a missing snapshot is a
/// failure, never written silently.
#[test]
fn paper_mission_items_snapshot() {
    let s = mission("paper-3uav.toml");
    let doc = plan_doc(&s);
    let got: Vec<(String, Vec<MissionItem>)> =
        doc.uavs.iter().map(|u| (u.id.clone(), u.mission_items.clone())).collect();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/paper-3uav.items.json");
    if std::env::var_os("RENDEZVOUS_UPDATE_FIXTURES").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&got).unwrap() + "\n").unwrap();
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; the snapshot is part of the repository (RENDEZVOUS_UPDATE_FIXTURES=1 writes it)",
            path.display()
        )
    });
    let want: Vec<(String, Vec<MissionItem>)> = serde_json::from_str(&text).unwrap();
    assert_eq!(want.len(), got.len());
    for ((wid, w), (gid, g)) in want.iter().zip(&got) {
        assert_eq!(wid, gid);
        assert_eq!(w.len(), g.len(), "{gid}: item count");
        for (a, b) in w.iter().zip(g) {
            assert_eq!((a.seq, a.frame, a.command, a.autocontinue), (b.seq, b.frame, b.command, b.autocontinue));
            assert!((a.x - b.x).abs() <= 1 && (a.y - b.y).abs() <= 1, "{gid} item {}", a.seq);
            assert!((a.z - b.z).abs() < 1e-3 && (a.param2 - b.param2).abs() < 1e-3, "{gid} item {}", a.seq);
        }
    }
}

fn check_discretisation(path: &Path, opt: DiscretiseOptions) {
    let w = discretise(path, opt).unwrap();
    assert!(w[0].metric_distance(&path.start().unwrap()) < 1e-9);
    assert!(w.last().unwrap().metric_distance(&path.end().unwrap()) < 1e-6);
    let dev = max_deviation(path, &w);
    assert!(dev <= opt.chord_tolerance_m, "deviation {dev} over {}", opt.chord_tolerance_m);
    for (i, s) in w.windows(2).enumerate() {
        if i + 2 < w.len() {
            assert!(
                s[0].metric_distance(&s[1]) >= opt.min_spacing_m - 1e-6,
                "spacing {} < {}",
                s[0].metric_distance(&s[1]),
                opt.min_spacing_m
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, .. ProptestConfig::default() })]
    /// The chord deviation bound and the spacing floor, on the real flyable paths of random fields.
    #[test]
    fn discretisation_respects_tolerance_and_spacing(seed in 0u64..100_000, tol in 1.0f64..4.0, spacing in 3.0f64..12.0) {
        let s = random_scenario(seed, FieldSpec { uavs: 3, obstacles: 25, size_m: 3000.0, ..FieldSpec::default() });
        let plan = flyable_plan(&s, 3).unwrap_or_else(|e| panic!("seed {seed}: planning failed: {e}"));
        for (i, u) in plan.rendezvous.uavs.iter().enumerate() {
            let path = Path::new(u.final_path.segments.clone());
            let opt = DiscretiseOptions { chord_tolerance_m: tol, min_spacing_m: spacing };
            match discretise(&path, opt) {
                Ok(_) => check_discretisation(&path, opt),
                // Options that cannot both hold on this path's tightest turn: the error is
                // only right where they really cannot (a chord of the spacing deviates more).
                Err(DiscretiseError::SpacingConflict { spacing_m, deviation_m, tolerance_m, .. }) => {
                    prop_assert!(spacing_m == spacing && tolerance_m == tol);
                    prop_assert!(deviation_m > tol, "seed {seed}: conflict reported at deviation {deviation_m} <= {tol}");
                }
                Err(e) => panic!("seed {seed}, UAV {i}: {e}"),
            }
        }
    }
}

/// The time matching builds every mission again after lengthening some paths; what it
/// remembers between rounds gives the missions of a fresh build, for the UAVs it changed
/// and those it did not.
#[test]
fn missions_built_again_from_the_memo_are_those_of_a_fresh_build() {
    use rendezvous::mission::build::{MissionMemo, build_every_mission, build_every_mission_again};
    let s = mission("paper-3uav.toml");
    let plan = flyable_plan(&s, s.k).unwrap();
    let inputs = rendezvous::plandoc::mission_inputs(&s, &plan, &[]);
    let fresh = build_every_mission(&s, &inputs).unwrap();
    let mut memo = MissionMemo::default();
    assert_eq!(build_every_mission_again(&s, &inputs, &mut memo).unwrap(), fresh);
    assert_eq!(build_every_mission_again(&s, &inputs, &mut memo).unwrap(), fresh, "all from the memo");
    // One UAV's input changes (a start waypoint, as `fly` asks): its mission is built anew.
    let mut changed = inputs.clone();
    changed[1].start_waypoint = true;
    let want = build_every_mission(&s, &changed).unwrap();
    assert_ne!(want[1], fresh[1], "the change shows in the mission");
    assert_eq!(build_every_mission_again(&s, &changed, &mut memo).unwrap(), want);
}

/// A UAV below its lowest airspeed: the first lengthening asks for the margin to its
/// planned airspeed (`LENGTHEN_SHARE` of it), the least (after a lengthening, or where the
/// margin finds no room) only what brings it to its lowest airspeed, with a share more.
#[test]
fn a_uav_too_fast_is_lengthened_by_the_margin_or_by_the_least() {
    use rendezvous::mission::build::{LEAST_EXTRA_SHARE, LENGTHEN_SHARE, MissionError, UNMATCHED_NUDGE_M};
    let e = MissionError::TooSlow {
        uav: "uav3".into(),
        needed: 15.9,
        min: 16.0,
        index: 2,
        common_s: 200.0,
        planned_mps: 16.64,
    };
    let (i, margin) = e.extra_length_m().unwrap();
    let (j, least) = e.least_extra_length_m().unwrap();
    assert_eq!((i, j), (2, 2));
    assert!((margin - LENGTHEN_SHARE * 200.0 * 0.74).abs() < 1e-9, "{margin}");
    assert!((least - (LEAST_EXTRA_SHARE * 200.0 * 0.1 + UNMATCHED_NUDGE_M)).abs() < 1e-9, "{least}");
    assert!(least < margin && least > 200.0 * 0.1, "the least closes the gap to 16 m/s: {least} of {margin}");
    // Other timing failures have one figure.
    let u =
        MissionError::Unmatched { uav: "uav1".into(), index: 0, arrival_s: 99.0, common_s: 100.0, airspeed_mps: 20.0 };
    assert_eq!(u.least_extra_length_m(), u.extra_length_m());
}

/// The plan reports its smallest separation (issue 20), recomputed here by brute force from
/// each mission's polyline and planned times (20 ms steps): on the shipped missions, where
/// every UAV arrives at the one target at the one time, it is 0 m at the arrival, between
/// two named UAVs, and the plan warns of the collision.
#[test]
fn the_plan_reports_its_smallest_separation() {
    use rendezvous::plandoc::build::COLLISION_WARNING;
    for name in ["paper-3uav.toml", "large-10uav.toml"] {
        // The paper's case: every UAV at the target point (a ring is `tests/arrive_apart.rs`'s).
        let mut s = mission(name);
        s.arrival.geometry = rendezvous::scenario::ArrivalGeometry::Point;
        let plan = flyable_plan(&s, s.k).unwrap();
        let missions = build_missions(&s, &rendezvous::plandoc::mission_inputs(&s, &plan, &[])).unwrap();
        let mut doc = rendezvous::plandoc::plan_doc(&s, &plan);
        rendezvous::plandoc::attach_missions(&mut doc, &missions);
        let at = |m: &rendezvous::mission::build::UavMission, t: f64| {
            let ts = &m.vertex_times_s;
            let k = ts.iter().position(|&x| x > t).unwrap_or(ts.len());
            if k == 0 || k == ts.len() {
                return m.polyline[k.saturating_sub(1).min(ts.len() - 1)];
            }
            let f = (t - ts[k - 1]) / (ts[k] - ts[k - 1]);
            m.polyline[k - 1] + (m.polyline[k] - m.polyline[k - 1]) * f
        };
        let end = missions[0].arrival_time_s;
        let mut brute = (f64::INFINITY, 0, 0, 0.0);
        for step in 0..=(end / 0.02) as usize {
            let t = step as f64 * 0.02;
            for a in 0..missions.len() {
                for b in a + 1..missions.len() {
                    let d = (at(&missions[a], t) - at(&missions[b], t)).norm();
                    if d < brute.0 {
                        brute = (d, a, b, t);
                    }
                }
            }
        }
        let sep = doc.separation.as_ref().expect("a separation");
        assert!(sep.min_m <= brute.0 + 1e-6 && sep.min_m < 1.0, "{name}: {sep:?} against {brute:?}");
        assert!((sep.time_s - end).abs() < 0.5, "{name}: at the arrival {end}: {sep:?}");
        assert!(s.uavs.iter().any(|u| u.id == sep.uavs[0]) && sep.uavs[0] != sep.uavs[1], "{sep:?}");
        let warned: Vec<&String> = doc.warnings.iter().filter(|w| w.starts_with(COLLISION_WARNING)).collect();
        assert_eq!(warned.len(), 1, "{name}: {:?}", doc.warnings);
        assert!(warned[0].contains(&sep.uavs[0]) && warned[0].contains("at the arrival"), "{}", warned[0]);
        // Attached again (the service does after a re-plan): still one warning.
        rendezvous::plandoc::attach_missions(&mut doc, &missions);
        assert_eq!(doc.warnings.iter().filter(|w| w.starts_with(COLLISION_WARNING)).count(), 1);
    }
}
