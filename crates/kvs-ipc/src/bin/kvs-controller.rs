//! `kvs-controller --config controller.toml`: the standalone kvs controller process.
//!
//! Loads the robot (preset or URDF), the laws, gains, limits and the IPC prefix from a TOML
//! file (see `configs/kvs-controller.toml`), then runs the 1 kHz loop driven by the robot
//! driver's joint states on `<prefix>/joint_state`, reading `<prefix>/vision` and publishing
//! `<prefix>/command` and `<prefix>/status` over iceoryx2 shared memory. SIGINT/SIGTERM stop it
//! after a final safe-stop command; a summary is printed as JSON on exit.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use kvs_ipc::process::{run, ProcessConfig};

const HELP: &str = "\
kvs-controller — the kvs cascade (VSDC -> KVS -> DSC -> RDC) as a standalone process on iceoryx2

USAGE:
    kvs-controller --config <FILE> [--prefix <PREFIX>] [--check]

OPTIONS:
    --config <FILE>     controller configuration (TOML). Sections:
                          [robot]      preset = \"m16ib\" | \"planar2\", or urdf = \"path\" (+ tool),
                                       tool_offset = { xyz = [..], rpy = [..] }
                          [camera]     frame = \"tool\" (or a link, or \"base\" for a fixed camera),
                                       mount = { xyz = [..] (m), rpy = [..] (rad) }
                          [ipc]        prefix = \"kvs/<robot>\", wait = \"hybrid\" | \"event\" | \"spin\",
                                       deadline (s, guard tick without a joint state),
                                       period (s, expected joint-state period), source (id)
                          [log]        mcap = \"file.mcap\", queue = records (optional)
                          [controller] kvs_core::ControllerConfig: law, gains, dsc, rdc, limits,
                                       modes, vsdc (see configs/m16ib_fig6.toml)
    --prefix <PREFIX>   override [ipc].prefix
    --check             validate the configuration, print it as TOML and exit
    -h, --help          this text

SERVICES (under the prefix):
    joint_state  in   kvs::JointState, one per control period (the clock)
    vision       in   kvs::VisionMeasurement (target pose in the camera frame, capture time)
    command      out  kvs::ControlCommand, one per joint state (answers its sequence number)
    status       out  kvs::ControllerStatus (telemetry, counters)

EXIT: 0 after a clean stop, 2 for a bad configuration, 1 for a transport error.";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "-h" || a == "--help") || args.is_empty() {
        println!("{HELP}");
        return if args.is_empty() {
            ExitCode::from(2)
        } else {
            ExitCode::SUCCESS
        };
    }
    let mut config: Option<PathBuf> = None;
    let mut prefix: Option<String> = None;
    let mut check = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--config" => config = it.next().map(PathBuf::from),
            "--prefix" => prefix = it.next().cloned(),
            "--check" => check = true,
            other => {
                eprintln!("kvs-controller: unknown argument {other:?} (see --help)");
                return ExitCode::from(2);
            }
        }
    }
    let Some(path) = config else {
        eprintln!("kvs-controller: --config <FILE> is required (see --help)");
        return ExitCode::from(2);
    };
    let mut cfg = match ProcessConfig::load(&path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("kvs-controller: {}: {e}", path.display());
            return ExitCode::from(2);
        }
    };
    if let Some(p) = prefix {
        cfg.ipc.prefix = p;
        if let Err(e) = cfg.validate() {
            eprintln!("kvs-controller: {e}");
            return ExitCode::from(2);
        }
    }
    if check {
        match toml::to_string(&cfg) {
            Ok(t) => println!("{t}"),
            Err(e) => {
                eprintln!("kvs-controller: {e}");
                return ExitCode::from(2);
            }
        }
        return ExitCode::SUCCESS;
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, stop.clone()) {
            eprintln!("kvs-controller: cannot install the signal handler: {e}");
            return ExitCode::from(1);
        }
    }
    eprintln!(
        "kvs-controller: prefix {:?}, waiting for joint states",
        cfg.ipc.prefix
    );
    match run(&cfg, stop) {
        Ok(s) => {
            println!("{}", serde_json::to_string(&s).unwrap_or_default());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("kvs-controller: {e}");
            ExitCode::from(1)
        }
    }
}
