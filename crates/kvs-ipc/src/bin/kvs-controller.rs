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

use clap::{Parser, Subcommand, ValueEnum};

use kvs_ipc::msg::{mode_from_code, Operation};
use kvs_ipc::operator::Operator;
use kvs_ipc::process::{run, ProcessConfig};

const SECTIONS: &str = "\
CONFIGURATION (--config, TOML):
    [robot]      preset = \"m16ib\" | \"planar2\", or urdf = \"path\" (+ tool),
                 tool_offset = { xyz = [..], rpy = [..] }
    [camera]     frame = \"tool\" (or a link, or \"base\" for a fixed camera),
                 mount = { xyz = [..] (m), rpy = [..] (rad) }
    [ipc]        prefix = \"kvs/<robot>\", wait = \"hybrid\" | \"event\" | \"spin\",
                 deadline (s, guard tick without a joint state), period (s, expected
                 joint-state period), source (id), cpu, clock = \"wall\" | \"joint_stamp\"
    [log]        mcap = \"file.mcap\", queue = records (optional)
    [controller] kvs_core::ControllerConfig: law, gains, dsc, rdc, limits, modes, vsdc
                 (see configs/m16ib_fig6.toml)
A started controller waits for `ctl engage` unless its config sets
[controller.modes] auto_engage = true.

SERVICES (under the prefix):
    joint_state  in   kvs::JointState, one per control period (the clock)
    vision       in   kvs::VisionMeasurement (target pose in the camera frame, capture time)
    command      out  kvs::ControlCommand, one per joint state (one publisher only)
    status       out  kvs::ControllerStatus (telemetry, counters)
    operator     in   kvs::OperatorCommand (engage, disengage, reset)

EXIT: 0 after a clean stop (SIGINT/SIGTERM: a final safe command, the summary as JSON on
stdout), 1 for a transport error, 2 for bad arguments or a bad configuration.";

/// The kvs cascade (VSDC -> KVS -> DSC -> RDC) as a standalone process on iceoryx2 shared
/// memory, driven by the robot driver's joint states.
#[derive(Parser)]
#[command(name = "kvs-controller", version, after_long_help = SECTIONS, args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct Cli {
    /// The controller configuration (TOML; sections in --help).
    #[arg(long, value_name = "FILE", required = true)]
    config: Option<PathBuf>,
    /// Override [ipc].prefix.
    #[arg(long)]
    prefix: Option<String>,
    /// Check the configuration as a start would (model, controller, log path), print it as
    /// TOML and exit.
    #[arg(long)]
    check: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The operator: engage, disengage, reset a running controller, or read its status.
    Ctl {
        /// What to do.
        #[arg(value_enum)]
        operation: Op,
        /// The controller's prefix.
        #[arg(long)]
        prefix: String,
        /// Seconds to wait for the controller's status, in (0, 60].
        #[arg(long, default_value_t = 1.0, value_parser = timeout)]
        timeout: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Op {
    /// Start pursuing the target; clears a latched safe stop.
    Engage,
    /// Stop pursuing and hold (always honoured).
    Disengage,
    /// Forget estimate, references and mode (disengaged afterwards).
    Reset,
    /// Print the controller's newest status as JSON (exit 1 if none within --timeout).
    Status,
}

fn timeout(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 && t <= 60.0 => Ok(t),
        _ => Err("seconds in (0, 60]".into()),
    }
}

/// `kvs-controller ctl <op> --prefix P [--timeout S]`.
fn ctl(op: Op, prefix: &str, timeout: f64) -> ExitCode {
    let operation = match op {
        Op::Engage => Some(Operation::Engage),
        Op::Disengage => Some(Operation::Disengage),
        Op::Reset => Some(Operation::Reset),
        Op::Status => None,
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
            let v = serde_json::json!({
                "mode": mode_from_code(s.mode).name(),
                "ticks": s.ticks,
                "position_error": s.position_error,
                "fault": s.fault,
                "bad_joint_ticks": s.bad_joint_ticks,
                "vision_fused": s.vision_fused,
            });
            println!("{v}");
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
    let cli = Cli::parse();
    if let Some(Command::Ctl {
        operation,
        prefix,
        timeout,
    }) = cli.command
    {
        return ctl(operation, &prefix, timeout);
    }
    let Some(path) = cli.config else {
        eprintln!("kvs-controller: --config <FILE> is required (see --help)");
        return ExitCode::from(2);
    };
    let (prefix, check) = (cli.prefix, cli.check);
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
