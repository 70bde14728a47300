//! `kvs-vision --prefix kvs/m16ib`: the vision process between a camera and `kvs-controller`.
//! Reads 8-bit grey frames from `<prefix>/frames` (shared memory, zero copy), finds the
//! workpiece's AprilTag, publishes the grasp frame's pose in the camera frame with the frame's
//! capture time and the detection's variances on `<prefix>/vision`. SIGINT/SIGTERM stop it;
//! a JSON summary (frames, skipped, detected, detection time, capture-to-publish latency) is
//! printed on exit.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::Parser;
use kvs_core::Transform;
use kvs_ipc::vision::{run, VisionConfig};
use kvs_vision::{DetectorConfig, Family, Lens, Marker};

#[derive(Parser)]
#[command(
    name = "kvs-vision",
    version,
    about = "AprilTag detection between a camera's frames (<prefix>/frames) and kvs-controller (<prefix>/vision), over iceoryx2 shared memory."
)]
struct Cli {
    /// Service prefix (the robot's).
    #[arg(long, default_value = "kvs/m16ib")]
    prefix: String,
    /// Frame width and height (px).
    #[arg(long, num_args = 2, value_names = ["W", "H"], default_values_t = [640u32, 480])]
    size: Vec<u32>,
    /// Vertical field of view (deg), square pixels, centred principal point (ignored with --intrinsics).
    #[arg(long, default_value_t = 90.0)]
    vfov_deg: f64,
    /// Intrinsics fx fy cx cy (px), from a calibration.
    #[arg(long, num_args = 4, value_names = ["FX", "FY", "CX", "CY"])]
    intrinsics: Option<Vec<f64>>,
    /// Distortion k1 k2 p1 p2 k3 (OpenCV's order).
    #[arg(long, num_args = 5, allow_negative_numbers = true)]
    distortion: Option<Vec<f64>>,
    /// Tag family: tag36h11, tag25h9, tag16h5.
    #[arg(long, default_value = "tag36h11")]
    family: String,
    /// Tag id.
    #[arg(long, default_value_t = 0)]
    id: u32,
    /// Edge of the tag's black square (m).
    #[arg(long, default_value_t = 0.08)]
    size_m: f64,
    /// The marker in the target's grasp frame: x y z (m) roll pitch yaw (rad). Default: at the
    /// origin, facing the grasp frame's −z (a half turn about x), as kvs-robot-sim places it.
    #[arg(long, num_args = 6, allow_negative_numbers = true)]
    marker_in_target: Option<Vec<f64>>,
    /// The corners' noise (px) where the frame cannot say (see kvs_vision::DetectorConfig).
    #[arg(long, default_value_t = 0.3)]
    pixel_std: f64,
    /// Source id of the published measurements.
    #[arg(long, default_value_t = 3)]
    source: u32,
    /// Also write the summary to this file.
    #[arg(long)]
    summary: Option<PathBuf>,
}

fn config(cli: &Cli) -> Result<VisionConfig, String> {
    let (w, h) = (cli.size[0], cli.size[1]);
    let mut lens = match &cli.intrinsics {
        Some(k) => {
            let p = kvs_core::camera::Pinhole::new(k[0], k[1], k[2], k[3], w, h)
                .map_err(|e| format!("--intrinsics: {e}"))?;
            Lens::new(p, [0.0; 5]).map_err(|e| e.to_string())?
        }
        None => Lens::from_vertical_fov(w, h, cli.vfov_deg.to_radians())
            .map_err(|e| format!("--vfov-deg: {e}"))?,
    };
    if let Some(d) = &cli.distortion {
        lens = Lens::new(lens.pinhole, [d[0], d[1], d[2], d[3], d[4]])
            .map_err(|e| format!("--distortion: {e}"))?;
    }
    let marker = Marker {
        family: Family::from_name(&cli.family).map_err(|e| format!("--family: {e}"))?,
        id: cli.id,
        size: cli.size_m,
    };
    marker
        .texture()
        .map_err(|e| format!("--id/--size-m: {e}"))?;
    let marker_in_target = match &cli.marker_in_target {
        Some(v) => Transform::from_xyz_rpy([v[0], v[1], v[2]], [v[3], v[4], v[5]]),
        None => Transform::from_xyz_rpy([0.0; 3], [core::f64::consts::PI, 0.0, 0.0]),
    };
    if !marker_in_target.is_finite() {
        return Err("--marker-in-target: must be finite".into());
    }
    Ok(VisionConfig {
        prefix: cli.prefix.clone(),
        lens,
        marker,
        marker_in_target,
        detector: DetectorConfig {
            pixel_std: cli.pixel_std,
            ..DetectorConfig::default()
        },
        source: cli.source,
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let cfg = match config(&cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("kvs-vision: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, stop.clone()) {
            eprintln!("kvs-vision: cannot install the signal handler: {e}");
            return ExitCode::from(1);
        }
    }
    eprintln!("kvs-vision: reading {}/frames", cfg.prefix);
    match run(&cfg, &stop) {
        Ok(sum) => {
            let text = serde_json::to_string_pretty(&sum).unwrap_or_default();
            println!("{text}");
            if let Some(p) = &cli.summary {
                if let Err(e) = std::fs::write(p, &text) {
                    eprintln!("kvs-vision: cannot write {}: {e}", p.display());
                    return ExitCode::from(1);
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("kvs-vision: {e}");
            ExitCode::from(1)
        }
    }
}
