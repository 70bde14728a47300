//! The M-16iB-like arm following a swinging workpiece by inverse kinematics: the kinematics and
//! dynamics demo that stands in for the simulator until `kvs-sim` lands.
//!
//! The tool tracks a point on a damped pendulum swinging in the y–z plane 1.1 m in front of the
//! robot, pointing forward. J1..J3 come from the closed-form wrist-point IK, J4..J6 from the
//! spherical-wrist solution; q̇, q̈ by central differences; torques by RNEA, reported motor side
//! against the paper's limits; the simplified J1..J3 model (wrist frozen once per 33 ms vision
//! period) is compared with the full one (the paper's Fig. 11).
//!
//! ```text
//! cargo run --release --example m16ib_demo            # writes out/m16ib_demo.csv
//! ```

use std::io::Write;

use kvs::core::dynamics::rnea;
use kvs::core::nalgebra::{SVector, Vector3};
use kvs::core::presets::m16ib;
use kvs::core::reduced::{compare_simplified, FreezePolicy};
use kvs::core::spatial::rpy_to_matrix;
use kvs::core::wrist::{ArmBranch, ArmWrist};
use kvs::core::Data;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = m16ib();
    let aw = ArmWrist::new(&model)?;
    let dt = 1e-3;
    let n = 6000;
    // Damped pendulum: pivot 1.1 m forward, 2.2 m up; length 1.0 m; 0.35 rad initial amplitude.
    let (pivot, len, theta0, zeta) = (Vector3::new(1.1, 0.0, 2.2), 1.0, 0.35, 0.02);
    let wn = (9.81f64 / len).sqrt();
    let target = |t: f64| {
        let th = theta0 * (-zeta * wn * t).exp() * (wn * t).cos();
        pivot + Vector3::new(0.0, len * th.sin(), -len * th.cos())
    };
    let tool_rot = rpy_to_matrix([0.0, std::f64::consts::FRAC_PI_2, 0.0]);
    let mut qs: Vec<SVector<f64, 6>> = Vec::with_capacity(n + 2);
    let mut cur = [0.0; 6];
    for k in 0..n + 2 {
        let p_tool = target(k as f64 * dt);
        let w = p_tool - tool_rot.column(2) * 0.100;
        let q3 = if k == 0 {
            aw.inverse_position(&model, &w, ArmBranch::FRONT_UP)?
        } else {
            aw.inverse_position_nearest(&model, &w, &[cur[0], cur[1], cur[2]])?
        };
        let s = aw.wrist_angles(
            &aw.arm_rotation(&model, &q3),
            &tool_rot,
            &[cur[3], cur[4], cur[5]],
        );
        cur = [q3[0], q3[1], q3[2], s.q[0], s.q[1], s.q[2]];
        qs.push(SVector::from_column_slice(&cur));
    }
    let mut traj = Vec::with_capacity(n);
    for k in 1..=n {
        let qd = (qs[k + 1] - qs[k - 1]) / (2.0 * dt);
        let qdd = (qs[k + 1] - qs[k] * 2.0 + qs[k - 1]) / (dt * dt);
        traj.push((qs[k], qd, qdd));
    }
    std::fs::create_dir_all("out")?;
    let mut csv = std::io::BufWriter::new(std::fs::File::create("out/m16ib_demo.csv")?);
    write!(csv, "t")?;
    for i in 1..=6 {
        write!(csv, ",q{i},qd{i},tau_motor{i}")?;
    }
    writeln!(csv)?;
    let mut d = Data::new(&model);
    let limits = model.motor_torque_limits();
    let mut peak = [0.0f64; 6];
    let t0 = std::time::Instant::now();
    for (k, (q, qd, qdd)) in traj.iter().enumerate() {
        let tau = rnea(&model, &mut d, q, qd, qdd);
        write!(csv, "{:.3}", (k + 1) as f64 * dt)?;
        for i in 0..6 {
            let tm = model.joint(i).drive.to_motor_torque(tau[i]);
            peak[i] = peak[i].max(tm.abs());
            write!(csv, ",{:.6},{:.6},{:.6}", q[i], qd[i], tm)?;
        }
        writeln!(csv)?;
    }
    let rnea_time = t0.elapsed();
    let stats = compare_simplified::<6, 3, _>(
        &model,
        traj.iter().map(|(a, b, c)| (a, b, c)),
        FreezePolicy::EveryK(33),
    )?;
    println!(
        "M-16iB-like arm following a swinging workpiece for {:.1} s at 1 kHz",
        n as f64 * dt
    );
    println!("joint   peak |tau_motor| (N m)   limit (N m)   share");
    for i in 0..6 {
        println!(
            "J{}      {:10.3}               {:5.1}       {:5.1} %",
            i + 1,
            peak[i],
            limits[i],
            100.0 * peak[i] / limits[i]
        );
    }
    let rel = stats.relative_rms();
    println!("simplified J1..J3 model (wrist frozen every 33 ms) vs full RNEA (Fig. 11):");
    for i in 0..3 {
        println!(
            "J{}      RMS error {:7.3} N m ({:4.2} % of RMS torque), max {:7.3} N m (joint side)",
            i + 1,
            stats.rms_error[i],
            100.0 * rel[i],
            stats.max_abs_error[i]
        );
    }
    println!(
        "{} RNEA calls + CSV rows in {:.1} ms; wrote out/m16ib_demo.csv",
        n,
        rnea_time.as_secs_f64() * 1e3
    );
    Ok(())
}
