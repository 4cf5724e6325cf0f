//! ST-GCN's preprocessed NTU files (`{train,val}_data.npy` of shape `(N, 3, T, 25, M)` with
//! `{train,val}_label.pkl`), read memory-mapped, and the import of a directory of raw `.skeleton`
//! files into that layout plus this crate's own documented label file.
//!
//! # The `csgn-ntu/1` label file
//! Next to every `{part}_data.npy` the importer writes `{part}_label.pkl` (ST-GCN's pickle of
//! `(names, labels)`, whose names are the source file names with their `.skeleton` suffix, as
//! ST-GCN's `tools/ntu_gendata.py` stores them; [`StgcnDataset`] gives the sample names without it,
//! for these files and for older ones written without the suffix alike) and `{part}_label.json`, a
//! JSON object with: `format` (`"csgn-ntu/1"`), `benchmark` (`"xsub"`/`"xview"`), `part`
//! (`"train"`/`"val"`), `max_frames`, `max_bodies`, `body_order` (`"file"`/`"motion"`), and per
//! sample (same order as the `.npy` rows): `names` (the sample names without the suffix), `labels`
//! (0-based), `frames` (frame count of the source file, before padding or truncation) and `bodies`
//! (the largest body count in any frame).

use std::path::{Path, PathBuf};

use ndarray::{Array3, Array4, ArrayView5, s};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::npy::{self, MmapNpy, NpyWriter};
use crate::ntu::{self, Benchmark, BodyOrder, NtuName, NtuSkeleton, Part};

/// A memory-mapped ST-GCN data file with its labels.
#[derive(Debug)]
pub struct StgcnDataset {
    data: MmapNpy,
    names: Vec<String>,
    labels: Vec<usize>,
}

impl StgcnDataset {
    /// Opens `data.npy` (shape `(N, 3, T, V, M)`, float32) memory-mapped, with `label.pkl`. The
    /// names are the sample names, without the `.skeleton` suffix of ST-GCN's label files.
    pub fn open(data_path: impl AsRef<Path>, label_path: impl AsRef<Path>) -> Result<StgcnDataset> {
        let data = MmapNpy::open(data_path.as_ref())?;
        if data.shape().len() != 5 || data.shape()[1] != 3 {
            return Err(DataError::format(
                data_path.as_ref(),
                format!("shape {:?} is not (N, 3, T, V, M)", data.shape()),
            ));
        }
        let (mut names, labels) = npy::read_stgcn_labels(label_path.as_ref())?;
        // ST-GCN's pickles hold file names (`S001C001P001R001A001.skeleton`); older csgn files the
        // bare sample names: both give the sample names.
        for name in &mut names {
            if let Some(stem) = name.strip_suffix(".skeleton") {
                *name = stem.to_string();
            }
        }
        if names.len() != data.n_rows() {
            return Err(DataError::format(
                label_path.as_ref(),
                format!(
                    "{} labels for the {} samples of {}",
                    names.len(),
                    data.n_rows(),
                    data_path.as_ref().display()
                ),
            ));
        }
        let labels = labels
            .into_iter()
            .enumerate()
            .map(|(i, l)| {
                usize::try_from(l).map_err(|_| {
                    DataError::format(label_path.as_ref(), format!("label {l} of sample {i} is negative"))
                })
            })
            .collect::<Result<Vec<usize>>>()?;
        Ok(StgcnDataset { data, names, labels })
    }

    /// Opens `{dir}/{part}_data.npy` with `{dir}/{part}_label.pkl` (ST-GCN's names).
    pub fn open_part(dir: impl AsRef<Path>, part: Part) -> Result<StgcnDataset> {
        let dir = dir.as_ref();
        let prefix = part.file_prefix();
        StgcnDataset::open(dir.join(format!("{prefix}_data.npy")), dir.join(format!("{prefix}_label.pkl")))
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Frames per sample (`T`, 300 in ST-GCN's files).
    pub fn n_frames(&self) -> usize {
        self.data.shape()[2]
    }

    /// Joints per body (`V`).
    pub fn n_joints(&self) -> usize {
        self.data.shape()[3]
    }

    /// Body slots per sample (`M`).
    pub fn n_bodies(&self) -> usize {
        self.data.shape()[4]
    }

    /// The sample names (`S001C001P001R001A001`, whether or not the label file has the suffix).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The 0-based labels.
    pub fn labels(&self) -> &[usize] {
        &self.labels
    }

    /// Sample `idx`, shape `(3, T, V, M)`.
    pub fn sample(&self, idx: usize) -> Result<Array4<f32>> {
        let values = self.data.read_row(idx)?;
        let shape = (3, self.n_frames(), self.n_joints(), self.n_bodies());
        Ok(Array4::from_shape_vec(shape, values).expect("row length matches the shape"))
    }

    /// Body slot `body` of sample `idx`, shape `(3, T, V)`, truncated after its last non-zero frame
    /// (ST-GCN's zero padding removed).
    pub fn body(&self, idx: usize, body: usize) -> Result<Array3<f32>> {
        if body >= self.n_bodies() {
            return Err(DataError::invalid(
                "StgcnDataset::body",
                format!("body slot {body} of {} in {}", self.n_bodies(), self.data.path().display()),
            ));
        }
        let sample = self.sample(idx)?;
        let one = sample.slice(s![.., .., .., body]);
        let valid = crate::preprocess::valid_frames(one);
        Ok(one.slice(s![.., ..valid, ..]).to_owned())
    }
}

/// Samples `(N, C, T, V)` read from a float32 or float64 `.npy` file, with a note on what was done to a
/// file of another layout: an `(N, C, T, V, M)` file (ST-GCN's layout, as `csgn data convert-ntu`
/// writes it) gives body 0 of every sample without its zero padding, all cut to the shortest such
/// length of at least `min_frames`; samples shorter than `min_frames` are left out. What `csgn eval`
/// scores.
pub fn read_samples(path: &Path, min_frames: usize) -> Result<(Array4<f32>, Option<String>)> {
    if !path.is_file() {
        return Err(DataError::format(path, "the samples file does not exist"));
    }
    let (shape, values) = npy::read_npy(path)?;
    let wrong = |e: ndarray::ShapeError| DataError::format(path, format!("shape {shape:?}: {e}"));
    match shape[..] {
        [n, c, t, v] => Ok((Array4::from_shape_vec((n, c, t, v), values).map_err(wrong)?, None)),
        [n, c, t, v, m] => {
            let all = ndarray::Array5::from_shape_vec((n, c, t, v, m), values).map_err(wrong)?;
            let bodies: Vec<Array3<f32>> =
                bodies_of(all.view(), 0)?.into_iter().filter(|b| b.shape()[1] >= min_frames).collect();
            let Some(len) = bodies.iter().map(|b| b.shape()[1]).min() else {
                return Err(DataError::format(
                    path,
                    format!(
                        "no sample of shape {shape:?} has {min_frames} frames in body 0 after its zero padding"
                    ),
                ));
            };
            let mut out = Array4::zeros((bodies.len(), c, len, v));
            for (k, body) in bodies.iter().enumerate() {
                out.slice_mut(s![k, .., .., ..]).assign(&body.slice(s![.., ..len, ..]));
            }
            let note = format!(
                "{} is (N, C, T, V, M) = {shape:?}: scoring body 0 of {} samples, zero padding removed and \
                 cut to {len} frames each ({} samples shorter than {min_frames} frames left out)",
                path.display(),
                bodies.len(),
                n - bodies.len()
            );
            Ok((out, Some(note)))
        }
        _ => Err(DataError::format(
            path,
            format!("samples have shape {shape:?}, expected (N, C, T, V) or (N, C, T, V, M)"),
        )),
    }
}

/// Body slot `body` of every sample of an `(N, C, T, V, M)` array (the layout of ST-GCN's data
/// files), each cut after its last non-zero frame (ST-GCN's zero padding removed), as
/// [`StgcnDataset::body`] reads one sample. Fails when `body` is not a slot.
pub fn bodies_of(data: ArrayView5<'_, f32>, body: usize) -> Result<Vec<Array3<f32>>> {
    let n_bodies = data.shape()[4];
    if body >= n_bodies {
        return Err(DataError::invalid("stgcn::bodies_of", format!("body slot {body} of {n_bodies}")));
    }
    Ok(data
        .outer_iter()
        .map(|sample| {
            let one = sample.slice(s![.., .., .., body]);
            let valid = crate::preprocess::valid_frames(one);
            one.slice(s![.., ..valid, ..]).to_owned()
        })
        .collect())
}

/// The per-part label file of this crate's format (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelFile {
    /// Always `"csgn-ntu/1"`.
    pub format: String,
    /// `"xsub"` or `"xview"`.
    pub benchmark: String,
    /// `"train"` or `"val"`.
    pub part: String,
    /// `T` of the data file.
    pub max_frames: usize,
    /// `M` of the data file.
    pub max_bodies: usize,
    /// `"file"` or `"motion"`.
    pub body_order: String,
    /// Sample names.
    pub names: Vec<String>,
    /// 0-based labels.
    pub labels: Vec<usize>,
    /// Frames of each source file.
    pub frames: Vec<usize>,
    /// Largest body count of each source file.
    pub bodies: Vec<usize>,
}

impl LabelFile {
    /// Reads a `{part}_label.json`.
    pub fn read(path: impl AsRef<Path>) -> Result<LabelFile> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, "read", e))?;
        let file: LabelFile = serde_json::from_str(&text)
            .map_err(|e| DataError::format(path, format!("not a csgn-ntu/1 label file: {e}")))?;
        if file.format != "csgn-ntu/1" {
            return Err(DataError::format(path, format!("format `{}` is not csgn-ntu/1", file.format)));
        }
        Ok(file)
    }
}

/// Settings of [`import_ntu`].
#[derive(Debug, Clone, PartialEq)]
pub struct ImportConfig {
    /// The benchmarks to write (one folder each: `xsub`, `xview`).
    pub benchmarks: Vec<Benchmark>,
    /// `T`: frames per sample (zero-padded or truncated); ST-GCN uses 300.
    pub max_frames: usize,
    /// `M`: body slots per sample; ST-GCN uses 2.
    pub max_bodies: usize,
    /// How bodies fill the slots.
    pub body_order: BodyOrder,
    /// Skip the samples of [`ntu::missing_skeletons`] (the convention).
    pub skip_missing: bool,
    /// Files parsed in parallel per batch (bounds the memory in use).
    pub chunk: usize,
}

impl Default for ImportConfig {
    fn default() -> Self {
        ImportConfig {
            benchmarks: vec![Benchmark::CrossSubject, Benchmark::CrossView],
            max_frames: 300,
            max_bodies: 2,
            body_order: BodyOrder::Motion,
            skip_missing: true,
            chunk: 64,
        }
    }
}

/// What [`import_ntu`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSummary {
    /// Files converted.
    pub n_samples: usize,
    /// Every file written.
    pub written: Vec<PathBuf>,
    /// Samples whose frame count exceeded `max_frames` and were truncated.
    pub truncated: usize,
}

/// A converted file: its name, its `(3, T, 25, M)` array, its frame count and largest body count.
type ParsedSample = (NtuName, Array4<f32>, usize, usize);

struct PartOutput {
    benchmark: Benchmark,
    part: Part,
    writer: NpyWriter,
    labels: LabelFile,
}

/// Converts every `.skeleton` file of `input_dir` into `{output_dir}/{xsub,xview}/{train,val}_data.npy`
/// (`(N, 3, max_frames, 25, max_bodies)` float32), `{part}_label.pkl` (names with the `.skeleton`
/// suffix, like ST-GCN's) and `{part}_label.json`,
/// parsing files in parallel with rayon and streaming the arrays to disk (memory stays bounded by
/// `chunk` samples). `progress` is called with the number of files done so far, from one thread.
pub fn import_ntu(
    input_dir: &Path,
    output_dir: &Path,
    config: &ImportConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ImportSummary> {
    if config.benchmarks.is_empty() || config.max_frames == 0 || config.max_bodies == 0 || config.chunk == 0 {
        return Err(DataError::invalid("import_ntu", format!("nothing to write with {config:?}")));
    }
    let files = ntu::list_skeleton_files(input_dir, config.skip_missing)?;
    if files.is_empty() {
        return Err(DataError::invalid(
            "import_ntu",
            format!("{}: no .skeleton files (named SsssCcccPpppRrrrAaaa.skeleton)", input_dir.display()),
        ));
    }
    let order_name = match config.body_order {
        BodyOrder::FileOrder => "file",
        BodyOrder::Motion => "motion",
    };
    let mut outputs = Vec::new();
    let mut written = Vec::new();
    for &benchmark in &config.benchmarks {
        let dir = output_dir.join(benchmark.dir_name());
        std::fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, "create directory", e))?;
        for part in [Part::Train, Part::Val] {
            let n = files.iter().filter(|(_, name)| name.part(benchmark) == part).count();
            let path = dir.join(format!("{}_data.npy", part.file_prefix()));
            let writer = NpyWriter::create(&path, &[n, 3, config.max_frames, 25, config.max_bodies])?;
            written.push(path);
            outputs.push(PartOutput {
                benchmark,
                part,
                writer,
                labels: LabelFile {
                    format: "csgn-ntu/1".into(),
                    benchmark: benchmark.dir_name().into(),
                    part: part.file_prefix().into(),
                    max_frames: config.max_frames,
                    max_bodies: config.max_bodies,
                    body_order: order_name.into(),
                    names: Vec::new(),
                    labels: Vec::new(),
                    frames: Vec::new(),
                    bodies: Vec::new(),
                },
            });
        }
    }
    let mut done = 0;
    let mut truncated = 0;
    for chunk in files.chunks(config.chunk) {
        let parsed: Vec<Result<ParsedSample>> = chunk
            .par_iter()
            .map(|(path, name)| {
                let skeleton = NtuSkeleton::read(path)?;
                let array = skeleton.to_array(config.max_frames, config.max_bodies, config.body_order);
                Ok((*name, array, skeleton.n_frames(), skeleton.max_bodies()))
            })
            .collect();
        for item in parsed {
            let (name, array, n_frames, n_bodies) = item?;
            if n_frames > config.max_frames {
                truncated += 1;
            }
            let values = array.as_standard_layout();
            let values = values.as_slice().expect("standard layout");
            for output in outputs.iter_mut().filter(|o| name.part(o.benchmark) == o.part) {
                output.writer.write(values)?;
                output.labels.names.push(name.to_string());
                output.labels.labels.push(name.label());
                output.labels.frames.push(n_frames);
                output.labels.bodies.push(n_bodies);
            }
            done += 1;
        }
        progress(done, files.len());
    }
    for output in outputs {
        output.writer.finish()?;
        let dir = output_dir.join(output.benchmark.dir_name());
        let prefix = output.part.file_prefix();
        let pkl = dir.join(format!("{prefix}_label.pkl"));
        let labels: Vec<i64> = output.labels.labels.iter().map(|&l| l as i64).collect();
        let file_names: Vec<String> = output.labels.names.iter().map(|n| format!("{n}.skeleton")).collect();
        npy::write_stgcn_labels(&pkl, &file_names, &labels)?;
        let json = dir.join(format!("{prefix}_label.json"));
        let text = serde_json::to_string(&output.labels).expect("label file serialises");
        csgn_fs::write_atomic(&json, text)?;
        written.push(pkl);
        written.push(json);
    }
    Ok(ImportSummary { n_samples: files.len(), written, truncated })
}
