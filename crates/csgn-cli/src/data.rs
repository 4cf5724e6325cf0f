//! `csgn data convert-ntu`, `csgn data inspect`, `csgn data synth` and `csgn data convert-mmd`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use csgn_data::npy::{self, NpyWriter};
use csgn_data::ntu::{Benchmark, BodyOrder};
use csgn_data::stgcn::{self, ImportConfig};
use csgn_data::synth::{SYNTH_FPS, SynthAction, SynthConfig, SynthGenerator, SynthLabelFile};
use csgn_train::progress::Progress;
use csgn_train::staging::StagedOutput;
use ndarray::{Array3, s};
use rayon::prelude::*;

/// The long help of `csgn data convert-ntu`.
const CONVERT_NTU_HELP: &str = "Convert a folder of raw NTU RGB+D .skeleton files (named like S001C002P003R002A013.skeleton) \
into the layout ST-GCN's preprocessed files use, so that training and the metrics can read them \
memory-mapped:\n\n  OUTPUT/xsub/train_data.npy   float32 (N, 3, T, 25, M), frames zero-padded to T\n  \
OUTPUT/xsub/train_label.pkl  ST-GCN's pickle of (names, labels): file names with .skeleton, labels 0-based\n  \
OUTPUT/xsub/train_label.json the same (names without .skeleton) plus frame and body counts (format csgn-ntu/1)\n\n\
and likewise val_* and xview/. Cross-subject training performers are 1 2 4 5 8 9 13 14 15 16 17 18 19 \
25 27 28 31 34 35 38; cross-view training cameras are 2 and 3. The 302 samples with missing skeletons \
are skipped, as is the convention. Files are parsed in parallel and streamed to disk, so the full \
56,880-sample dataset converts with little memory (the xsub training file is about 7 GB for T = 300).\n\n\
Examples:\n\n  csgn data convert-ntu --input nturgb+d_skeletons --output data/ntu\n  \
csgn data convert-ntu --input skeletons --output data/ntu --benchmark xsub --body-order file";

/// The long help of `csgn data inspect`.
const INSPECT_HELP: &str = "Print what a data file holds: for an NTU .skeleton file the frames, bodies per frame, joints, \
coordinate ranges and tracking quality (how many joints were tracked, inferred or lost); for a .npy the \
shape, value ranges and, for (N, 3, T, V, M) files, the valid frames and bodies per sample and the \
labels from the label file beside it; for a .bvh the hierarchy, frame rate and position ranges; for a \
.pkl or csgn label .json the samples and classes.\n\nExamples:\n\n  \
csgn data inspect S001C001P001R001A001.skeleton\n  csgn data inspect data/ntu/xsub/train_data.npy\n  \
csgn data inspect walk.bvh";

/// The long help of `csgn data synth`.
const SYNTH_HELP: &str = "Write the synthetic NTU-25 action dataset: a procedural adult skeleton (NTU's 25 joints, \
realistic bone lengths) driven by joint angles through forward kinematics, performing 12 action classes \
(wave, walk_in_place, squat, jump, punch, kick, clap, arm_circles, bow, turn, jumping_jacks, side_bend) \
with random speed, amplitude, phase, body size, viewpoint and sensor noise. Positions are metres in \
NTU's camera convention (x right, y up, z depth), 30 frames per second. The same --seed always gives \
the same numbers.\n\nWrites into OUTPUT:\n\n  PREFIX_data.npy   float32, (N, 3, T, 25, 1) or (N, 3, T, 25) with --layout nctv\n  \
PREFIX_label.pkl  ST-GCN's pickle of (names, labels)\n  PREFIX_label.json the same plus class names and, for \
--long, per-frame labels (format csgn-synth/1)\n\nShort clips (default) have one action each; --long \
writes sequences in which actions flow into each other with 0.5 s blends.\n\nExamples:\n\n  \
csgn data synth --output data/synth\n  csgn data synth --output data/synth --clips 600 --frames 32 --role classifier --prefix val\n  \
csgn data synth --output data/long --long --clips 10 --frames 9000 --clean";

/// The long help of `csgn data convert-mmd`.
const CONVERT_MMD_HELP: &str = "Turn a folder of MikuMikuDance motions (.vmd) into a MikuDance-style dataset \
for training (the paper's second dataset: 46 joints, quaternions (4, 46, T)). Every motion is sampled at \
30 fps on the given model (.pmd) with MMD's semantics: Bezier easing, slerp, forward kinematics and the \
model's leg IK. The 46 joints are the mmd46 set (trunk, legs, arms, fingers); rotations are local to \
the mmd46 parent, in a right-handed frame (+Y up, the model faces +Z).\n\n\
Writes into OUT, one long sequence per motion:\n\n  \
NAME.quat.npy    float32 (4, 46, T): local quaternions (x, y, z, w), signs continuous over time\n  \
NAME.pos.npy     float32 (3, 46, T): world joint positions (MMD units, about 8 cm each)\n  \
NAME.centre.npy  float32 (3, T): the centre (root) trajectory\n  \
index.json       names, frame counts, joint names, parents, rest offsets (format csgn-mmd46)\n  \
skeleton.json    the mmd46 skeleton for the training configuration\n\n\
A warning line names every motion with bone keys that match no bone of the model (they are dropped, \
as MMD ignores them: counts and the first names) and every motion made for another model.\n\n\
Train on it with `[data] source = \"mmd\"`, `path = \"OUT\"` and `[skeleton] name = \"OUT/skeleton.json\"` \
(preset paper-miku: 4 output channels).\n\n\
Examples:\n\n  csgn data convert-mmd --model mei.pmd --motions vmd/ --out data/mei\n  \
csgn data convert-mmd --model mei.pmd --motions vmd/ --out data/mei-fk --no-ik";

/// The long help of `csgn data convert-bvh`.
const CONVERT_BVH_HELP: &str = "Turn a folder of BVH motion capture files of one hierarchy into training \
clips: joint positions by forward kinematics (a joint's position channels replace its OFFSET, as \
Blender's importer reads them), multiplied by --scale, resampled to --fps, turned upright and cut into \
consecutive clips of --frames frames.\n\n\
Up axis: with --up auto (the default) a file whose joints spread further along z than along y, on \
average over its frames, is taken as z-up and turned y-up by (x, y, z) -> (x, z, -y); --up y or --up z \
sets the axis of every file. So the clips are y-up, like NTU's, and `csgn render` draws them upright.\n\n\
Writes into OUTPUT:\n\n  \
data.npy       float32 (N, 3, T, V): the clips, in file order\n  \
skeleton.json  the hierarchy as a skeleton spec (centre: the root)\n  \
index.json     per file: up axis, frame counts, first clip and clip count, figure height (format csgn-bvh/1)\n\n\
Train on it with `[data] source = \"npy\"`, `path = \"OUTPUT/data.npy\"` and `[skeleton] name = \
\"OUTPUT/skeleton.json\"`; draw it with `csgn render --input OUTPUT/data.npy --skeleton OUTPUT/skeleton.json`.\n\n\
Examples:\n\n  csgn data convert-bvh --input mocap/ --output data/mocap\n  \
csgn data convert-bvh --input cmu/ --output data/cmu --scale 0.056 --fps 30 --frames 32";

/// The `csgn data` subcommands.
#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Convert a folder of raw NTU RGB+D .skeleton files into ST-GCN-style .npy/.pkl files.
    #[command(long_about = CONVERT_NTU_HELP)]
    ConvertNtu(ConvertNtuArgs),
    /// Describe a data file: .skeleton, .npy, .bvh, .pkl or a csgn label .json.
    #[command(long_about = INSPECT_HELP)]
    Inspect(InspectArgs),
    /// Write the synthetic NTU-25 action dataset (no download needed).
    #[command(long_about = SYNTH_HELP)]
    Synth(SynthArgs),
    /// Convert a folder of MikuMikuDance .vmd motions on a .pmd model into an mmd46 quaternion dataset.
    #[command(long_about = CONVERT_MMD_HELP)]
    ConvertMmd(ConvertMmdArgs),
    /// Convert a folder of BVH files of one hierarchy into y-up (N, 3, T, V) clips and a skeleton.
    #[command(long_about = CONVERT_BVH_HELP)]
    ConvertBvh(ConvertBvhArgs),
}

/// Runs one `csgn data` subcommand.
pub fn run(command: &DataCommand) -> Result<()> {
    match command {
        DataCommand::ConvertNtu(args) => run_convert_ntu(args),
        DataCommand::Inspect(args) => run_inspect(args),
        DataCommand::Synth(args) => run_synth(args),
        DataCommand::ConvertMmd(args) => run_convert_mmd(args),
        DataCommand::ConvertBvh(args) => run_convert_bvh(args),
    }
}

/// Which NTU benchmark folders to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchmarkArg {
    /// Cross-subject (xsub/).
    Xsub,
    /// Cross-view (xview/).
    Xview,
    /// Both.
    Both,
}

/// How bodies fill the M slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BodyOrderArg {
    /// The main actor (most motion, followed by body id) in slot 0.
    Motion,
    /// The order bodies are listed in each frame, exactly like ST-GCN's ntu_gendata.py.
    File,
}

/// Arguments of `csgn data convert-ntu`.
#[derive(Debug, Args)]
pub struct ConvertNtuArgs {
    /// The folder holding the .skeleton files.
    #[arg(long, value_name = "DIR")]
    pub input: PathBuf,
    /// The folder to write xsub/ and xview/ into (created if needed).
    #[arg(long, value_name = "DIR")]
    pub output: PathBuf,
    /// Which benchmark folders to write.
    #[arg(long, value_enum, default_value_t = BenchmarkArg::Both)]
    pub benchmark: BenchmarkArg,
    /// T: frames per sample (longer samples are truncated, shorter ones zero-padded). ST-GCN uses 300.
    #[arg(long, default_value_t = 300)]
    pub max_frames: usize,
    /// M: body slots per sample. ST-GCN uses 2.
    #[arg(long, default_value_t = 2)]
    pub max_bodies: usize,
    /// How bodies fill the slots: `file` reproduces ST-GCN's files exactly.
    #[arg(long, value_enum, default_value_t = BodyOrderArg::Motion)]
    pub body_order: BodyOrderArg,
    /// Also convert the samples listed as having missing skeletons.
    #[arg(long)]
    pub keep_missing: bool,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

fn progress_bar(total: u64, hidden: bool, command: &str, unit: &str) -> Progress {
    Progress::new(&format!("csgn data {command}"), unit, total, !hidden)
}

fn run_convert_ntu(args: &ConvertNtuArgs) -> Result<()> {
    let benchmarks = match args.benchmark {
        BenchmarkArg::Xsub => vec![Benchmark::CrossSubject],
        BenchmarkArg::Xview => vec![Benchmark::CrossView],
        BenchmarkArg::Both => vec![Benchmark::CrossSubject, Benchmark::CrossView],
    };
    let config = ImportConfig {
        benchmarks,
        max_frames: args.max_frames,
        max_bodies: args.max_bodies,
        body_order: match args.body_order {
            BodyOrderArg::Motion => BodyOrder::Motion,
            BodyOrderArg::File => BodyOrder::FileOrder,
        },
        skip_missing: !args.keep_missing,
        ..ImportConfig::default()
    };
    let bar = progress_bar(0, args.no_progress, "convert-ntu", "files");
    // Written beside the output and moved into it only when complete: a failure keeps the old dataset.
    let staged = StagedOutput::new(&args.output)?;
    let summary = stgcn::import_ntu(&args.input, staged.path(), &config, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| {
        format!("converting the NTU files of {} into {}", args.input.display(), args.output.display())
    })?;
    let written: Vec<PathBuf> = summary.written.iter().map(|p| staged.final_path(p)).collect();
    staged.commit()?;
    bar.finish_and_clear();
    println!(
        "converted {} samples ({} longer than {} frames were truncated)",
        summary.n_samples, summary.truncated, args.max_frames
    );
    for path in &written {
        println!("  wrote {}", path.display());
    }
    Ok(())
}

/// Arguments of `csgn data convert-mmd`.
#[derive(Debug, Args)]
pub struct ConvertMmdArgs {
    /// The MMD model (.pmd) the motions play on.
    #[arg(long, value_name = "M.pmd")]
    pub model: PathBuf,
    /// The folder holding the .vmd motions (any case of the extension; other files are ignored).
    #[arg(long, value_name = "DIR")]
    pub motions: PathBuf,
    /// The folder to write the dataset into (created if needed).
    #[arg(long, value_name = "OUT")]
    pub out: PathBuf,
    /// Do not solve the model's leg IK chains (forward kinematics of the keyed rotations only).
    #[arg(long)]
    pub no_ik: bool,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

/// How many unmatched bone names a convert-mmd warning lists.
const WARN_NAMES: usize = 5;

fn run_convert_mmd(args: &ConvertMmdArgs) -> Result<()> {
    let options = csgn_mmd::EvalOptions { solve_ik: !args.no_ik, ..csgn_mmd::EvalOptions::default() };
    for (path, matched) in csgn_mmd::match_motion_folder(&args.model, &args.motions)? {
        for warning in matched.warnings(&path.display().to_string(), WARN_NAMES) {
            eprintln!("warning: {warning}");
        }
    }
    let bar = progress_bar(0, args.no_progress, "convert-mmd", "motions");
    let staged = StagedOutput::new(&args.out)?;
    let index = csgn_mmd::convert_motion_folder(
        &args.model,
        &args.motions,
        staged.path(),
        &options,
        &mut |done, total, name| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(name);
        },
    )
    .with_context(|| {
        format!(
            "converting the motions of {} on {} into {}",
            args.motions.display(),
            args.model.display(),
            args.out.display()
        )
    })?;
    if index.sequences.is_empty() {
        bail!("{} holds no .vmd motions", args.motions.display());
    }
    staged.commit()?;
    bar.finish_and_clear();
    let frames: usize = index.sequences.iter().map(|s| s.n_frames).sum();
    println!(
        "converted {} motions ({frames} frames, {:.1} minutes at 30 fps) on model `{}` into {}",
        index.sequences.len(),
        frames as f64 / 1800.0,
        index.model,
        args.out.display()
    );
    for entry in &index.sequences {
        println!("  {:<32} {:>6} frames", entry.name, entry.n_frames);
    }
    println!(
        "train with [data] source = \"mmd\", path = \"{}\" and [skeleton] name = \"{}\"",
        args.out.display(),
        args.out.join(csgn_mmd::SKELETON_FILE).display()
    );
    Ok(())
}

/// The up axis of the BVH files on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BvhUpArg {
    /// Detect each file's up axis (y or z).
    Auto,
    /// Every file is y-up.
    Y,
    /// Every file is z-up.
    Z,
}

/// Arguments of `csgn data convert-bvh`.
#[derive(Debug, Args)]
pub struct ConvertBvhArgs {
    /// The folder holding the .bvh files (any case of the extension; other files are ignored).
    #[arg(long, value_name = "DIR")]
    pub input: PathBuf,
    /// The folder to write data.npy, skeleton.json and index.json into (created if needed).
    #[arg(long, value_name = "DIR")]
    pub output: PathBuf,
    /// T: frames per clip.
    #[arg(long, default_value_t = 64)]
    pub frames: usize,
    /// Multiplies every position (0.01: centimetres to metres).
    #[arg(long, default_value_t = 0.01)]
    pub scale: f64,
    /// Frames per second of the clips (every file is resampled to it).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// The up axis of the files.
    #[arg(long, value_enum, default_value_t = BvhUpArg::Auto)]
    pub up: BvhUpArg,
}

fn run_convert_bvh(args: &ConvertBvhArgs) -> Result<()> {
    use csgn_data::bvh_convert::{self, ConvertBvhConfig, UpAxis, UpChoice};
    let paths = bvh_convert::list_bvh_files(&args.input)?;
    if paths.is_empty() {
        bail!("{} holds no .bvh files", args.input.display());
    }
    let config = ConvertBvhConfig {
        scale: args.scale,
        fps: args.fps,
        clip_frames: args.frames,
        up: match args.up {
            BvhUpArg::Auto => UpChoice::Auto,
            BvhUpArg::Y => UpChoice::Fixed(UpAxis::Y),
            BvhUpArg::Z => UpChoice::Fixed(UpAxis::Z),
        },
    };
    let dataset = bvh_convert::convert_bvh_files(&paths, &config)
        .with_context(|| format!("converting the BVH files of {}", args.input.display()))?;
    // Written into a staging folder and moved into place only when complete, as the other conversions.
    let staged = StagedOutput::new(&args.output)?;
    let written: Vec<PathBuf> = dataset.write(staged.path())?.iter().map(|p| staged.final_path(p)).collect();
    staged.commit()?;
    let shape = dataset.clips.shape();
    println!(
        "converted {} BVH files into {} clips of {} frames at {} fps ({} joints)",
        dataset.index.files.len(),
        shape[0],
        shape[2],
        args.fps,
        shape[3]
    );
    for entry in &dataset.index.files {
        let up = match (entry.up, entry.up_detected) {
            (UpAxis::Y, true) => "y-up (detected)",
            (UpAxis::Z, true) => "z-up (detected), turned y-up",
            (UpAxis::Y, false) => "y-up (given)",
            (UpAxis::Z, false) => "z-up (given), turned y-up",
        };
        println!(
            "  {:<32} {:>6} frames at {:.1} fps -> {:>6} frames, {:>4} clips, {up}, height {:.2}",
            entry.source, entry.source_frames, entry.source_fps, entry.frames, entry.n_clips, entry.height
        );
    }
    for path in &written {
        println!("  wrote {}", path.display());
    }
    let data = &written[0];
    let skeleton = &written[1];
    println!(
        "train with [data] source = \"npy\", path = \"{}\" and [skeleton] name = \"{}\"",
        data.display(),
        skeleton.display()
    );
    Ok(())
}

/// Arguments of `csgn data inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The file to describe.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Samples of a large .npy to scan for statistics (0 = all).
    #[arg(long, default_value_t = 2000)]
    pub max_samples: usize,
}

fn run_inspect(args: &InspectArgs) -> Result<()> {
    let path = &args.file;
    let report = csgn_data::inspect::inspect(path, args.max_samples)
        .with_context(|| format!("inspecting {}", path.display()))?;
    print!("{report}");
    Ok(())
}

/// Layout of the written data file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LayoutArg {
    /// (N, 3, T, 25, 1): the layout of ST-GCN's files, readable like converted NTU data.
    Stgcn,
    /// (N, 3, T, 25): one body, no body axis.
    Nctv,
}

/// Which disjoint set of synthetic clips to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RoleArg {
    /// Clips for training the generator.
    Generator,
    /// Clips for training the metric classifier (disjoint from the generator's).
    Classifier,
}

/// Arguments of `csgn data synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The folder to write into (created if needed).
    #[arg(long, value_name = "DIR")]
    pub output: PathBuf,
    /// Number of clips (or sequences with --long).
    #[arg(long, default_value_t = 1200)]
    pub clips: usize,
    /// Frames per clip (or per sequence with --long).
    #[arg(long, default_value_t = 64)]
    pub frames: usize,
    /// Seed of the dataset.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Long sequences with transitions between actions instead of one-action clips.
    #[arg(long)]
    pub long: bool,
    /// No sensor noise and no joint dropouts (exact forward kinematics).
    #[arg(long)]
    pub clean: bool,
    /// Which disjoint set of clips: the generator's or the metric classifier's.
    #[arg(long, value_enum, default_value_t = RoleArg::Generator)]
    pub role: RoleArg,
    /// Layout of the data file.
    #[arg(long, value_enum, default_value_t = LayoutArg::Stgcn)]
    pub layout: LayoutArg,
    /// File name prefix: PREFIX_data.npy, PREFIX_label.pkl, PREFIX_label.json.
    #[arg(long, default_value = "train")]
    pub prefix: String,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

fn run_synth(args: &SynthArgs) -> Result<()> {
    if args.clips == 0 || args.frames == 0 {
        bail!("--clips and --frames must be positive");
    }
    let config = if args.clean { SynthConfig::clean() } else { SynthConfig::default() };
    let generator = SynthGenerator::new(config, args.seed);
    let staged = StagedOutput::new(&args.output)?;
    let data_path = staged.path().join(format!("{}_data.npy", args.prefix));
    let shape: Vec<usize> = match args.layout {
        LayoutArg::Stgcn => vec![args.clips, 3, args.frames, 25, 1],
        LayoutArg::Nctv => vec![args.clips, 3, args.frames, 25],
    };
    let mut writer = NpyWriter::create(&data_path, &shape)?;
    let offset: u64 = if args.role == RoleArg::Classifier { 1 << 40 } else { 0 };
    let bar = progress_bar(args.clips as u64, args.no_progress, "synth", "clips");
    let mut labels = SynthLabelFile {
        format: SynthLabelFile::FORMAT.to_string(),
        seed: args.seed,
        clean: args.clean,
        long: args.long,
        fps: SYNTH_FPS,
        classes: SynthAction::ALL.iter().map(|a| a.name().to_string()).collect(),
        names: Vec::with_capacity(args.clips),
        labels: Vec::with_capacity(args.clips),
        frame_labels: Vec::new(),
    };
    let chunk = if args.long { 4 } else { 256 };
    let indices: Vec<u64> = (0..args.clips as u64).map(|i| i + offset).collect();
    for batch in indices.chunks(chunk) {
        let made: Vec<(String, Array3<f32>, usize, Vec<usize>)> = batch
            .par_iter()
            .map(|&index| {
                if args.long {
                    let seq = generator.sequence(index, args.frames);
                    let label = seq.labels[0];
                    (format!("synth-sequence-{index}"), seq.data, label, seq.labels)
                } else {
                    let clip = generator.clip_with_len(index, args.frames);
                    (format!("synth-clip-{index}"), clip.data, clip.label, Vec::new())
                }
            })
            .collect();
        for (name, data, label, frame_labels) in made {
            // (3, T, 25) is the (3, T, 25, 1) row in C order: the body axis has length 1.
            let data = data.as_standard_layout();
            writer.write(data.slice(s![.., .., ..]).as_slice().expect("standard layout"))?;
            labels.names.push(name);
            labels.labels.push(label);
            if args.long {
                labels.frame_labels.push(frame_labels);
            }
            bar.inc(1);
        }
    }
    writer.finish().with_context(|| format!("writing {}", data_path.display()))?;
    bar.finish_and_clear();
    let pkl = staged.path().join(format!("{}_label.pkl", args.prefix));
    let label_values: Vec<i64> = labels.labels.iter().map(|&l| l as i64).collect();
    npy::write_stgcn_labels(&pkl, &labels.names, &label_values)?;
    let json = staged.path().join(format!("{}_label.json", args.prefix));
    csgn_fs::write_atomic(&json, serde_json::to_string(&labels)?)?;
    let written = [&data_path, &pkl, &json].map(|p| staged.final_path(p));
    staged.commit()?;
    println!(
        "wrote {} {} of {} frames",
        args.clips,
        if args.long { "sequences" } else { "clips" },
        args.frames
    );
    for path in &written {
        println!("  {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cli, run};
    use clap::{CommandFactory, Parser};
    use std::path::Path;

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("csgn-cli-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn csgn(args: &[&str]) -> Result<()> {
        let mut argv = vec!["csgn"];
        argv.extend_from_slice(args);
        run(&Cli::try_parse_from(argv)?)
    }

    fn ntu_test_data() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../csgn-data/tests/data")
    }

    #[test]
    fn the_command_line_is_well_formed_and_documented() {
        Cli::command().debug_assert();
        let help = Cli::command()
            .find_subcommand_mut("data")
            .unwrap()
            .find_subcommand_mut("synth")
            .unwrap()
            .render_long_help();
        assert!(help.to_string().contains("Examples"));
    }

    #[test]
    fn synth_writes_readable_data_and_labels() {
        let dir = temp_dir("synth");
        let out = dir.to_str().unwrap();
        csgn(&["data", "synth", "--output", out, "--clips", "24", "--frames", "32", "--no-progress"])
            .unwrap();
        let dataset = stgcn::StgcnDataset::open_part(&dir, csgn_data::ntu::Part::Train).unwrap();
        assert_eq!(dataset.len(), 24);
        assert_eq!((dataset.n_frames(), dataset.n_joints(), dataset.n_bodies()), (32, 25, 1));
        assert_eq!(dataset.labels()[13], 1);
        let clip = SynthGenerator::new(SynthConfig::default(), 7).clip_with_len(5, 32);
        assert_eq!(dataset.sample(5).unwrap().slice(s![.., .., .., 0]), clip.data);
        csgn(&["data", "inspect", dir.join("train_data.npy").to_str().unwrap()]).unwrap();
        csgn(&["data", "inspect", dir.join("train_label.pkl").to_str().unwrap()]).unwrap();
        csgn(&["data", "inspect", dir.join("train_label.json").to_str().unwrap()]).unwrap();
        csgn(&[
            "data",
            "synth",
            "--output",
            out,
            "--clips",
            "2",
            "--frames",
            "400",
            "--long",
            "--clean",
            "--layout",
            "nctv",
            "--prefix",
            "long",
            "--no-progress",
        ])
        .unwrap();
        let (shape, _) = npy::read_npy(dir.join("long_data.npy")).unwrap();
        assert_eq!(shape, [2, 3, 400, 25]);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("long_label.json")).unwrap()).unwrap();
        assert_eq!(json["frame_labels"][1].as_array().unwrap().len(), 400);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn convert_ntu_and_inspect_every_kind_of_file() {
        let dir = temp_dir("convert");
        let input = ntu_test_data().join("ntu");
        csgn(&[
            "data",
            "convert-ntu",
            "--input",
            input.to_str().unwrap(),
            "--output",
            dir.to_str().unwrap(),
            "--max-frames",
            "48",
            "--no-progress",
        ])
        .unwrap();
        for part in ["xsub/train", "xsub/val", "xview/train", "xview/val"] {
            assert!(dir.join(format!("{part}_data.npy")).exists(), "{part}");
            assert!(dir.join(format!("{part}_label.pkl")).exists(), "{part}");
        }
        csgn(&["data", "inspect", dir.join("xsub/train_data.npy").to_str().unwrap()]).unwrap();
        csgn(&["data", "inspect", dir.join("xsub/train_label.json").to_str().unwrap()]).unwrap();
        let skeleton = input.join("S001C002P002R001A023.skeleton");
        csgn(&["data", "inspect", skeleton.to_str().unwrap()]).unwrap();
        csgn(&["data", "inspect", ntu_test_data().join("cmu_jumping_jacks.bvh").to_str().unwrap()]).unwrap();
        // Errors name the file.
        let bad = ntu_test_data().join("ntu-bad/non_numeric.skeleton");
        let error = format!("{:#}", csgn(&["data", "inspect", bad.to_str().unwrap()]).unwrap_err());
        assert!(error.contains("non_numeric.skeleton:8"), "{error}");
        let error = format!(
            "{:#}",
            csgn(&["data", "convert-ntu", "--input", "/no/such/dir", "--output", "x"]).unwrap_err()
        );
        assert!(error.contains("/no/such/dir"), "{error}");
        assert!(csgn(&["data", "inspect", "notes.txt"]).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_conversion_keeps_the_previous_dataset_whole() {
        // The reproducer: rerunning convert-ntu into a good output with one bad input file shrank
        // train_data.npy (its header still giving the old size) and kept the old label files.
        let dir = temp_dir("keep");
        let (input, output) = (dir.join("input"), dir.join("out"));
        std::fs::create_dir_all(&input).unwrap();
        for entry in std::fs::read_dir(ntu_test_data().join("ntu")).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(&path, input.join(path.file_name().unwrap())).unwrap();
        }
        let convert = || {
            csgn(&[
                "data",
                "convert-ntu",
                "--input",
                input.to_str().unwrap(),
                "--output",
                output.to_str().unwrap(),
                "--max-frames",
                "48",
                "--no-progress",
            ])
        };
        convert().unwrap();
        let files =
            ["xsub/train_data.npy", "xsub/train_label.pkl", "xsub/val_label.json", "xview/train_data.npy"];
        let before: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(output.join(f)).unwrap()).collect();
        std::fs::copy(
            ntu_test_data().join("ntu-bad/non_numeric.skeleton"),
            input.join("S001C001P001R001A001.skeleton"),
        )
        .unwrap();
        let error = format!("{:#}", convert().unwrap_err());
        assert!(error.contains("S001C001P001R001A001.skeleton"), "{error}");
        for (file, old) in files.iter().zip(&before) {
            assert_eq!(&std::fs::read(output.join(file)).unwrap(), old, "{file} changed");
        }
        assert!(!dir.join(".out.partial").exists(), "the staging folder is removed");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
