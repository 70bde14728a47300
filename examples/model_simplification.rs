//! The paper's Fig. 11: the J1..J3 torques of the full model against those of the simplified
//! model the constrained-optimal law plans with (J4..J6 frozen at the angles of each vision
//! period's start), along the reference trajectory the tailored Jacobian law generates in the
//! Fig. 6 run. Prints the error statistics and plots both torques per joint.
//!
//! ```text
//! cargo run --release --example model_simplification [-- --out out]
//! ```

use std::path::Path;

use kvs::core::dynamics::rnea;
use kvs::core::reduced::{compare_simplified, freeze_tail, FreezePolicy};
use kvs::core::{Data, Model};
use kvs::sim::paper::{fig6_config, run_cascade};
use kvs::sim::plot::{draw_panels, Panel, RGBColor, Series};
use kvs::sim::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = kvs::cli::Example::new(
        "model_simplification",
        "The paper's Fig. 11: full against simplified-model torques",
    )
    .parse()
    .out;
    let sc = Scenario::m16ib_swinging()?;
    let (log, _) = run_cascade(&sc, &fig6_config(), "tailored KVS (9)")?;
    let traj: Vec<_> = log
        .records
        .iter()
        .map(|r| (r.q_ref, r.qd_ref, r.qdd_ref))
        .collect();
    let period = 33;
    let stats = compare_simplified::<6, 3, _>(
        &sc.model,
        traj.iter().map(|(q, qd, qdd)| (q, qd, qdd)),
        FreezePolicy::EveryK(period),
    )?;
    println!(
        "J1..J3 torque, simplified − full model along the Fig. 6 reference ({} samples, wrist \
         frozen every {period} ticks):",
        stats.samples
    );
    for j in 0..3 {
        println!(
            "  J{}: RMS error {:6.2} N·m ({:4.1} % of the RMS torque {:6.1} N·m), max {:6.2} N·m",
            j + 1,
            stats.rms_error[j],
            stats.relative_rms()[j] * 100.0,
            stats.rms_torque[j],
            stats.max_abs_error[j]
        );
    }
    // The torques themselves, for the plot.
    let mut df = Data::new(&sc.model);
    let mut dr = Data::<3>::new_empty();
    let mut reduced: Option<Model<3>> = None;
    let mut full = vec![Vec::new(); 3];
    let mut simp = vec![Vec::new(); 3];
    for (k, (r, (q, qd, qdd))) in log.records.iter().zip(&traj).enumerate() {
        if k % period == 0 {
            reduced = Some(freeze_tail::<6, 3>(&sc.model, &[q[3], q[4], q[5]])?);
        }
        let Some(red) = reduced.as_ref() else {
            continue;
        };
        let tf = *rnea(&sc.model, &mut df, q, qd, qdd);
        let ts = *rnea(
            red,
            &mut dr,
            &q.fixed_rows::<3>(0).into_owned(),
            &qd.fixed_rows::<3>(0).into_owned(),
            &qdd.fixed_rows::<3>(0).into_owned(),
        );
        if k % 5 == 0 {
            for j in 0..3 {
                full[j].push((r.t, tf[j]));
                simp[j].push((r.t, ts[j]));
            }
        }
    }
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    let panels: Vec<Panel> = (0..3)
        .map(|j| Panel {
            title: format!("J{} torque, link side", j + 1),
            x_label: "t (s)".into(),
            y_label: "N·m".into(),
            series: vec![
                Series {
                    label: "full model".into(),
                    color: blue,
                    points: full[j].clone(),
                    dashed: false,
                },
                Series {
                    label: "simplified (wrist frozen)".into(),
                    color: red,
                    points: simp[j].clone(),
                    dashed: true,
                },
            ],
        })
        .collect();
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir)?;
    let p = dir.join("fig11_model_simplification.png");
    draw_panels(&p, "Full vs simplified model (Fig. 11)", &panels, 1)?;
    println!("wrote {}", p.display());
    Ok(())
}
