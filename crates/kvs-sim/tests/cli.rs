//! The `kvs-sim` command line: help, strict flags with named errors, and a small sweep's
//! outputs read back.

use std::process::Command;

fn kvs_sim(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_kvs-sim"))
        .args(args)
        .output()
        .expect("the kvs-sim binary runs")
}

#[test]
fn help_and_strict_flags() {
    let out = kvs_sim(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("sweep") && text.contains("run"), "{text}");
    // An unknown flag and a missing value are errors, not ignored.
    let out = kvs_sim(&["sweep", "--bogus"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--bogus"));
    let out = kvs_sim(&["sweep", "--seeds"]);
    assert_eq!(out.status.code(), Some(2));
    // A bad value names the flag and lists the choices.
    let out = kvs_sim(&["sweep", "--cases", "nope"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--cases") && err.contains("nominal"), "{err}");
    let out = kvs_sim(&["sweep", "--seeds", "3..1"]);
    assert_eq!(out.status.code(), Some(2));
    let out = kvs_sim(&["run", "--set", "modes.nope=1", "--duration", "0.1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));
}

#[test]
fn a_small_sweep_writes_its_json_table_and_chart() {
    let dir = std::env::temp_dir().join(format!("kvs-sim-cli-{}", std::process::id()));
    let (json, md, png) = (
        dir.join("sub/r.json"),
        dir.join("sub/r.md"),
        dir.join("sub/r.png"),
    );
    let out = kvs_sim(&[
        "sweep",
        "--cases",
        "nominal",
        "--laws",
        "tailored",
        "--seeds",
        "1,2",
        "--json",
        json.to_str().unwrap(),
        "--md",
        md.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let records = records.as_array().unwrap();
    assert_eq!(records.len(), 2);
    for r in records {
        assert_eq!(r["case"], "nominal");
        assert_eq!(r["ok"], true);
        assert!(r["time_to_5mm_s"].as_f64().unwrap() < 2.5);
        assert!(r["failed"].as_array().unwrap().is_empty());
    }
    let table = std::fs::read_to_string(&md).unwrap();
    // Passed / judged, with the Wilson 95 % interval (2/2: [0.34, 1.00]).
    assert!(
        table.contains("| nominal | tailored | 2/2 [0.34, 1.00] |"),
        "{table}"
    );
    assert!(std::fs::metadata(&png).unwrap().len() > 5_000);
    let _ = std::fs::remove_dir_all(&dir);
}
