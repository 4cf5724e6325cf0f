//! NTU RGB+D: the `.skeleton` text format, sample names, the cross-subject and cross-view splits,
//! the list of samples with missing skeletons, and main-body selection (the benchmarks of Shahroudy et al.,
//! CVPR 2016; the format of the authors' `read_skeleton_file.m` and their
//! `NTU_RGBD_samples_with_missing_skeletons.txt`, github.com/shahroudy/NTURGB-D).
//!
//! A `.skeleton` file is whitespace separated text (real files have CRLF line ends): the frame
//! count; per frame a body count (0, 1, 2 or more); per body one line of 10 fields (bodyID,
//! clippedEdges, handLeftConfidence, handLeftState, handRightConfidence, handRightState,
//! isRestricted, leanX, leanY, trackingState), the joint count (25), then 25 lines of 12 fields
//! (x y z in camera space in metres, depthX depthY, colorX colorY, orientation W X Y Z,
//! trackingState: 0 not tracked, 1 inferred, 2 tracked).

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ndarray::{Array2, Array3, Array4, s};

use crate::error::{DataError, Result, excerpt};
use crate::ntu25::N_JOINTS;

/// One joint of one body in one frame, every field of the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NtuJoint {
    /// Camera-space position `x y z`, metres.
    pub position: [f32; 3],
    /// Position in the depth image, pixels.
    pub depth: [f32; 2],
    /// Position in the colour image, pixels.
    pub color: [f32; 2],
    /// Joint orientation quaternion `W X Y Z`.
    pub orientation: [f32; 4],
    /// 0 not tracked, 1 inferred, 2 tracked.
    pub tracking_state: u8,
}

/// One body in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct NtuBody {
    /// Kinect's body tracking id (stable while the body stays tracked).
    pub body_id: u64,
    /// Clipped-edges bit field.
    pub clipped_edges: u32,
    /// Left-hand confidence.
    pub hand_left_confidence: u8,
    /// Left-hand state.
    pub hand_left_state: u8,
    /// Right-hand confidence.
    pub hand_right_confidence: u8,
    /// Right-hand state.
    pub hand_right_state: u8,
    /// Whether the body is restricted.
    pub is_restricted: u8,
    /// Lean `x y`.
    pub lean: [f32; 2],
    /// Body tracking state.
    pub tracking_state: u8,
    /// The 25 joints in NTU order.
    pub joints: Vec<NtuJoint>,
}

/// One frame: zero or more bodies.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NtuFrame {
    /// The bodies in file order.
    pub bodies: Vec<NtuBody>,
}

/// A parsed `.skeleton` file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NtuSkeleton {
    /// The frames in order.
    pub frames: Vec<NtuFrame>,
}

/// The frames of one body (one Kinect body id) across a file, dense in time (see
/// [`BodyFrames`] for the compact form).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyTrack {
    /// The Kinect body id.
    pub body_id: u64,
    /// Positions, shape `(3, T, 25)`, zero in frames where the body is absent.
    pub data: Array3<f32>,
    /// Tracking states, shape `(T, 25)`, 0 where the body is absent.
    pub tracking: Array2<u8>,
    /// Whether the body is present in each frame.
    pub present: Vec<bool>,
}

impl BodyTrack {
    /// The motion score used to pick the main body: the sum over joints and coordinates of the
    /// variance of the position over the frames where the body is present, times the fraction of
    /// frames present (a body seen briefly or standing still scores low).
    pub fn motion_score(&self) -> f64 {
        let frames: Vec<usize> = (0..self.present.len()).filter(|&t| self.present[t]).collect();
        if frames.len() < 2 {
            return 0.0;
        }
        let n = frames.len() as f64;
        let mut total = 0.0;
        for c in 0..3 {
            for v in 0..N_JOINTS {
                let mean = frames.iter().map(|&t| self.data[[c, t, v]] as f64).sum::<f64>() / n;
                total +=
                    frames.iter().map(|&t| (self.data[[c, t, v]] as f64 - mean).powi(2)).sum::<f64>() / n;
            }
        }
        total * n / self.present.len() as f64
    }
}

/// How bodies are assigned to the `M` slots of an `(3, T, 25, M)` array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BodyOrder {
    /// The m-th body listed in each frame goes to slot m (ST-GCN's `ntu_gendata`; byte-compatible
    /// with its files).
    FileOrder,
    /// Bodies are followed by id across frames and slots are sorted by [`BodyTrack::motion_score`],
    /// so slot 0 holds the main actor in every frame.
    #[default]
    Motion,
}

/// The fewest bytes a body takes in a `.skeleton` file: a body-info line of 10 fields (20 bytes), a
/// joint count line (3 bytes) and 25 joint lines of 12 fields (24 bytes each).
const MIN_BODY_BYTES: usize = 20 + 3 + N_JOINTS * 24;

/// The fewest bytes a frame takes: its body count and a line end.
const MIN_FRAME_BYTES: usize = 2;

/// Lazy line cursor over the non-blank lines that names the file, line and field of every error.
struct Lines<'a> {
    rest: &'a str,
    /// The 1-based number of the last raw line taken from `rest`.
    line: usize,
    peeked: Option<(usize, &'a str)>,
    path: &'a Path,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str, path: &'a Path) -> Self {
        Lines { rest: text, line: 0, peeked: None, path }
    }

    fn error(&self, line: usize, field: impl Into<String>, message: impl Into<String>) -> DataError {
        DataError::Parse { path: self.path.to_path_buf(), line, field: field.into(), message: message.into() }
    }

    /// The next non-blank line and its 1-based number, without consuming it.
    fn peek(&mut self) -> Option<(usize, &'a str)> {
        while self.peeked.is_none() && !self.rest.is_empty() {
            let (text, rest) = self.rest.split_once('\n').unwrap_or((self.rest, ""));
            self.rest = rest;
            self.line += 1;
            if !text.trim().is_empty() {
                self.peeked = Some((self.line, text));
            }
        }
        self.peeked
    }

    /// The number of bytes from the next non-blank line to the end of the text (one more than
    /// stored when the last line has no line end, which only loosens the bound).
    fn remaining_bytes(&mut self) -> usize {
        let peeked = self.peek().map_or(0, |(_, text)| text.len() + 1);
        peeked + self.rest.len()
    }

    fn next_fields(&mut self, what: &str, expected: usize) -> Result<(usize, Vec<&'a str>)> {
        let Some((line, text)) = self.peek() else {
            return Err(self.error(self.line + 1, what, "truncated file: unexpected end"));
        };
        self.peeked = None;
        let mut fields: Vec<&str> = text.split_whitespace().take(expected + 1).collect();
        if fields.len() != expected {
            if fields.len() > expected {
                let n = text.split_whitespace().count();
                return Err(self.error(line, what, format!("expected {expected} fields, found {n}")));
            }
            return Err(self.error(
                line,
                what,
                format!("expected {expected} fields, found {}", fields.len()),
            ));
        }
        fields.truncate(expected);
        Ok((line, fields))
    }

    /// A count on a line of its own and that line's number.
    fn count(&mut self, what: &str) -> Result<(usize, usize)> {
        let (line, fields) = self.next_fields(what, 1)?;
        let value: i64 = fields[0]
            .parse()
            .map_err(|_| self.error(line, what, format!("`{}` is not an integer", excerpt(fields[0]))))?;
        let count = usize::try_from(value)
            .map_err(|_| self.error(line, what, format!("count {value} is negative")))?;
        Ok((line, count))
    }
}

fn parse_field<T: std::str::FromStr>(lines: &Lines<'_>, line: usize, field: &str, token: &str) -> Result<T> {
    token
        .parse::<T>()
        .map_err(|_| lines.error(line, field, format!("`{}` is not a valid value", excerpt(token))))
}

fn parse_f32(lines: &Lines<'_>, line: usize, field: &str, token: &str) -> Result<f32> {
    let v: f32 = parse_field(lines, line, field, token)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(lines.error(line, field, format!("`{}` is not finite", excerpt(token))))
    }
}

const BODY_FIELDS: [&str; 10] = [
    "bodyID",
    "clippedEdges",
    "handLeftConfidence",
    "handLeftState",
    "handRightConfidence",
    "handRightState",
    "isRestricted",
    "leanX",
    "leanY",
    "trackingState",
];

const JOINT_FIELDS: [&str; 12] = [
    "x",
    "y",
    "z",
    "depthX",
    "depthY",
    "colorX",
    "colorY",
    "orientationW",
    "orientationX",
    "orientationY",
    "orientationZ",
    "trackingState",
];

impl NtuSkeleton {
    /// Reads and parses a `.skeleton` file.
    pub fn read(path: impl AsRef<Path>) -> Result<NtuSkeleton> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, "read", e))?;
        NtuSkeleton::parse_bytes(&bytes, path)
    }

    /// Parses the bytes of a `.skeleton` file (bytes that are not UTF-8 become U+FFFD, so the line
    /// holding them fails with its line number); `path` names the source in errors.
    pub fn parse_bytes(bytes: &[u8], path: &Path) -> Result<NtuSkeleton> {
        NtuSkeleton::parse(&String::from_utf8_lossy(bytes), path)
    }

    /// Parses `.skeleton` text (CRLF or LF; blank lines are ignored); `path` names the source in errors.
    ///
    /// Memory is bounded by the input: the reservation for the frames is capped by the bytes that
    /// remain (a frame needs at least 2), and that for each frame's bodies by the bytes after its
    /// count (a body needs at least 623: 27 lines); every frame and body then consumes lines, so a
    /// count larger than the file holds fails at the file's end, naming that line.
    pub fn parse(text: &str, path: &Path) -> Result<NtuSkeleton> {
        let mut cur = Lines::new(text, path);
        let (_, n_frames) = cur.count("frame count")?;
        // Every frame takes a line, so a count larger than the file can hold fails at its end; the
        // reservation is capped by what the remaining bytes can hold.
        let mut frames = Vec::with_capacity(n_frames.min((cur.remaining_bytes() + 1) / MIN_FRAME_BYTES));
        for frame_idx in 0..n_frames {
            let (_, n_bodies) = cur.count(&format!("frame {frame_idx}: body count"))?;
            let mut bodies = Vec::with_capacity(n_bodies.min((cur.remaining_bytes() + 1) / MIN_BODY_BYTES));
            for body_idx in 0..n_bodies {
                let what = format!("frame {frame_idx} body {body_idx}: body info");
                let (line, f) = cur.next_fields(&what, 10)?;
                let field = |k: usize| format!("frame {frame_idx} body {body_idx}: {}", BODY_FIELDS[k]);
                let mut body = NtuBody {
                    body_id: parse_field(&cur, line, &field(0), f[0])?,
                    clipped_edges: parse_field(&cur, line, &field(1), f[1])?,
                    hand_left_confidence: parse_field(&cur, line, &field(2), f[2])?,
                    hand_left_state: parse_field(&cur, line, &field(3), f[3])?,
                    hand_right_confidence: parse_field(&cur, line, &field(4), f[4])?,
                    hand_right_state: parse_field(&cur, line, &field(5), f[5])?,
                    is_restricted: parse_field(&cur, line, &field(6), f[6])?,
                    lean: [parse_f32(&cur, line, &field(7), f[7])?, parse_f32(&cur, line, &field(8), f[8])?],
                    tracking_state: parse_field(&cur, line, &field(9), f[9])?,
                    joints: Vec::with_capacity(N_JOINTS),
                };
                let count_what = format!("frame {frame_idx} body {body_idx}: joint count");
                let (count_line, n_joints) = cur.count(&count_what)?;
                if n_joints != N_JOINTS {
                    return Err(cur.error(
                        count_line,
                        count_what,
                        format!("expected {N_JOINTS} joints, found {n_joints}"),
                    ));
                }
                for joint_idx in 0..N_JOINTS {
                    let what = format!("frame {frame_idx} body {body_idx} joint {joint_idx}");
                    let (line, f) = cur.next_fields(&what, 12)?;
                    let field = |k: usize| format!("{what}: {}", JOINT_FIELDS[k]);
                    let mut values = [0f32; 11];
                    for k in 0..11 {
                        values[k] = parse_f32(&cur, line, &field(k), f[k])?;
                    }
                    let tracking_state: u8 = parse_field(&cur, line, &field(11), f[11])?;
                    if tracking_state > 2 {
                        return Err(cur.error(
                            line,
                            field(11),
                            format!("tracking state {tracking_state} is not 0, 1 or 2"),
                        ));
                    }
                    body.joints.push(NtuJoint {
                        position: [values[0], values[1], values[2]],
                        depth: [values[3], values[4]],
                        color: [values[5], values[6]],
                        orientation: [values[7], values[8], values[9], values[10]],
                        tracking_state,
                    });
                }
                bodies.push(body);
            }
            frames.push(NtuFrame { bodies });
        }
        if let Some((line, text)) = cur.peek() {
            return Err(cur.error(
                line,
                "end of file",
                format!("unexpected content after the last frame: `{}`", excerpt(text.trim())),
            ));
        }
        Ok(NtuSkeleton { frames })
    }

    /// The number of frames.
    pub fn n_frames(&self) -> usize {
        self.frames.len()
    }

    /// The largest number of bodies in any frame.
    pub fn max_bodies(&self) -> usize {
        self.frames.iter().map(|f| f.bodies.len()).max().unwrap_or(0)
    }

    /// The frames of each body id, in order of first appearance. Each [`BodyFrames`] holds only the
    /// frames its body appears in, so memory grows with the bodies in the file, not with frames x
    /// distinct ids. A body id listed twice in one frame keeps its first entry.
    pub fn body_tracks(&self) -> Vec<BodyFrames> {
        let n_frames = self.n_frames();
        let mut index: HashMap<u64, usize> = HashMap::new();
        // Per body id: the id, its frames, their positions (x y z per joint) and tracking states.
        type Builder = (u64, Vec<usize>, Vec<f32>, Vec<u8>);
        let mut builders: Vec<Builder> = Vec::new();
        for (t, frame) in self.frames.iter().enumerate() {
            for body in &frame.bodies {
                let slot = *index.entry(body.body_id).or_insert_with(|| {
                    builders.push((body.body_id, Vec::new(), Vec::new(), Vec::new()));
                    builders.len() - 1
                });
                let (_, frames, positions, tracking) = &mut builders[slot];
                if frames.last() == Some(&t) {
                    continue;
                }
                frames.push(t);
                positions.extend(body.joints.iter().flat_map(|j| j.position));
                tracking.extend(body.joints.iter().map(|j| j.tracking_state));
            }
        }
        builders
            .into_iter()
            .map(|(body_id, frames, positions, tracking)| {
                let n_seen = frames.len();
                // Stored (T', 25, 3) as read; the track keeps (3, T', 25).
                let data = Array3::from_shape_vec((n_seen, N_JOINTS, 3), positions)
                    .map(|a| a.permuted_axes([2, 0, 1]).as_standard_layout().to_owned())
                    .unwrap_or_else(|_| Array3::zeros((3, n_seen, N_JOINTS)));
                let tracking = Array2::from_shape_vec((n_seen, N_JOINTS), tracking)
                    .unwrap_or_else(|_| Array2::zeros((n_seen, N_JOINTS)));
                BodyFrames { body_id, n_frames, frames, data, tracking }
            })
            .collect()
    }

    /// The body tracks sorted by decreasing [`BodyFrames::motion_score`] (ties: first appearance).
    pub fn tracks_by_motion(&self) -> Vec<BodyFrames> {
        let mut tracks: Vec<(f64, BodyFrames)> =
            self.body_tracks().into_iter().map(|t| (t.motion_score(), t)).collect();
        tracks.sort_by(|a, b| b.0.total_cmp(&a.0));
        tracks.into_iter().map(|(_, t)| t).collect()
    }

    /// The main body over every frame of the file: the track with the highest motion score (`None`
    /// if no frame has a body).
    pub fn main_body(&self) -> Option<BodyTrack> {
        self.tracks_by_motion().first().map(BodyFrames::to_track)
    }

    /// Positions as an `(3, max_frames, 25, max_bodies)` array, zero-padded (and truncated) in time
    /// and in bodies, with slots assigned by `order`.
    pub fn to_array(&self, max_frames: usize, max_bodies: usize, order: BodyOrder) -> Array4<f32> {
        let mut out = Array4::zeros((3, max_frames, N_JOINTS, max_bodies));
        let n = self.n_frames().min(max_frames);
        match order {
            BodyOrder::FileOrder => {
                for (t, frame) in self.frames.iter().take(n).enumerate() {
                    for (m, body) in frame.bodies.iter().take(max_bodies).enumerate() {
                        for (v, joint) in body.joints.iter().enumerate() {
                            for c in 0..3 {
                                out[[c, t, v, m]] = joint.position[c];
                            }
                        }
                    }
                }
            }
            BodyOrder::Motion => {
                for (m, track) in self.tracks_by_motion().into_iter().take(max_bodies).enumerate() {
                    for (k, &t) in track.frames.iter().enumerate().take_while(|&(_, &t)| t < n) {
                        out.slice_mut(s![.., t, .., m]).assign(&track.data.slice(s![.., k, ..]));
                    }
                }
            }
        }
        out
    }
}

/// The frames in which one body id appears, stored compactly: memory proportional to those frames.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyFrames {
    /// The Kinect body id.
    pub body_id: u64,
    /// The number of frames of the whole file.
    pub n_frames: usize,
    /// The indices of the frames the body appears in, increasing.
    pub frames: Vec<usize>,
    /// Positions in those frames, shape `(3, frames.len(), 25)`.
    pub data: Array3<f32>,
    /// Tracking states in those frames, shape `(frames.len(), 25)`.
    pub tracking: Array2<u8>,
}

impl BodyFrames {
    /// The number of frames the body appears in.
    pub fn n_present(&self) -> usize {
        self.frames.len()
    }

    /// The motion score of [`BodyTrack::motion_score`], computed on the stored frames (the same
    /// value as the dense track's).
    pub fn motion_score(&self) -> f64 {
        let n_seen = self.frames.len();
        if n_seen < 2 {
            return 0.0;
        }
        let n = n_seen as f64;
        let mut total = 0.0;
        for c in 0..3 {
            for v in 0..N_JOINTS {
                let mean = (0..n_seen).map(|k| self.data[[c, k, v]] as f64).sum::<f64>() / n;
                total += (0..n_seen).map(|k| (self.data[[c, k, v]] as f64 - mean).powi(2)).sum::<f64>() / n;
            }
        }
        total * n / self.n_frames as f64
    }

    /// The dense track over all `n_frames` frames of the file, zero where the body is absent.
    pub fn to_track(&self) -> BodyTrack {
        let mut data = Array3::zeros((3, self.n_frames, N_JOINTS));
        let mut tracking = Array2::zeros((self.n_frames, N_JOINTS));
        let mut present = vec![false; self.n_frames];
        for (k, &t) in self.frames.iter().enumerate() {
            data.slice_mut(s![.., t, ..]).assign(&self.data.slice(s![.., k, ..]));
            tracking.row_mut(t).assign(&self.tracking.row(k));
            present[t] = true;
        }
        BodyTrack { body_id: self.body_id, data, tracking, present }
    }
}

/// The parts of an NTU sample name `SsssCcccPpppRrrrAaaa`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NtuName {
    /// Setup number (1-based).
    pub setup: u16,
    /// Camera number (1, 2 or 3).
    pub camera: u16,
    /// Performer (subject) number.
    pub performer: u16,
    /// Replication number.
    pub replication: u16,
    /// Action number (1-based).
    pub action: u16,
}

impl NtuName {
    /// Parses `S001C002P003R002A013`, with or without a directory and `.skeleton` suffix.
    pub fn parse(name: &str) -> Result<NtuName> {
        let stem = Path::new(name).file_name().and_then(|n| n.to_str()).unwrap_or(name);
        let stem = stem.strip_suffix(".skeleton").unwrap_or(stem);
        let bad =
            || DataError::Name { name: name.to_string(), message: "expected SsssCcccPpppRrrrAaaa".into() };
        let bytes = stem.as_bytes();
        if bytes.len() != 20 {
            return Err(bad());
        }
        let mut values = [0u16; 5];
        for (k, letter) in [b'S', b'C', b'P', b'R', b'A'].into_iter().enumerate() {
            let part = &stem[4 * k..4 * k + 4];
            if part.as_bytes()[0].to_ascii_uppercase() != letter {
                return Err(bad());
            }
            values[k] = part[1..].parse().map_err(|_| bad())?;
        }
        Ok(NtuName {
            setup: values[0],
            camera: values[1],
            performer: values[2],
            replication: values[3],
            action: values[4],
        })
    }

    /// The 0-based class label (`action - 1`).
    pub fn label(&self) -> usize {
        (self.action as usize).saturating_sub(1)
    }

    /// Which part of `benchmark` this sample belongs to.
    pub fn part(&self, benchmark: Benchmark) -> Part {
        let train = match benchmark {
            Benchmark::CrossSubject => XSUB_TRAIN_SUBJECTS.contains(&self.performer),
            Benchmark::CrossView => XVIEW_TRAIN_CAMERAS.contains(&self.camera),
        };
        if train { Part::Train } else { Part::Val }
    }
}

impl fmt::Display for NtuName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "S{:03}C{:03}P{:03}R{:03}A{:03}",
            self.setup, self.camera, self.performer, self.replication, self.action
        )
    }
}

/// The two NTU RGB+D benchmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Benchmark {
    /// Cross-subject (`xsub`): split by performer.
    CrossSubject,
    /// Cross-view (`xview`): split by camera.
    CrossView,
}

impl Benchmark {
    /// The folder name ST-GCN uses: `xsub` or `xview`.
    pub fn dir_name(self) -> &'static str {
        match self {
            Benchmark::CrossSubject => "xsub",
            Benchmark::CrossView => "xview",
        }
    }
}

/// The training or validation part of a benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Part {
    /// The training part.
    Train,
    /// The validation part.
    Val,
}

impl Part {
    /// `train` or `val`, as in ST-GCN's file names.
    pub fn file_prefix(self) -> &'static str {
        match self {
            Part::Train => "train",
            Part::Val => "val",
        }
    }
}

/// Cross-subject training performers (the cross-subject benchmark of Shahroudy et al., CVPR 2016).
pub const XSUB_TRAIN_SUBJECTS: [u16; 20] =
    [1, 2, 4, 5, 8, 9, 13, 14, 15, 16, 17, 18, 19, 25, 27, 28, 31, 34, 35, 38];

/// Cross-view training cameras.
pub const XVIEW_TRAIN_CAMERAS: [u16; 2] = [2, 3];

/// The list of NTU samples with missing skeletons, shipped in the crate.
pub const MISSING_SKELETONS_TXT: &str = include_str!("../data/ntu-samples-with-missing-skeletons.txt");

/// The names of the 302 samples with missing skeletons, skipped by convention.
pub fn missing_skeletons() -> &'static HashSet<&'static str> {
    static SET: OnceLock<HashSet<&'static str>> = OnceLock::new();
    SET.get_or_init(|| MISSING_SKELETONS_TXT.lines().map(str::trim).filter(|l| !l.is_empty()).collect())
}

/// The `.skeleton` files of `dir` (not recursive) with their parsed names, sorted by name. Files
/// whose stem is in [`missing_skeletons`] are left out when `skip_missing`; a `.skeleton` file with
/// a name that does not parse is an error.
pub fn list_skeleton_files(dir: &Path, skip_missing: bool) -> Result<Vec<(PathBuf, NtuName)>> {
    let entries = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, "list directory", e))?;
    let mut out = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| DataError::io(dir, "list directory", e))?.path();
        if path.extension().is_none_or(|e| e != "skeleton") {
            continue;
        }
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        if skip_missing && missing_skeletons().contains(stem.as_str()) {
            continue;
        }
        let name = NtuName::parse(&stem)?;
        out.push((path, name));
    }
    out.sort_by_key(|a| a.1.to_string());
    Ok(out)
}
