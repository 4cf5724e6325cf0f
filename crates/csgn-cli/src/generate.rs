//! `csgn sample`, `csgn predict`, `csgn complete` and `csgn interpolate`: using a trained run.

use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use csgn_data::synth::{SynthConfig, SynthGenerator};
use csgn_train::generate::{DEFAULT_EDGE_MARGIN, Model, Request, read_sequence_npy, write_npy};
use csgn_train::script::{Script, ScriptRecord};
use ndarray::Array3;

use crate::ranks::Ranks;

/// Where a given sequence comes from.
#[derive(Debug, Args)]
pub struct SequenceInput {
    /// A .npy file of float32, shape (C, T, V) or (N, C, T, V), in data units (metres for NTU).
    #[arg(long, value_name = "FILE", conflicts_with = "synthetic_clip")]
    pub input: Option<PathBuf>,
    /// Which sequence of an (N, C, T, V) file to use.
    #[arg(long, default_value_t = 0)]
    pub index: usize,
    /// Use clip INDEX of the synthetic NTU-25 dataset (seed 7, clean) instead of a file.
    #[arg(long, value_name = "INDEX")]
    pub synthetic_clip: Option<u64>,
    /// Frames of the synthetic clip.
    #[arg(long, default_value_t = 64)]
    pub synthetic_frames: usize,
}

impl SequenceInput {
    fn load(&self) -> Result<Array3<f32>> {
        match (&self.input, self.synthetic_clip) {
            (Some(path), _) => Ok(read_sequence_npy(path, self.index)?),
            (None, Some(clip)) => Ok(SynthGenerator::new(SynthConfig::clean(), 7)
                .clip_with_len(clip, self.synthetic_frames)
                .data),
            (None, None) => {
                bail!("give the observed sequence with --input FILE.npy or --synthetic-clip INDEX")
            }
        }
    }
}

/// How far beyond each end of a sequence the generator runs before the ends are cut off.
#[derive(Debug, Args)]
pub struct EdgeMarginArg {
    /// Latent steps (16 frames each) generated beyond each end of every sequence and cut off: the
    /// generator's zero padding makes the outermost frames shrink towards a point. 0 turns it off.
    #[arg(long, value_name = "STEPS", default_value_t = DEFAULT_EDGE_MARGIN)]
    pub edge_margin: usize,
}

/// The action a conditional model is asked for where no script gives one.
#[derive(Debug, Args)]
pub struct ClassArg {
    /// Conditional models: the action, by name or label (default: the mean of the classes).
    #[arg(long = "class", value_name = "CLASS")]
    pub class: Option<String>,
}

impl ClassArg {
    /// `model` asked for this class.
    fn apply(&self, model: Model, run_dir: &Path) -> Result<Model> {
        let Some(class) = &self.class else { return Ok(model) };
        if !model.is_conditional() {
            bail!(
                "{} is an unconditional model: --class needs one trained with model.classes",
                run_dir.display()
            );
        }
        let label = csgn_train::script::class_label(class, model.classes())?;
        Ok(model.with_class(Some(label))?)
    }
}

/// Generate skeleton sequences of any length from a trained run.
#[derive(Debug, Args)]
#[command(
    long_about = "Generate N sequences of any length from the GP latent prior through the trained generator, \
in data units (metres for NTU, relative to the first frame's spine base), written as a float32 .npy of \
shape (N, C, T, V). Long sequences are generated in overlapping windows, so memory stays bounded (five \
minutes at 30 fps is --frames 9000). The same --seed gives the same sequences.\n\nA conditional model \
(trained with model.classes) generates a requested action (--class) or follows a script of actions \
(--script), and writes each sequence's class beside the output (<out>.labels.txt) or the script's \
segments in frames (<out>.script.json).\n\nExamples:\n\n  \
csgn sample runs/tiny-synthetic --n 8 --frames 9000 --seed 3 --out samples.npy\n  \
csgn sample runs/conditional --class wave --n 8 --frames 300 --out waves.npy\n  \
csgn sample runs/conditional --script \"wave:5s,squat:3s,jump:4s\" --n 4 --out scripted.npy"
)]
pub struct SampleArgs {
    /// The run folder.
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// A checkpoint file (default: the newest of the run).
    #[arg(long, value_name = "FILE")]
    pub checkpoint: Option<PathBuf>,
    /// Number of sequences.
    #[arg(long, default_value_t = 4)]
    pub n: usize,
    /// Frames per sequence (a --script sets its own length).
    #[arg(long, default_value_t = 128)]
    pub frames: usize,
    /// Seed of the latent draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The edge margin.
    #[command(flatten)]
    pub margin: EdgeMarginArg,
    /// Conditional models: the action every sequence shows, by name or label (default: sequence i
    /// shows class i mod K).
    #[arg(long, value_name = "CLASS", conflicts_with = "script")]
    pub class: Option<String>,
    /// Conditional models: a script of actions, `wave:5s,squat:3s,jump:4s` (seconds at --fps, or
    /// frame counts without the `s`), or a JSON file `[{"class": "wave", "seconds": 5}, ...]`.
    #[arg(long, value_name = "SCRIPT")]
    pub script: Option<String>,
    /// Frame rate of the script's seconds.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Latent steps (16 frames each) over which each transition of a script is blended.
    #[arg(long, value_name = "STEPS", default_value_t = 2)]
    pub blend: usize,
    /// Output .npy file.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Continue the first frames of a sequence in K different ways.
#[derive(Debug, Args)]
#[command(
    long_about = "Probabilistic prediction (paper section 4): the inverse mapping H encodes the observed first \
frames into latent vectors, the GP prior conditioned on them draws the rest of the latent sequence, and \
G decodes it. Observed frames are used in whole blocks of 16. Writes (K, C, T, V) to --out and prints the \
mean absolute error on the observed frames.\n\nExample:\n\n  \
csgn predict runs/tiny-synthetic --synthetic-clip 3 --synthetic-frames 32 --frames 128 --k 5 --out pred.npy"
)]
pub struct PredictArgs {
    /// The run folder.
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// The observed sequence.
    #[command(flatten)]
    pub given: SequenceInput,
    /// Use only the first OBSERVED frames of the given sequence (default: all of it).
    #[arg(long)]
    pub observed: Option<usize>,
    /// Total frames of each continuation.
    #[arg(long, default_value_t = 128)]
    pub frames: usize,
    /// Number of continuations.
    #[arg(long, default_value_t = 4)]
    pub k: usize,
    /// Seed of the conditional latent draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The action of a conditional model.
    #[command(flatten)]
    pub class: ClassArg,
    /// The edge margin.
    #[command(flatten)]
    pub margin: EdgeMarginArg,
    /// Output .npy file.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Fill in a sequence around several observed frame ranges.
#[derive(Debug, Args)]
#[command(
    long_about = "Action completion (paper section 4): keep the frames in the --keep ranges of the given \
sequence and fill everything else, K ways. Ranges are START:END in frames (END exclusive), e.g. \
--keep 0:16 --keep 48:64; each is used in whole aligned blocks of 16 frames. Writes (K, C, T, V) and prints \
the error on the kept frames.\n\nExample:\n\n  \
csgn complete runs/tiny-synthetic --synthetic-clip 5 --keep 0:16 --keep 48:64 --k 3 --out filled.npy"
)]
pub struct CompleteArgs {
    /// The run folder.
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// The sequence (its length must be a multiple of 16).
    #[command(flatten)]
    pub given: SequenceInput,
    /// A kept frame range START:END (repeat for several).
    #[arg(long = "keep", value_name = "START:END", required = true)]
    pub keep: Vec<String>,
    /// Number of completions.
    #[arg(long, default_value_t = 4)]
    pub k: usize,
    /// Seed of the conditional latent draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The action of a conditional model.
    #[command(flatten)]
    pub class: ClassArg,
    /// The edge margin.
    #[command(flatten)]
    pub margin: EdgeMarginArg,
    /// Output .npy file.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Interpolate between two sequences in latent space.
#[derive(Debug, Args)]
#[command(
    long_about = "Latent interpolation: H encodes sequences A and B (same length, a multiple of 16) and G decodes \
(1 - a) H(A) + a H(B) for STEPS values of a from 0 to 1. Writes (STEPS, C, T, V).\n\nExample:\n\n  \
csgn interpolate runs/tiny-synthetic --a-synthetic 0 --b-synthetic 1 --steps 5 --out interp.npy"
)]
pub struct InterpolateArgs {
    /// The run folder.
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// Sequence A as a .npy file.
    #[arg(long, value_name = "FILE")]
    pub a: Option<PathBuf>,
    /// Sequence B as a .npy file.
    #[arg(long, value_name = "FILE")]
    pub b: Option<PathBuf>,
    /// Sequence A as a synthetic clip index.
    #[arg(long, value_name = "INDEX", conflicts_with = "a")]
    pub a_synthetic: Option<u64>,
    /// Sequence B as a synthetic clip index.
    #[arg(long, value_name = "INDEX", conflicts_with = "b")]
    pub b_synthetic: Option<u64>,
    /// Frames of synthetic clips.
    #[arg(long, default_value_t = 64)]
    pub synthetic_frames: usize,
    /// Number of interpolation steps (both ends included).
    #[arg(long, default_value_t = 5)]
    pub steps: usize,
    /// The action of a conditional model.
    #[command(flatten)]
    pub class: ClassArg,
    /// Output .npy file.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

fn load_model(run_dir: &Path, checkpoint: Option<&Path>, margin: Option<&EdgeMarginArg>) -> Result<Model> {
    load_model_quietly(run_dir, checkpoint, margin, false)
}

/// [`load_model`], without the warnings about skipped checkpoints when `quiet` (the ranks other
/// than 0 of a split run).
fn load_model_quietly(
    run_dir: &Path,
    checkpoint: Option<&Path>,
    margin: Option<&EdgeMarginArg>,
    quiet: bool,
) -> Result<Model> {
    let model = Model::load(run_dir, checkpoint)
        .with_context(|| format!("cannot load the trained model of {}", run_dir.display()))?;
    for (path, reason) in model.skipped_checkpoints().iter().filter(|_| !quiet) {
        eprintln!("warning: skipped the unreadable checkpoint {}: {reason}", path.display());
    }
    Ok(match margin {
        Some(margin) => model.with_edge_margin(margin.edge_margin),
        None => model,
    })
}

/// Runs `csgn sample`. Under `mpirun -np K` (feature `mpi`) every rank generates a block of the
/// sequences and rank 0 writes the files, the same bytes as one process.
pub fn run_sample(args: &SampleArgs) -> Result<()> {
    if csgn_train::baselines::is_baseline_run(&args.run_dir) {
        crate::train::baselines_on_one_rank("sample")?;
        return run_sample_baseline(args);
    }
    let ranks = Ranks::start()?;
    let leader = ranks.is_leader();
    let model = load_model_quietly(&args.run_dir, args.checkpoint.as_deref(), Some(&args.margin), !leader)?;
    if args.frames == 0 || args.n == 0 {
        bail!("--n and --frames must be at least 1");
    }
    let request = sample_request(&model, args)?;
    let bar = csgn_train::progress::Progress::new("csgn sample", "sequences", args.n as u64, leader);
    let comm = ranks.communicator();
    model.sample_requested_to_npy_on(
        comm.as_ref(),
        &args.out,
        args.n,
        args.frames,
        args.seed,
        &request,
        |done| bar.set_position(done as u64),
    )?;
    bar.finish();
    if !leader {
        return Ok(());
    }
    let frames = request.frames(args.frames);
    let split =
        if ranks.size() > 1 { format!(" (split over {} MPI ranks)", ranks.size()) } else { String::new() };
    eprintln!("csgn sample: wrote {} sequences of {frames} frames to {}{split}", args.n, args.out.display());
    if let Some(labels) = model.requested_labels(args.n, &request) {
        let path = args.out.with_extension("labels.txt");
        let text: String = labels.iter().map(|&l| format!("{}\n", model.classes()[l])).collect();
        csgn_fs::write_atomic(&path, &text)?;
        eprintln!("csgn sample: the class of every sequence is in {}", path.display());
    }
    if let Request::Script { script, blend_steps } = &request {
        let path = ScriptRecord::beside(&args.out);
        ScriptRecord::of(script, *blend_steps, args.fps).write(&path)?;
        eprintln!("csgn sample: the script's segments (in frames) are in {}", path.display());
    }
    Ok(())
}

/// What `csgn sample` asks the model for: a class, a script (its text or a JSON file), or any motion.
fn sample_request(model: &Model, args: &SampleArgs) -> Result<Request> {
    if (args.class.is_some() || args.script.is_some()) && !model.is_conditional() {
        bail!(
            "{} is an unconditional model: --class and --script need one trained with model.classes",
            args.run_dir.display()
        );
    }
    if let Some(class) = &args.class {
        return Ok(Request::Class(csgn_train::script::class_label(class, model.classes())?));
    }
    let Some(script) = &args.script else { return Ok(Request::Any) };
    let path = Path::new(script);
    let text = if script.trim_start().starts_with('[') || !path.is_file() {
        script.clone()
    } else {
        std::fs::read_to_string(path).with_context(|| format!("cannot read the script {}", path.display()))?
    };
    let script = Script::parse(&text, args.fps, model.classes())?;
    Ok(Request::Script { script, blend_steps: args.blend })
}

/// `csgn sample` on a baseline run: seeds are the first frames of training clips drawn with --seed;
/// --out receives the generated frames after each seed and `<out>.seeds.npy` the seeds.
fn run_sample_baseline(args: &SampleArgs) -> Result<()> {
    use csgn_train::baselines::BaselineModel;
    let model = match &args.checkpoint {
        Some(checkpoint) => BaselineModel::load_checkpoint(&args.run_dir, checkpoint),
        None => BaselineModel::load(&args.run_dir),
    }
    .with_context(|| format!("cannot load the baseline run {}", args.run_dir.display()))?;
    if args.frames == 0 || args.n == 0 {
        bail!("--n and --frames must be at least 1");
    }
    let (seeds, generated) = model.sample(args.n, args.frames, args.seed)?;
    write_npy(&args.out, &generated)?;
    let seeds_path = args.out.with_extension("seeds.npy");
    write_npy(&seeds_path, &seeds)?;
    eprintln!(
        "csgn sample: {} wrote {} sequences of {} frames (after {}-frame training seeds, in {}) to {}",
        model.kind().paper_name(),
        args.n,
        generated.shape()[2],
        seeds.shape()[2],
        seeds_path.display(),
        args.out.display()
    );
    Ok(())
}

/// Runs `csgn predict`.
pub fn run_predict(args: &PredictArgs) -> Result<()> {
    let model = args.class.apply(load_model(&args.run_dir, None, Some(&args.margin))?, &args.run_dir)?;
    let mut given = args.given.load()?;
    if let Some(observed) = args.observed {
        if observed == 0 || observed > given.shape()[1] {
            bail!("--observed {observed} must be between 1 and the sequence length {}", given.shape()[1]);
        }
        given = given.slice_move(ndarray::s![.., ..observed, ..]);
    }
    let result = model.predict(given.view(), args.frames, args.k, args.seed)?;
    write_npy(&args.out, &result.samples)?;
    eprintln!(
        "csgn predict: {} continuations of {} frames written to {}; observed {} frames, mean abs error on them {:.4} data units",
        args.k,
        result.samples.shape()[2],
        args.out.display(),
        result.observed_frames.len(),
        result.observed_error
    );
    Ok(())
}

/// Parses `START:END`.
pub fn parse_range(text: &str) -> Result<Range<usize>> {
    let (a, b) = text.split_once(':').with_context(|| format!("range `{text}` is not START:END"))?;
    let start: usize =
        a.trim().parse().with_context(|| format!("range `{text}`: START is not a frame number"))?;
    let end: usize =
        b.trim().parse().with_context(|| format!("range `{text}`: END is not a frame number"))?;
    if end <= start {
        bail!("range `{text}`: END must be larger than START");
    }
    Ok(start..end)
}

/// Runs `csgn complete`.
pub fn run_complete(args: &CompleteArgs) -> Result<()> {
    let model = args.class.apply(load_model(&args.run_dir, None, Some(&args.margin))?, &args.run_dir)?;
    let given = args.given.load()?;
    let ranges = args.keep.iter().map(|r| parse_range(r)).collect::<Result<Vec<_>>>()?;
    let result = model.complete(given.view(), &ranges, args.k, args.seed)?;
    write_npy(&args.out, &result.samples)?;
    eprintln!(
        "csgn complete: {} completions written to {}; kept {} frames, mean abs error on them {:.4} data units",
        args.k,
        args.out.display(),
        result.observed_frames.len(),
        result.observed_error
    );
    Ok(())
}

/// Runs `csgn interpolate`.
pub fn run_interpolate(args: &InterpolateArgs) -> Result<()> {
    let model = args.class.apply(load_model(&args.run_dir, None, None)?, &args.run_dir)?;
    let synth = SynthGenerator::new(SynthConfig::clean(), 7);
    let pick = |file: &Option<PathBuf>, clip: Option<u64>, name: &str| -> Result<Array3<f32>> {
        match (file, clip) {
            (Some(path), _) => Ok(read_sequence_npy(path, 0)?),
            (None, Some(i)) => Ok(synth.clip_with_len(i, args.synthetic_frames).data),
            (None, None) => bail!("give sequence {name} with --{name} FILE.npy or --{name}-synthetic INDEX"),
        }
    };
    let a = pick(&args.a, args.a_synthetic, "a")?;
    let b = pick(&args.b, args.b_synthetic, "b")?;
    let out = model.interpolate(a.view(), b.view(), args.steps)?;
    write_npy(&args.out, &out)?;
    eprintln!("csgn interpolate: {} sequences written to {}", args.steps, args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_range;

    #[test]
    fn ranges_parse_with_clear_errors() {
        assert_eq!(parse_range("16:48").unwrap(), 16..48);
        for bad in ["16", "a:4", "8:4"] {
            let err = parse_range(bad).unwrap_err().to_string();
            assert!(err.contains(bad), "{err}");
        }
    }
}
