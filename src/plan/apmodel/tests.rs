use super::*;
use crate::geometry::Vec3;

fn straight_start(eas: f64) -> StartState {
    StartState { position: Vec3::new(0.0, 0.0, 100.0), heading_rad: 0.0, eas }
}

#[test]
fn flies_true_airspeed_on_a_straight_leg() {
    let p = AutopilotParams::default();
    let t = simulate(&[Vec3::new(0.0, 2000.0, 100.0)], &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
    let tas = 22.0 * eas2tas(684.0);
    assert_eq!(t.waypoints.len(), 1);
    assert_eq!(t.waypoints[0].how, Completion::Reached);
    // 2000 m at the true airspeed (the pitot reads TAS cos(alpha): ~0.2 % more)
    let expect = 2000.0 / tas;
    assert!((t.duration_s - expect).abs() < 0.006 * expect, "{} vs {expect}", t.duration_s);
    assert!((t.length_m - 2000.0).abs() < 3.0, "{}", t.length_m);
}

#[test]
fn sea_level_eas2tas_and_the_autopilots_estimate() {
    assert!((eas2tas(684.0) - 1.0521).abs() < 2e-4);
    assert!((150.0 * autopilot_eas2tas(684.0, 584.0, 28.7).powi(2) - 170.2).abs() < 0.5);
}

#[test]
fn corner_overshoots_and_costs_time() {
    let p = AutopilotParams::default();
    let wps = [Vec3::new(0.0, 1000.0, 100.0), Vec3::new(1000.0, 1000.0, 100.0)];
    let t = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
    let swing = t.samples.iter().map(|s| s.position.y - 1000.0).fold(f64::MIN, f64::max);
    assert!(swing > 40.0 && swing < 90.0, "swing {swing}");
    let straight = 2000.0 / (22.0 * eas2tas(684.0));
    assert!(t.duration_s > straight + 1.0, "{} vs {straight}", t.duration_s);
    // bank within ROLL_LIMIT_DEG (+ a little overshoot of the roll response)
    assert!(t.samples.iter().all(|s| s.bank_rad.abs() < (p.roll_limit_deg + 3.0).to_radians()));
}

#[test]
fn climb_limited_by_tecs() {
    let p = AutopilotParams::default();
    // 200 m up over 800 m: far steeper than 5 m/s at 23 m/s
    let wps = [Vec3::new(0.0, 800.0, 300.0), Vec3::new(0.0, 3000.0, 300.0)];
    let t = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
    let max_rate =
        t.samples.windows(2).map(|w| (w[1].position.z - w[0].position.z) / (w[1].t - w[0].t)).fold(f64::MIN, f64::max);
    assert!(max_rate > 4.5 && max_rate < 5.5, "climb {max_rate}");
    // the first waypoint completes (horizontally) well below its altitude
    assert!(t.waypoints[0].position.z < 260.0);
}

#[test]
fn headwind_makes_it_late() {
    let p = AutopilotParams::default();
    let wps = [Vec3::new(0.0, 3000.0, 100.0)];
    let calm = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
    let head = simulate(&wps, &[2.0], &p, straight_start(22.0), Vec3::new(0.0, -5.0, 0.0), 0.02).unwrap();
    let tas = 22.0 * eas2tas(684.0);
    let ratio = head.duration_s / calm.duration_s;
    assert!((ratio - tas / (tas - 5.0)).abs() < 0.01, "{ratio}");
}

#[test]
fn dense_circle_flown_outside_like_arduplane() {
    // measured on ArduPlane 4.5.6 SITL: 174.0 m for 150 m, 20 m chords, 22 m/s; 100.2 for 60/10
    let p = AutopilotParams::default();
    let r150 = steady_circle_radius(150.0, 20.0, 22.0, 0.0, &p).unwrap();
    assert!((r150 - 174.0).abs() < 2.0, "{r150}");
    let r60 = steady_circle_radius(60.0, 10.0, 22.0, 0.0, &p).unwrap();
    assert!((r60 - 100.2).abs() < 3.0, "{r60}");
    let mut p10 = p.clone();
    p10.navl1_period = 10.0;
    let r100p10 = steady_circle_radius(100.0, 20.0, 22.0, 0.0, &p10).unwrap();
    assert!((r100p10 - 115.9).abs() < 2.0, "{r100p10}");
}

#[test]
fn turn_distance_from_wp_radius_without_param2() {
    let p = AutopilotParams::default();
    let wps = [Vec3::new(0.0, 800.0, 100.0), Vec3::new(800.0, 800.0, 100.0)];
    let t = simulate(&wps, &[0.0], &p, straight_start(22.0), Vec3::zeros(), 0.02).unwrap();
    let d = t.waypoints[0].distance_m;
    let expect = 50.0 * autopilot_eas2tas(684.0, 584.0, 28.7).powi(2);
    assert!(d <= expect && d > expect - 2.6, "{d} vs {expect}");
    assert_eq!(t.waypoints[0].how, Completion::Reached);
}

#[test]
fn bad_input_is_refused_with_what_is_wrong() {
    let p = AutopilotParams::default();
    let wps = [Vec3::new(0.0, 100.0, 100.0), Vec3::new(0.0, 200.0, 100.0)];
    let s = straight_start(22.0);
    let e = simulate(&wps, &[1.0, 2.0, 3.0], &p, s, Vec3::zeros(), 0.02).unwrap_err();
    assert_eq!(e, ModelError::RadiiCount { waypoints: 2, radii: 3 });
    assert!(e.to_string().contains("3 acceptance radii for 2 waypoints"));
    assert_eq!(simulate(&wps, &[1.0], &p, s, Vec3::zeros(), 0.0).unwrap_err(), ModelError::BadTimeStep(0.0));
    assert!(matches!(
        simulate(&wps, &[1.0], &p, StartState { eas: 0.0, ..s }, Vec3::zeros(), 0.02),
        Err(ModelError::NotPositive { what: "start EAS", .. })
    ));
    assert!(matches!(
        simulate(&[Vec3::new(f64::NAN, 0.0, 0.0)], &[1.0], &p, s, Vec3::zeros(), 0.02),
        Err(ModelError::NonFinite { .. })
    ));
    assert!(simulate(&[], &[0.0], &p, s, Vec3::zeros(), 0.02).is_ok());
    // a headwind faster than the aircraft: never arrives, said so instead of looping
    let e = simulate(&wps, &[1.0], &p, s, Vec3::new(0.0, -40.0, 0.0), 0.02).unwrap_err();
    assert!(matches!(e, ModelError::NotReached { index: 0, .. }), "{e}");
}

/// The Python stub's model (sitl/rendezvous_sitl/apmodel.py `simulate`) on the missions of
/// `tests/data/autopilot_model_golden.json` (written by sitl/tools/record_model_golden.py):
/// this copy completes each waypoint at the same time and place.
#[test]
fn agrees_with_the_python_stub_model() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/autopilot_model_golden.json");
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let missions = doc["missions"].as_array().unwrap();
    assert!(missions.len() >= 5);
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let vec = |v: &serde_json::Value| Vec3::new(num(&v[0]), num(&v[1]), num(&v[2]));
    for m in missions {
        let name = m["name"].as_str().unwrap();
        let wps: Vec<Vec3> = m["waypoints"].as_array().unwrap().iter().map(vec).collect();
        let radii: Vec<f64> = m["radii"].as_array().unwrap().iter().map(num).collect();
        let mut p = AutopilotParams::default();
        for (k, v) in m["params"].as_object().unwrap() {
            match k.as_str() {
                "AIRSPEED_CRUISE" => p.airspeed_cruise = num(v),
                "NAVL1_PERIOD" => p.navl1_period = num(v),
                "ROLL_LIMIT_DEG" => p.roll_limit_deg = num(v),
                "TECS_CLMB_MAX" => p.tecs_clmb_max = num(v),
                other => panic!("{name}: parameter {other} not mapped in this test"),
            }
        }
        p.origin_alt_amsl_m = num(&m["origin_alt"]);
        let st = &m["start"];
        let start = StartState {
            position: Vec3::new(num(&st[0]), num(&st[1]), num(&st[2])),
            heading_rad: num(&st[3]).to_radians(),
            eas: num(&st[4]),
        };
        let t = simulate(&wps, &radii, &p, start, vec(&m["wind"]), num(&m["dt"])).unwrap();
        let want = m["events"].as_array().unwrap();
        assert_eq!(t.waypoints.len(), want.len(), "{name}");
        let (mut dt_max, mut dp_max) = (0.0f64, 0.0f64);
        for (got, w) in t.waypoints.iter().zip(want) {
            let (wt, wp) = (num(&w[1]), Vec3::new(num(&w[2]), num(&w[3]), num(&w[4])));
            dt_max = dt_max.max((got.t - wt).abs());
            dp_max = dp_max.max(got.position.metric_distance(&wp));
            // the same navigation tick and (to rounding) the same place: one model in two languages
            assert!((got.t - wt).abs() <= 1e-6, "{name} wp {}: t {} vs {wt}", got.index, got.t);
            assert!(got.position.metric_distance(&wp) < 0.01, "{name} wp {}: {:?} vs {wp:?}", got.index, got.position);
            let how = if w[5] == "Reached" { Completion::Reached } else { Completion::Passed };
            assert_eq!(got.how, how, "{name} wp {}", got.index);
        }
        let (wl, wd) = (num(&m["length_m"]), num(&m["duration_s"]));
        eprintln!("{name}: waypoint times within {dt_max:.3} s, positions within {dp_max:.4} m of the Python model");
        assert!((t.length_m - wl).abs() < 0.01, "{name}: length {} vs {wl}", t.length_m);
        assert!((t.duration_s - wd).abs() <= 1e-6, "{name}: duration {} vs {wd}", t.duration_s);
    }
}
