//! PNG plots of a run in the style of the paper's figures: tracking error (Fig. 6), motor torques
//! against their limits (Figs. 8, 12), joint velocities against their limits, and the target and
//! tool paths. Drawn with plotters and an embedded font, so no system fonts are needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;

/// The colour type of [`Series`] (re-exported so callers need not depend on plotters).
pub use plotters::style::RGBColor;

use crate::scenario::RunLog;
use crate::SimError;

pub(crate) const FONT: &str = "kvs-sans";

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TTF; if registration failed, text would be missing but
        // the plot would still be drawn.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// One line of a panel.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Line colour.
    pub color: RGBColor,
    /// Points `(t, y)`.
    pub points: Vec<(f64, f64)>,
    /// Dashed (limits).
    pub dashed: bool,
}

/// One subplot.
pub struct Panel {
    /// Title.
    pub title: String,
    /// X-axis label (`"t (s)"` for time series).
    pub x_label: String,
    /// Y-axis label.
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
}

pub(crate) const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Draws `panels` stacked in a grid of `cols` columns into a PNG at `path`.
pub fn draw_panels(
    path: &Path,
    title: &str,
    panels: &[Panel],
    cols: usize,
) -> Result<(), SimError> {
    register_font();
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let (w, h) = (560 * cols as u32, 300 * rows as u32 + 40);
    let err = |e: &dyn std::fmt::Display| SimError::Io(format!("plot {}: {e}", path.display()));
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, (FONT, 24).into_font())
        .map_err(|e| err(&e))?;
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for s in &panel.series {
            for &(x, y) in &s.points {
                if x.is_finite() && y.is_finite() {
                    x0 = x0.min(x);
                    x1 = x1.max(x);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
        }
        if !(x0.is_finite() && y0.is_finite()) {
            (x0, x1, y0, y1) = (0.0, 1.0, -1.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        let pad = ((y1 - y0) * 0.08).max(1e-9);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT, 16).into_font())
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .label_style((FONT, 12).into_font())
            .axis_desc_style((FONT, 13).into_font())
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(&e))?;
        for s in &panel.series {
            let style = ShapeStyle::from(&s.color).stroke_width(if s.dashed { 1 } else { 2 });
            let pts = s.points.iter().copied().filter(|p| p.1.is_finite());
            let drawn = if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                    .map_err(|e| err(&e))?
            } else {
                chart
                    .draw_series(LineSeries::new(pts, style))
                    .map_err(|e| err(&e))?
            };
            // An unlabelled series (the lower limit line) has no legend entry.
            if !s.label.is_empty() {
                drawn
                    .label(s.label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
            }
        }
        draw_legend(&mut chart).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// The plots' legend: upper right, framed, on a translucent white box.
pub(crate) fn draw_legend<'a, 'b: 'a>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .label_font((FONT, 12).into_font())
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| e.to_string())
}

fn series(
    label: impl Into<String>,
    color: RGBColor,
    points: Vec<(f64, f64)>,
    dashed: bool,
) -> Series {
    Series {
        label: label.into(),
        color,
        points,
        dashed,
    }
}

/// Writes the standard plots of `log` into `dir` as `<prefix>_tracking.png`, `_torques.png`,
/// `_velocities.png` and `_path.png`; returns the paths.
pub fn plot_run<const N: usize>(
    log: &RunLog<N>,
    dir: &Path,
    prefix: &str,
) -> Result<Vec<PathBuf>, SimError> {
    std::fs::create_dir_all(dir)?;
    let r = &log.records;
    // Decimate to ≤ 4000 points per line.
    let step = (r.len() / 4000).max(1);
    let pts = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        (0..r.len()).step_by(step).map(|k| (r[k].t, f(k))).collect()
    };
    let t_end = r.last().map_or(0.0, |x| x.t);
    let flat = |v: f64| vec![(0.0, v), (t_end, v)];
    let mut out = Vec::new();
    let title = format!("{} — {}", log.scenario, log.controller);

    let p = dir.join(format!("{prefix}_tracking.png"));
    let est_err: Vec<(f64, f64)> = pts(&|k| {
        r[k].estimate.map_or(f64::NAN, |e| {
            (e.pose.trans - r[k].target.pose.trans).norm() * 1e3
        })
    });
    let mut pos = vec![
        series(
            "|e| (mm)",
            COLORS[0],
            pts(&|k| r[k].pos_error.norm() * 1e3),
            false,
        ),
        series("e_x", COLORS[1], pts(&|k| r[k].pos_error.x * 1e3), false),
        series("e_y", COLORS[2], pts(&|k| r[k].pos_error.y * 1e3), false),
        series("e_z", COLORS[3], pts(&|k| r[k].pos_error.z * 1e3), false),
    ];
    if est_err.iter().any(|p| p.1.is_finite()) {
        pos.push(series("estimate error (mm)", COLORS[4], est_err, false));
    }
    // The millimetre steady state, which the approach's scale hides: |e| from the first time
    // it falls below 5 mm, on its own axis.
    let near = r.iter().position(|x| x.pos_error.norm() < 5e-3);
    let zoom: Vec<(f64, f64)> = match near {
        Some(k0) => pts(&|k| {
            if k >= k0 {
                r[k].pos_error.norm() * 1e3
            } else {
                f64::NAN
            }
        }),
        None => Vec::new(),
    };
    draw_panels(
        &p,
        &title,
        &[
            Panel {
                title: "Position error, target − tool".into(),
                x_label: "t (s)".into(),
                y_label: "mm".into(),
                series: pos,
            },
            Panel {
                title: "|e| from the first time below 5 mm (zoom)".into(),
                x_label: "t (s)".into(),
                y_label: "mm".into(),
                series: vec![series("|e| (mm)", COLORS[0], zoom, false)],
            },
            Panel {
                title: "Orientation error".into(),
                x_label: "t (s)".into(),
                y_label: "deg".into(),
                series: vec![series(
                    "angle",
                    COLORS[0],
                    pts(&|k| r[k].rot_error.to_degrees()),
                    false,
                )],
            },
        ],
        1,
    )?;
    out.push(p);

    let p = dir.join(format!("{prefix}_torques.png"));
    let panels: Vec<Panel> = (0..N)
        .map(|i| {
            let gear = log.model.joint(i).drive.gear_ratio;
            let lim = log.torque_limits[i] / gear;
            Panel {
                title: format!("J{} motor torque: requested and applied", i + 1),
                x_label: "t (s)".into(),
                y_label: "N·m (motor)".into(),
                series: vec![
                    series(
                        "requested (command)",
                        COLORS[0],
                        pts(&|k| r[k].tau_cmd[i] / gear),
                        false,
                    ),
                    series(
                        "applied (saturated, delayed)",
                        COLORS[1],
                        pts(&|k| r[k].tau_applied[i] / gear),
                        false,
                    ),
                    series("limit", COLORS[3], flat(lim), true),
                    series("", COLORS[3], flat(-lim), true),
                ],
            }
        })
        .collect();
    draw_panels(&p, &title, &panels, 2)?;
    out.push(p);

    let p = dir.join(format!("{prefix}_velocities.png"));
    let panels: Vec<Panel> = (0..N)
        .map(|i| {
            let lim = log.velocity_limits[i];
            let mut s = vec![
                // ASCII names: the plot font has no combining dot for q̇.
                series("dq/dt", COLORS[0], pts(&|k| r[k].qd[i]), false),
                series(
                    "dq/dt reference",
                    COLORS[2],
                    pts(&|k| r[k].qd_ref[i]),
                    false,
                ),
            ];
            if lim.is_finite() {
                s.push(series("limit", COLORS[3], flat(lim), true));
                s.push(series("", COLORS[3], flat(-lim), true));
            }
            Panel {
                title: format!("J{} velocity", i + 1),
                x_label: "t (s)".into(),
                y_label: "rad/s".into(),
                series: s,
            }
        })
        .collect();
    draw_panels(&p, &title, &panels, 2)?;
    out.push(p);

    let p = dir.join(format!("{prefix}_path.png"));
    let axes = ["x", "y", "z"];
    let panels: Vec<Panel> = (0..3)
        .map(|a| Panel {
            title: format!("{} of target and tool", axes[a]),
            x_label: "t (s)".into(),
            y_label: "m".into(),
            series: vec![
                series(
                    "target",
                    COLORS[1],
                    pts(&|k| r[k].target.pose.trans[a]),
                    false,
                ),
                series("tool", COLORS[0], pts(&|k| r[k].tool.trans[a]), false),
            ],
        })
        .collect();
    draw_panels(&p, &title, &panels, 1)?;
    out.push(p);
    Ok(out)
}
