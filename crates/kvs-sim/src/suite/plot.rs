//! The sweep's chart: per case, how many seeds each law passed (grouped bars).

use std::path::Path;

use plotters::prelude::*;

use super::Summary;
use crate::plot::{draw_legend, register_font, COLORS, FONT};
use crate::SimError;

/// Draws the passed-seed counts of `summaries` (one group of bars per case, one bar per law)
/// into a PNG at `path`.
pub fn plot_grid(path: &Path, summaries: &[Summary]) -> Result<(), SimError> {
    register_font();
    let err = |e: &dyn std::fmt::Display| SimError::Io(format!("plot {}: {e}", path.display()));
    let mut cases: Vec<_> = summaries.iter().map(|s| s.case).collect();
    cases.dedup();
    // In the summaries' order (shipped laws first).
    let mut laws: Vec<&str> = Vec::new();
    for s in summaries {
        if !laws.contains(&s.law.as_str()) {
            laws.push(&s.law);
        }
    }
    let runs = summaries.iter().map(|s| s.runs).max().unwrap_or(1).max(1);
    let n = cases.len().max(1);
    // Horizontal bars: one row per case (top to bottom in table order), the case names on
    // the y axis where they can be read.
    let root = BitMapBackend::new(path, (900, 90 + 34 * n as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Robustness suite: seeds passed per case",
            (FONT, 20).into_font(),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(190)
        .build_cartesian_2d(0f64..runs as f64 * 1.18, -0.5f64..n as f64 - 0.5)
        .map_err(|e| err(&e))?;
    let labels = cases.clone();
    let row = |ci: usize| (n - 1 - ci) as f64;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(n)
        .y_label_formatter(&|y| {
            let k = y.round();
            if (y - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < labels.len() {
                labels[n - 1 - k as usize].name().to_string()
            } else {
                String::new()
            }
        })
        .x_labels(runs.min(12) + 1)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("seeds passed")
        .label_style((FONT, 13).into_font())
        .axis_desc_style((FONT, 13).into_font())
        .draw()
        .map_err(|e| err(&e))?;
    let h = 0.8 / laws.len().max(1) as f64;
    for (li, law) in laws.iter().enumerate() {
        let color = COLORS[li % COLORS.len()];
        let bars: Vec<_> = summaries
            .iter()
            .filter(|s| s.law == *law)
            .filter_map(|s| {
                let y = row(cases.iter().position(|c| *c == s.case)?);
                let y1 = y + 0.4 - h * li as f64;
                Some(Rectangle::new(
                    [(0.0, y1), (s.ok as f64, y1 - h * 0.9)],
                    color.filled(),
                ))
            })
            .collect();
        chart
            .draw_series(bars)
            .map_err(|e| err(&e))?
            .label(*law)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    chart
        .draw_series(DashedLineSeries::new(
            [(runs as f64, -0.5), (runs as f64, n as f64 - 0.5)],
            6,
            4,
            ShapeStyle::from(&BLACK).stroke_width(1),
        ))
        .map_err(|e| err(&e))?;
    draw_legend(&mut chart).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
