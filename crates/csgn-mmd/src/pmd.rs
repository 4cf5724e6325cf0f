//! PMD model reading (header through the IK chains), laid out as MMDAgent's `PMDFile.h` reads it.

use std::path::Path;

use crate::bytes::{ByteReader, RecordRef};
use crate::error::MmdError;
use crate::name::MmdName;

/// Size of one vertex record.
const VERTEX_SIZE: usize = 38;
/// Size of one material record.
const MATERIAL_SIZE: usize = 70;
/// Size of one bone record.
const BONE_SIZE: usize = 39;
/// Size of an IK chain record without its links.
const IK_HEAD_SIZE: usize = 11;

/// The most CCD iterations [`crate::ModelEvaluator`] runs for one IK chain, whatever the file says.
/// Real models ask for 3 (toes) to 40 (legs) and CCD converges or stalls well within that; a corrupt
/// or hostile count of 65,535 made every frame take over 100 ms. 256 keeps every real chain as
/// written and bounds the rest.
pub const MAX_IK_ITERATIONS: u16 = 256;

/// The smallest per-step angle (radians) the evaluator uses as a chain's limit. A limit at or below
/// zero, or as tiny as 1e-30, would never let the chain move; real limits are 0.5 to 2 raw units
/// (times pi: 1.5 to 6 rad per step), thousands of times above this floor.
pub const MIN_IK_STEP: f64 = 1e-4;

/// The depth of every bone below its root (0 for a root), in one pass over the bones: memory and
/// time linear in the bone count however deep the hierarchy. A parent index that is not a bone
/// counts as no parent. Fails with the index of the first bone whose parent chain forms a cycle.
pub fn bone_depths(parents: &[Option<usize>]) -> Result<Vec<usize>, usize> {
    const UNSEEN: usize = usize::MAX;
    const ON_PATH: usize = usize::MAX - 1;
    let n = parents.len();
    let mut depth = vec![UNSEEN; n];
    let mut path = Vec::new();
    for start in 0..n {
        let mut current = start;
        let known = loop {
            match depth[current] {
                UNSEEN => {}
                ON_PATH => return Err(start),
                d => break Some(d),
            }
            depth[current] = ON_PATH;
            path.push(current);
            match parents[current] {
                Some(parent) if parent < n => current = parent,
                _ => break None,
            }
        };
        let mut next = known.map_or(0, |d| d + 1);
        while let Some(bone) = path.pop() {
            depth[bone] = next;
            next += 1;
        }
    }
    Ok(depth)
}

/// The type byte of a PMD bone (MMDAgent's `PMDFile.h`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoneType {
    /// 0: rotates.
    Rotate,
    /// 1: rotates and moves.
    RotateMove,
    /// 2: an IK handle (the goal of a chain).
    IkHandle,
    /// 3: unknown.
    Unknown,
    /// 4: a member of an IK chain.
    UnderIk,
    /// 5: copies the rotation of its `target` bone.
    UnderRotate,
    /// 6: the tip an IK chain pulls.
    IkEffector,
    /// 7: an invisible tip (names ending in 先).
    Invisible,
    /// 8: a twist bone.
    Twist,
    /// 9: follows a fraction (its `target` field, in percent) of its `child` bone's rotation.
    FollowRotate,
    /// Any other type byte.
    Other(u8),
}

impl BoneType {
    /// The type of a type byte.
    pub fn from_byte(byte: u8) -> BoneType {
        match byte {
            0 => BoneType::Rotate,
            1 => BoneType::RotateMove,
            2 => BoneType::IkHandle,
            3 => BoneType::Unknown,
            4 => BoneType::UnderIk,
            5 => BoneType::UnderRotate,
            6 => BoneType::IkEffector,
            7 => BoneType::Invisible,
            8 => BoneType::Twist,
            9 => BoneType::FollowRotate,
            other => BoneType::Other(other),
        }
    }
}

/// One PMD bone.
#[derive(Clone, Debug, PartialEq)]
pub struct PmdBone {
    /// The name (from a 20-byte field).
    pub name: MmdName,
    /// The parent bone; `None` for a root (stored as -1).
    pub parent: Option<usize>,
    /// The raw `child` (tail) field; for [`BoneType::FollowRotate`] the bone whose rotation is followed.
    pub child: i16,
    /// The bone type.
    pub bone_type: BoneType,
    /// The raw `target` field: the copied bone for [`BoneType::UnderRotate`], the coefficient in percent
    /// for [`BoneType::FollowRotate`].
    pub target: i16,
    /// The absolute head position in model space, native (left-handed) coordinates.
    pub position: [f32; 3],
}

/// One IK chain of a PMD model.
#[derive(Clone, Debug, PartialEq)]
pub struct PmdIkChain {
    /// The IK bone: the goal handle (e.g. 左足ＩＫ).
    pub ik_bone: usize,
    /// The effector: the bone pulled to the goal (e.g. 左足首).
    pub effector: usize,
    /// The links, ordered from the effector's parent towards the root.
    pub links: Vec<usize>,
    /// The number of CCD iterations as stored (the evaluator runs at most [`MAX_IK_ITERATIONS`]).
    pub iterations: u16,
    /// The raw per-step angle limit as stored (MMDAgent multiplies it by pi to get radians; the
    /// evaluator uses at least [`MIN_IK_STEP`] radians).
    pub limit: f32,
}

/// A PMD model, read from the header through the IK chains (morphs and the rest are not read).
#[derive(Clone, Debug, PartialEq)]
pub struct PmdModel {
    /// The format version (1.0).
    pub version: f32,
    /// The model name (from a 20-byte field).
    pub name: MmdName,
    /// The comment (from a 256-byte field).
    pub comment: MmdName,
    /// The number of vertices (the records are skipped).
    pub n_vertices: usize,
    /// The number of triangle vertex indices (the records are skipped).
    pub n_indices: usize,
    /// The number of materials (the records are skipped).
    pub n_materials: usize,
    /// The bones, in file order.
    pub bones: Vec<PmdBone>,
    /// The IK chains, in file order.
    pub ik_chains: Vec<PmdIkChain>,
}

impl PmdModel {
    /// Reads a PMD file.
    pub fn read_file(path: impl AsRef<Path>) -> Result<PmdModel, MmdError> {
        let path = path.as_ref();
        let label = path.display().to_string();
        let data = std::fs::read(path).map_err(|e| MmdError::io(label.clone(), "read", e))?;
        PmdModel::from_bytes(&data, &label)
    }

    /// Parses PMD bytes; `file` names the source in errors.
    ///
    /// Checks that every parent, IK bone, effector and link index is a bone, that the parents form a
    /// forest (no cycles), that type-5 bones copy an existing bone and type-9 bones follow an existing bone.
    pub fn from_bytes(data: &[u8], file: &str) -> Result<PmdModel, MmdError> {
        let mut r = ByteReader::new(data, file);
        r.section("header");
        let magic = r.bytes(3, "magic")?;
        if magic != b"Pmd" {
            return Err(MmdError::BadMagic {
                file: file.to_string(),
                format: "PMD",
                expected: "Pmd".to_string(),
                found: String::from_utf8_lossy(magic).into_owned(),
            });
        }
        let version = r.f32("version")?;
        let name = MmdName::from_field(r.bytes(20, "name")?);
        let comment = MmdName::from_field(r.bytes(256, "comment")?);

        r.section("vertices");
        let n_vertices = r.u32("count")? as usize;
        r.skip_records(n_vertices, VERTEX_SIZE, "vertex")?;
        r.section("indices");
        let n_indices = r.u32("count")? as usize;
        r.skip_records(n_indices, 2, "index")?;
        r.section("materials");
        let n_materials = r.u32("count")? as usize;
        r.skip_records(n_materials, MATERIAL_SIZE, "material")?;

        r.section("bones");
        let n_bones = r.u16("count")? as usize;
        let mut bones = Vec::with_capacity(r.capped_count(n_bones, BONE_SIZE));
        for bone_idx in 0..n_bones {
            r.record(RecordRef::Index(bone_idx));
            let name = MmdName::from_field(r.bytes(20, "name")?);
            let parent_raw = r.i16("parent")?;
            let child = r.i16("child")?;
            let bone_type = BoneType::from_byte(r.u8("type")?);
            let target = r.i16("target")?;
            let position = r.f32s::<3>("position")?;
            let parent = match parent_raw {
                -1 => None,
                p if p >= 0 && (p as usize) < n_bones && p as usize != bone_idx => Some(p as usize),
                p => {
                    return Err(
                        r.invalid("parent", format!("{p} is not -1 or another of the {n_bones} bones"))
                    );
                }
            };
            if position.iter().any(|v| !v.is_finite()) {
                return Err(r.invalid("position", format!("{position:?} is not finite")));
            }
            let index_ok = |i: i16| i >= 0 && (i as usize) < n_bones;
            match bone_type {
                BoneType::UnderRotate if !index_ok(target) => {
                    return Err(r.invalid("target", format!("type-5 bone copies bone {target}, not a bone")));
                }
                BoneType::FollowRotate if !index_ok(child) => {
                    return Err(r.invalid("child", format!("type-9 bone follows bone {child}, not a bone")));
                }
                _ => {}
            }
            bones.push(PmdBone { name, parent, child, bone_type, target, position });
        }
        // The parents must form a forest (checked in linear time).
        let parents: Vec<Option<usize>> = bones.iter().map(|bone| bone.parent).collect();
        if let Err(bone_idx) = bone_depths(&parents) {
            r.record(RecordRef::Index(bone_idx));
            return Err(r.invalid("parent", "the parent chain forms a cycle".to_string()));
        }

        r.section("IK chains");
        let n_chains = r.u16("count")? as usize;
        let mut ik_chains = Vec::with_capacity(r.capped_count(n_chains, IK_HEAD_SIZE));
        let bone_index = |r: &ByteReader<'_>, raw: i16, field: &'static str| -> Result<usize, MmdError> {
            if raw >= 0 && (raw as usize) < n_bones {
                Ok(raw as usize)
            } else {
                Err(r.invalid(field, format!("{raw} is not one of the {n_bones} bones")))
            }
        };
        for chain_idx in 0..n_chains {
            r.record(RecordRef::Index(chain_idx));
            let ik_raw = r.i16("IK bone")?;
            let ik_bone = bone_index(&r, ik_raw, "IK bone")?;
            let effector_raw = r.i16("effector")?;
            let effector = bone_index(&r, effector_raw, "effector")?;
            let n_links = r.u8("link count")? as usize;
            let iterations = r.u16("iterations")?;
            let limit = r.f32("limit")?;
            if !limit.is_finite() {
                return Err(r.invalid("limit", format!("{limit} is not finite")));
            }
            let mut links = Vec::with_capacity(r.capped_count(n_links, 2));
            for link_idx in 0..n_links {
                r.record(RecordRef::Sub(chain_idx, "link", link_idx));
                let raw = r.i16("link")?;
                links.push(bone_index(&r, raw, "link")?);
            }
            ik_chains.push(PmdIkChain { ik_bone, effector, links, iterations, limit });
        }
        Ok(PmdModel { version, name, comment, n_vertices, n_indices, n_materials, bones, ik_chains })
    }

    /// The index of the bone whose stored name equals `name`'s Shift-JIS bytes.
    pub fn bone_index(&self, name: &str) -> Option<usize> {
        let encoded = MmdName::encode(name, usize::MAX).ok()?;
        self.bone_index_by_name(&encoded)
    }

    /// The index of the first bone whose stored name is exactly `name`.
    pub fn bone_index_by_name(&self, name: &MmdName) -> Option<usize> {
        self.bones.iter().position(|bone| &bone.name == name)
    }

    /// Bone indices ordered parents first (a topological order; file order among independent bones).
    /// A hand-built model whose parents form a cycle gets file order.
    pub fn bone_order(&self) -> Vec<usize> {
        let parents: Vec<Option<usize>> = self.bones.iter().map(|bone| bone.parent).collect();
        let depth = bone_depths(&parents).unwrap_or_else(|_| vec![0; parents.len()]);
        let mut order: Vec<usize> = (0..parents.len()).collect();
        order.sort_by_key(|&bone_idx| depth[bone_idx]);
        order
    }
}
