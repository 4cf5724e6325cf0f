//! VMD motion reading and writing (every section), laid out as MMDAgent's `VMDFile.h` reads it.

use std::path::Path;

use crate::bytes::{ByteReader, PutLe, RecordRef};
use crate::error::MmdError;
use crate::name::MmdName;

/// The magic of the format this crate reads, padded with NULs to 30 bytes.
pub const VMD_MAGIC: &[u8] = b"Vocaloid Motion Data 0002";
/// Bytes of a bone or morph key's name field.
pub const VMD_BONE_NAME_LEN: usize = 15;
/// Bytes of the model name field of the header.
pub const VMD_MODEL_NAME_LEN: usize = 20;
/// Bytes of an IK switch's bone name field.
pub const VMD_IK_NAME_LEN: usize = 20;
/// Frames per second of VMD motion.
pub const VMD_FPS: f64 = 30.0;

const BONE_KEY_SIZE: usize = 111;
const MORPH_KEY_SIZE: usize = 23;
const CAMERA_KEY_SIZE: usize = 61;
const LIGHT_KEY_SIZE: usize = 28;
const SHADOW_KEY_SIZE: usize = 9;
/// The smallest IK key: frame, show flag and a zero switch count.
const IK_KEY_MIN_SIZE: usize = 9;

/// The 64 interpolation bytes of a bone key that give four linear curves (the default 20, 20, 107, 107).
pub const LINEAR_INTERPOLATION: [u8; 64] = interpolation_bytes([[20, 20, 107, 107]; 4]);

/// The 64 interpolation bytes for the control points `[x1, y1, x2, y2]` (each 0..=127) of the curves
/// X, Y, Z and rotation, in MMD's layout: four rows of 16 bytes, row `r` being the first row shifted by
/// `r` bytes (then a 1 and zeros, as MMD writes them), so that curve `c`'s points sit at bytes `16c`,
/// `16c + 4`, `16c + 8` and `16c + 12`.
pub const fn interpolation_bytes(curves: [[u8; 4]; 4]) -> [u8; 64] {
    let mut first_row = [0u8; 16];
    let mut curve = 0;
    while curve < 4 {
        let mut point = 0;
        while point < 4 {
            first_row[4 * point + curve] = curves[curve][point];
            point += 1;
        }
        curve += 1;
    }
    let mut out = [0u8; 64];
    let mut row = 0;
    while row < 4 {
        let mut k = 0;
        while k + row < 16 {
            out[16 * row + k] = first_row[k + row];
            k += 1;
        }
        // MMD ends each shifted row with a 1, then zeros.
        if row > 0 {
            out[16 * row + 16 - row] = 1;
        }
        row += 1;
    }
    out
}

/// One bone key frame.
#[derive(Clone, Debug, PartialEq)]
pub struct VmdBoneKey {
    /// The bone name (15-byte field).
    pub name: MmdName,
    /// The frame number (30 frames per second).
    pub frame: u32,
    /// The offset from the rest position, in the parent's frame (native left-handed coordinates).
    pub position: [f32; 3],
    /// The rotation quaternion (x, y, z, w), native left-handed coordinates.
    pub rotation: [f32; 4],
    /// The interpolation bytes: Bezier control points of the curves X, Y, Z and rotation.
    pub interpolation: [u8; 64],
}

impl VmdBoneKey {
    /// The control points `[x1, y1, x2, y2]` (0..=127) of curve `curve` (0: X, 1: Y, 2: Z, 3: rotation),
    /// read at bytes `16c`, `16c + 4`, `16c + 8`, `16c + 12` (as MMDAgent reads it: the first row may hold
    /// a physics flag in its bytes 2 and 3).
    pub fn curve(&self, curve: usize) -> [u8; 4] {
        let base = 16 * curve;
        [
            self.interpolation[base],
            self.interpolation[base + 4],
            self.interpolation[base + 8],
            self.interpolation[base + 12],
        ]
    }
}

/// One morph key frame.
#[derive(Clone, Debug, PartialEq)]
pub struct VmdMorphKey {
    /// The morph name (15-byte field).
    pub name: MmdName,
    /// The frame number.
    pub frame: u32,
    /// The morph weight.
    pub weight: f32,
}

/// One camera key frame.
#[derive(Clone, Debug, PartialEq)]
pub struct VmdCameraKey {
    /// The frame number.
    pub frame: u32,
    /// The distance from the target.
    pub distance: f32,
    /// The target position.
    pub position: [f32; 3],
    /// The rotation (Euler angles, radians).
    pub rotation: [f32; 3],
    /// The interpolation bytes.
    pub interpolation: [u8; 24],
    /// The view angle in degrees.
    pub view_angle: u32,
    /// The perspective flag.
    pub perspective: u8,
}

/// One light key frame.
#[derive(Clone, Debug, PartialEq)]
pub struct VmdLightKey {
    /// The frame number.
    pub frame: u32,
    /// The colour (RGB).
    pub color: [f32; 3],
    /// The direction.
    pub direction: [f32; 3],
}

/// One self-shadow key frame.
#[derive(Clone, Debug, PartialEq)]
pub struct VmdShadowKey {
    /// The frame number.
    pub frame: u32,
    /// The shadow mode.
    pub mode: u8,
    /// The shadow distance.
    pub distance: f32,
}

/// One IK key frame: the model's visibility and an on/off switch per IK bone.
#[derive(Clone, Debug, PartialEq)]
pub struct VmdIkKey {
    /// The frame number.
    pub frame: u32,
    /// The model's visibility flag.
    pub show: u8,
    /// The switches: IK bone name (20-byte field) and whether its chain is solved.
    pub switches: Vec<(MmdName, bool)>,
}

/// A VMD motion with every section. Keys are kept in file order (VMD keys are unsorted).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VmdMotion {
    /// The name of the model the motion was made for (20-byte field).
    pub model_name: MmdName,
    /// The bone keys.
    pub bone_keys: Vec<VmdBoneKey>,
    /// The morph keys.
    pub morph_keys: Vec<VmdMorphKey>,
    /// The camera keys.
    pub camera_keys: Vec<VmdCameraKey>,
    /// The light keys.
    pub light_keys: Vec<VmdLightKey>,
    /// The self-shadow keys.
    pub shadow_keys: Vec<VmdShadowKey>,
    /// The IK switch keys.
    pub ik_keys: Vec<VmdIkKey>,
}

impl VmdMotion {
    /// Reads a VMD file.
    pub fn read_file(path: impl AsRef<Path>) -> Result<VmdMotion, MmdError> {
        let path = path.as_ref();
        let label = path.display().to_string();
        let data = std::fs::read(path).map_err(|e| MmdError::io(label.clone(), "read", e))?;
        VmdMotion::from_bytes(&data, &label)
    }

    /// Parses VMD bytes; `file` names the source in errors.
    ///
    /// The file may end after any complete section (the missing sections are empty); a file that ends
    /// inside a section's count or records is an error naming the section, record and field.
    pub fn from_bytes(data: &[u8], file: &str) -> Result<VmdMotion, MmdError> {
        let mut r = ByteReader::new(data, file);
        r.section("header");
        let magic = r.bytes(30, "magic")?;
        let magic_text = MmdName::from_field(magic);
        if magic_text.as_bytes() != VMD_MAGIC {
            return Err(MmdError::BadMagic {
                file: file.to_string(),
                format: "VMD",
                expected: String::from_utf8_lossy(VMD_MAGIC).into_owned(),
                found: String::from_utf8_lossy(magic_text.as_bytes()).into_owned(),
            });
        }
        let model_name = MmdName::from_field(r.bytes(VMD_MODEL_NAME_LEN, "model name")?);
        let mut motion = VmdMotion { model_name, ..VmdMotion::default() };

        // A section is present unless the file ends right where it would start.
        r.section("bone keys");
        if r.remaining() == 0 {
            return Ok(motion);
        }
        let count = r.u32("count")? as usize;
        motion.bone_keys.reserve(r.capped_count(count, BONE_KEY_SIZE));
        for key_idx in 0..count {
            r.record(RecordRef::Index(key_idx));
            let name = MmdName::from_field(r.bytes(VMD_BONE_NAME_LEN, "name")?);
            let frame = r.u32("frame")?;
            let position = r.f32s::<3>("position")?;
            let rotation = r.f32s::<4>("rotation")?;
            let interpolation = r.array::<64>("interpolation")?;
            if position.iter().chain(&rotation).any(|v| !v.is_finite()) {
                return Err(r.invalid("position/rotation", "holds a non-finite value".to_string()));
            }
            motion.bone_keys.push(VmdBoneKey { name, frame, position, rotation, interpolation });
        }

        r.section("morph keys");
        if r.remaining() == 0 {
            return Ok(motion);
        }
        let count = r.u32("count")? as usize;
        motion.morph_keys.reserve(r.capped_count(count, MORPH_KEY_SIZE));
        for key_idx in 0..count {
            r.record(RecordRef::Index(key_idx));
            let name = MmdName::from_field(r.bytes(VMD_BONE_NAME_LEN, "name")?);
            let frame = r.u32("frame")?;
            let weight = r.f32("weight")?;
            motion.morph_keys.push(VmdMorphKey { name, frame, weight });
        }

        r.section("camera keys");
        if r.remaining() == 0 {
            return Ok(motion);
        }
        let count = r.u32("count")? as usize;
        motion.camera_keys.reserve(r.capped_count(count, CAMERA_KEY_SIZE));
        for key_idx in 0..count {
            r.record(RecordRef::Index(key_idx));
            let frame = r.u32("frame")?;
            let distance = r.f32("distance")?;
            let position = r.f32s::<3>("position")?;
            let rotation = r.f32s::<3>("rotation")?;
            let interpolation = r.array::<24>("interpolation")?;
            let view_angle = r.u32("view angle")?;
            let perspective = r.u8("perspective")?;
            motion.camera_keys.push(VmdCameraKey {
                frame,
                distance,
                position,
                rotation,
                interpolation,
                view_angle,
                perspective,
            });
        }

        r.section("light keys");
        if r.remaining() == 0 {
            return Ok(motion);
        }
        let count = r.u32("count")? as usize;
        motion.light_keys.reserve(r.capped_count(count, LIGHT_KEY_SIZE));
        for key_idx in 0..count {
            r.record(RecordRef::Index(key_idx));
            let frame = r.u32("frame")?;
            let color = r.f32s::<3>("color")?;
            let direction = r.f32s::<3>("direction")?;
            motion.light_keys.push(VmdLightKey { frame, color, direction });
        }

        r.section("self-shadow keys");
        if r.remaining() == 0 {
            return Ok(motion);
        }
        let count = r.u32("count")? as usize;
        motion.shadow_keys.reserve(r.capped_count(count, SHADOW_KEY_SIZE));
        for key_idx in 0..count {
            r.record(RecordRef::Index(key_idx));
            let frame = r.u32("frame")?;
            let mode = r.u8("mode")?;
            let distance = r.f32("distance")?;
            motion.shadow_keys.push(VmdShadowKey { frame, mode, distance });
        }

        r.section("IK keys");
        if r.remaining() == 0 {
            return Ok(motion);
        }
        let count = r.u32("count")? as usize;
        motion.ik_keys.reserve(r.capped_count(count, IK_KEY_MIN_SIZE));
        for key_idx in 0..count {
            r.record(RecordRef::Index(key_idx));
            let frame = r.u32("frame")?;
            let show = r.u8("show")?;
            let n_switches = r.u32("switch count")? as usize;
            let mut switches = Vec::with_capacity(r.capped_count(n_switches, VMD_IK_NAME_LEN + 1));
            for switch_idx in 0..n_switches {
                r.record(RecordRef::Sub(key_idx, "switch", switch_idx));
                let name = MmdName::from_field(r.bytes(VMD_IK_NAME_LEN, "IK bone name")?);
                let enabled = r.u8("enabled")? != 0;
                switches.push((name, enabled));
            }
            motion.ik_keys.push(VmdIkKey { frame, show, switches });
        }
        Ok(motion)
    }

    /// The file bytes of this motion, with every section (empty sections are written with count 0).
    ///
    /// Names are written as stored; a name longer than its field is cut to the field.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(54 + self.bone_keys.len() * BONE_KEY_SIZE + 20);
        let mut magic = [0u8; 30];
        magic[..VMD_MAGIC.len()].copy_from_slice(VMD_MAGIC);
        out.extend_from_slice(&magic);
        out.extend_from_slice(&self.model_name.to_field::<VMD_MODEL_NAME_LEN>());
        out.put_u32(self.bone_keys.len() as u32);
        for key in &self.bone_keys {
            out.extend_from_slice(&key.name.to_field::<VMD_BONE_NAME_LEN>());
            out.put_u32(key.frame);
            out.put_f32s(&key.position);
            out.put_f32s(&key.rotation);
            out.extend_from_slice(&key.interpolation);
        }
        out.put_u32(self.morph_keys.len() as u32);
        for key in &self.morph_keys {
            out.extend_from_slice(&key.name.to_field::<VMD_BONE_NAME_LEN>());
            out.put_u32(key.frame);
            out.put_f32s(&[key.weight]);
        }
        out.put_u32(self.camera_keys.len() as u32);
        for key in &self.camera_keys {
            out.put_u32(key.frame);
            out.put_f32s(&[key.distance]);
            out.put_f32s(&key.position);
            out.put_f32s(&key.rotation);
            out.extend_from_slice(&key.interpolation);
            out.put_u32(key.view_angle);
            out.push(key.perspective);
        }
        out.put_u32(self.light_keys.len() as u32);
        for key in &self.light_keys {
            out.put_u32(key.frame);
            out.put_f32s(&key.color);
            out.put_f32s(&key.direction);
        }
        out.put_u32(self.shadow_keys.len() as u32);
        for key in &self.shadow_keys {
            out.put_u32(key.frame);
            out.push(key.mode);
            out.put_f32s(&[key.distance]);
        }
        out.put_u32(self.ik_keys.len() as u32);
        for key in &self.ik_keys {
            out.put_u32(key.frame);
            out.push(key.show);
            out.put_u32(key.switches.len() as u32);
            for (name, enabled) in &key.switches {
                out.extend_from_slice(&name.to_field::<VMD_IK_NAME_LEN>());
                out.push(u8::from(*enabled));
            }
        }
        out
    }

    /// Writes the motion to a file, atomically.
    pub fn write_file(&self, path: impl AsRef<Path>) -> Result<(), MmdError> {
        Ok(csgn_fs::write_atomic(path, self.to_bytes())?)
    }

    /// The last frame of any bone key (0 without keys).
    pub fn last_bone_frame(&self) -> u32 {
        self.bone_keys.iter().map(|key| key.frame).max().unwrap_or(0)
    }
}
