//! The `orchard` binary as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn orchard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_orchard"))
}

/// A real cloud in the repository's `tests/data`.
fn test_data(rel: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(rel);
    assert!(p.exists(), "test data missing: {}", p.display());
    p
}

#[test]
fn info_describes_a_real_pcd() {
    let out = orchard().arg("info").arg(test_data("orchard_scans/orchard_colored.pcd")).output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("PCD binary"), "{text}");
    assert!(text.contains("points      47863 (of 65536 in the file)"), "{text}");
    assert!(text.contains("17673 no-return"), "{text}");
}

#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    // `orchard info ... | head -0`: the reader is gone before the first line
    // (the file is read first), so every write fails with a broken pipe.
    let mut child = orchard()
        .arg("info")
        .arg(test_data("orchard_scans/orchard_colored.pcd"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("waits");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(141), "{err}");
}

#[test]
fn info_json_is_machine_readable() {
    let out = orchard().arg("info").arg("--json").arg(test_data("isprs/samp11-utm.pcd")).output().expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert_eq!(v["points"], 38_010);
    assert_eq!(v["format"]["format"], "pcd");
    assert_eq!(v["format"]["encoding"], "binary_compressed");
    assert!(v["origin"][0].as_f64().expect("number") > 500_000.0);
}

#[test]
fn info_on_a_bad_file_fails_with_a_clear_message() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("field.pcd");
    std::fs::write(&path, "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 900\nPOINTS 900\nDATA binary\nshort").expect("write");
    let out = orchard().arg("info").arg(&path).output().expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("field.pcd") && err.contains("declares 900 points"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn info_on_a_missing_file_names_it() {
    let out = orchard().args(["info", "/nonexistent/map.pcd"]).output().expect("runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/map.pcd"), "{err}");
}
