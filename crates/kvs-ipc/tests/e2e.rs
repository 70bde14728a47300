//! End to end over shared memory: `kvs-robot-sim` (plant + camera, real time) and
//! `kvs-controller` as separate processes on the Fig. 6 scenario.
//!
//! 1. The tracking metrics match the in-process simulation of the same scenario and controller
//!    configuration: convergence within 0.3 s, steady-state RMS within 1 mm; no command missed
//!    (the robot runs in lockstep: each tick waits for its command); SIGINT stops the controller cleanly with a final
//!    safe-stop command; the MCAP log is written.
//! 2. The controller is killed (SIGKILL) mid-run: the robot side declares it lost within a few
//!    ticks; a new controller started on the same services (no manual clean-up of the shared
//!    memory) takes over.
//!
//! The joint-data timeout and the deadline guard are 50 ms here instead of the sample's 5 ms,
//! and the ride-through of stale data 0.15 s instead of 0.05: this shared development VM stalls
//! processes for several milliseconds now and then (CI's machine, with the test script's busy
//! loops beside these tests, longer), and a stale-data safe stop latches by design. The stalls the
//! tests inject last 0.3 s, beyond the ride-through.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use kvs_ipc::process::{ProcessConfig, Wait};
use kvs_sim::{Metrics, MetricsConfig, Scenario};

/// The tests start two processes each and share this 2-core machine: one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kvs-e2e-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(dir: &Path, prefix: &str) -> (PathBuf, ProcessConfig) {
    let mut cfg = ProcessConfig::load(&root().join("configs/kvs-controller.toml"))
        .expect("the shipped sample config loads");
    cfg.ipc.prefix = prefix.to_owned();
    cfg.ipc.wait = Wait::Spin;
    // The lockstep runs' plant falls behind the wall clock on a loaded machine; the
    // controller ticks on its stamps so the result does not depend on the load.
    cfg.ipc.clock = kvs_ipc::process::Clock::JointStamp;
    cfg.ipc.deadline = 0.05;
    cfg.controller.modes.joint_timeout = 0.05;
    cfg.controller.modes.stale_tolerance = 0.15;
    // These runs compare with the in-process simulation, which engages at the first estimate.
    cfg.controller.modes.auto_engage = true;
    if let Some(l) = cfg.log.as_mut() {
        l.mcap = dir.join("controller.mcap");
    }
    let path = dir.join("controller.toml");
    std::fs::write(&path, toml::to_string(&cfg).unwrap()).unwrap();
    (path, cfg)
}

/// A child process that is killed when dropped, so a failing test leaves no spinning process
/// behind to load the machine for the tests after it.
struct Proc(Child);

impl std::ops::Deref for Proc {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Proc {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn controller(cfg: &Path) -> Proc {
    Command::new(env!("CARGO_BIN_EXE_kvs-controller"))
        .args(["--config", cfg.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map(Proc)
        .expect("start kvs-controller")
}

fn robot(prefix: &str, duration: f64, summary: &Path, lost_after: u32, lockstep: bool) -> Proc {
    Command::new(env!("CARGO_BIN_EXE_kvs-robot-sim"))
        .args(lockstep.then_some("--lockstep"))
        .args([
            "--lost-after",
            &lost_after.to_string(),
            "--prefix",
            prefix,
            "--duration",
            &duration.to_string(),
            "--summary",
            summary.to_str().unwrap(),
            "--cpu",
            "0", // the controller is pinned to CPU 1 by the sample config
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map(Proc)
        .expect("start kvs-robot-sim")
}

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} failed");
}

/// `kvs-controller ctl <op> --prefix <prefix>`: the status it prints, as JSON.
fn ctl_cmd(prefix: &str, op: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_kvs-controller"))
        .args(["ctl", op, "--prefix", prefix, "--timeout", "5"])
        .output()
        .expect("run kvs-controller ctl");
    assert!(
        out.status.success(),
        "ctl {op}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Polls `ctl status` until the controller tracks; fails with `what` and the last status after
/// 20 s.
///
/// A host stall longer than the ride-through (`modes.stale_tolerance` from the last good sample, 0.15 s here)
/// latches a safe stop by design, and a loaded CI machine stalls that long now and then. These
/// tests inject their fault after tracking is established, so a latch that comes before it is
/// answered as an operator would: `ctl engage` (at most 3 times, each one printed).
fn wait_for_track(prefix: &str, what: &str) -> u64 {
    let t0 = Instant::now();
    let mut engages = 0;
    loop {
        let s = ctl_cmd(prefix, "status");
        if s["mode"] == "track" {
            eprintln!("{what}: tracking after {:.2} s", t0.elapsed().as_secs_f64());
            return engages;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "{what}: {s}");
        if s["mode"] == "safe_stop" && engages < 3 {
            engages += 1;
            eprintln!("{what}: a host stall latched a safe stop ({s}); engage again");
            ctl_cmd(prefix, "engage");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The longest of the robot's losses of the controller (`end`: the run's end, for one that
/// never recovered).
fn longest_loss(losses: &[serde_json::Value], end: f64) -> Option<&serde_json::Value> {
    let len = |e: &serde_json::Value| {
        e["recovered_at"].as_f64().unwrap_or(end) - e["lost_at"].as_f64().unwrap_or(end)
    };
    losses.iter().max_by(|a, b| len(a).total_cmp(&len(b)))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn two_processes_track_like_the_in_process_simulation_and_survive_a_controller_crash() {
    let _one_at_a_time = serial();
    let prefix = format!("kvs/e2e-{}-a", std::process::id());
    let dir = tmp_dir("a");
    let (cfg_path, cfg) = config(&dir, &prefix);
    let summary = dir.join("robot.json");
    let duration = 4.0;

    // In lockstep no command can miss unless the link breaks; if one does, say so and run again
    // (at most 3 runs). In real-time mode this debug build on the shared VM lets 0.2–2 % of the
    // ticks miss their 0.9 ms window (the release latency bench: 0.08 %), and a burst of misses
    // slowed convergence to 3.2 s once: that is why the tracking comparison runs in lockstep.
    let mut attempt = 0;
    let (cs, rs) = loop {
        attempt += 1;
        let mut ctl = controller(&cfg_path);
        // Tracking run in lockstep: every tick waits for its command, so a stall of this shared
        // VM delays the plant instead of dropping commands (the real-time behaviour is the
        // latency bench's).
        let mut rob = robot(&prefix, duration, &summary, 20, true);
        assert!(wait(&mut rob, Duration::from_secs(120)).success());
        signal(&ctl, "-INT");
        assert!(
            wait(&mut ctl, Duration::from_secs(20)).success(),
            "clean stop on SIGINT"
        );
        let mut out = String::new();
        ctl.stdout.take().unwrap().read_to_string(&mut out).unwrap();
        let cs: serde_json::Value = serde_json::from_str(out.trim()).expect("controller summary");
        let rs = json(&summary);
        let link = &rs["link"];
        let missed = link["missed"].as_f64().unwrap() / link["ticks"].as_f64().unwrap();
        // The controller runs on the wall clock even in lockstep: a stall of this shared VM
        // (a command taking tens of ms) shifts its time against the plant's and shows in the
        // tracking; such a run is reported and repeated too.
        let stalled = link["latency_us_max"].as_f64().unwrap_or(0.0) > 20_000.0;
        if (missed == 0.0 && link["lost_at"].is_null() && !stalled) || attempt == 3 {
            break (cs, rs);
        }
        eprintln!("run {attempt}: {:.1} % of the ticks missed their command, slowest command {:.1} ms (machine loaded?): {link}; again", missed * 100.0, link["latency_us_max"].as_f64().unwrap_or(0.0) * 1e-3);
    };

    // In-process reference: the same scenario and controller configuration.
    let mut sc = Scenario::m16ib_swinging().unwrap();
    sc.duration = duration;
    let (log, _) = kvs_sim::paper::run_cascade(&sc, &cfg.controller, "in-process").unwrap();
    let m = Metrics::compute(&log, &MetricsConfig::default());
    eprintln!("over IPC: {rs}");
    let tc_ipc = rs["converge_time"].as_f64().expect("converged over IPC");
    let tc_ref = m.converge_time.expect("converged in process");
    let rms_ipc = rs["rms_position"].as_f64().unwrap();
    eprintln!(
        "in-process: converge {tc_ref:.3} s, RMS {:.2} mm; over IPC: converge {tc_ipc:.3} s, RMS {:.2} mm; link {}; controller {}",
        m.rms_position * 1e3,
        rms_ipc * 1e3,
        rs["link"],
        cs
    );
    assert!((tc_ipc - tc_ref).abs() <= 0.3, "{tc_ipc} vs {tc_ref}");
    assert!(
        (rms_ipc - m.rms_position).abs() <= 1e-3,
        "{rms_ipc} vs {}",
        m.rms_position
    );
    let link = &rs["link"];
    let ticks = link["ticks"].as_f64().unwrap();
    assert_eq!(ticks, (duration / sc.dt).round() + 1.0);
    assert_eq!(
        link["commands"].as_f64().unwrap(),
        ticks,
        "no command missed: {link}"
    );
    assert_eq!(link["missed"], 0);
    assert!(link["lost_at"].is_null());
    assert!(cs["ticks"].as_u64().unwrap() as f64 >= ticks);
    assert_eq!(cs["joint_reordered"], 0);
    assert!(cs["log_written"].as_u64().unwrap() > 0);
    assert!(dir.join("controller.mcap").metadata().unwrap().len() > 1000);

    // 2. Kill the controller mid-run, then start a new one on the same services.
    let prefix = format!("kvs/e2e-{}-b", std::process::id());
    let dir = tmp_dir("b");
    let (cfg_path, _) = config(&dir, &prefix);
    let summary = dir.join("robot.json");
    let mut ctl = controller(&cfg_path);
    let mut rob = robot(&prefix, 5.0, &summary, 5, false);
    // Kill a second after the controller tracks, not a fixed time after the spawn: on a slow
    // machine the debug robot took 1.75 s to start, and a kill at a fixed 2 s landed at its
    // 0.24 s (CI at 4cbbf30).
    wait_for_track(&prefix, "never tracked");
    std::thread::sleep(Duration::from_millis(1000));
    ctl.kill().unwrap(); // SIGKILL: no clean-up on the controller's side
    let _ = ctl.wait();
    std::thread::sleep(Duration::from_millis(500));
    let mut ctl2 = controller(&cfg_path);
    assert!(wait(&mut rob, Duration::from_secs(120)).success());
    signal(&ctl2, "-INT");
    assert!(wait(&mut ctl2, Duration::from_secs(20)).success());
    let rs = json(&summary);
    let link = &rs["link"];
    eprintln!("crash run: {link}");
    // The kill's loss is the longest outage (a stall of this VM can trip short ones; they are
    // counted, and the robot holds through them).
    let end = link["ticks"].as_f64().unwrap() * 1e-3;
    let losses = link["losses"]
        .as_array()
        .expect("the robot noticed the controller was gone");
    let kill = longest_loss(losses, end).expect("at least one loss");
    let lost = kill["lost_at"].as_f64().unwrap();
    assert!(lost > 0.5 && lost < 4.0, "lost at {lost}");
    // Declared after 5 consecutive missing commands; the first miss is at most one tick after
    // the kill.
    let delay = kill["detect_delay"].as_f64().unwrap();
    assert!(delay <= 0.0065, "detected {delay} s after the last command");
    let back = kill["recovered_at"]
        .as_f64()
        .expect("the restarted controller took over");
    assert!(back > lost + 0.3, "{kill}");
    assert!(
        link["last_command_at"].as_f64().unwrap() > 4.5,
        "the restarted controller took over: {link}"
    );

    let _ = std::fs::remove_dir_all(
        std::env::temp_dir().join(format!("kvs-e2e-{}-a", std::process::id())),
    );
}

/// The constrained-optimal law in the standalone controller: its plans are solved on the
/// `kvs-controller` worker thread while the 1 kHz loop runs on. The robot runs in lockstep (a
/// stall of this shared VM delays the plant instead of dropping commands), so its joint
/// stamps fall behind the wall clock whenever a round trip takes longer than a period; the
/// joint-age check is relaxed to 1 s for that (at 50 ms it tripped a safe stop at 3 s, the
/// plant 50 ms behind). It tracks the swinging workpiece, every plan solves, no command is
/// missed.
#[test]
fn the_optimal_law_runs_in_the_controller_process_with_its_solver_on_a_worker_thread() {
    let _one_at_a_time = serial();
    let prefix = format!("kvs/e2e-{}-opt", std::process::id());
    let dir = tmp_dir("opt");
    let (_, mut cfg) = config(&dir, &prefix);
    cfg.controller = kvs_sim::paper::fig12_config();
    cfg.controller.modes.joint_timeout = 1.0;
    let cfg_path = dir.join("controller-optimal.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let summary = dir.join("robot.json");
    let duration = 5.0;
    let mut ctl = controller(&cfg_path);
    let mut rob = robot(&prefix, duration, &summary, 20, true);
    assert!(wait(&mut rob, Duration::from_secs(120)).success());
    signal(&ctl, "-INT");
    assert!(wait(&mut ctl, Duration::from_secs(20)).success());
    let mut out = String::new();
    ctl.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    let cs: serde_json::Value = serde_json::from_str(out.trim()).expect("controller summary");
    let rs = json(&summary);
    eprintln!("optimal law over IPC: robot {rs}; controller {cs}");
    let solved = cs["plans_solved"].as_u64().unwrap();
    assert!(solved >= 60, "{solved} plans solved in {duration} s");
    assert_eq!(cs["plans_failed"], 0);
    assert!(cs["plan_solve_us_max"].as_f64().unwrap() > 0.0);
    let link = &rs["link"];
    assert_eq!(link["missed"], 0, "{link}");
    assert_eq!(link["safe_stop_commands"], 0, "{link}");
    assert!(link["lost_at"].is_null());
    let rms = rs["rms_position"].as_f64().unwrap();
    assert!(rms < 5e-3, "RMS {rms}");
    // In lockstep the plant waits for each command, but not for the plans: the solver's worker
    // thread shares the loaded machine, so a plan reaches the loop more ticks after its request
    // than in-process (1.2 s here idle; 3.7 s once with four busy loops beside the test).
    assert!(
        rs["converge_time"].as_f64().is_some_and(|t| t < 4.0),
        "converged within 4 s: {rs}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped configuration waits for an operator: the controller holds (Idle) until
/// `kvs-controller ctl engage`, then tracks; `ctl disengage` holds again; `ctl status` reads it.
#[test]
fn the_controller_waits_for_the_operator_to_engage() {
    let _one = serial();
    let prefix = format!("kvs/e2e-{}-op", std::process::id());
    let dir = tmp_dir("op");
    let (cfg_path, _) = config(&dir, &prefix);
    // As shipped: no auto-engage.
    let text = std::fs::read_to_string(&cfg_path)
        .unwrap()
        .replace("auto_engage = true", "auto_engage = false");
    std::fs::write(&cfg_path, text).unwrap();
    let summary = dir.join("robot.json");
    let mut ctl = controller(&cfg_path);
    let _rob = robot(&prefix, 30.0, &summary, 50, false); // killed when the test ends
    let ctl_cmd = |op: &str| ctl_cmd(&prefix, op);
    std::thread::sleep(Duration::from_millis(1500));
    let s = ctl_cmd("status");
    assert_eq!(s["mode"], "idle", "not engaged by itself: {s}");
    ctl_cmd("engage");
    let engages = 1 + wait_for_track(&prefix, "engaged and tracking");
    ctl_cmd("disengage");
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(ctl_cmd("status")["mode"], "idle");
    signal(&ctl, "-INT");
    assert!(wait(&mut ctl, Duration::from_secs(20)).success());
    let mut out = String::new();
    ctl.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    let cs: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    // The engage(s) and the disengage.
    assert_eq!(cs["operator_commands"][0], engages + 1, "{cs}");
}

/// Fault injection: the robot driver is stopped (SIGSTOP) for 300 ms, longer than the
/// controller rides stale data through. The controller's deadline guard sees the joint data go
/// stale and safe-stops, latched: when the driver resumes, the controller still holds until an
/// operator engages it, and then tracks again. Every command stays finite.
#[test]
fn a_stalled_robot_driver_safe_stops_the_controller_until_the_operator_engages() {
    let _one = serial();
    let prefix = format!("kvs/e2e-{}-stall", std::process::id());
    let dir = tmp_dir("stall");
    let (cfg_path, cfg) = config(&dir, &prefix);
    assert!(cfg.controller.modes.stale_tolerance < 0.3);
    let summary = dir.join("robot.json");
    let mut ctl = controller(&cfg_path);
    let rob = robot(&prefix, 30.0, &summary, 50, false); // killed when the test ends
    let status = |what: &str| ctl_cmd(&prefix, what);
    // Tracking first.
    wait_for_track(&prefix, "never tracked");
    signal(&rob, "-STOP");
    std::thread::sleep(Duration::from_millis(300));
    signal(&rob, "-CONT");
    std::thread::sleep(Duration::from_millis(300));
    let s = status("status");
    assert_eq!(s["mode"], "safe_stop", "latched after the stall: {s}");
    assert!(s["bad_joint_ticks"].as_u64().unwrap() > 0, "{s}");
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        status("status")["mode"],
        "safe_stop",
        "still latched without an operator"
    );
    status("engage");
    wait_for_track(&prefix, "tracking again after engage");
    signal(&ctl, "-INT");
    assert!(wait(&mut ctl, Duration::from_secs(20)).success());
}

/// Fault injection: the controller is stopped (SIGSTOP) for 300 ms. The robot side declares it
/// lost within its 5-tick limit and holds; when the controller resumes, its commands are taken
/// again. The controller itself either goes on (it was stopped while waiting, and its next joint
/// sample is fresh) or safe-stops (it was stopped holding a sample, which is 300 ms old when it
/// resumes: stale beyond the ride-through) — both are safe; after the latter only an engage
/// moves it, and then it tracks again.
#[test]
fn a_stalled_controller_is_detected_by_the_robot_which_holds_and_takes_it_back() {
    let _one = serial();
    let prefix = format!("kvs/e2e-{}-cstop", std::process::id());
    let dir = tmp_dir("cstop");
    let (cfg_path, _) = config(&dir, &prefix);
    let summary = dir.join("robot.json");
    let mut ctl = controller(&cfg_path);
    let mut rob = robot(&prefix, 14.0, &summary, 5, false);
    let status = |what: &str| ctl_cmd(&prefix, what);
    // Stopped a second after it tracks (not a fixed time after the spawn: see the crash test).
    wait_for_track(&prefix, "never tracked");
    std::thread::sleep(Duration::from_millis(1000));
    signal(&ctl, "-STOP");
    std::thread::sleep(Duration::from_millis(300));
    signal(&ctl, "-CONT");
    std::thread::sleep(Duration::from_millis(500));
    let s = status("status");
    if s["mode"] == "safe_stop" {
        status("engage");
    } else {
        assert!(s["mode"] == "track" || s["mode"] == "approach", "{s}");
    }
    wait_for_track(&prefix, "tracking again after the stall");
    assert!(wait(&mut rob, Duration::from_secs(60)).success());
    signal(&ctl, "-INT");
    assert!(wait(&mut ctl, Duration::from_secs(20)).success());
    let rs = json(&summary);
    let link = &rs["link"];
    let end = link["ticks"].as_f64().unwrap() * 1e-3;
    let losses = link["losses"].as_array().expect("the robot noticed");
    let stop = longest_loss(losses, end)
        .expect("at least one loss")
        .clone();
    let lost = stop["lost_at"].as_f64().unwrap();
    let back = stop["recovered_at"].as_f64().expect("commands came back");
    assert!(stop["detect_delay"].as_f64().unwrap() <= 0.0065, "{stop}");
    assert!(
        (0.2..=0.6).contains(&(back - lost)),
        "held for {} s: {stop}",
        back - lost
    );
    assert!(
        link["last_command_at"].as_f64().unwrap() > end - 0.1,
        "{link}"
    );
}

/// Fault injection: the robot driver is killed (SIGKILL). The controller safe-stops once the
/// joint data is older than its ride-through; a restarted driver reconnects (its numbering
/// from 1 is taken as a new stream), and the controller waits for the operator before it moves.
#[test]
fn a_killed_robot_driver_safe_stops_the_controller_and_a_restarted_one_waits_for_engage() {
    let _one = serial();
    let prefix = format!("kvs/e2e-{}-rkill", std::process::id());
    let dir = tmp_dir("rkill");
    let (cfg_path, _) = config(&dir, &prefix);
    let summary = dir.join("robot.json");
    let mut ctl = controller(&cfg_path);
    let mut rob = robot(&prefix, 30.0, &summary, 50, false);
    let status = |what: &str| ctl_cmd(&prefix, what);
    wait_for_track(&prefix, "never tracked");
    rob.kill().unwrap();
    let _ = rob.wait();
    std::thread::sleep(Duration::from_millis(300));
    let s = status("status");
    assert_eq!(s["mode"], "safe_stop", "{s}");
    // A new driver on the same services.
    let _rob2 = robot(&prefix, 30.0, &dir.join("robot2.json"), 50, false); // killed at the end
    std::thread::sleep(Duration::from_millis(1000));
    let s = status("status");
    assert_eq!(
        s["mode"], "safe_stop",
        "reconnected but still waiting for the operator: {s}"
    );
    status("engage");
    wait_for_track(&prefix, "tracking again after engage");
    signal(&ctl, "-INT");
    assert!(wait(&mut ctl, Duration::from_secs(20)).success());
}

/// Fault injection: a second controller started on a robot's prefix refuses to start (exit 1,
/// naming the running one), and the first drives on to the run's end.
#[test]
fn a_second_controller_on_the_prefix_refuses_to_start() {
    let _one = serial();
    let prefix = format!("kvs/e2e-{}-two", std::process::id());
    let dir = tmp_dir("two");
    let (cfg_path, _) = config(&dir, &prefix);
    let summary = dir.join("robot.json");
    let mut first = controller(&cfg_path);
    let mut rob = robot(&prefix, 3.0, &summary, 50, false);
    std::thread::sleep(Duration::from_millis(1000));
    let second = Command::new(env!("CARGO_BIN_EXE_kvs-controller"))
        .args(["--config", cfg_path.to_str().unwrap()])
        .output()
        .expect("start a second kvs-controller");
    assert_eq!(second.status.code(), Some(1), "the second one must not run");
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("busy") && err.contains("kvs-controller-"),
        "{err}"
    );
    assert!(wait(&mut rob, Duration::from_secs(60)).success());
    signal(&first, "-INT");
    assert!(wait(&mut first, Duration::from_secs(20)).success());
    let rs = json(&summary);
    // The second one shared the first one's CPU for a moment (the sample config pins both to
    // CPU 1, beside test.sh's busy loop there): some commands were late, and on a loaded machine
    // the robot's 50 ms watchdog may fire once and take the first one back at its next command.
    // What must hold: every loss recovered, none longer than a start-up's stall, and the first
    // one commanded to the run's end.
    let link = &rs["link"];
    let end = 3.0;
    let losses = link["losses"].as_array().cloned().unwrap_or_default();
    assert!(
        losses.iter().all(|e| e["recovered_at"].is_f64()),
        "the first one drove on: {link}"
    );
    if let Some(e) = longest_loss(&losses, end) {
        let len = e["recovered_at"].as_f64().unwrap() - e["lost_at"].as_f64().unwrap();
        eprintln!(
            "the robot lost the first controller for {len:.3} s while the second started: {link}"
        );
        assert!(len < 0.5, "the first one stalled: {link}");
    }
    assert!(
        link["last_command_at"].as_f64().unwrap() > end - 0.1,
        "the first one drove to the end: {link}"
    );
}

/// SIGTERM while tracking, in every wait mode (spin, the iceoryx2 event wait, hybrid): the
/// controller exits 0 with its summary, and its final safe-stop command reaches the robot,
/// which holds it (counted as an unsolicited safe stop: it answers no joint state).
#[test]
fn sigterm_in_every_wait_mode_exits_cleanly_with_a_final_safe_command() {
    let _one = serial();
    for wait_mode in [Wait::Spin, Wait::Event, Wait::Hybrid] {
        let tag = format!("term-{wait_mode:?}").to_lowercase();
        let prefix = format!("kvs/e2e-{}-{tag}", std::process::id());
        let dir = tmp_dir(&tag);
        let (cfg_path, mut cfg) = config(&dir, &prefix);
        cfg.ipc.wait = wait_mode;
        std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
        let summary = dir.join("robot.json");
        let mut ctl = controller(&cfg_path);
        let mut rob = robot(&prefix, 10.0, &summary, 50, false);
        wait_for_track(&prefix, "never tracked");
        std::thread::sleep(Duration::from_millis(300));
        signal(&ctl, "-TERM");
        assert!(
            wait(&mut ctl, Duration::from_secs(20)).success(),
            "{wait_mode:?}: exit 0 on SIGTERM"
        );
        let mut out = String::new();
        ctl.stdout.take().unwrap().read_to_string(&mut out).unwrap();
        let cs: serde_json::Value = serde_json::from_str(out.lines().last().unwrap_or(""))
            .unwrap_or_else(|e| panic!("{wait_mode:?}: summary on stdout ({e}): {out}"));
        assert_eq!(cs["final_mode"], "safe_stop", "{wait_mode:?}: {cs}");
        assert!(wait(&mut rob, Duration::from_secs(60)).success());
        let link = &json(&summary)["link"];
        assert!(
            link["unsolicited_safe_stops"].as_u64().unwrap() >= 1,
            "{wait_mode:?}: the final safe command reached the robot: {link}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
