//! The figures of a reproduction, drawn with csgn-viz: an animated GIF of a generated long sequence
//! for every table row with numbers, and the training curves of every run (SVG from `log.jsonl`).

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use csgn_train::generate::read_sequence_npy;
use csgn_viz::Panel;
use csgn_viz::curves::{CurveOptions, read_jsonl_series, write_curves_svg};
use csgn_viz::gif::{GifOptions, write_gif};

use crate::dataset::EvalSpace;
use crate::plan::{Plan, RowSource, slugify};
use crate::runs::{self, Which};

/// One figure file and what it shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// What it shows.
    pub caption: String,
    /// The file, relative to the output folder.
    pub path: PathBuf,
}

/// The figures of a reproduction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Figures {
    /// GIFs of generated sequences, one per evaluated table row.
    pub rows: Vec<Figure>,
    /// Training curves, one per run.
    pub curves: Vec<Figure>,
}

impl Figures {
    /// The report's figure section (GIFs and SVGs embedded as images).
    pub fn markdown(&self) -> String {
        let mut md = String::from("## Figures\n\n");
        if !self.rows.is_empty() {
            md.push_str(
                "Generated long sequences (the first of the N scored, played at 30 fps, subsampled):\n\n",
            );
            for f in &self.rows {
                let _ = writeln!(md, "- {}: ![{}]({})", f.caption, f.caption, f.path.display());
            }
            md.push('\n');
        }
        if !self.curves.is_empty() {
            md.push_str(
                "Training curves (losses, Wasserstein estimate, gradient penalty, step time per step):\n\n",
            );
            for f in &self.curves {
                let _ = writeln!(md, "- {}: ![{}]({})", f.caption, f.caption, f.path.display());
            }
            md.push('\n');
        }
        md
    }
}

fn relative(out: &Path, path: &Path) -> PathBuf {
    path.strip_prefix(out).map_or_else(|_| path.to_path_buf(), Path::to_path_buf)
}

/// Draws every figure of `plan` into `out/figures`: a GIF per evaluated row (from the sequence
/// `runs::evaluate_run` saved, as positions through `space`; for a conditional row, one scripted
/// sequence per script with each frame's action) and the training curves of every run.
pub fn write_figures(plan: &Plan, space: &EvalSpace, out: &Path) -> Result<Figures> {
    let dir = out.join("figures");
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut figures = Figures::default();
    let options =
        GifOptions { panel_width: 160, panel_height: 160, max_frames: 160, ..GifOptions::default() };
    for row in &plan.rows {
        // The GIF shows repeat 0's sequence.
        let (idx, which) = match &row.source {
            RowSource::Trained(runs) | RowSource::Baseline(runs) => (runs[0], Which::Trained),
            RowSource::Untrained(runs) => (runs[0], Which::Untrained),
            RowSource::Missing(_) => continue,
        };
        // A conditional row shows the first sequence of each of its scripts, each frame named.
        let Some(number) = row.table.number() else {
            let spec = &plan.runs[idx];
            let run_folder = runs::run_dir(spec);
            let sample = run_folder.join(crate::conditional::SCRIPT_SAMPLE);
            let labels_path = run_folder.join(crate::conditional::SCRIPT_SAMPLE_LABELS);
            let labels: Vec<Vec<String>> = serde_json::from_str(
                &fs::read_to_string(&labels_path)
                    .with_context(|| format!("cannot read {}", labels_path.display()))?,
            )?;
            let skeleton = runs::skeleton_of(spec).build()?;
            let sequences = (0..labels.len())
                .map(|i| space.sequence(read_sequence_npy(&sample, i)?.view()))
                .collect::<Result<Vec<_>>>()?;
            let mut panels = Vec::new();
            for (i, (sequence, frame_labels)) in sequences.iter().zip(labels).enumerate() {
                let caption = format!("{} script {}", row.label, i + 1);
                panels
                    .push(Panel::new(caption, sequence.view(), &skeleton)?.with_frame_labels(frame_labels)?);
            }
            let caption = format!("{} {}: one sequence of each script", row.table, row.label);
            let path = dir.join(format!("conditional-{}.gif", slugify(&row.label)));
            write_gif(&path, &panels, &options).with_context(|| format!("cannot draw {}", path.display()))?;
            figures.rows.push(Figure { caption, path: relative(out, &path) });
            continue;
        };
        let spec = &plan.runs[idx];
        let sample = runs::sample_path(spec, which);
        let sequence = space.sequence(read_sequence_npy(&sample, 0)?.view())?;
        let skeleton = runs::skeleton_of(spec).build()?;
        let caption = format!("{} {} {}", row.table, row.group, row.label).replace("  ", " ");
        let panel = Panel::new(caption.clone(), sequence.view(), &skeleton)?;
        let path =
            dir.join(format!("table{}-{}.gif", number, slugify(&format!("{} {}", row.group, row.label))));
        write_gif(&path, &[panel], &options).with_context(|| format!("cannot draw {}", path.display()))?;
        figures.rows.push(Figure { caption, path: relative(out, &path) });
    }
    for spec in &plan.runs {
        let log = runs::run_dir(spec).join(csgn_train::run_folder::files::LOG);
        let series = read_jsonl_series(&log, "step")?;
        let curve_options = CurveOptions {
            title: format!("training curves of {}", spec.folder_name()),
            groups: vec![
                vec!["critic_loss".into(), "generator_loss".into()],
                vec!["wasserstein".into()],
                vec!["gradient_penalty".into(), "grad_norm".into()],
            ],
            ..CurveOptions::default()
        };
        let path = dir.join(format!("curves-{}.svg", spec.folder_name()));
        write_curves_svg(&path, &series, &curve_options)
            .with_context(|| format!("cannot draw {}", path.display()))?;
        figures.curves.push(Figure { caption: spec.folder_name(), path: relative(out, &path) });
    }
    Ok(figures)
}
