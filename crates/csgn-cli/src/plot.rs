//! `csgn plot curves` and `csgn plot pyramid`: training curves and the graph pyramid as SVG (csgn-viz).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use csgn_graph::GraphPyramid;
use csgn_mmd::{Mmd46Rig, PmdModel};
use csgn_train::run_folder::files;
use csgn_viz::curves::{CurveOptions, read_jsonl_series, write_curves_svg};
use csgn_viz::layout::{ntu25_rest_pose_2d, tree_layout};
use csgn_viz::pyramid::{PyramidOptions, write_pyramid_svg};
use ndarray::Array2;

use super::eval::skeleton_by_name;

/// `csgn plot ...`.
#[derive(Debug, Subcommand)]
pub enum PlotCommand {
    /// Training curves of a run (losses, Wasserstein estimate, gradient penalty, diagnostics) as SVG.
    #[command(long_about = CURVES_HELP)]
    Curves(CurvesArgs),
    /// The graph pyramid of a skeleton drawn level by level (the paper's Figure 4) as SVG.
    #[command(long_about = PYRAMID_HELP)]
    Pyramid(PyramidArgs),
}

/// The long help of `csgn plot curves`.
const CURVES_HELP: &str = "Plot the training curves of a run folder as one SVG picture: every numeric field \
of RUN_DIR/log.jsonl (critic and generator loss together, the Wasserstein estimate, the gradient penalty, \
the critic's gradient norm, the cycle loss, the step time) and of RUN_DIR/diagnostics.jsonl when it exists \
(bone-length error, speed ratio, range; prefixed `diagnostics.`), against the step. Open the SVG in a \
browser.\n\nExample:\n\n  csgn plot curves runs/tiny-synthetic --out curves.svg";

/// The long help of `csgn plot pyramid`.
const PYRAMID_HELP: &str = "Draw the graph pyramid of a skeleton (paper section 3.2, Figure 4) as SVG: the \
levels side by side, finest first, each vertex at its original joint's rest position, with the level's \
edges (original bones and the edges that coarsening added) and its vertex count; the centre vertex is red. \
NTU skeletons use a built-in front view of the rest pose; mmd46 uses the rest pose of --model M.pmd \
(seen from the front); without a model, and for skeleton spec files, a tree layout from the centre joint.\n\n\
Examples:\n\n  csgn plot pyramid --skeleton ntu25 --out pyramid.svg\n  \
csgn plot pyramid --skeleton mmd46 --model mei.pmd --out mmd46_pyramid.svg --joint-names";

/// Arguments of `csgn plot curves`.
#[derive(Debug, Args)]
pub struct CurvesArgs {
    /// The run folder (holds log.jsonl).
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// The output .svg file.
    #[arg(long, value_name = "FILE.svg")]
    pub out: PathBuf,
    /// Panels per row.
    #[arg(long, default_value_t = 3)]
    pub columns: usize,
}

/// Arguments of `csgn plot pyramid`.
#[derive(Debug, Args)]
pub struct PyramidArgs {
    /// ntu25, ntu25-stgcn-hands, mmd46 or a JSON/TOML skeleton spec file.
    #[arg(long, default_value = "ntu25", value_name = "NAME|SPEC")]
    pub skeleton: String,
    /// mmd46: the MikuMikuDance model (.pmd) whose rest pose places the vertices.
    #[arg(long, value_name = "M.pmd")]
    pub model: Option<PathBuf>,
    /// The output .svg file.
    #[arg(long, value_name = "FILE.svg")]
    pub out: PathBuf,
    /// Write every vertex's joint name.
    #[arg(long)]
    pub joint_names: bool,
}

/// Runs `csgn plot ...`.
pub fn run(command: &PlotCommand) -> Result<()> {
    match command {
        PlotCommand::Curves(args) => run_curves(args),
        PlotCommand::Pyramid(args) => run_pyramid(args),
    }
}

/// Checks that `out` ends in .svg.
fn check_svg(out: &std::path::Path) -> Result<()> {
    if out.extension().is_none_or(|e| !e.eq_ignore_ascii_case("svg")) {
        bail!("--out {}: only .svg pictures are written", out.display());
    }
    Ok(())
}

/// Runs `csgn plot curves`.
pub fn run_curves(args: &CurvesArgs) -> Result<()> {
    check_svg(&args.out)?;
    let log = args.run_dir.join(files::LOG);
    if !log.is_file() {
        bail!(
            "{} does not exist: is {} a run folder of `csgn train`?",
            log.display(),
            args.run_dir.display()
        );
    }
    let mut series = read_jsonl_series(&log, "step")?;
    let diagnostics = args.run_dir.join(files::DIAGNOSTICS);
    if diagnostics.is_file() {
        series.extend(read_jsonl_series(&diagnostics, "step")?);
    }
    if series.iter().all(|s| s.points.is_empty()) {
        bail!("{} holds no numeric fields yet (has the run done a step?)", log.display());
    }
    let group = |names: &[&str]| names.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let options = CurveOptions {
        title: format!("training curves: {}", args.run_dir.display()),
        groups: vec![
            group(&["critic_loss", "generator_loss"]),
            group(&["wasserstein"]),
            group(&["gradient_penalty"]),
        ],
        columns: args.columns,
        ..CurveOptions::default()
    };
    let report = write_curves_svg(&args.out, &series, &options)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}: {} panels, {} curves", args.out.display(), report.n_panels, report.n_curves);
    Ok(())
}

/// Runs `csgn plot pyramid`.
pub fn run_pyramid(args: &PyramidArgs) -> Result<()> {
    check_svg(&args.out)?;
    let skeleton = skeleton_by_name(&args.skeleton)?;
    let is_mmd46 = args.skeleton == "mmd46";
    let pyramid = if is_mmd46 { csgn_mmd::mmd46_pyramid() } else { GraphPyramid::build(&skeleton) };
    let positions: Array2<f32> = if skeleton.name().starts_with("ntu25") && skeleton.n_joints() == 25 {
        ntu25_rest_pose_2d()
    } else if let (true, Some(model)) = (is_mmd46, &args.model) {
        let pmd = PmdModel::read_file(model)?;
        let rig = Mmd46Rig::new(&pmd)
            .with_context(|| format!("binding the mmd46 joints to {}", model.display()))?;
        // Front view: x and y of the right-handed rest positions.
        let rest = rig.rest_positions();
        Array2::from_shape_fn((rest.nrows(), 2), |(j, c)| rest[[j, c]] as f32)
    } else {
        tree_layout(&skeleton)
    };
    let options = PyramidOptions {
        title: format!(
            "graph pyramid of {} ({})",
            skeleton.name(),
            pyramid.sizes().iter().map(|n| n.to_string()).collect::<Vec<_>>().join(" -> ")
        ),
        vertex_labels: args.joint_names,
        ..PyramidOptions::default()
    };
    let report = write_pyramid_svg(&args.out, &pyramid, &skeleton, positions.view(), &options)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {}: levels of {:?} vertices, {:?} edges",
        args.out.display(),
        report.vertices_per_level,
        report.edges_per_level
    );
    Ok(())
}
