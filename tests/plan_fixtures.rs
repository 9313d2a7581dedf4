//! The plan JSON that `rendezvous plan MISSION --json` writes for every mission file in
//! `missions/`, held byte for byte against `tests/fixtures/plans/*.json` (only the stage
//! timings, which vary from run to run, are masked). A change of the planner's behaviour
//! shows here as a diff; a change meant to alter the plans rewrites the fixtures with
//! `RENDEZVOUS_UPDATE_FIXTURES=1 cargo test --release --test plan_fixtures`, and the diff
//! of the fixtures is part of the commit. A missing fixture is a failure, never written
//! silently.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `text` with every value of the `timings_ms` object set to 0 (its keys kept).
fn mask_timings(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut inside = false;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if inside {
            if trimmed.starts_with('}') {
                inside = false;
                out.push_str(line);
            } else if let Some((key, rest)) = line.split_once(": ") {
                let comma = if rest.trim_end().ends_with(',') { "," } else { "" };
                out.push_str(key);
                out.push_str(": 0");
                out.push_str(comma);
                out.push('\n');
            } else {
                out.push_str(line);
            }
            continue;
        }
        if trimmed.starts_with("\"timings_ms\": {") && !trimmed.contains('}') {
            inside = true;
        }
        out.push_str(line);
    }
    out
}

fn missions() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("missions"))
        .expect("missions/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn masking_keeps_everything_but_the_timings() {
    let text = "{\n  \"a\": 1.5,\n  \"timings_ms\": {\n    \"graph\": 1.25,\n    \"kbest\": 3.0\n  },\n  \"b\": 2\n}\n";
    let want = "{\n  \"a\": 1.5,\n  \"timings_ms\": {\n    \"graph\": 0,\n    \"kbest\": 0\n  },\n  \"b\": 2\n}\n";
    assert_eq!(mask_timings(text), want);
    assert_eq!(mask_timings("{\n  \"timings_ms\": {},\n  \"x\": 1\n}\n"), "{\n  \"timings_ms\": {},\n  \"x\": 1\n}\n");
}

#[test]
fn every_mission_file_plans_to_its_fixture() {
    let update = std::env::var_os("RENDEZVOUS_UPDATE_FIXTURES").is_some();
    let dir = tempfile::tempdir().expect("tempdir");
    let fixtures = root().join("tests/fixtures/plans");
    let list = missions();
    assert!(list.len() >= 3, "missions/ has {} mission files", list.len());
    let mut differ = Vec::new();
    for m in &list {
        let name = m.file_stem().expect("a name").to_string_lossy().to_string();
        let out = dir.path().join(format!("{name}.json"));
        let run = Command::new(env!("CARGO_BIN_EXE_rendezvous"))
            .arg("plan")
            .arg(m)
            .arg("--json")
            .arg(&out)
            .output()
            .expect("running rendezvous plan");
        assert!(run.status.success(), "{name}: plan failed: {}", String::from_utf8_lossy(&run.stderr));
        let got = mask_timings(&std::fs::read_to_string(&out).expect("the plan JSON"));
        let fixture = fixtures.join(format!("{name}.json"));
        if update {
            std::fs::create_dir_all(&fixtures).expect("fixture dir");
            std::fs::write(&fixture, &got).expect("writing the fixture");
            continue;
        }
        let want = std::fs::read_to_string(&fixture).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; every mission file needs its fixture (RENDEZVOUS_UPDATE_FIXTURES=1 writes them)",
                fixture.display()
            )
        });
        if got != want {
            let line = got.lines().zip(want.lines()).position(|(a, b)| a != b).map_or(0, |i| i + 1);
            differ.push(format!(
                "{name}: differs from {} from line {line} (got {:?}, fixture {:?})",
                fixture.display(),
                got.lines().nth(line.saturating_sub(1)).unwrap_or(""),
                want.lines().nth(line.saturating_sub(1)).unwrap_or("")
            ));
        }
    }
    assert!(differ.is_empty(), "{}", differ.join("\n"));
}
