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

use kvs_ipc::msg::{mode_from_code, Operation};
use kvs_ipc::operator::Operator;
use kvs_ipc::process::{run, ProcessConfig};

const HELP: &str = "\
kvs-controller — the kvs cascade (VSDC -> KVS -> DSC -> RDC) as a standalone process on iceoryx2

USAGE:
    kvs-controller --config <FILE> [--prefix <PREFIX>] [--check]
    kvs-controller ctl <engage|disengage|reset|status> --prefix <PREFIX> [--timeout <S>]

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
    --check             check the configuration as a start would (model, controller, log path),
                        print it as TOML and exit
    -h, --help          this text

OPERATOR (ctl):
    engage              start pursuing the target; clears a latched safe stop
    disengage           stop pursuing and hold
    reset               forget estimate, references and mode (disengaged afterwards)
    status              print the controller's newest status as JSON (exit 1 if none within
                        --timeout, default 1 s)
    A started controller waits for `ctl engage` unless its config sets
    [controller.modes] auto_engage = true.

SERVICES (under the prefix):
    joint_state  in   kvs::JointState, one per control period (the clock)
    vision       in   kvs::VisionMeasurement (target pose in the camera frame, capture time)
    command      out  kvs::ControlCommand, one per joint state (answers its sequence number)
    status       out  kvs::ControllerStatus (telemetry, counters)
    operator     in   kvs::OperatorCommand (engage, disengage, reset)

EXIT: 0 after a clean stop, 2 for a bad configuration, 1 for a transport error.";

/// `kvs-controller ctl <op> --prefix P [--timeout S]`.
fn ctl(args: &[String]) -> ExitCode {
    let mut op: Option<&str> = None;
    let mut prefix: Option<&str> = None;
    let mut timeout = 1.0f64;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--prefix" => prefix = it.next().map(String::as_str),
            "--timeout" => match it.next().and_then(|t| t.parse::<f64>().ok()) {
                Some(t) if t.is_finite() && t > 0.0 && t <= 60.0 => timeout = t,
                _ => {
                    eprintln!("kvs-controller ctl: --timeout takes seconds in (0, 60]");
                    return ExitCode::from(2);
                }
            },
            other if op.is_none() && !other.starts_with('-') => op = Some(other),
            other => {
                eprintln!("kvs-controller ctl: unknown argument {other:?} (see --help)");
                return ExitCode::from(2);
            }
        }
    }
    let (Some(op), Some(prefix)) = (op, prefix) else {
        eprintln!(
            "kvs-controller ctl: usage: ctl <engage|disengage|reset|status> --prefix <PREFIX>"
        );
        return ExitCode::from(2);
    };
    let operation = match op {
        "status" => None,
        name => match Operation::from_name(name) {
            Some(o) => Some(o),
            None => {
                eprintln!("kvs-controller ctl: unknown operation {name:?} (engage, disengage, reset, status)");
                return ExitCode::from(2);
            }
        },
    };
    let mut operator = match Operator::connect(prefix) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("kvs-controller ctl: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(o) = operation {
        if let Err(e) = operator.send(o) {
            eprintln!("kvs-controller ctl: {e}");
            return ExitCode::from(1);
        }
        // Let the controller see it before the status is read back.
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    match operator.status(std::time::Duration::from_secs_f64(timeout)) {
        Ok(Some(s)) => {
            println!(
                "{{\"mode\":\"{}\",\"ticks\":{},\"position_error\":{:?},\"fault\":{},\"bad_joint_ticks\":{},\"vision_fused\":{}}}",
                mode_from_code(s.mode).name(),
                s.ticks,
                s.position_error,
                s.fault,
                s.bad_joint_ticks,
                s.vision_fused
            );
            ExitCode::SUCCESS
        }
        Ok(None) => {
            eprintln!("kvs-controller ctl: no status from {prefix:?} within {timeout} s (is a controller running?)");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("kvs-controller ctl: {e}");
            ExitCode::from(1)
        }
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "ctl") {
        return ctl(&args[1..]);
    }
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
        if let Err(e) = kvs_ipc::process::check(&cfg) {
            eprintln!("kvs-controller: {}: {e}", path.display());
            return ExitCode::from(2);
        }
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
