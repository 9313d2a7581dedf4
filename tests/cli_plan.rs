//! The `plan` command as a user runs it: exit codes, messages, JSON output.

use std::path::Path;
use std::process::Command;

fn rendezvous() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rendezvous"))
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn plan_writes_json_with_candidates() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("plan.json");
    let st =
        rendezvous().arg("plan").arg(root().join("missions/paper-3uav.toml")).arg("--json").arg(&out).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(stdout.contains("uav1") && stdout.contains("1st"), "{stdout}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let uavs = v["uavs"].as_array().unwrap();
    assert_eq!(uavs.len(), 3);
    for u in uavs {
        assert!(u["id"].is_string() && u["sysid"].is_u64());
        let range = &u["airspeed_range"];
        assert_eq!((range["min_mps"].as_f64(), range["max_mps"].as_f64()), (Some(16.0), Some(24.0)));
        assert_eq!(range["source"], "file", "the mission file writes the range");
        let c = u["candidates"].as_array().unwrap();
        // Every graph path of the paper's field shortcuts to the straight line: one distinct
        // candidate, the others dropped as duplicates (issue 23).
        assert_eq!((c.len(), u["distinct_candidates"].as_u64()), (1, Some(1)));
        assert!(u["duplicates_dropped"].as_u64().unwrap() >= 4);
        assert_eq!(c[0]["rank"], 1);
        assert!(c[0]["polyline_length_m"].as_f64().unwrap() > 1000.0);
        assert_eq!(c[0]["waypoints"][0].as_array().unwrap().len(), 3);
        // The autopilot envelope it was planned in, and its arcs keep to it: level, on its radius.
        let e = &u["envelope"];
        assert_eq!(e["guidance"], "autopilot");
        let r = e["turn_radius_m"].as_f64().unwrap();
        assert!(r > 100.0 && e["climb_gradient"].as_f64().unwrap() > 0.0 && e["tas_factor"].as_f64().unwrap() > 1.0);
        let arcs: Vec<&serde_json::Value> =
            u["segments"].as_array().unwrap().iter().filter(|s| s["type"] == "arc").collect();
        assert!(!arcs.is_empty());
        for a in arcs {
            assert!((a["axis"][2].as_f64().unwrap().abs() - 1.0).abs() < 1e-9, "level: {a}");
            assert!(a["radius_m"].as_f64().unwrap() >= r * (1.0 - 1e-9), "on the envelope radius: {a}");
        }
    }
    for stage in ["graph", "kbest", "qhull"] {
        assert!(v["timings_ms"][stage].is_number(), "timings_ms.{stage}");
    }
}

#[test]
fn a_range_not_written_is_the_default_band_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("missions/paper-3uav.toml")).unwrap();
    let text: String = text.lines().filter(|l| !l.contains("_airspeed_mps")).map(|l| format!("{l}\n")).collect();
    let text = text.replace("id = \"uav3\"\n", "id = \"uav3\"\nmax_airspeed_mps = 23.0\n");
    let (mission, out) = (dir.path().join("m.toml"), dir.path().join("plan.json"));
    std::fs::write(&mission, text).unwrap();
    let st = rendezvous().arg("plan").arg(&mission).arg("--json").arg(&out).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let got: Vec<(f64, f64, String)> = v["uavs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| {
            let r = &u["airspeed_range"];
            (r["min_mps"].as_f64().unwrap(), r["max_mps"].as_f64().unwrap(), r["source"].as_str().unwrap().to_string())
        })
        .collect();
    let band = (16.0, 24.0, "default".to_string());
    assert_eq!(got, [band.clone(), band, (16.0, 23.0, "file".to_string())]);
    let limit = &v["uavs"][0]["limits"][1];
    assert_eq!(
        (limit["name"].as_str(), limit["source"].as_str()),
        (Some("min_airspeed_mps"), Some("default band (cruise +-20%)"))
    );
}

#[test]
fn bad_mission_exits_2_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("missions/paper-3uav.toml")).unwrap();
    let bad = text.replacen("radius = ", "radius = -", 1);
    let line = bad.lines().position(|l| l.starts_with("radius = -")).unwrap() + 1;
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, bad).unwrap();
    let st = rendezvous().arg("plan").arg(&path).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains(&format!("bad.toml:{line}:")), "{err}");
    assert!(err.contains("obstacle[0].radius"), "{err}");
}

#[test]
fn missing_file_and_bad_k_exit_2() {
    let st = rendezvous().args(["plan", "/nonexistent/m.toml"]).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("/nonexistent/m.toml"));
    let st = rendezvous().arg("plan").arg(root().join("missions/paper-3uav.toml")).args(["--k", "0"]).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
}

#[test]
fn garbage_input_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    for (i, text) in ["\u{feff}garbage", "name = \"x\"\n[[uav]]\n", "[origin]\nlat = \"north\"", "k = -3", "\0\0\0"]
        .iter()
        .enumerate()
    {
        let p = dir.path().join(format!("g{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let st = rendezvous().arg("plan").arg(&p).output().unwrap();
        assert_eq!(st.status.code(), Some(2), "{text:?}");
        assert!(!String::from_utf8_lossy(&st.stderr).contains("panicked"));
    }
}
