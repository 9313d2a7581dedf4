//! `fly` failure paths as a user meets them: bad flags exit 2, missing aircraft exit 1 with
//! their names.

use std::path::Path;
use std::process::Command;

fn rendezvous() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rendezvous"))
}

fn mission() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("missions/paper-3uav.toml")
}

#[test]
fn missing_aircraft_are_named_and_exit_1() {
    let out =
        rendezvous().arg("fly").arg(mission()).args(["--link", "udpin:127.0.0.1:0", "--wait", "1"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    for id in ["uav1 (sysid 1)", "uav2 (sysid 2)", "uav3 (sysid 3)"] {
        assert!(err.contains(id), "{err}");
    }
}

#[test]
fn bad_link_and_flags_exit_2() {
    let out = rendezvous().arg("fly").arg(mission()).args(["--link", "carrier-pigeon:coop"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("carrier-pigeon"));
    let out =
        rendezvous().arg("fly").arg(mission()).args(["--link", "udpin:127.0.0.1:0", "--wait", "-1"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = rendezvous().arg("fly").arg("/nonexistent.toml").args(["--link", "udpin:127.0.0.1:0"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}
