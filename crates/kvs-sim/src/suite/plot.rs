//! The sweep's chart: per case, how many seeds each law passed (grouped bars).

use std::path::Path;

use plotters::prelude::*;

use super::Summary;
use crate::plot::{register_font, COLORS, FONT};
use crate::SimError;

/// Draws the passed-seed counts of `summaries` (one group of bars per case, one bar per law)
/// into a PNG at `path`.
pub fn plot_grid(path: &Path, summaries: &[Summary]) -> Result<(), SimError> {
    register_font();
    let err = |e: &dyn std::fmt::Display| SimError::Io(format!("plot {}: {e}", path.display()));
    let mut cases: Vec<_> = summaries.iter().map(|s| s.case).collect();
    cases.dedup();
    let mut laws: Vec<_> = summaries.iter().map(|s| s.law).collect();
    laws.sort();
    laws.dedup();
    let runs = summaries.iter().map(|s| s.runs).max().unwrap_or(1).max(1);
    let n = cases.len().max(1);
    let root = BitMapBackend::new(path, (120 + 70 * n as u32, 460)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Robustness suite: seeds passed per case",
            (FONT, 20).into_font(),
        )
        .margin(10)
        .x_label_area_size(110)
        .y_label_area_size(50)
        .build_cartesian_2d(-0.5f64..n as f64 - 0.5, 0f64..runs as f64 * 1.15)
        .map_err(|e| err(&e))?;
    let labels = cases.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let k = x.round();
            if (x - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < labels.len() {
                labels[k as usize].name().to_string()
            } else {
                String::new()
            }
        })
        .x_label_style(
            (FONT, 11)
                .into_font()
                .transform(FontTransform::Rotate90)
                .into_text_style(&root),
        )
        .y_desc("seeds passed")
        .label_style((FONT, 12).into_font())
        .axis_desc_style((FONT, 13).into_font())
        .draw()
        .map_err(|e| err(&e))?;
    let w = 0.8 / laws.len().max(1) as f64;
    for (li, law) in laws.iter().enumerate() {
        let color = COLORS[li % COLORS.len()];
        let bars: Vec<_> = summaries
            .iter()
            .filter(|s| s.law == *law)
            .filter_map(|s| {
                let ci = cases.iter().position(|c| *c == s.case)? as f64;
                let x0 = ci - 0.4 + w * li as f64;
                Some(Rectangle::new(
                    [(x0, 0.0), (x0 + w * 0.9, s.ok as f64)],
                    color.filled(),
                ))
            })
            .collect();
        chart
            .draw_series(bars)
            .map_err(|e| err(&e))?
            .label(law.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    chart
        .draw_series(DashedLineSeries::new(
            [(-0.5, runs as f64), (n as f64 - 0.5, runs as f64)],
            6,
            4,
            ShapeStyle::from(&BLACK).stroke_width(1),
        ))
        .map_err(|e| err(&e))?;
    chart
        .configure_series_labels()
        .label_font((FONT, 12).into_font())
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
