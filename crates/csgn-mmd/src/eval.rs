//! Motion evaluation with MMD's semantics: key sampling, forward kinematics with the bone-type rules and
//! leg IK by cyclic coordinate descent, as MMDAgent's MMD library (Nagoya Institute of Technology) does
//! it in `VMD.cpp`, `MotionController.cpp`, `PMDBone.cpp` and `PMDIK.cpp`.
//!
//! Everything here works in the crate's right-handed frame: MMD's native frame (left-handed, +Y up, the
//! model facing -Z, its left side at +X) mirrored in z, so positions are (x, y, -z) and quaternions
//! (-x, -y, z, w) of the native values. In this frame +Y is up, the model faces +Z and its left side is at
//! +X, and a knee bends by a positive angle about its X axis (MMDAgent's convention).

use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;

use crate::curve::bezier_ease;
use crate::error::MmdError;
use crate::math::{Quat, Transform, Vec3, add, cross, dot, mirror_z, norm, scale, sub};
use crate::name::MmdName;
use crate::pmd::{BoneType, MAX_IK_ITERATIONS, MIN_IK_STEP, PmdModel, bone_depths};
use crate::vmd::{VMD_BONE_NAME_LEN, VmdMotion};

/// Squared distance below which a chain counts as converged (0.01 units).
const IK_MIN_DISTANCE_SQUARED: f64 = 1e-4;
/// Step angles below this are skipped.
const IK_MIN_ANGLE: f64 = 1e-8;
/// Smallest total knee angle the knee rule allows (MMDAgent's `PMDIK_MINROTSUM`).
const KNEE_MIN_ANGLE: f64 = 0.002;
/// Squared rotation-axis lengths below this count as no axis.
const IK_MIN_AXIS_SQUARED: f64 = 1e-18;

/// The most bone updates the IK chains of one model may need per frame (an upper bound computed
/// from the chains, their links, the effector depths and [`MAX_IK_ITERATIONS`]). Real models need a
/// few thousand (Mei: 4 chains); a model over this bound (about 0.1 s per frame) is refused by
/// [`ModelEvaluator::new`] rather than evaluated for hours.
pub const MAX_IK_WORK: usize = 1 << 22;

/// Options of [`ModelEvaluator::pose`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalOptions {
    /// Solve the model's IK chains (subject to the motion's IK switches). Default: true.
    pub solve_ik: bool,
    /// Radians per unit of a chain's raw limit: pi as in MMDAgent (0.314 rad per step for Mei); some
    /// other loaders use 4.
    pub ik_limit_scale: f64,
    /// The most frames a sampled motion may have (default 324 000: three hours at 30 fps).
    pub max_frames: usize,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions { solve_ik: true, ik_limit_scale: PI, max_frames: 324_000 }
    }
}

/// One key of a bone track, in the right-handed frame.
#[derive(Clone, Debug, PartialEq)]
struct TrackKey {
    frame: u32,
    position: Vec3,
    rotation: Quat,
    /// Control points of the curves X, Y, Z and rotation.
    curves: [[u8; 4]; 4],
}

/// The keys of one bone, sorted by frame, at most one per frame.
#[derive(Clone, Debug, Default, PartialEq)]
struct BoneTrack {
    keys: Vec<TrackKey>,
}

impl BoneTrack {
    /// The key value at `frame`: the pair of keys around it, eased by the later key's curves; the first
    /// key's value before it and the last key's after it.
    fn sample(&self, frame: f64) -> (Vec3, Quat) {
        let keys = &self.keys;
        let first = &keys[0];
        if frame <= first.frame as f64 {
            return (first.position, first.rotation);
        }
        let last = &keys[keys.len() - 1];
        if frame >= last.frame as f64 {
            return (last.position, last.rotation);
        }
        // The first key after `frame`; there is one because frame < last.frame.
        let next_idx = keys.partition_point(|key| key.frame as f64 <= frame);
        let (k0, k1) = (&keys[next_idx - 1], &keys[next_idx]);
        let w = (frame - k0.frame as f64) / (k1.frame as f64 - k0.frame as f64);
        if w == 0.0 {
            return (k0.position, k0.rotation);
        }
        let mut position = [0.0; 3];
        for axis in 0..3 {
            let eased = bezier_ease(w, k1.curves[axis]);
            position[axis] = k0.position[axis] + (k1.position[axis] - k0.position[axis]) * eased;
        }
        let rotation = k0.rotation.slerp(k1.rotation, bezier_ease(w, k1.curves[3]));
        (position, rotation)
    }
}

/// A VMD motion bound to a model: one track per bone (by exact 15-byte name match) and the IK switches.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundMotion {
    tracks: Vec<Option<BoneTrack>>,
    /// IK switch keys sorted by frame: (frame, per chain Some(enabled) where the key names the chain).
    ik_switches: Vec<(u32, Vec<Option<bool>>)>,
    last_frame: u32,
    n_matched_keys: usize,
    n_unmatched_keys: usize,
}

impl BoundMotion {
    /// The number of frames at 30 fps from frame 0 through the last bone key.
    pub fn n_frames(&self) -> usize {
        self.last_frame as usize + 1
    }

    /// The last bone key frame (0 without keys).
    pub fn last_frame(&self) -> u32 {
        self.last_frame
    }

    /// The number of bone keys that found a bone of the model.
    pub fn n_matched_keys(&self) -> usize {
        self.n_matched_keys
    }

    /// The number of bone keys whose name is no bone of the model (MMD ignores them).
    pub fn n_unmatched_keys(&self) -> usize {
        self.n_unmatched_keys
    }

    /// Whether bone `bone_idx` has keys.
    pub fn has_track(&self, bone_idx: usize) -> bool {
        self.tracks.get(bone_idx).is_some_and(Option::is_some)
    }

    /// Which chains are switched on at `frame`: the latest IK key at or before it that names the chain's
    /// IK bone decides; chains are on before any such key.
    pub fn ik_enabled(&self, frame: f64, n_chains: usize) -> Vec<bool> {
        let mut enabled = vec![true; n_chains];
        for (key_frame, switches) in &self.ik_switches {
            if *key_frame as f64 > frame {
                break;
            }
            for (chain_idx, switch) in switches.iter().enumerate().take(n_chains) {
                if let Some(on) = switch {
                    enabled[chain_idx] = *on;
                }
            }
        }
        enabled
    }
}

/// The motion state of every bone at one instant, before the bone-type rules: local rotations and the
/// key translations (offsets from rest in the parent's frame), right-handed.
#[derive(Clone, Debug, PartialEq)]
pub struct BoneState {
    /// Local rotation per bone.
    pub rotations: Vec<Quat>,
    /// Key translation per bone.
    pub translations: Vec<Vec3>,
}

impl BoneState {
    /// The rest state of `n_bones` bones.
    pub fn rest(n_bones: usize) -> BoneState {
        BoneState { rotations: vec![Quat::IDENTITY; n_bones], translations: vec![[0.0; 3]; n_bones] }
    }
}

/// A posed model at one instant: the bone state after IK and the world transform of every bone.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    /// The bone state (motion values, with IK link rotations replaced by the solver's).
    pub state: BoneState,
    /// World transform per bone (right-handed): the bone's head position and its world rotation.
    pub world: Vec<Transform>,
}

/// A prepared IK chain.
#[derive(Clone, Debug)]
struct IkPlan {
    ik_bone: usize,
    effector: usize,
    /// Per link: the bone, whether it is a knee, and the bones from it down to the effector (to refresh).
    links: Vec<(usize, bool, Vec<usize>)>,
    iterations: usize,
    raw_limit: f64,
}

/// How the bone keys and the model name of a VMD motion match a model ([`ModelEvaluator::match_motion`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MotionMatch {
    /// The model's name.
    pub model: String,
    /// The name of the model the motion was made for (its header field).
    pub motion_model: String,
    /// The motion's bone keys.
    pub n_keys: usize,
    /// The distinct bone names of the motion's keys.
    pub n_names: usize,
    /// Every key name that is no bone of the model, in the order of first appearance, with its number
    /// of keys (all dropped when the motion plays on the model).
    pub unmatched: Vec<(String, usize)>,
}

impl MotionMatch {
    /// The number of keys dropped because their name is no bone of the model.
    pub fn n_unmatched_keys(&self) -> usize {
        self.unmatched.iter().map(|(_, n)| n).sum()
    }

    /// Whether the motion names another model than this one (after trimming spaces).
    pub fn model_differs(&self) -> bool {
        self.motion_model.trim() != self.model.trim()
    }

    /// One-line warnings about `motion` (its file, for the messages): one for the unmatched keys, with
    /// the first `max_names` of their names, and one for a model name that differs; none when both
    /// match.
    pub fn warnings(&self, motion: &str, max_names: usize) -> Vec<String> {
        let mut out = Vec::new();
        if !self.unmatched.is_empty() {
            let shown: Vec<String> =
                self.unmatched.iter().take(max_names).map(|(name, n)| format!("`{name}` ({n})")).collect();
            let more = self.unmatched.len().saturating_sub(max_names);
            let more = if more > 0 { format!(" and {more} more") } else { String::new() };
            out.push(format!(
                "{motion}: {} of {} bone keys ({} of {} bone names) match no bone of model `{}` and are \
                 dropped: {}{more}",
                self.n_unmatched_keys(),
                self.n_keys,
                self.unmatched.len(),
                self.n_names,
                self.model,
                shown.join(", ")
            ));
        }
        if self.model_differs() {
            out.push(format!(
                "{motion}: the motion was made for model `{}`, not `{}`; bones of the same name are played",
                self.motion_model, self.model
            ));
        }
        out
    }
}

/// Evaluates VMD motion on one PMD model with MMD's semantics.
#[derive(Clone, Debug)]
pub struct ModelEvaluator {
    model_name: String,
    bone_names: Vec<MmdName>,
    parents: Vec<Option<usize>>,
    bone_types: Vec<BoneType>,
    /// For type 5: the copied bone; for type 9: (followed bone, coefficient).
    copy_source: Vec<Option<usize>>,
    follow_source: Vec<Option<(usize, f64)>>,
    order: Vec<usize>,
    rest_positions: Vec<Vec3>,
    offsets: Vec<Vec3>,
    chains: Vec<IkPlan>,
    chain_ik_names: Vec<MmdName>,
}

impl ModelEvaluator {
    /// Prepares a model: rest positions and offsets in the right-handed frame, the parents-first order,
    /// the bone-type sources and the IK chains (knees are the links whose name contains ひざ).
    ///
    /// Fails when a parent, type-5 target, type-9 child or IK index is not a bone, or the parents form a
    /// cycle (possible only for a model built by hand; the reader rejects such files).
    pub fn new(model: &PmdModel) -> Result<ModelEvaluator, MmdError> {
        let n_bones = model.bones.len();
        let model_name = model.name.to_text();
        let invalid =
            |section: &'static str, record: usize, field: &'static str, message: String| MmdError::Invalid {
                file: format!("model `{model_name}`"),
                section,
                record: format!("record {record}"),
                field,
                message,
            };
        let in_range = |i: i16| i >= 0 && (i as usize) < n_bones;
        let mut copy_source = vec![None; n_bones];
        let mut follow_source = vec![None; n_bones];
        for (bone_idx, bone) in model.bones.iter().enumerate() {
            if let Some(parent) = bone.parent
                && parent >= n_bones
            {
                return Err(invalid("bones", bone_idx, "parent", format!("{parent} is not a bone")));
            }
            match bone.bone_type {
                BoneType::UnderRotate => {
                    if !in_range(bone.target) {
                        return Err(invalid(
                            "bones",
                            bone_idx,
                            "target",
                            format!("{} is not a bone", bone.target),
                        ));
                    }
                    copy_source[bone_idx] = Some(bone.target as usize);
                }
                BoneType::FollowRotate => {
                    if !in_range(bone.child) {
                        return Err(invalid(
                            "bones",
                            bone_idx,
                            "child",
                            format!("{} is not a bone", bone.child),
                        ));
                    }
                    follow_source[bone_idx] = Some((bone.child as usize, bone.target as f64 / 100.0));
                }
                _ => {}
            }
        }
        // Depth of each bone, in linear time; a cycle is an error.
        let parents: Vec<Option<usize>> = model.bones.iter().map(|bone| bone.parent).collect();
        let depth = bone_depths(&parents).map_err(|bone_idx| {
            invalid("bones", bone_idx, "parent", "the parent chain forms a cycle".to_string())
        })?;
        let mut order: Vec<usize> = (0..n_bones).collect();
        order.sort_by_key(|&bone_idx| depth[bone_idx]);

        let rest_positions: Vec<Vec3> =
            model.bones.iter().map(|bone| mirror_z(bone.position.map(f64::from))).collect();
        let offsets = (0..n_bones)
            .map(|bone_idx| match model.bones[bone_idx].parent {
                Some(parent) => sub(rest_positions[bone_idx], rest_positions[parent]),
                None => rest_positions[bone_idx],
            })
            .collect();

        let mut chains = Vec::with_capacity(model.ik_chains.len());
        let mut work = 0usize;
        for (chain_idx, chain) in model.ik_chains.iter().enumerate() {
            for &bone in [chain.ik_bone, chain.effector].iter().chain(&chain.links) {
                if bone >= n_bones {
                    return Err(invalid("IK chains", chain_idx, "bone", format!("{bone} is not a bone")));
                }
            }
            // An upper bound on this chain's bone updates per frame: the forward kinematics after it,
            // and per iteration (plus the set-up) each link's refresh path, at most the effector's depth.
            let iterations = chain.iterations.min(MAX_IK_ITERATIONS) as usize;
            let per_pass = chain.links.len().saturating_mul(depth[chain.effector] + 2);
            work = work.saturating_add(n_bones).saturating_add(per_pass.saturating_mul(iterations + 1));
            if work > MAX_IK_WORK {
                return Err(invalid(
                    "IK chains",
                    chain_idx,
                    "links",
                    format!(
                        "the first {} of {} chains would need over {MAX_IK_WORK} bone updates per frame \
                         ({n_bones} bones, effector depth {}, {} links, {iterations} iterations)",
                        chain_idx + 1,
                        model.ik_chains.len(),
                        depth[chain.effector],
                        chain.links.len()
                    ),
                ));
            }
            // The effector and its ancestors, effector first.
            let mut ancestors = vec![chain.effector];
            while let Some(parent) = model.bones[*ancestors.last().expect("non-empty")].parent {
                ancestors.push(parent);
            }
            let links = chain
                .links
                .iter()
                .map(|&link| {
                    let is_knee = model.bones[link].name.to_text().contains("ひざ");
                    let path = match ancestors.iter().position(|&b| b == link) {
                        Some(pos) => ancestors[..=pos].iter().rev().copied().collect(),
                        None => vec![link],
                    };
                    (link, is_knee, path)
                })
                .collect();
            chains.push(IkPlan {
                ik_bone: chain.ik_bone,
                effector: chain.effector,
                links,
                iterations: chain.iterations.min(MAX_IK_ITERATIONS) as usize,
                raw_limit: chain.limit as f64,
            });
        }
        let chain_ik_names =
            model.ik_chains.iter().map(|chain| model.bones[chain.ik_bone].name.clone()).collect();
        Ok(ModelEvaluator {
            model_name,
            bone_names: model.bones.iter().map(|bone| bone.name.clone()).collect(),
            parents: model.bones.iter().map(|bone| bone.parent).collect(),
            bone_types: model.bones.iter().map(|bone| bone.bone_type).collect(),
            copy_source,
            follow_source,
            order,
            rest_positions,
            offsets,
            chains,
            chain_ik_names,
        })
    }

    /// The model's name.
    pub fn model_name(&self) -> &str {
        &self.model_name
    }

    /// The number of bones.
    pub fn n_bones(&self) -> usize {
        self.bone_names.len()
    }

    /// The number of IK chains.
    pub fn n_chains(&self) -> usize {
        self.chains.len()
    }

    /// The rest (head) position of every bone, right-handed.
    pub fn rest_positions(&self) -> &[Vec3] {
        &self.rest_positions
    }

    /// The parent of every bone.
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// The bone names.
    pub fn bone_names(&self) -> &[MmdName] {
        &self.bone_names
    }

    /// Binds a motion: groups its bone keys by exact name (a key names a bone when the bone's stored name
    /// fits the 15-byte key field and equals it), sorts each group by frame and keeps the last key (in file
    /// order) of any frame given twice. Key values are converted to the right-handed frame and rotations
    /// normalised.
    pub fn bind(&self, motion: &VmdMotion) -> BoundMotion {
        let mut by_name: HashMap<&[u8], Vec<(usize, &crate::vmd::VmdBoneKey)>> = HashMap::new();
        for (key_idx, key) in motion.bone_keys.iter().enumerate() {
            by_name.entry(key.name.as_bytes()).or_default().push((key_idx, key));
        }
        let mut n_matched_keys = 0;
        let mut matched_names: Vec<&[u8]> = Vec::new();
        let mut last_frame = 0;
        let tracks = self
            .bone_names
            .iter()
            .map(|name| {
                if name.as_bytes().len() > VMD_BONE_NAME_LEN {
                    return None;
                }
                let keys = by_name.get(name.as_bytes())?;
                if !matched_names.contains(&name.as_bytes()) {
                    matched_names.push(name.as_bytes());
                    n_matched_keys += keys.len();
                }
                let mut sorted = keys.clone();
                // Stable: keys of one frame stay in file order, and the last of them is kept.
                sorted.sort_by_key(|(key_idx, key)| (key.frame, *key_idx));
                let mut track = BoneTrack::default();
                for (_, key) in sorted {
                    let track_key = TrackKey {
                        frame: key.frame,
                        position: mirror_z(key.position.map(f64::from)),
                        rotation: Quat::from_xyzw(key.rotation.map(f64::from)).normalized().mirror_z(),
                        curves: [key.curve(0), key.curve(1), key.curve(2), key.curve(3)],
                    };
                    last_frame = last_frame.max(key.frame);
                    match track.keys.last_mut() {
                        Some(previous) if previous.frame == key.frame => *previous = track_key,
                        _ => track.keys.push(track_key),
                    }
                }
                Some(track)
            })
            .collect();
        let mut ik_keys: Vec<_> = motion.ik_keys.iter().collect();
        ik_keys.sort_by_key(|key| key.frame);
        let ik_switches = ik_keys
            .into_iter()
            .map(|key| {
                let switches = self
                    .chain_ik_names
                    .iter()
                    .map(|ik_name| {
                        key.switches
                            .iter()
                            .rev()
                            .find(|(name, _)| name == ik_name)
                            .map(|(_, enabled)| *enabled)
                    })
                    .collect();
                (key.frame, switches)
            })
            .collect();
        BoundMotion {
            tracks,
            ik_switches,
            last_frame,
            n_matched_keys,
            n_unmatched_keys: motion.bone_keys.len() - n_matched_keys,
        }
    }

    /// How `motion` matches this model: its bone keys whose name is no bone of the model (by the rule
    /// of [`ModelEvaluator::bind`], which drops them, as MMD does) and the model name it was made for.
    pub fn match_motion(&self, motion: &VmdMotion) -> MotionMatch {
        let bones: HashSet<&[u8]> = self
            .bone_names
            .iter()
            .map(MmdName::as_bytes)
            .filter(|name| name.len() <= VMD_BONE_NAME_LEN)
            .collect();
        let mut names: HashMap<&[u8], usize> = HashMap::new();
        let mut unmatched: Vec<(String, usize)> = Vec::new();
        let mut unmatched_slot: HashMap<&[u8], usize> = HashMap::new();
        for key in &motion.bone_keys {
            let name = key.name.as_bytes();
            *names.entry(name).or_default() += 1;
            if !bones.contains(name) {
                let slot = *unmatched_slot.entry(name).or_insert_with(|| {
                    unmatched.push((key.name.to_text(), 0));
                    unmatched.len() - 1
                });
                unmatched[slot].1 += 1;
            }
        }
        MotionMatch {
            model: self.model_name.clone(),
            motion_model: motion.model_name.to_text(),
            n_keys: motion.bone_keys.len(),
            n_names: names.len(),
            unmatched,
        }
    }

    /// The motion values of every bone at `frame` (30 fps; fractional frames interpolate); bones without
    /// keys stay at rest.
    pub fn sample(&self, motion: &BoundMotion, frame: f64) -> BoneState {
        let mut state = BoneState::rest(self.n_bones());
        for (bone_idx, track) in motion.tracks.iter().enumerate() {
            if let Some(track) = track {
                let (position, rotation) = track.sample(frame);
                state.translations[bone_idx] = position;
                state.rotations[bone_idx] = rotation;
            }
        }
        state
    }

    /// The rotation bone `bone_idx` applies under the bone-type rules: type 5 takes its target's rotation,
    /// type 9 composes its own with the coefficient's fraction (a slerp from the identity) of its child's.
    fn effective_rotation(&self, state: &BoneState, bone_idx: usize) -> Quat {
        match self.bone_types[bone_idx] {
            BoneType::UnderRotate => state.rotations[self.copy_source[bone_idx].expect("checked in new")],
            BoneType::FollowRotate => {
                let (source, coefficient) = self.follow_source[bone_idx].expect("checked in new");
                state.rotations[bone_idx].compose(Quat::IDENTITY.slerp(state.rotations[source], coefficient))
            }
            _ => state.rotations[bone_idx],
        }
    }

    /// World transform of one bone from its parent's: translate(offset + key translation) * rotate.
    fn update_bone(&self, state: &BoneState, world: &mut [Transform], bone_idx: usize) {
        let local = Transform {
            rotation: self.effective_rotation(state, bone_idx),
            translation: add(self.offsets[bone_idx], state.translations[bone_idx]),
        };
        world[bone_idx] = match self.parents[bone_idx] {
            Some(parent) => world[parent].compose(&local),
            None => local,
        };
    }

    /// Forward kinematics of all bones, parents first: world = parent world * translate(offset + key
    /// translation) * rotate(rotation), with the bone-type rules.
    pub fn forward_kinematics(&self, state: &BoneState) -> Vec<Transform> {
        let mut world = vec![Transform::IDENTITY; self.n_bones()];
        for &bone_idx in &self.order {
            self.update_bone(state, &mut world, bone_idx);
        }
        world
    }

    /// Solves IK chain `chain_idx` by cyclic coordinate descent (MMDAgent's `PMDIK.cpp`), changing the link
    /// rotations of `state` and refreshing `world` (which must be the forward kinematics of `state`).
    ///
    /// # Panics
    /// If `chain_idx` is not below [`ModelEvaluator::n_chains`] or `state` is not sized for the model.
    pub fn solve_chain(
        &self,
        chain_idx: usize,
        state: &mut BoneState,
        world: &mut Vec<Transform>,
        limit_scale: f64,
    ) {
        let chain = &self.chains[chain_idx];
        let goal = world[chain.ik_bone].translation;
        let saved_effector_rotation = state.rotations[chain.effector];
        // A limit at or below MIN_IK_STEP (or NaN, for a hand-built model) would stall the chain.
        let step_limit = (chain.raw_limit * limit_scale).max(MIN_IK_STEP);
        'iterations: for iteration in 0..chain.iterations {
            for (link, is_knee, path) in &chain.links {
                let link = *link;
                let effector_position = world[chain.effector].translation;
                let local_goal = world[link].apply_inverse(goal);
                let local_effector = world[link].apply_inverse(effector_position);
                let gap = sub(local_goal, local_effector);
                if dot(gap, gap) < IK_MIN_DISTANCE_SQUARED {
                    break 'iterations;
                }
                let (goal_norm, effector_norm) = (norm(local_goal), norm(local_effector));
                if goal_norm == 0.0 || effector_norm == 0.0 {
                    continue;
                }
                let (goal_dir, effector_dir) =
                    (scale(local_goal, 1.0 / goal_norm), scale(local_effector, 1.0 / effector_norm));
                let angle = dot(goal_dir, effector_dir).clamp(-1.0, 1.0).acos();
                if angle.abs() < IK_MIN_ANGLE {
                    continue;
                }
                let angle = angle.min(step_limit);
                let axis = cross(effector_dir, goal_dir);
                let axis_len_sq = dot(axis, axis);
                let current = state.rotations[link];
                let updated = if *is_knee {
                    let x_angle = if iteration == 0 {
                        // A forced bend by the full step about X speeds up convergence of legs.
                        angle
                    } else {
                        if axis_len_sq < IK_MIN_AXIS_SQUARED {
                            continue;
                        }
                        let step = Quat::from_axis_angle(scale(axis, 1.0 / axis_len_sq.sqrt()), angle);
                        let mut x = step.euler_zyx_x();
                        let current_x = current.euler_zyx_x();
                        if x + current_x > PI {
                            x = PI - current_x;
                        }
                        if x + current_x < KNEE_MIN_ANGLE {
                            x = KNEE_MIN_ANGLE - current_x;
                        }
                        x
                    };
                    Quat::from_axis_angle([1.0, 0.0, 0.0], x_angle).compose(current)
                } else {
                    if axis_len_sq < IK_MIN_AXIS_SQUARED {
                        continue;
                    }
                    current.compose(Quat::from_axis_angle(scale(axis, 1.0 / axis_len_sq.sqrt()), angle))
                };
                state.rotations[link] = updated.normalized();
                for &bone_idx in path {
                    self.update_bone(state, world, bone_idx);
                }
            }
        }
        state.rotations[chain.effector] = saved_effector_rotation;
        *world = self.forward_kinematics(state);
    }

    /// The posed model at `frame`: sample the motion, forward kinematics, each switched-on IK chain in file
    /// order (when `options.solve_ik`), then forward kinematics again so that type-5 bones and everything
    /// below the chains is up to date.
    pub fn pose(&self, motion: &BoundMotion, frame: f64, options: &EvalOptions) -> Pose {
        let state = self.sample(motion, frame);
        let enabled = if options.solve_ik {
            motion.ik_enabled(frame, self.n_chains())
        } else {
            vec![false; self.n_chains()]
        };
        self.pose_state(state, &enabled, options.ik_limit_scale)
    }

    /// The posed model for a given bone state, solving the chains whose entry of `enabled` is true.
    pub fn pose_state(&self, mut state: BoneState, enabled: &[bool], limit_scale: f64) -> Pose {
        let mut world = self.forward_kinematics(&state);
        for chain_idx in 0..self.n_chains() {
            if enabled.get(chain_idx).copied().unwrap_or(false) {
                self.solve_chain(chain_idx, &mut state, &mut world, limit_scale);
            }
        }
        Pose { state, world }
    }

    /// The IK bone, effector and links of chain `chain_idx`.
    ///
    /// # Panics
    /// If `chain_idx` is not below [`ModelEvaluator::n_chains`].
    pub fn chain_bones(&self, chain_idx: usize) -> (usize, usize, Vec<usize>) {
        let chain = &self.chains[chain_idx];
        (chain.ik_bone, chain.effector, chain.links.iter().map(|(link, _, _)| *link).collect())
    }
}
