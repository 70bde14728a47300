//! End to end with images: `kvs-robot-sim --vision rendered` renders the eye-in-hand camera's
//! frames of the workpiece's AprilTag and publishes them on `<prefix>/frames` (shared memory,
//! 33 ms after capture, as the camera delivers them); `kvs-vision` detects the tag in each and
//! publishes the pose on `<prefix>/vision`; `kvs-controller` tracks with it. Three processes,
//! every one waiting on iceoryx2 events (not spinning: the machine has two cores), the robot in
//! lockstep (a stall delays the plant instead of dropping commands).
//!
//! Checked: the loop converges and tracks (RMS within 3 mm), nearly every frame is detected
//! and fused, SIGINT stops the vision process and the controller cleanly (exit 0 while they
//! wait on events), and the end-to-end latency from capture to the command that used the
//! measurement is printed — at least the camera's 33 ms, the detection's time on top.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use kvs_ipc::process::{ProcessConfig, Wait};

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(
            t0.elapsed() < limit,
            "process did not finish within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn interrupt(child: &Child) {
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
}

fn stdout_json(child: &mut Child) -> serde_json::Value {
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"))
}

#[test]
fn the_detector_in_its_own_process_closes_the_loop_over_shared_memory_frames() {
    let prefix = format!("kvs/e2e-vision-{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("kvs-e2e-vision-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = ProcessConfig::load(&root().join("configs/kvs-controller.toml")).unwrap();
    cfg.ipc.prefix = prefix.clone();
    cfg.ipc.wait = Wait::Event;
    cfg.ipc.clock = kvs_ipc::process::Clock::JointStamp;
    cfg.ipc.cpu = None;
    cfg.ipc.deadline = 0.05;
    cfg.controller.modes.joint_timeout = 0.05;
    cfg.controller.modes.auto_engage = true;
    cfg.log = None;
    let cfg_path = dir.join("controller.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let robot_summary = dir.join("robot.json");

    let mut ctl = Proc(
        Command::new(env!("CARGO_BIN_EXE_kvs-controller"))
            .args(["--config", cfg_path.to_str().unwrap()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut vis = Proc(
        Command::new(env!("CARGO_BIN_EXE_kvs-vision"))
            .args(["--prefix", &prefix])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let duration = 4.0;
    let mut rob = Proc(
        Command::new(env!("CARGO_BIN_EXE_kvs-robot-sim"))
            .args([
                "--prefix",
                &prefix,
                "--duration",
                &duration.to_string(),
                "--vision",
                "rendered",
                "--wait",
                "event",
                "--lockstep",
                "--summary",
                robot_summary.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    assert!(wait(&mut rob.0, Duration::from_secs(180)).success());
    interrupt(&vis.0);
    interrupt(&ctl.0);
    assert!(
        wait(&mut vis.0, Duration::from_secs(20)).success(),
        "kvs-vision stops cleanly on SIGINT while it waits on events"
    );
    assert!(
        wait(&mut ctl.0, Duration::from_secs(20)).success(),
        "kvs-controller stops cleanly on SIGINT while it waits on events"
    );
    let vs = stdout_json(&mut vis.0);
    let cs = stdout_json(&mut ctl.0);
    let rs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&robot_summary).unwrap()).unwrap();
    let lat = &cs["vision_latency_us"];
    eprintln!(
        "robot: converged {} s, RMS {:.2} mm, {} frames sent; vision: {vs}; controller: fused {}, capture → command latency median {:.1} ms, p90 {:.1} ms, worst {:.1} ms over {} measurements",
        rs["converge_time"],
        rs["rms_position"].as_f64().unwrap_or(f64::NAN) * 1e3,
        rs["link"]["frames_sent"],
        cs["vision_fused"],
        lat[0].as_f64().unwrap_or(f64::NAN) * 1e-3,
        lat[1].as_f64().unwrap_or(f64::NAN) * 1e-3,
        lat[2].as_f64().unwrap_or(f64::NAN) * 1e-3,
        cs["vision_latency_n"]
    );
    let frames = rs["link"]["frames_sent"].as_u64().unwrap();
    assert!(frames as f64 >= duration * 30.0 - 5.0, "{frames} frames");
    let read = vs["frames"].as_u64().unwrap();
    let detected = vs["detected"].as_u64().unwrap();
    assert!(read + vs["skipped"].as_u64().unwrap() >= frames - 2);
    assert!(
        detected as f64 >= 0.9 * read as f64,
        "{detected} of {read} detected"
    );
    assert!(
        cs["vision_fused"].as_u64().unwrap() as f64 >= 0.8 * detected as f64,
        "fused {} of {detected}",
        cs["vision_fused"]
    );
    let tc = rs["converge_time"].as_f64().expect("converged");
    assert!(tc < 2.5, "converged in {tc} s");
    assert!(rs["rms_position"].as_f64().unwrap() < 3e-3, "{rs}");
    // Capture → command: the camera's 33 ms, then the detection and the next tick.
    let median_ms = lat[0].as_f64().unwrap() * 1e-3;
    assert!(
        (33.0..200.0).contains(&median_ms),
        "median latency {median_ms} ms"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
