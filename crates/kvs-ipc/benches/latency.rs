//! Round-trip latency over shared memory: joint state published by `kvs-robot-sim` → command
//! received from `kvs-controller` (the Fig. 6 scenario, both processes on this machine, 1 kHz).
//! Prints the median, p99 and worst latency, the ticks whose command did not arrive before the
//! next joint state was due (missed), and the commands that came after that (late).
//!
//!     cargo bench -p kvs-ipc --bench latency          # 60 s; KVS_LATENCY_SECONDS to change
//!
//! Targets: median <= 20 µs, p99 <= 100 µs, missed <= 0.1 %.

use std::path::Path;
use std::process::{Command, Stdio};

use kvs_ipc::process::{ProcessConfig, Wait};

fn main() {
    let seconds: f64 = std::env::var("KVS_LATENCY_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = std::env::temp_dir().join(format!("kvs-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for wait in [Wait::Spin, Wait::Event] {
        let mut cfg = ProcessConfig::load(&root.join("configs/kvs-controller.toml")).unwrap();
        cfg.controller.modes.auto_engage = true;
        let prefix = format!("kvs/latency-{}-{wait:?}", std::process::id());
        cfg.ipc.prefix = prefix.clone();
        cfg.ipc.wait = wait;
        cfg.ipc.cpu = Some(1); // the robot runs on CPU 0
                               // A safe stop latched by a stall of the shared machine would not change the latency.
        cfg.log = None;
        let cfg_path = dir.join("controller.toml");
        std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
        let summary = dir.join("robot.json");
        let mut ctl = Command::new(env!("CARGO_BIN_EXE_kvs-controller"))
            .args(["--config", cfg_path.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let status = Command::new(env!("CARGO_BIN_EXE_kvs-robot-sim"))
            .args([
                "--prefix",
                &prefix,
                "--duration",
                &seconds.to_string(),
                "--cpu",
                "0",
            ])
            .args(["--summary", summary.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .unwrap();
        let _ = Command::new("kill")
            .args(["-INT", &ctl.id().to_string()])
            .status();
        let _ = ctl.wait();
        assert!(status.success(), "kvs-robot-sim failed");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
        let l = &s["link"];
        let ticks = l["ticks"].as_f64().unwrap();
        let missed = l["missed"].as_f64().unwrap();
        println!(
            "controller wait {wait:?} ({seconds} s, {ticks} ticks): latency median {:.1} µs, p99 {:.1} µs, worst {:.0} µs; missed {missed} ({:.3} %), late {}",
            l["latency_us_median"].as_f64().unwrap(),
            l["latency_us_p99"].as_f64().unwrap(),
            l["latency_us_max"].as_f64().unwrap(),
            100.0 * missed / ticks,
            l["late"],
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
