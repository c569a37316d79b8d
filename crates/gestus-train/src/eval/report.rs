//! The evaluation's tables in the paper's layout (Tables 1–4), plus the
//! significance tests, the affect scores (§5.1), the Fig. 4 sweep and the
//! animator proxies: Markdown for people, CSV for tools. A table whose
//! structures were not evaluated is left out.

use std::fmt::Write as _;
use std::path::Path;

use super::{EvalError, EvalReport, StructureScores};
use gestus_core::affect::ATTRIBUTES;
use gestus_core::clock::FPS;
use gestus_core::hsmm::{AffectDims, AffectSource, Structure};

/// One table: a title, a header row and rows of cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// File stem of its CSV.
    pub name: &'static str,
    pub title: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn markdown(&self) -> String {
        let mut out = format!("{}\n\n", self.title);
        let line = |cells: &[String]| {
            let cells: Vec<String> = cells.iter().map(|c| c.replace('|', "\\|")).collect();
            format!("| {} |\n", cells.join(" | "))
        };
        out += &line(&self.header);
        out += &line(&vec!["---".to_string(); self.header.len()]);
        for row in &self.rows {
            out += &line(row);
        }
        out
    }

    pub fn csv(&self) -> String {
        let quote = |c: &String| {
            if c.contains([',', '"']) {
                format!("\"{}\"", c.replace('"', "\"\""))
            } else {
                c.clone()
            }
        };
        let mut out = String::new();
        for row in std::iter::once(&self.header).chain(&self.rows) {
            let cells: Vec<String> = row.iter().map(quote).collect();
            let _ = writeln!(out, "{}", cells.join(","));
        }
        out
    }
}

fn column_name(s: Structure) -> String {
    s.to_string()
}

/// Decimals of the Markdown tables (the paper's) and of the CSV files.
const MARKDOWN_DECIMALS: usize = 2;
const CSV_DECIMALS: usize = 5;

fn present<'a>(report: &'a EvalReport, wanted: &[Structure]) -> Vec<&'a StructureScores> {
    wanted.iter().filter_map(|&s| report.scores(s)).collect()
}

const DURATION_ROWS: [&str; 6] = [
    "D_KL^d(O‖S)",
    "D_KL^d(S‖O)",
    "D_KL^d",
    "S_KL^d(O‖S)",
    "S_KL^d(S‖O)",
    "S_KL^d",
];

fn header(first: &str, columns: &[&StructureScores]) -> Vec<String> {
    std::iter::once(first.to_string())
        .chain(columns.iter().map(|c| column_name(c.structure)))
        .collect()
}

fn duration_rows(columns: &[&StructureScores], f2: &dyn Fn(f64) -> String) -> Vec<Vec<String>> {
    DURATION_ROWS
        .iter()
        .enumerate()
        .map(|(r, name)| {
            std::iter::once(name.to_string())
                .chain(columns.iter().map(|c| f2(c.duration.rows()[r])))
                .collect()
        })
        .collect()
}

/// The subset structures of Tables 3 (annotated) and 4 (estimated).
fn subsets(source: AffectSource) -> Vec<Structure> {
    AffectDims::SUBSETS[1..]
        .iter()
        .map(|&given| Structure::ProsodyGivenAffect { given, source })
        .collect()
}

/// Every table of the report, in print order, numbers with `decimals`
/// decimals (one more for correlations and MSEs).
pub fn tables(report: &EvalReport, decimals: usize) -> Vec<Table> {
    let f2 = move |x: f64| format!("{x:.decimals$}");
    let f3 = move |x: f64| format!("{x:.*}", decimals + 1);
    let mut out = Vec::new();
    let paper = present(report, &Structure::PAPER);
    let last_q = *report.quantisation_levels.last().unwrap_or(&64);
    if !paper.is_empty() {
        out.push(Table {
            name: "table1_duration_kld",
            title: "Table 1: mean and std of the duration KLD (nats; mean of the resamples)".into(),
            header: header("", &paper),
            rows: duration_rows(&paper, &f2),
        });
        out.push(Table {
            name: "table2_gesture_prosody_kld",
            title: "Table 2: mean gesture–prosody KLD D_KL^gp(Q) (nats; symmetric; mean of the resamples)"
                .into(),
            header: header("Q", &paper),
            rows: report
                .quantisation_levels
                .iter()
                .enumerate()
                .map(|(q, level)| {
                    std::iter::once(level.to_string())
                        .chain(paper.iter().map(|c| f2(c.gesture_prosody[q].1)))
                        .collect()
                })
                .collect(),
        });
    }
    if let Some(original) = &report.original_motion {
        let rows = original.rows();
        out.push(Table {
            name: "motion",
            title: "Arm motion of the held-out sessions (`gestus motion-stats`'s figures, sessions pooled): the original mocap, and each structure's synthesis with its ratio to the original".into(),
            header: std::iter::once("figure".to_string())
                .chain(std::iter::once("original".to_string()))
                .chain(report.motion.iter().map(|(s, _)| column_name(*s)))
                .collect(),
            rows: rows
                .iter()
                .enumerate()
                .map(|(i, (name, value))| {
                    std::iter::once(name.to_string())
                        .chain(std::iter::once(format!("{value:.2}")))
                        .chain(report.motion.iter().map(|(_, m)| {
                            let v = m.rows()[i].1;
                            format!("{v:.2} ({:.2}×)", v / value)
                        }))
                        .collect()
                })
                .collect(),
        });
    }
    if !report.calibrated.is_empty() {
        let seconds = |frames: usize| format!("{:.2}", frames as f64 / f64::from(FPS));
        out.push(Table {
            name: "duration_calibration",
            title: format!(
                "Decoded durations: eq. (2) against the calibrated emission weight (D_KL^d over every held-out session; {})",
                if report.calibrated.iter().any(|c| c.in_sample) {
                    "one fold only, so its weight was chosen on itself"
                } else {
                    "each fold's weight chosen on the other folds"
                }
            ),
            header: [
                "structure",
                "D_KL^d eq. (2)",
                "D_KL^d calibrated",
                "median eq. (2) (s)",
                "median calibrated (s)",
                "weight per fold",
            ]
            .map(String::from)
            .to_vec(),
            rows: report
                .calibrated
                .iter()
                .map(|c| {
                    vec![
                        column_name(c.structure),
                        f2(c.eq2.mean),
                        f2(c.calibrated.mean),
                        seconds(c.eq2_median_frames),
                        seconds(c.calibrated_median_frames),
                        c.weights
                            .iter()
                            .map(|(fold, w)| format!("{fold} {w}"))
                            .collect::<Vec<_>>()
                            .join("; "),
                    ]
                })
                .collect(),
        });
    }
    for (name, title, source) in [
        (
            "table3_annotated_subsets",
            "Table 3: KLD of duration and gesture–prosody statistics, annotated affect subsets",
            AffectSource::Annotated,
        ),
        (
            "table4_estimated_subsets",
            "Table 4: KLD of duration and gesture–prosody statistics, estimated affect subsets",
            AffectSource::Estimated,
        ),
    ] {
        let columns = present(report, &subsets(source));
        if columns.is_empty() {
            continue;
        }
        let mut rows = duration_rows(&columns, &f2);
        rows.push(
            std::iter::once(format!("D_KL^gp({last_q})"))
                .chain(
                    columns
                        .iter()
                        .map(|c| f2(c.gesture_prosody.last().map_or(f64::NAN, |g| g.1))),
                )
                .collect(),
        );
        out.push(Table {
            name,
            title: title.into(),
            header: header("", &columns),
            rows,
        });
    }
    out.push(significance(report, &f2));
    out.push(Table {
        name: "affect_estimation",
        title: "Affect estimation on the held-out groups (§5.1)".into(),
        header: vec!["attribute".into(), "MSE".into(), "Pearson".into()],
        rows: (0..3)
            .map(|d| {
                vec![
                    ATTRIBUTES[d].into(),
                    f3(report.affect_mse[d]),
                    f3(report.affect_pearson[d]),
                ]
            })
            .collect(),
    });
    if !report.sweep.is_empty() {
        out.push(Table {
            name: "fig4_cca",
            title: "Fig. 4: weighted gesture–affect CCA ρ̄_M^a against M".into(),
            header: vec!["M".into(), "A".into(), "V".into(), "D".into()],
            rows: report
                .sweep
                .iter()
                .map(|(m, r)| vec![m.to_string(), f3(r[0]), f3(r[1]), f3(r[2])])
                .collect(),
        });
    }
    let proxy_row = |name: String, p: &super::proxies::Proxies| {
        vec![
            name,
            format!("{:.0}", p.mean_jerk_rad_s3),
            format!("{:.1}", p.max_boundary_jump_deg),
            f2(p.aligned_strokes),
            format!("{:.0}", p.stroke_offset_ms),
            p.strokes.to_string(),
        ]
    };
    out.push(Table {
        name: "animator_proxies",
        title: "Animator proxies (beyond the paper): held-out sessions, unit selection over the fold's pool".into(),
        header: vec![
            "animation".into(),
            "mean jerk (rad/s³)".into(),
            "largest boundary jump (°)".into(),
            "strokes within ±100 ms of an intensity peak".into(),
            "mean stroke–peak distance (ms)".into(),
            "strokes".into(),
        ],
        rows: std::iter::once(proxy_row("original mocap".into(), &report.original_proxies))
            .chain(
                report
                    .scores
                    .iter()
                    .map(|s| proxy_row(column_name(s.structure), &s.proxies)),
            )
            .collect(),
    });
    out
}

/// Paired t-tests against the baselines: the mean difference, the p-value
/// and how often the structure was the smaller.
fn significance(report: &EvalReport, f2: &dyn Fn(f64) -> String) -> Table {
    let mut rows = Vec::new();
    for s in &report.scores {
        for sig in &s.significance {
            rows.push(vec![
                column_name(s.structure),
                sig.metric.clone(),
                column_name(sig.baseline),
                format!("{:+.3}", sig.test.mean_difference),
                format!("{:.2e}", sig.test.p_value),
                f2(sig.test.a_smaller),
            ]);
        }
    }
    Table {
        name: "significance",
        title: format!(
            "Significance: paired two-tailed t-test over {} block-bootstrap resamples",
            report.resamples
        ),
        header: vec![
            "structure".into(),
            "metric".into(),
            "baseline".into(),
            "mean difference".into(),
            "p-value".into(),
            "fraction smaller".into(),
        ],
        rows,
    }
}

/// The report as Markdown: a header line, then every table.
pub fn markdown(report: &EvalReport) -> String {
    let mut out = format!(
        "# gestus eval: {}\n\nM = {}, K = {}, `p|…hat` joint trained on {} affect; folds (held-out groups): {}; {} held-out frames ({:.1} min); {} resamples.\n\n",
        report.corpus,
        report.classes,
        report.mixtures,
        report.hat_affect,
        report.folds.join(", "),
        report.held_out_frames,
        report.held_out_frames as f64 / 2400.0,
        report.resamples
    );
    for t in tables(report, MARKDOWN_DECIMALS) {
        out += &t.markdown();
        out += "\n";
    }
    let t = &report.timing;
    let _ = writeln!(
        out,
        "Time: {:.1} s (features and clustering {:.1} s, Fig. 4 sweep {:.1} s, folds {:.1} s, scoring {:.1} s).",
        t.total.as_secs_f64(),
        t.prepare.as_secs_f64(),
        t.sweep.as_secs_f64(),
        t.folds.as_secs_f64(),
        t.scoring.as_secs_f64()
    );
    out
}

/// Writes `report.md` and one CSV per table into `dir`.
pub fn write(report: &EvalReport, dir: &Path) -> Result<(), EvalError> {
    let write = |name: String, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|e| EvalError::Write {
            path,
            source: e.into(),
        })
    };
    for t in tables(report, CSV_DECIMALS) {
        write(format!("{}.csv", t.name), t.csv())?;
    }
    write("report.md".into(), markdown(report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_and_csv_layout() {
        let t = Table {
            name: "t",
            title: "T".into(),
            header: vec!["".into(), "p|a".into()],
            rows: vec![vec!["x".into(), "1.00".into()]],
        };
        assert_eq!(
            t.markdown(),
            "T\n\n|  | p\\|a |\n| --- | --- |\n| x | 1.00 |\n"
        );
        assert_eq!(t.csv(), ",p|a\nx,1.00\n");
    }
}
