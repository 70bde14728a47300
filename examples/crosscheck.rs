//! Machine-readable dump of kvs-core results for cross-checking against another library
//! (used by `tests/python/test_pinocchio.py`).
//!
//! ```text
//! cargo run --example crosscheck -- <model.urdf> <dof> [--tool LINK] [--lock JOINT=VALUE]...
//! ```
//!
//! Reads lines of `3·dof` numbers (q, q̇, q̈) from stdin; for each prints one JSON object with
//! the joint names, gravity, RNEA (rigid, no friction), G, C q̇ + G, M, C, ABA of the RNEA torque,
//! the tool pose, its Jacobian and J̇q̇, and the pose of every named frame.

use std::io::{BufRead, Write};

use kvs::core::dynamics::{aba, coriolis_matrix, crba, gravity, nonlinear_effects, rnea_rigid};
use kvs::core::kinematics::{forward_kinematics, frame_pose, jacobian, jacobian_dot_times_qdot};
use kvs::core::nalgebra::SVector;
use kvs::core::urdf::{model_from_urdf_file, UrdfOptions};
use kvs::core::{Data, FrameId, Model, Transform};

fn list(v: impl IntoIterator<Item = f64>) -> String {
    let items: Vec<String> = v.into_iter().map(|x| format!("{x:e}")).collect();
    format!("[{}]", items.join(","))
}

fn pose(t: &Transform) -> String {
    // Row-major 3x4 [R | p].
    let mut v = Vec::new();
    for r in 0..3 {
        for c in 0..3 {
            v.push(t.rot[(r, c)]);
        }
        v.push(t.trans[r]);
    }
    list(v)
}

fn run<const N: usize>(
    path: &str,
    tool: Option<&str>,
    locks: &[(&str, f64)],
) -> Result<(), String> {
    let opts = UrdfOptions {
        tool_frame: tool,
        locked_joints: locks,
        ..Default::default()
    };
    let (model, _report): (Model<N>, _) =
        model_from_urdf_file(path, &opts).map_err(|e| e.to_string())?;
    let mut d = Data::new(&model);
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let line = line.map_err(|e| e.to_string())?;
        let nums: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse::<f64>().map_err(|e| e.to_string()))
            .collect::<Result<_, _>>()?;
        if nums.len() != 3 * N {
            return Err(format!(
                "expected {} numbers per line, got {}",
                3 * N,
                nums.len()
            ));
        }
        let q = SVector::<f64, N>::from_column_slice(&nums[..N]);
        let qd = SVector::<f64, N>::from_column_slice(&nums[N..2 * N]);
        let qdd = SVector::<f64, N>::from_column_slice(&nums[2 * N..]);
        let tau = *rnea_rigid(&model, &mut d, &q, &qd, &qdd);
        let g = *gravity(&model, &mut d, &q);
        let nle = *nonlinear_effects(&model, &mut d, &q, &qd);
        let m = *crba(&model, &mut d, &q);
        let c = *coriolis_matrix(&model, &mut d, &q, &qd);
        // ABA with friction removed from the torque so it inverts the rigid RNEA.
        let tau_f = tau + kvs::core::dynamics::friction(&model, &qd);
        let acc = *aba(&model, &mut d, &q, &qd, &tau_f);
        forward_kinematics(&model, &mut d, &q);
        let tool_pose = frame_pose(&model, &d, FrameId::Tool);
        let jac = jacobian(&model, &d, FrameId::Tool);
        let mut frames = Vec::new();
        for (i, l) in model.links().iter().enumerate() {
            frames.push(format!(
                "\"{}\":{}",
                l.name,
                pose(&frame_pose(&model, &d, FrameId::Link(i)))
            ));
        }
        for (k, f) in model.frames().iter().enumerate() {
            frames.push(format!(
                "\"{}\":{}",
                f.name,
                pose(&frame_pose(&model, &d, FrameId::Extra(k)))
            ));
        }
        let jdqd = jacobian_dot_times_qdot(&model, &mut d, &q, &qd, FrameId::Tool);
        let names: Vec<String> = model
            .links()
            .iter()
            .map(|l| format!("\"{}\"", l.joint.name))
            .collect();
        let armature = list(model.armature().iter().copied());
        writeln!(
            out,
            "{{\"joints\":[{}],\"armature\":{},\"gravity_vector\":{},\"rnea\":{},\"gravity\":{},\"nle\":{},\"crba\":{},\"coriolis\":{},\"aba\":{},\"tool\":{},\"jacobian\":{},\"jdot_qdot\":{},\"frames\":{{{}}}}}",
            names.join(","),
            armature,
            list(model.gravity().iter().copied()),
            list(tau.iter().copied()),
            list(g.iter().copied()),
            list(nle.iter().copied()),
            list(m.transpose().iter().copied()),
            list(c.transpose().iter().copied()),
            list(acc.iter().copied()),
            pose(&tool_pose),
            list(jac.transpose().iter().copied()),
            list(jdqd.iter().copied()),
            frames.join(",")
        )
        .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: crosscheck <model.urdf> <dof> [--tool LINK] [--lock JOINT=VALUE]...");
        std::process::exit(2);
    }
    let mut tool = None;
    let mut locks_owned: Vec<(String, f64)> = Vec::new();
    let mut i = 2;
    while i < args.len() {
        match args[i].as_str() {
            "--tool" if i + 1 < args.len() => {
                tool = Some(args[i + 1].clone());
                i += 2;
            }
            "--lock" if i + 1 < args.len() => {
                let (n, v) = args[i + 1].split_once('=').unwrap_or((&args[i + 1], "0"));
                locks_owned.push((n.to_owned(), v.parse().unwrap_or(0.0)));
                i += 2;
            }
            other => {
                eprintln!("unknown argument {other}");
                std::process::exit(2);
            }
        }
    }
    let locks: Vec<(&str, f64)> = locks_owned.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    let tool = tool.as_deref();
    let r = match args[1].as_str() {
        "2" => run::<2>(&args[0], tool, &locks),
        "3" => run::<3>(&args[0], tool, &locks),
        "4" => run::<4>(&args[0], tool, &locks),
        "5" => run::<5>(&args[0], tool, &locks),
        "6" => run::<6>(&args[0], tool, &locks),
        "7" => run::<7>(&args[0], tool, &locks),
        d => Err(format!("unsupported dof {d} (2..=7)")),
    };
    if let Err(e) = r {
        eprintln!("crosscheck: {e}");
        std::process::exit(1);
    }
}
