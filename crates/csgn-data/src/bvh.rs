//! BVH motion capture: parse, forward kinematics, quaternions, write, and the skeleton graph.
//!
//! Format (Biovision BVH): `HIERARCHY`, nested `ROOT`/`JOINT` blocks with `OFFSET x y z`,
//! `CHANNELS n ...` and `End Site`; then `MOTION`, `Frames: N`, `Frame Time: dt` and N frames holding
//! every channel in depth-first order. The parser tokenises on any whitespace (tabs, CRLF) and reads
//! numbers such as `.03333`; any hierarchy and any channel order are accepted.
//!
//! # Kinematics
//! The local transform of a joint is `T(t) * R`. The translation `t` is the joint's `OFFSET` when it
//! has no position channels; when it has any, `t` is the vector of its position channels (an axis
//! without a channel is zero) and the `OFFSET` is not added: this is what Blender's BVH importer does
//! (`io_anim_bvh/import_bvh.py` keys each bone's location as the channels minus its rest head), and
//! it matters for files whose root has a non-zero `OFFSET` (often the rest height of the hips) beside
//! absolute root positions. `R = R_c1 * R_c2 * ...` multiplies the rotation channels in the order
//! listed (degrees; `Zrotation Xrotation Yrotation` is `Rz * Rx * Ry`). Global transforms compose
//! from the root down; positions are in the file's units.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ndarray::{Array2, Array3};

use crate::error::{DataError, Result, excerpt};
use crate::geom::{self, Axis, IDENTITY, Mat3, Quat, Vec3};

/// One channel of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// A translation along an axis (`Xposition`, ...).
    Position(Axis),
    /// A rotation about an axis in degrees (`Xrotation`, ...).
    Rotation(Axis),
}

impl Channel {
    fn parse(token: &str) -> Option<Channel> {
        let axis = match token.as_bytes().first()?.to_ascii_uppercase() {
            b'X' => Axis::X,
            b'Y' => Axis::Y,
            b'Z' => Axis::Z,
            _ => return None,
        };
        match token[1..].to_ascii_lowercase().as_str() {
            "position" => Some(Channel::Position(axis)),
            "rotation" => Some(Channel::Rotation(axis)),
            _ => None,
        }
    }

    /// The channel name as BVH writes it.
    pub fn name(self) -> String {
        match self {
            Channel::Position(a) => format!("{}position", a.letter()),
            Channel::Rotation(a) => format!("{}rotation", a.letter()),
        }
    }
}

/// A joint of the BVH hierarchy (end sites are not joints: they are stored on their parent).
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// The joint name.
    pub name: String,
    /// The parent joint index (`None` for the root); parents come before children.
    pub parent: Option<usize>,
    /// The rest offset from the parent, file units.
    pub offset: Vec3,
    /// The channels of this joint, in file order.
    pub channels: Vec<Channel>,
    /// The column of this joint's first channel in the motion table.
    pub first_channel: usize,
    /// The offsets of the `End Site` blocks directly under this joint.
    pub end_sites: Vec<Vec3>,
}

/// A parsed BVH file: hierarchy and motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints in depth-first file order.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values, shape `(n_frames, n_channels)`, degrees for rotations.
    pub motion: Array2<f64>,
}

/// The deepest `JOINT` nesting read; real skeletons are below 30 levels (fingers included), and the
/// cap keeps the recursive reader far from the stack's end.
pub const MAX_DEPTH: usize = 256;

/// The fewest bytes one frame of `n` channels takes in the motion table: each value is at least one
/// character and one separator (the file's last value may lack its separator). A frame of a file
/// without channels still counts one byte (a line end).
fn min_frame_bytes(n_channels: usize) -> usize {
    n_channels.saturating_mul(2).max(1)
}

/// The most joint (and end-site) positions per byte of file that forward kinematics may produce:
/// `frames x (joints + end sites)` is capped at this many times the file's length, so that a small
/// file with many channel-less joints cannot make [`Bvh::positions`] allocate gigabytes. Real files
/// have one position per 6 or more bytes of motion text.
pub const MAX_POSITIONS_PER_BYTE: usize = 4;

/// A token: its 1-based line, its byte offset in the file and its text.
#[derive(Clone, Copy)]
struct Token<'a> {
    line: usize,
    offset: usize,
    text: &'a str,
}

/// A whitespace tokeniser that remembers 1-based line numbers and byte offsets.
struct Tokens<'a> {
    tokens: Vec<Token<'a>>,
    pos: usize,
    path: &'a Path,
    len: usize,
}

impl<'a> Tokens<'a> {
    /// Tokenises `bytes` line by line; a line that is not UTF-8 is an error naming it.
    fn new(bytes: &'a [u8], path: &'a Path) -> Result<Self> {
        let mut tokens = Vec::new();
        let mut offset = 0usize;
        for (line_idx, raw) in bytes.split(|&b| b == b'\n').enumerate() {
            let line = std::str::from_utf8(raw).map_err(|e| DataError::Parse {
                path: path.to_path_buf(),
                line: line_idx + 1,
                field: "text".into(),
                message: format!(
                    "byte {} (0x{:02x}, column {}) is not UTF-8",
                    offset + e.valid_up_to(),
                    raw[e.valid_up_to()],
                    e.valid_up_to() + 1
                ),
            })?;
            let base = line.as_ptr() as usize;
            for text in line.split_whitespace() {
                tokens.push(Token {
                    line: line_idx + 1,
                    offset: offset + (text.as_ptr() as usize - base),
                    text,
                });
            }
            offset += raw.len() + 1;
        }
        Ok(Tokens { tokens, pos: 0, path, len: bytes.len() })
    }

    fn line(&self) -> usize {
        self.tokens.get(self.pos).or(self.tokens.last()).map_or(1, |t| t.line)
    }

    /// The number of bytes of the file from the current token on.
    fn remaining_bytes(&self) -> usize {
        self.tokens.get(self.pos).map_or(0, |t| self.len - t.offset)
    }

    fn error(&self, line: usize, field: &str, message: impl Into<String>) -> DataError {
        DataError::Parse { path: self.path.to_path_buf(), line, field: field.into(), message: message.into() }
    }

    fn next(&mut self, field: &str) -> Result<(usize, &'a str)> {
        let token = self.tokens.get(self.pos).copied();
        match token {
            Some(t) => {
                self.pos += 1;
                Ok((t.line, t.text))
            }
            None => Err(self.error(self.line(), field, "unexpected end of file")),
        }
    }

    fn peek(&self) -> Option<&'a str> {
        self.tokens.get(self.pos).map(|t| t.text)
    }

    fn expect(&mut self, keyword: &str) -> Result<usize> {
        let (line, token) = self.next(keyword)?;
        if token.eq_ignore_ascii_case(keyword) {
            Ok(line)
        } else {
            Err(self.error(line, keyword, format!("expected `{keyword}`, found `{}`", excerpt(token))))
        }
    }

    fn number(&mut self, field: &str) -> Result<f64> {
        let (line, token) = self.next(field)?;
        parse_f64(token)
            .ok_or_else(|| self.error(line, field, format!("`{}` is not a finite number", excerpt(token))))
    }

    fn count(&mut self, field: &str) -> Result<(usize, usize)> {
        let (line, token) = self.next(field)?;
        let value: i64 = token
            .parse()
            .map_err(|_| self.error(line, field, format!("`{}` is not an integer", excerpt(token))))?;
        let count = usize::try_from(value)
            .map_err(|_| self.error(line, field, format!("count {value} is negative")))?;
        Ok((line, count))
    }

    /// The remaining tokens of the current line, joined by single spaces (joint names with spaces).
    fn rest_of_line(&mut self, field: &str) -> Result<String> {
        let (line, first) = self.next(field)?;
        let mut name = first.to_string();
        while let Some(&t) = self.tokens.get(self.pos) {
            if t.line != line || t.text == "{" {
                break;
            }
            name.push(' ');
            name.push_str(t.text);
            self.pos += 1;
        }
        Ok(name)
    }
}

fn parse_f64(token: &str) -> Option<f64> {
    token.parse::<f64>().ok().filter(|v| v.is_finite())
}

impl Bvh {
    /// Reads and parses the BVH file at `path`.
    pub fn read(path: impl AsRef<Path>) -> Result<Bvh> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, "read", e))?;
        Bvh::parse_bytes(&bytes, path)
    }

    /// Parses BVH text; `path` only names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Bvh> {
        Bvh::parse_bytes(text.as_bytes(), path)
    }

    /// Parses the bytes of a BVH file; `path` only names the source in errors. A line that is not
    /// UTF-8 is an error naming that line.
    ///
    /// Resources are bounded by the input: the frame count is checked against the bytes left after
    /// `Frame Time` (a frame of `n` channels needs at least `2 n` bytes) before the motion table is
    /// allocated, `frames x (joints + end sites)` may not exceed [`MAX_POSITIONS_PER_BYTE`] times
    /// the file's length, `JOINT` blocks nest at most [`MAX_DEPTH`] deep, and the duplicate-name
    /// check is a hash-set lookup.
    pub fn parse_bytes(bytes: &[u8], path: &Path) -> Result<Bvh> {
        let mut tokens = Tokens::new(bytes, path)?;
        tokens.expect("HIERARCHY")?;
        let mut joints: Vec<BvhJoint> = Vec::new();
        let mut n_channels = 0usize;
        let (root_line, root_kw) = tokens.next("ROOT")?;
        if !root_kw.eq_ignore_ascii_case("ROOT") {
            return Err(tokens.error(
                root_line,
                "ROOT",
                format!("expected `ROOT`, found `{}`", excerpt(root_kw)),
            ));
        }
        let mut names = HashSet::new();
        parse_joint(
            &mut tokens,
            &mut JointSink { joints: &mut joints, names: &mut names, n_channels: &mut n_channels },
            None,
            1,
        )?;
        if let Some(t) = tokens.peek().filter(|t| t.eq_ignore_ascii_case("ROOT")) {
            return Err(tokens.error(
                tokens.line(),
                "ROOT",
                format!("a second `{t}` block: only one root is supported"),
            ));
        }
        tokens.expect("MOTION")?;
        tokens.expect("Frames:")?;
        let (frames_line, n_frames) = tokens.count("Frames")?;
        tokens.expect("Frame")?;
        tokens.expect("Time:")?;
        let frame_time = tokens.number("Frame Time")?;
        if frame_time <= 0.0 {
            return Err(tokens.error(tokens.line(), "Frame Time", format!("{frame_time} is not positive")));
        }
        let remaining = tokens.remaining_bytes();
        let frame_bytes = min_frame_bytes(n_channels);
        // The last value may end the file without a separator, hence the one spare byte.
        if n_frames > (remaining + 1) / frame_bytes {
            return Err(tokens.error(
                frames_line,
                "Frames",
                format!(
                    "truncated motion: {n_frames} frames of {n_channels} channels need at least {frame_bytes} \
                     bytes each, but only {remaining} bytes follow `Frame Time`"
                ),
            ));
        }
        let n_sites: usize = joints.iter().map(|j| j.end_sites.len()).sum();
        let positions = n_frames.saturating_mul(joints.len() + n_sites);
        if positions > MAX_POSITIONS_PER_BYTE.saturating_mul(bytes.len().max(1)) {
            return Err(tokens.error(
                frames_line,
                "Frames",
                format!(
                    "{n_frames} frames of {} joints and {n_sites} end sites are {positions} positions, more \
                     than {MAX_POSITIONS_PER_BYTE} per byte of this {}-byte file",
                    joints.len(),
                    bytes.len()
                ),
            ));
        }
        let mut motion = Array2::zeros((n_frames, n_channels));
        for frame_idx in 0..n_frames {
            for channel_idx in 0..n_channels {
                let field = || format!("frame {frame_idx} channel {channel_idx}");
                let (line, token) = tokens.next(&field()).map_err(|e| match e {
                    DataError::Parse { path, line, .. } => DataError::Parse {
                        path,
                        line,
                        field: field(),
                        message: format!("truncated motion: {frame_idx} of {n_frames} frames present"),
                    },
                    other => other,
                })?;
                motion[[frame_idx, channel_idx]] = parse_f64(token).ok_or_else(|| {
                    tokens.error(line, &field(), format!("`{}` is not a finite number", excerpt(token)))
                })?;
            }
        }
        if let Some(t) = tokens.tokens.get(tokens.pos) {
            return Err(tokens.error(
                t.line,
                "MOTION",
                format!("unexpected `{}` after the last frame", excerpt(t.text)),
            ));
        }
        Ok(Bvh { joints, frame_time, motion })
    }

    /// The number of frames.
    pub fn n_frames(&self) -> usize {
        self.motion.nrows()
    }

    /// The number of joints (end sites excluded).
    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// The number of channels per frame.
    pub fn n_channels(&self) -> usize {
        self.motion.ncols()
    }

    /// The index of the joint named `name` (a linear search).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The local rotation and translation of `joint_idx` at `frame_idx`: the translation is the
    /// `OFFSET` for a joint without position channels and the channel values (missing axes zero,
    /// `OFFSET` not added) for a joint with any, as Blender's importer reads them.
    pub fn local_transform(&self, frame_idx: usize, joint_idx: usize) -> (Mat3, Vec3) {
        let joint = &self.joints[joint_idx];
        let mut rotation = IDENTITY;
        let has_position = joint.channels.iter().any(|c| matches!(c, Channel::Position(_)));
        let mut translation = if has_position { [0.0; 3] } else { joint.offset };
        for (k, channel) in joint.channels.iter().enumerate() {
            let value = self.motion[[frame_idx, joint.first_channel + k]];
            match channel {
                Channel::Position(axis) => translation[axis.index()] = value,
                Channel::Rotation(axis) => {
                    rotation = geom::mat_mul(&rotation, &geom::rotation(*axis, value.to_radians()))
                }
            }
        }
        (rotation, translation)
    }

    /// Global rotations and positions of every joint at `frame_idx` (forward kinematics).
    pub fn global_transforms(&self, frame_idx: usize) -> Vec<(Mat3, Vec3)> {
        let mut out: Vec<(Mat3, Vec3)> = Vec::with_capacity(self.joints.len());
        for (joint_idx, joint) in self.joints.iter().enumerate() {
            let (rotation, translation) = self.local_transform(frame_idx, joint_idx);
            let global = match joint.parent {
                None => (rotation, translation),
                Some(parent) => {
                    let (parent_rot, parent_pos) = out[parent];
                    (
                        geom::mat_mul(&parent_rot, &rotation),
                        geom::add(&parent_pos, &geom::mat_vec(&parent_rot, &translation)),
                    )
                }
            };
            out.push(global);
        }
        out
    }

    /// Joint positions by forward kinematics, shape `(n_frames, n_joints, 3)`, file units.
    pub fn positions(&self) -> Array3<f64> {
        let mut out = Array3::zeros((self.n_frames(), self.n_joints(), 3));
        for frame_idx in 0..self.n_frames() {
            for (joint_idx, (_, p)) in self.global_transforms(frame_idx).into_iter().enumerate() {
                for c in 0..3 {
                    out[[frame_idx, joint_idx, c]] = p[c];
                }
            }
        }
        out
    }

    /// End-site positions by forward kinematics, shape `(n_frames, n_end_sites, 3)`, in joint order.
    pub fn end_site_positions(&self) -> Array3<f64> {
        let n_sites: usize = self.joints.iter().map(|j| j.end_sites.len()).sum();
        let mut out = Array3::zeros((self.n_frames(), n_sites, 3));
        for frame_idx in 0..self.n_frames() {
            let globals = self.global_transforms(frame_idx);
            let mut site_idx = 0;
            for (joint, (rot, pos)) in self.joints.iter().zip(globals.iter()) {
                for site in &joint.end_sites {
                    let p = geom::add(pos, &geom::mat_vec(rot, site));
                    for c in 0..3 {
                        out[[frame_idx, site_idx, c]] = p[c];
                    }
                    site_idx += 1;
                }
            }
        }
        out
    }

    /// Local joint rotations as unit quaternions `[w, x, y, z]`, shape `(n_frames, n_joints, 4)`.
    pub fn local_quaternions(&self) -> Array3<f64> {
        let mut out = Array3::zeros((self.n_frames(), self.n_joints(), 4));
        for frame_idx in 0..self.n_frames() {
            for joint_idx in 0..self.n_joints() {
                let q = Quat::from_mat(&self.local_transform(frame_idx, joint_idx).0).to_array();
                for c in 0..4 {
                    out[[frame_idx, joint_idx, c]] = q[c];
                }
            }
        }
        out
    }

    /// Global joint rotations as unit quaternions `[w, x, y, z]`, shape `(n_frames, n_joints, 4)`.
    pub fn global_quaternions(&self) -> Array3<f64> {
        let mut out = Array3::zeros((self.n_frames(), self.n_joints(), 4));
        for frame_idx in 0..self.n_frames() {
            for (joint_idx, (rot, _)) in self.global_transforms(frame_idx).into_iter().enumerate() {
                let q = Quat::from_mat(&rot).to_array();
                for c in 0..4 {
                    out[[frame_idx, joint_idx, c]] = q[c];
                }
            }
        }
        out
    }

    /// Replaces the rotation channels with local rotations given as quaternions `[w, x, y, z]` of shape
    /// `(n_frames, n_joints, 4)`, decomposed into each joint's own Euler order. Joints without
    /// rotation channels must get the identity. Fails on a wrong shape, a joint whose rotation
    /// channels are not three distinct axes, or a non-identity rotation for a joint without any.
    pub fn set_local_quaternions(&mut self, quaternions: &Array3<f64>) -> Result<()> {
        let expected = [self.n_frames(), self.n_joints(), 4];
        if quaternions.shape() != expected {
            return Err(DataError::invalid(
                "Bvh::set_local_quaternions",
                format!("quaternions have shape {:?}, expected {expected:?}", quaternions.shape()),
            ));
        }
        for (joint_idx, joint) in self.joints.iter().enumerate() {
            let rotation_columns: Vec<(usize, Axis)> = joint
                .channels
                .iter()
                .enumerate()
                .filter_map(|(k, c)| match c {
                    Channel::Rotation(a) => Some((joint.first_channel + k, *a)),
                    Channel::Position(_) => None,
                })
                .collect();
            let axes: Vec<Axis> = rotation_columns.iter().map(|c| c.1).collect();
            let distinct = axes.len() == 3 && axes[0] != axes[1] && axes[1] != axes[2] && axes[0] != axes[2];
            for frame_idx in 0..self.n_frames() {
                let q = Quat {
                    w: quaternions[[frame_idx, joint_idx, 0]],
                    x: quaternions[[frame_idx, joint_idx, 1]],
                    y: quaternions[[frame_idx, joint_idx, 2]],
                    z: quaternions[[frame_idx, joint_idx, 3]],
                };
                if axes.is_empty() {
                    if q.angle_to(&Quat::IDENTITY) > 1e-9 {
                        return Err(DataError::invalid(
                            "Bvh::set_local_quaternions",
                            format!(
                                "joint `{}` has no rotation channels but frame {frame_idx} rotates it",
                                joint.name
                            ),
                        ));
                    }
                    continue;
                }
                if !distinct {
                    return Err(DataError::invalid(
                        "Bvh::set_local_quaternions",
                        format!(
                            "joint `{}` has rotation channels {axes:?}, not three distinct axes",
                            joint.name
                        ),
                    ));
                }
                let angles = geom::mat_to_euler([axes[0], axes[1], axes[2]], &q.normalized().to_mat());
                for ((column, _), angle) in rotation_columns.iter().zip(angles) {
                    self.motion[[frame_idx, *column]] = angle.to_degrees();
                }
            }
        }
        Ok(())
    }

    /// The BVH text of this motion (tab indentation, LF line ends, 6 decimals).
    pub fn to_bvh_string(&self) -> String {
        let mut out = String::from("HIERARCHY\n");
        // Children lists in one pass (parents come before children, so file order is kept).
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); self.joints.len()];
        for (c, joint) in self.joints.iter().enumerate() {
            if let Some(p) = joint.parent.filter(|&p| p < c) {
                children[p].push(c);
            }
        }
        fn write_joint(bvh: &Bvh, children: &[Vec<usize>], joint_idx: usize, depth: usize, out: &mut String) {
            let joint = &bvh.joints[joint_idx];
            let indent = "\t".repeat(depth);
            let keyword = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
            let _ = writeln!(out, "{indent}{keyword} {}", joint.name);
            let _ = writeln!(out, "{indent}{{");
            let o = joint.offset;
            let _ = writeln!(out, "{indent}\tOFFSET {:.6} {:.6} {:.6}", o[0], o[1], o[2]);
            let names: Vec<String> = joint.channels.iter().map(|c| c.name()).collect();
            let _ = writeln!(out, "{indent}\tCHANNELS {} {}", names.len(), names.join(" "));
            for &child in &children[joint_idx] {
                write_joint(bvh, children, child, depth + 1, out);
            }
            for site in &joint.end_sites {
                let _ = writeln!(out, "{indent}\tEnd Site");
                let _ = writeln!(out, "{indent}\t{{");
                let _ = writeln!(out, "{indent}\t\tOFFSET {:.6} {:.6} {:.6}", site[0], site[1], site[2]);
                let _ = writeln!(out, "{indent}\t}}");
            }
            let _ = writeln!(out, "{indent}}}");
        }
        write_joint(self, &children, 0, 0, &mut out);
        let _ = writeln!(out, "MOTION");
        let _ = writeln!(out, "Frames: {}", self.n_frames());
        let _ = writeln!(out, "Frame Time: {:.7}", self.frame_time);
        for row in self.motion.rows() {
            let values: Vec<String> = row.iter().map(|v| format!("{v:.6}")).collect();
            out.push_str(&values.join(" "));
            out.push('\n');
        }
        out
    }

    /// Writes the motion as a BVH file, atomically.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        Ok(csgn_fs::write_atomic(path, self.to_bvh_string())?)
    }

    /// Joint positions as a `(3, T, V)` `f32` sequence (the layout of the rest of csgn), multiplied
    /// by `scale` (e.g. 0.01 for centimetres to metres) and with the BVH axes kept (y up).
    pub fn to_sequence(&self, scale: f64) -> Array3<f32> {
        let positions = self.positions();
        let (n_frames, n_joints) = (self.n_frames(), self.n_joints());
        Array3::from_shape_fn((3, n_frames, n_joints), |(c, t, v)| (positions[[t, v, c]] * scale) as f32)
    }

    /// The parent of every joint (`None` for the root).
    pub fn parents(&self) -> Vec<Option<usize>> {
        self.joints.iter().map(|j| j.parent).collect()
    }

    /// The joint names.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// The skeleton graph of the hierarchy (end sites excluded), named `name`, with the partition
    /// centre `centre` (a joint name; the root when `None`).
    pub fn skeleton(&self, name: &str, centre: Option<&str>) -> Result<csgn_graph::Skeleton> {
        let centre_idx = match centre {
            None => 0,
            Some(c) => self.joint_index(c).ok_or_else(|| {
                DataError::invalid("Bvh::skeleton", format!("centre joint `{c}` is not in the hierarchy"))
            })?,
        };
        Ok(csgn_graph::Skeleton::from_parents(name, self.joint_names(), self.parents(), centre_idx)?)
    }
}

/// Where [`parse_joint`] puts what it reads.
struct JointSink<'s> {
    joints: &'s mut Vec<BvhJoint>,
    names: &'s mut HashSet<String>,
    n_channels: &'s mut usize,
}

fn parse_joint(
    tokens: &mut Tokens<'_>,
    sink: &mut JointSink<'_>,
    parent: Option<usize>,
    depth: usize,
) -> Result<()> {
    let name_line = tokens.line();
    if depth > MAX_DEPTH {
        return Err(tokens.error(name_line, "JOINT", format!("joints nest deeper than {MAX_DEPTH} levels")));
    }
    let name = tokens.rest_of_line("joint name")?;
    let quoted = excerpt(&name);
    if !sink.names.insert(name.clone()) {
        return Err(tokens.error(name_line, "joint name", format!("joint `{quoted}` appears twice")));
    }
    tokens.expect("{")?;
    tokens.expect("OFFSET")?;
    let offset = [tokens.number("OFFSET x")?, tokens.number("OFFSET y")?, tokens.number("OFFSET z")?];
    let mut channels = Vec::new();
    if tokens.peek().is_some_and(|t| t.eq_ignore_ascii_case("CHANNELS")) {
        tokens.next("CHANNELS")?;
        let (_, count) = tokens.count("CHANNELS count")?;
        for k in 0..count {
            let field = format!("channel {k} of `{quoted}`");
            let (line, token) = tokens.next(&field)?;
            let channel = Channel::parse(token).ok_or_else(|| {
                tokens.error(line, &field, format!("`{}` is not a BVH channel", excerpt(token)))
            })?;
            channels.push(channel);
        }
    }
    let joint_idx = sink.joints.len();
    let first_channel = *sink.n_channels;
    *sink.n_channels += channels.len();
    sink.joints.push(BvhJoint { name, parent, offset, first_channel, channels, end_sites: Vec::new() });
    let body = format!("body of `{quoted}`");
    loop {
        let (line, token) = tokens.next(&body)?;
        if token == "}" {
            return Ok(());
        } else if token.eq_ignore_ascii_case("JOINT") {
            parse_joint(tokens, sink, Some(joint_idx), depth + 1)?;
        } else if token.eq_ignore_ascii_case("End") {
            tokens.expect("Site")?;
            tokens.expect("{")?;
            tokens.expect("OFFSET")?;
            let site =
                [tokens.number("End Site x")?, tokens.number("End Site y")?, tokens.number("End Site z")?];
            tokens.expect("}")?;
            sink.joints[joint_idx].end_sites.push(site);
        } else {
            return Err(tokens.error(line, &body, format!("unexpected `{}`", excerpt(token))));
        }
    }
}

/// The default source name for in-memory BVH text in errors.
pub fn memory_path() -> PathBuf {
    PathBuf::from("<memory>")
}
