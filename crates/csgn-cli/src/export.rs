//! `csgn export`: mmd46 quaternion sequences (generated or real) as MikuMikuDance VMD motions or BVH.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use csgn_data::npy;
use csgn_mmd::{BvhOptions, Mmd46Rig, PmdModel, mmd46_to_bvh, mmd46_to_vmd};
use ndarray::Array2;

/// The long help of `csgn export`.
const EXPORT_HELP: &str = "Write mmd46 quaternion sequences as files MikuMikuDance and Blender load.\n\n\
INPUT is either what `csgn sample` writes for a model trained on MMD data, float32 (N, 4, T, 46) \
(quaternion channels x, y, z, w; T frames; the 46 mmd46 joints), or one converted motion \
NAME.quat.npy of `csgn data convert-mmd`, float32 (4, 46, T). Every quaternion is normalised to \
unit length first (a generator's output is only close to unit length).\n\n  \
--to vmd  a VMD motion for the model M.pmd: one key per mmd46 bone per frame (30 fps) with linear \
curves and the model's own bone names; the legs are given by rotations, so an IK key switches the \
model's IK off. Bones outside mmd46 stay at rest.\n  \
--to bvh  BVH with the mmd46 hierarchy and the model's rest offsets (MMD units; --scale to change), \
rotations as ZXY Euler angles, 30 fps.\n\n\
Generated samples carry no root trajectory: the centre stays at its rest position unless --centre \
gives a (3, T) trajectory (NAME.centre.npy of a converted motion). Files land in DIR as \
STEM_N.vmd or STEM_N.bvh, one per sequence (or only sequence N with --index N).\n\n\
Examples:\n\n  csgn export --to vmd --input samples.npy --model mei.pmd --out dances/\n  \
csgn export --to bvh --input samples.npy --model mei.pmd --out dances/ --index 3\n  \
csgn export --to vmd --input data/mei/mei_bye.quat.npy --centre data/mei/mei_bye.centre.npy --model mei.pmd --out back/";

/// The output format of `csgn export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportFormat {
    /// A MikuMikuDance motion (.vmd) for the given model.
    Vmd,
    /// A BVH file with the mmd46 hierarchy.
    Bvh,
}

/// Arguments of `csgn export`.
#[derive(Debug, Args)]
#[command(long_about = EXPORT_HELP)]
pub struct ExportArgs {
    /// The output format.
    #[arg(long, value_enum)]
    pub to: ExportFormat,
    /// The sequences: float32 (N, 4, T, 46) from `csgn sample`, or (4, 46, T) from `csgn data convert-mmd`.
    #[arg(long, value_name = "SAMPLES.npy")]
    pub input: PathBuf,
    /// The MMD model (.pmd) that gives bone names and rest offsets.
    #[arg(long, value_name = "M.pmd")]
    pub model: PathBuf,
    /// The folder to write into (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Export only sequence N (0-based) of a (N, 4, T, 46) file.
    #[arg(long, value_name = "N")]
    pub index: Option<usize>,
    /// A float32 (3, T) centre trajectory (right-handed model units) for every exported sequence.
    #[arg(long, value_name = "FILE.npy")]
    pub centre: Option<PathBuf>,
    /// BVH only: multiplies every offset and position (1 keeps MMD units, about 8 cm each).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
}

/// Runs `csgn export`.
pub fn run_export(args: &ExportArgs) -> Result<()> {
    let model = PmdModel::read_file(&args.model)?;
    let rig = Mmd46Rig::new(&model)
        .with_context(|| format!("binding the mmd46 joints to {}", args.model.display()))?;
    let sequences = csgn_mmd::read_mmd46_sequences(&args.input)?;
    let chosen: Vec<usize> = match args.index {
        Some(index) if index >= sequences.len() => {
            bail!("--index {index}: {} holds {} sequences", args.input.display(), sequences.len())
        }
        Some(index) => vec![index],
        None => (0..sequences.len()).collect(),
    };
    let centre = match &args.centre {
        Some(path) => {
            let (shape, values) =
                npy::read_npy(path).with_context(|| format!("cannot read the centre {}", path.display()))?;
            let [3, t] = shape[..] else {
                bail!("{}: centre has shape {shape:?}, expected (3, T)", path.display());
            };
            Some(Array2::from_shape_vec((3, t), values)?)
        }
        None => None,
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let stem = args.input.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = stem.trim_end_matches(".npy").trim_end_matches(".quat").to_string();
    for seq_idx in chosen {
        let quaternions = &sequences[seq_idx];
        let n_frames = quaternions.shape()[1];
        if let Some(centre) = &centre
            && centre.shape()[1] != n_frames
        {
            bail!(
                "{}: the centre has {} frames, sequence {seq_idx} of {} has {n_frames}",
                args.centre.as_ref().map_or(String::new(), |p| p.display().to_string()),
                centre.shape()[1],
                args.input.display()
            );
        }
        let extension = match args.to {
            ExportFormat::Vmd => "vmd",
            ExportFormat::Bvh => "bvh",
        };
        let path = args.out.join(format!("{stem}_{seq_idx}.{extension}"));
        match args.to {
            ExportFormat::Vmd => {
                let motion = mmd46_to_vmd(&rig, quaternions.view(), centre.as_ref().map(|c| c.view()))?;
                motion.write_file(&path)?;
            }
            ExportFormat::Bvh => {
                let centre = centre.clone().unwrap_or_else(|| rig.rest_centre(n_frames));
                let options = BvhOptions { scale: args.scale, ..BvhOptions::default() };
                let text = mmd46_to_bvh(&rig, quaternions.view(), centre.view(), &options)?;
                csgn_fs::write_atomic(&path, text)?;
            }
        }
        println!("wrote {} ({n_frames} frames)", path.display());
    }
    Ok(())
}
