//! The evaluation's figures as SVG (plotters' SVG backend writes text as
//! `<text>` elements, so no font files are needed: the crate is built
//! without its `ttf` feature):
//! - `fig4_cca.svg`: ρ̄_M^a against M for A, V and D (the paper's Fig. 4);
//! - `durations.svg`: original against synthesised duration pmfs of the
//!   eight heaviest classes (5-frame bins, for display only; the metrics use
//!   1-frame bins);
//! - `gesture_prosody.svg`: the joint (class, prosody cluster) histograms at
//!   the first Q, original and per paper structure.

use std::path::Path;

use plotters::prelude::*;

use super::metrics::{class_weights, DurationHistograms, JointCounts};
use super::{EvalError, EvalReport};
use gestus_core::hsmm::Structure;
use gestus_core::hsmm::D_MAX_FRAMES;

const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// What plotters reports (its error type is generic over the backend).
type PlotError = Box<dyn std::error::Error + Send + Sync>;

fn failed(path: &Path) -> impl Fn(PlotError) -> EvalError + '_ {
    move |source| EvalError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes the three figures into `dir`.
pub fn write(report: &EvalReport, dir: &Path) -> Result<(), EvalError> {
    if !report.sweep.is_empty() {
        let path = dir.join("fig4_cca.svg");
        fig4(report, &path).map_err(failed(&path))?;
    }
    let path = dir.join("durations.svg");
    durations(report, &path).map_err(failed(&path))?;
    let path = dir.join("gesture_prosody.svg");
    joint(report, &path).map_err(failed(&path))?;
    Ok(())
}

fn fig4(report: &EvalReport, path: &Path) -> Result<(), PlotError> {
    let root = SVGBackend::new(path, (640, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let max_m = report.sweep.iter().map(|s| s.0).max().unwrap_or(90) as f64;
    let min_m = report.sweep.iter().map(|s| s.0).min().unwrap_or(10) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Weighted gesture–affect CCA against M (Fig. 4)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((min_m - 5.0)..(max_m + 5.0), 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc("M (gesture classes)")
        .y_desc("ρ̄_M")
        .draw()?;
    for (d, name) in ["A (activation)", "V (valence)", "D (dominance)"]
        .iter()
        .enumerate()
    {
        let colour = COLOURS[d + 1];
        let points: Vec<(f64, f64)> = report
            .sweep
            .iter()
            .map(|(m, r)| (*m as f64, r[d]))
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Class i's pmf over bins of `bin` frames.
fn binned_pmf(h: &DurationHistograms, class: usize, bin: usize) -> Vec<f64> {
    let counts = &h.counts[class];
    let total: f64 = counts.iter().sum();
    counts
        .chunks(bin)
        .map(|c| {
            if total > 0.0 {
                c.iter().sum::<f64>() / total
            } else {
                0.0
            }
        })
        .collect()
}

fn durations(report: &EvalReport, path: &Path) -> Result<(), PlotError> {
    const BIN: usize = 5;
    let weights = class_weights(&report.original_durations.frames);
    let mut classes: Vec<usize> = (0..weights.len()).filter(|&i| weights[i] > 0.0).collect();
    classes.sort_by(|&a, &b| weights[b].total_cmp(&weights[a]));
    classes.truncate(8);
    let shown: Vec<_> = [
        Structure::Prosody,
        Structure::Affect,
        Structure::PROSODY_GIVEN_AFFECT,
        Structure::PROSODY_GIVEN_ESTIMATED_AFFECT,
    ]
    .iter()
    .filter_map(|&s| report.scores(s))
    .collect();
    let root = SVGBackend::new(path, (1280, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(36);
    title.titled(
        "Gesture durations of the held-out groups: original (black) against synthesised",
        ("sans-serif", 18),
    )?;
    for (panel, &class) in body.split_evenly((2, 4)).iter().zip(&classes) {
        let series: Vec<(String, Vec<f64>)> = std::iter::once((
            "original".to_string(),
            binned_pmf(&report.original_durations, class, BIN),
        ))
        .chain(shown.iter().map(|s| {
            (
                s.structure.to_string(),
                binned_pmf(&s.durations, class, BIN),
            )
        }))
        .collect();
        let top = series
            .iter()
            .flat_map(|s| s.1.iter().copied())
            .fold(0.0, f64::max)
            .max(1e-3);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("class {class} (ω = {:.3})", weights[class]),
                ("sans-serif", 14),
            )
            .margin(6)
            .x_label_area_size(28)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..(D_MAX_FRAMES as f64 / 40.0), 0.0..top * 1.1)?;
        chart
            .configure_mesh()
            .x_desc("duration (s)")
            .x_labels(6)
            .y_labels(4)
            .draw()?;
        for (k, (name, pmf)) in series.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let points = pmf
                .iter()
                .enumerate()
                .map(|(b, &p)| (((b as f64 + 0.5) * BIN as f64) / 40.0, p));
            chart
                .draw_series(LineSeries::new(
                    points,
                    colour.stroke_width(if k == 0 { 2 } else { 1 }),
                ))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

fn joint(report: &EvalReport, path: &Path) -> Result<(), PlotError> {
    let panels: Vec<(String, &JointCounts)> =
        std::iter::once(("original".to_string(), &report.original_joint))
            .chain(
                Structure::PAPER
                    .iter()
                    .filter_map(|&s| report.scores(s))
                    .map(|s| (s.structure.to_string(), &s.joint)),
            )
            .collect();
    let root = SVGBackend::new(path, (300 * panels.len() as u32, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let q = report.original_joint.clusters;
    let (title, body) = root.split_vertically(36);
    title.titled(
        &format!("Joint histogram of gesture class and prosody cluster (Q = {q}), held-out groups"),
        ("sans-serif", 18),
    )?;
    let top = panels
        .iter()
        .flat_map(|(_, j)| j.pmf())
        .fold(0.0, f64::max)
        .max(1e-12);
    for (area, (name, counts)) in body.split_evenly((1, panels.len())).iter().zip(&panels) {
        let (m, q) = (counts.classes, counts.clusters);
        let mut chart = ChartBuilder::on(area)
            .caption(name.as_str(), ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(28)
            .y_label_area_size(32)
            .build_cartesian_2d(0..q, 0..m)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("prosody cluster")
            .y_desc("class")
            .x_labels(4)
            .y_labels(5)
            .draw()?;
        let pmf = counts.pmf();
        chart.draw_series((0..m).flat_map(|i| {
            let pmf = &pmf;
            (0..q).map(move |j| {
                // Square-root scale: the histograms are sparse.
                let v = (pmf[i * q + j] / top).sqrt();
                let shade = (255.0 * (1.0 - v)) as u8;
                Rectangle::new(
                    [(j, i), (j + 1, i + 1)],
                    RGBColor(shade, shade, 255).filled(),
                )
            })
        }))?;
    }
    root.present()?;
    Ok(())
}
