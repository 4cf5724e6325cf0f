//! `csgn render`: animated GIFs, frame strips and HTML players of skeleton sequences (csgn-viz).

use std::ops::Range;
use std::path::{Path, PathBuf};

use super::eval::skeleton_by_name;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use csgn_mmd::read_positions;
use csgn_train::script::ScriptRecord;
use csgn_viz::gif::{GifOptions, write_gif};
use csgn_viz::html::{PlayerOptions, write_player};
use csgn_viz::strip::{StripOptions, write_strip_png};
use csgn_viz::{Camera, Panel, Projection, UpAxis, ViewMode};
use ndarray::Array3;

/// The long help of `csgn render`.
pub const RENDER_HELP: &str = "Draw skeleton sequences: an animated GIF of a grid of panels, a PNG strip of \
frames over time (one row per sequence, like the paper's Figure 6), or one self-contained HTML page that \
plays them (play/pause, scrub, speed, drag to orbit, auto-orbit; no network access). The output kind \
follows the extension of --out: .gif, .png or .html.\n\n\
Each --input is a float32 or float64 .npy in data units (metres for NTU): (N, C, T, V) as `csgn sample` \
and `csgn data convert-bvh` write, one (C, T, V) sequence, or (N, C, T, V, M) as `csgn data convert-ntu` \
writes (body 0 of each sample is drawn, its zero padding removed). --n takes the first N sequences of each file; give --input several times to put \
real and generated side by side, and name them with --labels (one per file, comma-separated). A file \
that `csgn sample --class` of a conditional model wrote has its classes beside it (<file>.labels.txt); \
each panel's name then says its class, and a file that `csgn sample --script` wrote has its script \
beside it (<file>.script.json): the GIF and the HTML player then name each frame's current action. C = 3 is joint positions. C = 4 is mmd46 local quaternions (x, y, z, w), turned into positions by forward \
kinematics with the rest offsets of --model M.pmd and the centre at its rest position; (4, 46, T) and \
(3, 46, T) files of `csgn data convert-mmd` work too. NaN coordinates are drawn as missing joints.\n\n\
The camera orbits the data: --camera AZ,EL in degrees (default: 180,10 for NTU, the Kinect's own view; \
0,10 for mmd46, the model's front). --view frames the panels: per-panel fits each panel to its own whole \
sequence; follow keeps each panel's camera on its root joint (smoothed over a second), scaled to the \
figure itself, so a walking figure stays large; shared is one fit over every panel and frame, for comparing \
positions (a figure that travels, or panels metres apart, come out small); auto (the default) follows a \
panel whose root travels further than the figure's height and fits the others per panel. The HTML \
player's panels grow to fill the window. Long sequences are subsampled to at most --max-frames frames \
(the GIF says so on the terminal).\n\n\
Examples:\n\n  \
csgn render --input samples.npy --skeleton ntu25 --out samples.gif\n  \
csgn render --input real.npy --input samples.npy --labels real,generated --n 2 --out strip.png\n  \
csgn render --input samples.npy --out player.html --frames 0:900\n  \
csgn render --input real.npy --input samples.npy --view shared --out positions.gif\n  \
csgn render --input mmd_samples.npy --skeleton mmd46 --model mei.pmd --out dance.gif --camera 30,15";

/// The data's up axis on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum UpArg {
    /// +y is up (NTU, mmd46).
    Y,
    /// +z is up.
    Z,
    /// -y is up (image-like coordinates).
    NegY,
}

/// How the camera frames the panels on the command line (csgn-viz's [`ViewMode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ViewArg {
    /// One fit over every panel and frame (for comparing positions).
    Shared,
    /// Each panel fitted to its own whole sequence.
    PerPanel,
    /// Each panel's camera follows its root joint, scaled to the figure.
    Follow,
    /// Follow a panel whose root travels further than the figure's height, per-panel otherwise.
    Auto,
}

impl From<ViewArg> for ViewMode {
    fn from(view: ViewArg) -> ViewMode {
        match view {
            ViewArg::Shared => ViewMode::Shared,
            ViewArg::PerPanel => ViewMode::PerPanel,
            ViewArg::Follow => ViewMode::Follow,
            ViewArg::Auto => ViewMode::Auto,
        }
    }
}

/// Arguments of `csgn render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A .npy of sequences, (N, C, T, V), (C, T, V) or (N, C, T, V, M); repeat for several files.
    #[arg(long = "input", value_name = "FILE.npy", required = true)]
    pub inputs: Vec<PathBuf>,
    /// One label per --input, comma-separated (default: the file names).
    #[arg(long, value_delimiter = ',', value_name = "A,B,...")]
    pub labels: Vec<String>,
    /// ntu25, ntu25-stgcn-hands, mmd46 or a JSON/TOML skeleton spec file.
    #[arg(long, default_value = "ntu25", value_name = "NAME|SPEC")]
    pub skeleton: String,
    /// The MikuMikuDance model (.pmd) whose rest offsets turn mmd46 quaternions (C = 4) into positions.
    #[arg(long, value_name = "M.pmd")]
    pub model: Option<PathBuf>,
    /// The picture: .gif (animation), .png (strip) or .html (player).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Sequences taken from each (N, C, T, V) file (the first N).
    #[arg(long, default_value_t = 4)]
    pub n: usize,
    /// Camera azimuth and elevation in degrees.
    #[arg(long, value_name = "AZ,EL", allow_hyphen_values = true)]
    pub camera: Option<String>,
    /// Orthographic instead of perspective projection.
    #[arg(long)]
    pub orthographic: bool,
    /// How the camera frames the panels: shared, per-panel, follow or auto (follow what travels
    /// further than its height, per-panel otherwise).
    #[arg(long, value_enum, default_value = "auto")]
    pub view: ViewArg,
    /// The data's up axis.
    #[arg(long, value_enum, default_value = "y")]
    pub up: UpArg,
    /// Frame rate of the data.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Only frames START:END (END exclusive; either may be left out).
    #[arg(long, value_name = "START:END")]
    pub frames: Option<String>,
    /// GIF: draw every STRIDE-th frame.
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
    /// GIF and HTML: at most this many frames (longer selections are subsampled).
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// PNG strip: number of frames per row.
    #[arg(long, default_value_t = 8)]
    pub columns: usize,
    /// Panel size in pixels (GIF panels; PNG cell height; HTML panels before they are fitted to the
    /// window, and their smallest size).
    #[arg(long, default_value_t = 240)]
    pub size: u32,
    /// HTML: keep the panels at --size instead of fitting them to the window.
    #[arg(long)]
    pub fixed_size: bool,
}

/// Parses `START:END` (either side may be empty).
pub fn parse_frames(text: &str) -> Result<Range<usize>> {
    let Some((start, end)) = text.split_once(':') else {
        bail!("--frames {text}: expected START:END, e.g. 0:300");
    };
    let parse = |s: &str, default: usize| -> Result<usize> {
        if s.trim().is_empty() {
            Ok(default)
        } else {
            s.trim().parse().with_context(|| format!("--frames {text}: '{s}' is not a frame number"))
        }
    };
    let range = parse(start, 0)?..parse(end, usize::MAX)?;
    if range.start >= range.end {
        bail!("--frames {text}: the range is empty");
    }
    Ok(range)
}

/// Parses `AZ,EL`.
fn parse_camera(text: &str) -> Result<(f64, f64)> {
    let parts: Vec<&str> = text.split(',').collect();
    let [az, el] = parts[..] else {
        bail!("--camera {text}: expected AZ,EL in degrees, e.g. 180,10");
    };
    let az: f64 = az.trim().parse().with_context(|| format!("--camera {text}: bad azimuth '{az}'"))?;
    let el: f64 = el.trim().parse().with_context(|| format!("--camera {text}: bad elevation '{el}'"))?;
    Ok((az, el))
}

/// `view auto: follow 1, per-panel 3`: the requested view and how many panels got each.
fn views_line(requested: ViewMode, views: &[ViewMode]) -> String {
    let counts: Vec<String> = ViewMode::ALL
        .into_iter()
        .filter_map(|mode| {
            let n = views.iter().filter(|&&v| v == mode).count();
            (n > 0).then(|| format!("{mode} {n}"))
        })
        .collect();
    format!("view {requested}: {}", counts.join(", "))
}

/// Runs `csgn render`.
pub fn run_render(args: &RenderArgs) -> Result<()> {
    let skeleton = skeleton_by_name(&args.skeleton)?;
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    if !args.labels.is_empty() && args.labels.len() != args.inputs.len() {
        bail!("--labels gives {} labels for {} --input files", args.labels.len(), args.inputs.len());
    }
    let mut rig = None;
    let mut sequences: Vec<(String, Array3<f32>)> = Vec::new();
    let mut frame_labels: Vec<Option<Vec<String>>> = Vec::new();
    for (file_idx, path) in args.inputs.iter().enumerate() {
        let base = match args.labels.get(file_idx) {
            Some(label) => label.clone(),
            None => path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        };
        let read = read_positions(path, args.n, &skeleton, args.model.as_deref(), &mut rig)?;
        if let Some(note) = &read.note {
            eprintln!("csgn render: {note}");
        }
        let several = read.sequences.len() > 1;
        let classes = sequence_classes(path)?;
        let script = script_frame_labels(path)?;
        for (seq_idx, positions) in read.sequences.into_iter().enumerate() {
            let mut label = if several { format!("{base} #{seq_idx}") } else { base.clone() };
            if let Some(class) = classes.as_ref().and_then(|c| c.get(seq_idx)) {
                label = format!("{label}: {class}");
            }
            if let Some(labels) = &script
                && labels.len() != positions.shape()[1]
            {
                bail!(
                    "{}: its script covers {} frames, sequence {seq_idx} has {}",
                    ScriptRecord::beside(path).display(),
                    labels.len(),
                    positions.shape()[1]
                );
            }
            frame_labels.push(script.clone());
            sequences.push((label, positions));
        }
    }
    let panels = sequences
        .iter()
        .zip(frame_labels)
        .map(|((label, positions), labels)| {
            let panel = Panel::new(label.clone(), positions.view(), &skeleton)?;
            match labels {
                Some(labels) => panel.with_frame_labels(labels),
                None => Ok(panel),
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    let (default_az, default_el) =
        if skeleton.name().starts_with("ntu25") { (180.0, 10.0) } else { (0.0, 10.0) };
    let (azimuth_deg, elevation_deg) = match &args.camera {
        Some(text) => parse_camera(text)?,
        None => (default_az, default_el),
    };
    let camera = Camera {
        azimuth_deg,
        elevation_deg,
        projection: if args.orthographic {
            Projection::Orthographic
        } else {
            Projection::Perspective { distance: 4.0 }
        },
        up: match args.up {
            UpArg::Y => UpAxis::Y,
            UpArg::Z => UpAxis::Z,
            UpArg::NegY => UpAxis::NegY,
        },
    };
    let frames = args.frames.as_deref().map(parse_frames).transpose()?;
    let view = ViewMode::from(args.view);
    let extension = args.out.extension().map(|e| e.to_string_lossy().to_lowercase()).unwrap_or_default();
    let out = args.out.display();
    match extension.as_str() {
        "gif" => {
            let defaults = GifOptions::default();
            let options = GifOptions {
                camera,
                view,
                panel_width: args.size,
                panel_height: args.size,
                fps: args.fps,
                stride: args.stride,
                frames,
                max_frames: args.max_frames.unwrap_or(defaults.max_frames),
                ..defaults
            };
            let report = write_gif(&args.out, &panels, &options).with_context(|| format!("writing {out}"))?;
            println!(
                "wrote {out}: {} panels, {} frames of {} x {} pixels, every {} data frame(s){}; {}",
                panels.len(),
                report.n_frames,
                report.width,
                report.height,
                report.stride,
                if report.subsampled {
                    format!(" (subsampled from stride {} to stay within the GIF size caps)", args.stride)
                } else {
                    String::new()
                },
                views_line(view, &report.views)
            );
        }
        "png" => {
            let options = StripOptions {
                camera,
                view,
                n_columns: args.columns,
                cell_width: (args.size * 3 / 4).max(16),
                cell_height: args.size,
                frames,
                ..StripOptions::default()
            };
            let report =
                write_strip_png(&args.out, &panels, &options).with_context(|| format!("writing {out}"))?;
            println!(
                "wrote {out}: {} rows, frames {:?}, {} x {} pixels; {}",
                panels.len(),
                report.frames,
                report.width,
                report.height,
                views_line(view, &report.views)
            );
        }
        "html" | "htm" => {
            let defaults = PlayerOptions::default();
            let options = PlayerOptions {
                camera,
                view,
                panel_width: args.size,
                panel_height: args.size,
                fps: args.fps,
                frames,
                max_frames: args.max_frames.unwrap_or(defaults.max_frames),
                fit_window: !args.fixed_size,
                title: format!(
                    "csgn render: {}",
                    sequences.iter().map(|s| s.0.as_str()).collect::<Vec<_>>().join(", ")
                ),
                ..defaults
            };
            let report =
                write_player(&args.out, &panels, &options).with_context(|| format!("writing {out}"))?;
            println!(
                "wrote {out}: {} panels, {} frames{}, {} bytes; {}; open it in a browser",
                panels.len(),
                report.n_frames,
                if report.subsampled { format!(" (every {}th frame)", report.stride) } else { String::new() },
                report.n_bytes,
                views_line(view, &report.views)
            );
        }
        _ => bail!("--out {out}: the extension must be .gif (animation), .png (strip) or .html (player)"),
    }
    Ok(())
}

/// The class of every sequence of `input` that `csgn sample` of a conditional model wrote beside it
/// (`<input>.labels.txt`, one class per line), or `None` when there is no such file.
fn sequence_classes(input: &Path) -> Result<Option<Vec<String>>> {
    let path = input.with_extension("labels.txt");
    match std::fs::read_to_string(&path) {
        Ok(text) => Ok(Some(text.lines().map(str::to_string).collect())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(anyhow::anyhow!("cannot read {}: {e}", path.display())),
    }
}

/// The current action of every frame of the sequences of `input`, from the script record that
/// `csgn sample --script` wrote beside it (`<input>.script.json`), or `None` when there is none.
fn script_frame_labels(input: &Path) -> Result<Option<Vec<String>>> {
    let path = ScriptRecord::beside(input);
    if !path.exists() {
        return Ok(None);
    }
    Ok(Some(ScriptRecord::read(&path)?.frame_labels()))
}
