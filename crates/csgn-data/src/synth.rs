//! The embedded synthetic NTU-25 action dataset: procedural motion generated on the fly from a seed.
//!
//! A first-time user has no data; this module gives every later step (training, sampling, metrics)
//! something realistic to work on. A procedural adult skeleton with NTU's 25 joints and realistic bone
//! lengths (about 1.7 m tall, scaled per sample) is posed by **forward kinematics of joint angles**, so
//! bone lengths are exactly constant over time before noise. Each of the [`SynthAction`] classes is a
//! smooth periodic pattern of joint angles and root motion, so the classes differ in *motion*.
//!
//! Per-sample variation: speed, amplitude, phase, body size and proportions, a personal rest-pose
//! style, viewpoint (rotation about the vertical axis and a small camera tilt), camera offset, and
//! sensor-like noise (Gaussian jitter plus occasional joint dropouts, which can be switched off).
//!
//! # Data layout and coordinates
//! Positions are `f32` arrays of shape `(C = 3, T, V = 25)` in metres, in the NTU camera convention (Kinect
//! v2 camera space, as NTU RGB+D stores it): `x` to the right as seen by the camera, `y` up, `z` the depth
//! away from the camera. A subject at yaw 0 faces the camera, so its left side is at larger `x`. The floor
//! lies at `y = -camera_height`; subjects stand 2.5 to 3.8 m from the camera. Clips are 30 frames per second.
//! Tracking states follow Kinect's (2 tracked, 1 inferred): dropped-out joints are marked 1.
//!
//! # Determinism
//! A [`SynthGenerator`] is a seed plus a [`SynthConfig`]; clip `i` and sequence `i` are pure functions
//! of `(seed, i)`, so they can be generated in any order, in parallel, and reproduced exactly.

use ndarray::{Array2, Array3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::{PI, TAU};

use crate::geom::{Axis, IDENTITY, Mat3, Vec3, add, mat_mul, mat_vec, rotation};
use crate::ntu25::{self, N_JOINTS, PARENTS, joint as j};

/// The frame rate of synthetic data (NTU's Kinect rate).
pub const SYNTH_FPS: f64 = 30.0;

/// The action classes of the synthetic dataset. The label of a class is its index in [`SynthAction::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SynthAction {
    /// Waving the right hand above the shoulder.
    Wave,
    /// Walking in place with arm swing.
    WalkInPlace,
    /// Deep knee bends with arms forward.
    Squat,
    /// Vertical jumps: crouch, take-off with arm swing, flight, landing.
    Jump,
    /// Alternating left and right punches from a guard.
    Punch,
    /// Front kicks with the right leg.
    Kick,
    /// Clapping the hands in front of the chest.
    Clap,
    /// Small circles with both arms stretched sideways.
    ArmCircles,
    /// A bow from the hips.
    Bow,
    /// Turning around on the spot and back, stepping.
    Turn,
    /// Jumping jacks.
    JumpingJacks,
    /// Bending the torso sideways with the opposite arm overhead.
    SideBend,
}

impl SynthAction {
    /// Every class, in label order.
    pub const ALL: [SynthAction; 12] = [
        SynthAction::Wave,
        SynthAction::WalkInPlace,
        SynthAction::Squat,
        SynthAction::Jump,
        SynthAction::Punch,
        SynthAction::Kick,
        SynthAction::Clap,
        SynthAction::ArmCircles,
        SynthAction::Bow,
        SynthAction::Turn,
        SynthAction::JumpingJacks,
        SynthAction::SideBend,
    ];

    /// The number of classes.
    pub const COUNT: usize = Self::ALL.len();

    /// The class label (index in [`SynthAction::ALL`]).
    pub fn label(self) -> usize {
        Self::ALL.iter().position(|&a| a == self).expect("every action is in ALL")
    }

    /// The class with label `label`, if any.
    pub fn from_label(label: usize) -> Option<SynthAction> {
        Self::ALL.get(label).copied()
    }

    /// A short lower-case name (`"wave"`, `"walk_in_place"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            SynthAction::Wave => "wave",
            SynthAction::WalkInPlace => "walk_in_place",
            SynthAction::Squat => "squat",
            SynthAction::Jump => "jump",
            SynthAction::Punch => "punch",
            SynthAction::Kick => "kick",
            SynthAction::Clap => "clap",
            SynthAction::ArmCircles => "arm_circles",
            SynthAction::Bow => "bow",
            SynthAction::Turn => "turn",
            SynthAction::JumpingJacks => "jumping_jacks",
            SynthAction::SideBend => "side_bend",
        }
    }

    /// The period of one cycle of the action at speed 1, in seconds.
    pub fn period_s(self) -> f64 {
        match self {
            SynthAction::Wave => 0.6,
            SynthAction::WalkInPlace => 1.1,
            SynthAction::Squat => 2.6,
            SynthAction::Jump => 1.3,
            SynthAction::Punch => 1.3,
            SynthAction::Kick => 1.6,
            SynthAction::Clap => 0.5,
            SynthAction::ArmCircles => 0.9,
            SynthAction::Bow => 3.0,
            SynthAction::Turn => 4.0,
            SynthAction::JumpingJacks => 1.15,
            SynthAction::SideBend => 3.0,
        }
    }
}

/// Settings of the synthetic dataset. Ranges are `(low, high)` of uniform draws per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    /// The classes clips are drawn from (clip `i` gets class `classes[i % len]`).
    pub classes: Vec<SynthAction>,
    /// Frame counts of short clips drawn by [`SynthGenerator::clip`] (inclusive range).
    pub clip_frames: (usize, usize),
    /// Speed factors (1 = the nominal period of the action).
    pub speed: (f64, f64),
    /// Amplitude factors multiplying the joint-angle pattern of the action.
    pub amplitude: (f64, f64),
    /// Body scale factors (1 = a 1.70 m adult).
    pub body_scale: (f64, f64),
    /// Relative per-segment variation of bone proportions (0.04 = up to +-4 %).
    pub proportion_jitter: f64,
    /// Viewpoint: rotation of the subject about the vertical axis, in degrees (0 = facing the camera).
    pub yaw_deg: (f64, f64),
    /// Camera tilt (pitch) in degrees.
    pub tilt_deg: (f64, f64),
    /// Distance of the subject from the camera, metres.
    pub distance: (f64, f64),
    /// Sideways offset of the subject from the optical axis, metres.
    pub lateral: (f64, f64),
    /// Height of the camera above the floor, metres.
    pub camera_height: (f64, f64),
    /// Standard deviation of the Gaussian sensor jitter, metres (0 switches it off).
    pub noise_std: f64,
    /// Expected joint dropouts per joint per second (0 switches them off). A dropout displaces a
    /// joint by 5 to 25 cm for 2 to 8 frames and marks it inferred (tracking state 1).
    pub dropout_rate: f64,
    /// Segment durations of long sequences, seconds.
    pub segment_s: (f64, f64),
    /// Duration of the blend between consecutive actions of a long sequence, seconds.
    pub transition_s: f64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            classes: SynthAction::ALL.to_vec(),
            clip_frames: (64, 300),
            speed: (0.75, 1.3),
            amplitude: (0.8, 1.15),
            body_scale: (0.88, 1.12),
            proportion_jitter: 0.04,
            yaw_deg: (-50.0, 50.0),
            tilt_deg: (-5.0, 5.0),
            distance: (2.5, 3.8),
            lateral: (-0.4, 0.4),
            camera_height: (0.8, 1.3),
            noise_std: 0.004,
            dropout_rate: 0.01,
            segment_s: (2.5, 6.0),
            transition_s: 0.5,
        }
    }
}

impl SynthConfig {
    /// The default settings without noise or dropouts: exact forward kinematics, for tests and
    /// for training on clean data.
    pub fn clean() -> SynthConfig {
        SynthConfig { noise_std: 0.0, dropout_rate: 0.0, ..SynthConfig::default() }
    }
}

/// The label file that `csgn data synth` writes beside its data (`PREFIX_label.json`, format
/// `csgn-synth/1`): the generator's settings, the class names, and per sample its name, its label
/// and, for long choreographies, the label of every frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SynthLabelFile {
    /// Always `"csgn-synth/1"`.
    pub format: String,
    /// The generator's seed.
    pub seed: u64,
    /// Exact forward kinematics (no sensor noise).
    pub clean: bool,
    /// Long choreographies rather than single-action clips.
    pub long: bool,
    /// Frames per second.
    pub fps: f64,
    /// The class names, by label.
    pub classes: Vec<String>,
    /// Sample names.
    pub names: Vec<String>,
    /// The label of each sample (of a choreography: its first frame's).
    pub labels: Vec<usize>,
    /// The label of every frame of each choreography (empty for clips).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub frame_labels: Vec<Vec<usize>>,
}

impl SynthLabelFile {
    /// The format name.
    pub const FORMAT: &'static str = "csgn-synth/1";

    /// Reads a `csgn-synth/1` label file; errors name the file.
    pub fn read(path: impl AsRef<std::path::Path>) -> crate::error::Result<SynthLabelFile> {
        use crate::error::DataError;
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, "read", e))?;
        let file: SynthLabelFile = serde_json::from_str(&text)
            .map_err(|e| DataError::format(path, format!("not a csgn-synth/1 label file: {e}")))?;
        if file.format != Self::FORMAT {
            return Err(DataError::format(path, format!("format `{}` is not csgn-synth/1", file.format)));
        }
        Ok(file)
    }
}

/// A short labelled clip.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthClip {
    /// Joint positions, shape `(3, T, 25)`, metres, NTU camera convention.
    pub data: Array3<f32>,
    /// Tracking states, shape `(T, 25)`: 2 tracked, 1 inferred (a dropout).
    pub tracking: Array2<u8>,
    /// The class label.
    pub label: usize,
    /// The class.
    pub action: SynthAction,
}

/// A long sequence in which actions flow into each other.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthSequence {
    /// Joint positions, shape `(3, T, 25)`, metres, NTU camera convention.
    pub data: Array3<f32>,
    /// Tracking states, shape `(T, 25)`.
    pub tracking: Array2<u8>,
    /// The label of the current action at every frame (the action whose blend weight is >= 1/2).
    pub labels: Vec<usize>,
    /// The first frame of every segment after the first (the middle of each transition).
    pub boundaries: Vec<usize>,
}

/// The deterministic generator of the synthetic dataset.
///
/// ```
/// use csgn_data::synth::{SynthConfig, SynthGenerator};
/// let generator = SynthGenerator::new(SynthConfig::default(), 7);
/// let clip = generator.clip_with_len(0, 64);
/// assert_eq!(clip.data.shape(), &[3, 64, 25]);
/// assert_eq!(clip, generator.clip_with_len(0, 64)); // same seed, same numbers
/// ```
#[derive(Debug, Clone)]
pub struct SynthGenerator {
    config: SynthConfig,
    seed: u64,
}

/// The SplitMix64 finaliser, used to derive independent stream seeds from `(seed, index)`.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Rest offsets of each joint from its parent for a 1.70 m adult, metres, in the body frame
/// (x = the subject's left, y = up, z = the subject's forward).
const REST_OFFSETS: [Vec3; N_JOINTS] = [
    [0.0, 0.0, 0.0],      // SpineBase (root)
    [0.0, 0.25, -0.01],   // SpineMid
    [0.0, 0.08, 0.01],    // Neck
    [0.0, 0.13, 0.02],    // Head
    [0.17, -0.03, -0.01], // LShoulder
    [0.0, -0.27, 0.0],    // LElbow
    [0.0, -0.25, 0.0],    // LWrist
    [0.0, -0.08, 0.0],    // LHand
    [-0.17, -0.03, -0.01],
    [0.0, -0.27, 0.0],
    [0.0, -0.25, 0.0],
    [0.0, -0.08, 0.0],
    [0.08, -0.05, 0.0], // LHip
    [0.0, -0.42, 0.0],  // LKnee
    [0.0, -0.40, 0.0],  // LAnkle
    [0.0, -0.05, 0.12], // LFoot
    [-0.08, -0.05, 0.0],
    [0.0, -0.42, 0.0],
    [0.0, -0.40, 0.0],
    [0.0, -0.05, 0.12],
    [0.0, 0.24, 0.0],     // SpineShoulder
    [0.0, -0.07, 0.01],   // LHandTip
    [-0.02, -0.03, 0.04], // LThumb
    [0.0, -0.07, 0.01],
    [0.02, -0.03, 0.04],
];

/// The height of the ankle joint above the floor at body scale 1, metres.
const ANKLE_HEIGHT: f64 = 0.08;

/// A body: bone offsets scaled for one subject.
#[derive(Debug, Clone)]
struct Body {
    offsets: [Vec3; N_JOINTS],
    scale: f64,
    /// The y of the ankles at rest relative to the root, body frame.
    ankle_rest_y: f64,
}

impl Body {
    fn sample(config: &SynthConfig, rng: &mut ChaCha8Rng) -> Body {
        let scale = uniform(rng, config.body_scale);
        let mut jitter = || 1.0 + config.proportion_jitter * (2.0 * rng.random::<f64>() - 1.0);
        // Segments get one factor each, shared by the left and right sides.
        let (torso, neck, arm_upper, arm_lower, hand, thigh, shank, shoulder_w, hip_w) =
            (jitter(), jitter(), jitter(), jitter(), jitter(), jitter(), jitter(), jitter(), jitter());
        let mut offsets = REST_OFFSETS;
        for (joint_idx, offset) in offsets.iter_mut().enumerate() {
            let factor = match joint_idx {
                j::SPINE_MID | j::SPINE_SHOULDER => torso,
                j::NECK | j::HEAD => neck,
                j::L_ELBOW | j::R_ELBOW => arm_upper,
                j::L_WRIST | j::R_WRIST => arm_lower,
                j::L_HAND | j::R_HAND | j::L_HAND_TIP | j::R_HAND_TIP | j::L_THUMB | j::R_THUMB => hand,
                j::L_KNEE | j::R_KNEE => thigh,
                j::L_ANKLE | j::R_ANKLE => shank,
                j::L_SHOULDER | j::R_SHOULDER => shoulder_w,
                j::L_HIP | j::R_HIP => hip_w,
                _ => 1.0,
            };
            for c in offset.iter_mut() {
                *c *= factor * scale;
            }
        }
        let ankle_rest_y = offsets[j::L_HIP][1] + offsets[j::L_KNEE][1] + offsets[j::L_ANKLE][1];
        Body { offsets, scale, ankle_rest_y }
    }
}

/// A pose: per-joint Euler angles `[rx, ry, rz]` (radians, composed as `Ry * Rx * Rz`) and an extra
/// root translation in the body frame (flight height, sway).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose {
    angles: [[f64; 3]; N_JOINTS],
    lift: Vec3,
}

impl Pose {
    const ZERO: Pose = Pose { angles: [[0.0; 3]; N_JOINTS], lift: [0.0; 3] };

    fn add_scaled(&mut self, other: &Pose, weight: f64) {
        for (a, b) in self.angles.iter_mut().zip(other.angles.iter()) {
            for c in 0..3 {
                a[c] += weight * b[c];
            }
        }
        for c in 0..3 {
            self.lift[c] += weight * other.lift[c];
        }
    }
}

const RX: usize = 0;
const RY: usize = 1;
const RZ: usize = 2;

/// A C1-smooth periodic bump: `cos^2` of half-width `width / 2` centred at `centre` (in cycles),
/// zero elsewhere; `phase` may be any real number.
fn bump(phase: f64, centre: f64, width: f64) -> f64 {
    let mut d = (phase - centre).rem_euclid(1.0);
    if d > 0.5 {
        d -= 1.0;
    }
    if d.abs() >= 0.5 * width {
        0.0
    } else {
        let c = (PI * d / width).cos();
        c * c
    }
}

/// Both arms in a boxing guard.
fn guard(p: &mut Pose, weight: f64) {
    p.angles[j::L_SHOULDER][RX] += -0.5 * weight;
    p.angles[j::R_SHOULDER][RX] += -0.5 * weight;
    p.angles[j::L_SHOULDER][RZ] += 0.25 * weight;
    p.angles[j::R_SHOULDER][RZ] += -0.25 * weight;
    p.angles[j::L_ELBOW][RX] += -2.1 * weight;
    p.angles[j::R_ELBOW][RX] += -2.1 * weight;
}

/// Knee bend of both legs with depth `d` in `[0, 1]` (squat, jump crouch).
fn crouch(p: &mut Pose, d: f64) {
    p.angles[j::SPINE_BASE][RX] += -0.5 * d;
    for (hip, knee, ankle) in [(j::L_HIP, j::L_KNEE, j::L_ANKLE), (j::R_HIP, j::R_KNEE, j::R_ANKLE)] {
        p.angles[hip][RX] -= d;
        p.angles[knee][RX] += 1.9 * d;
        p.angles[ankle][RX] += -0.4 * d;
    }
}

/// One step of the left (`left = true`) or right leg with lift `l` in `[0, 1]`.
fn step(p: &mut Pose, left: bool, l: f64) {
    let (hip, knee, ankle) =
        if left { (j::L_HIP, j::L_KNEE, j::L_ANKLE) } else { (j::R_HIP, j::R_KNEE, j::R_ANKLE) };
    p.angles[hip][RX] += -0.9 * l;
    p.angles[knee][RX] += 1.4 * l;
    p.angles[ankle][RX] += -0.3 * l;
}

/// The joint-angle pattern of `action` at `phase` (cycles), as a deviation from the rest pose.
fn action_delta(action: SynthAction, phase: f64) -> Pose {
    let mut p = Pose::ZERO;
    let s = (TAU * phase).sin();
    let c = (TAU * phase).cos();
    match action {
        SynthAction::Wave => {
            p.angles[j::R_SHOULDER][RZ] = -1.9;
            p.angles[j::R_SHOULDER][RX] = -0.3;
            p.angles[j::R_ELBOW][RZ] = -0.9 + 0.5 * s;
            p.angles[j::R_WRIST][RZ] = 0.25 * s;
            p.angles[j::NECK][RZ] = 0.05 * s;
        }
        SynthAction::WalkInPlace => {
            step(&mut p, true, bump(phase, 0.25, 0.5));
            step(&mut p, false, bump(phase, 0.75, 0.5));
            p.angles[j::L_SHOULDER][RX] = 0.35 * s;
            p.angles[j::R_SHOULDER][RX] = -0.35 * s;
            p.angles[j::L_ELBOW][RX] = -0.3;
            p.angles[j::R_ELBOW][RX] = -0.3;
            p.angles[j::SPINE_MID][RY] = 0.08 * s;
            p.angles[j::SPINE_BASE][RZ] = 0.04 * s;
        }
        SynthAction::Squat => {
            let d = 0.5 * (1.0 - c);
            crouch(&mut p, d);
            p.angles[j::L_SHOULDER][RX] = -1.2 * d;
            p.angles[j::R_SHOULDER][RX] = -1.2 * d;
        }
        SynthAction::Jump => {
            let prepare = bump(phase, 0.2, 0.4);
            let flight = bump(phase, 0.55, 0.34);
            let land = bump(phase, 0.86, 0.28);
            crouch(&mut p, 0.6 * prepare + 0.45 * land);
            // Arms swing back during the crouch and forward-up through the flight.
            let swing = -0.5 - 0.9 * (TAU * (phase - 0.55)).cos();
            for shoulder in [j::L_SHOULDER, j::R_SHOULDER] {
                p.angles[shoulder][RX] += swing;
            }
            p.angles[j::L_ANKLE][RX] += 0.5 * flight;
            p.angles[j::R_ANKLE][RX] += 0.5 * flight;
            p.lift[1] = 0.28 * flight;
        }
        SynthAction::Punch => {
            guard(&mut p, 1.0);
            let left = bump(phase, 0.25, 0.3);
            let right = bump(phase, 0.75, 0.3);
            p.angles[j::L_SHOULDER][RX] -= left;
            p.angles[j::L_SHOULDER][RZ] += -0.35 * left;
            p.angles[j::L_ELBOW][RX] += 2.0 * left;
            p.angles[j::R_SHOULDER][RX] -= right;
            p.angles[j::R_SHOULDER][RZ] += 0.35 * right;
            p.angles[j::R_ELBOW][RX] += 2.0 * right;
            p.angles[j::SPINE_MID][RY] = -0.35 * left + 0.35 * right;
            crouch(&mut p, 0.12);
        }
        SynthAction::Kick => {
            guard(&mut p, 0.8);
            let k = bump(phase, 0.45, 0.7);
            p.angles[j::SPINE_BASE][RX] += 0.2 * k;
            p.angles[j::L_HIP][RX] += -0.2 * k;
            p.angles[j::R_HIP][RX] += -1.2 * k - 0.2 * k;
            p.angles[j::R_KNEE][RX] += 4.4 * k * (1.0 - k);
            p.angles[j::R_ANKLE][RX] += 0.4 * k;
            p.angles[j::L_KNEE][RX] += 0.15 * k;
        }
        SynthAction::Clap => {
            let open = 0.5 * (1.0 + c);
            for (shoulder, elbow, side) in
                [(j::L_SHOULDER, j::L_ELBOW, 1.0), (j::R_SHOULDER, j::R_ELBOW, -1.0)]
            {
                p.angles[shoulder][RX] = -1.3;
                p.angles[shoulder][RY] = side * (-0.28 + 0.9 * open);
                p.angles[elbow][RX] = -0.5;
            }
        }
        SynthAction::ArmCircles => {
            p.angles[j::L_SHOULDER][RZ] = 1.45 + 0.35 * c;
            p.angles[j::R_SHOULDER][RZ] = -1.45 - 0.35 * c;
            p.angles[j::L_SHOULDER][RX] = 0.35 * s;
            p.angles[j::R_SHOULDER][RX] = 0.35 * s;
        }
        SynthAction::Bow => {
            let b = bump(phase, 0.5, 0.7);
            p.angles[j::SPINE_BASE][RX] = -b;
            p.angles[j::L_HIP][RX] = 1.0 * b;
            p.angles[j::R_HIP][RX] = 1.0 * b;
            p.angles[j::SPINE_MID][RX] = -0.25 * b;
            p.angles[j::NECK][RX] = -0.3 * b;
            p.angles[j::L_SHOULDER][RX] = 0.5 * b;
            p.angles[j::R_SHOULDER][RX] = 0.5 * b;
        }
        SynthAction::Turn => {
            p.angles[j::SPINE_BASE][RY] = PI * 0.5 * (1.0 - c);
            let turning = s.abs();
            let step_phase = 4.0 * phase;
            step(&mut p, true, 0.5 * turning * bump(step_phase, 0.25, 0.5));
            step(&mut p, false, 0.5 * turning * bump(step_phase, 0.75, 0.5));
            p.angles[j::SPINE_MID][RY] = 0.15 * s;
            p.angles[j::NECK][RY] = 0.2 * s;
        }
        SynthAction::JumpingJacks => {
            let open = 0.5 * (1.0 - c);
            p.angles[j::L_SHOULDER][RZ] = 2.7 * open;
            p.angles[j::R_SHOULDER][RZ] = -2.7 * open;
            p.angles[j::L_HIP][RZ] = 0.3 * open;
            p.angles[j::R_HIP][RZ] = -0.3 * open;
            p.angles[j::L_KNEE][RX] = 0.15 * s * s;
            p.angles[j::R_KNEE][RX] = 0.15 * s * s;
            p.lift[1] = 0.06 * s * s;
        }
        SynthAction::SideBend => {
            p.angles[j::SPINE_MID][RZ] = 0.4 * s;
            p.angles[j::SPINE_SHOULDER][RZ] = 0.2 * s;
            p.angles[j::L_SHOULDER][RZ] = 2.5 * bump(phase, 0.25, 0.6);
            p.angles[j::R_SHOULDER][RZ] = -2.5 * bump(phase, 0.75, 0.6);
            p.angles[j::NECK][RZ] = 0.1 * s;
        }
    }
    p
}

/// The per-subject rest pose: arms slightly away from the body, elbows and knees slightly bent, plus
/// a small personal style drawn per sample.
fn rest_pose(rng: &mut ChaCha8Rng) -> Pose {
    let mut p = Pose::ZERO;
    let mut style = |amount: f64| amount * (2.0 * rng.random::<f64>() - 1.0);
    p.angles[j::L_SHOULDER][RZ] = 0.12 + style(0.06);
    p.angles[j::R_SHOULDER][RZ] = -0.12 - style(0.06);
    p.angles[j::L_ELBOW][RX] = -0.15 - style(0.1).abs();
    p.angles[j::R_ELBOW][RX] = -0.15 - style(0.1).abs();
    p.angles[j::L_HIP][RZ] = 0.03 + style(0.02);
    p.angles[j::R_HIP][RZ] = -0.03 - style(0.02);
    p.angles[j::L_KNEE][RX] = 0.03 + style(0.03).abs();
    p.angles[j::R_KNEE][RX] = 0.03 + style(0.03).abs();
    p.angles[j::SPINE_MID][RX] = style(0.06);
    p.angles[j::NECK][RX] = style(0.1);
    p.angles[j::L_HIP][RY] = style(0.08);
    p.angles[j::R_HIP][RY] = style(0.08);
    p
}

/// How one action is performed in a clip or segment.
#[derive(Debug, Clone, Copy)]
struct Performance {
    action: SynthAction,
    /// Cycles per second.
    rate: f64,
    amplitude: f64,
    phase0: f64,
}

impl Performance {
    fn sample(action: SynthAction, config: &SynthConfig, rng: &mut ChaCha8Rng) -> Performance {
        let speed = uniform(rng, config.speed);
        Performance {
            action,
            rate: speed / action.period_s(),
            amplitude: uniform(rng, config.amplitude),
            phase0: rng.random::<f64>(),
        }
    }

    fn delta(&self, time_s: f64) -> Pose {
        action_delta(self.action, self.phase0 + self.rate * time_s)
    }
}

/// The camera placement of one sample.
#[derive(Debug, Clone)]
struct View {
    /// Body frame to camera frame rotation (viewpoint yaw, then tilt, then the axis flip).
    rotation: Mat3,
    /// Camera-frame position of the body-frame origin at rest.
    offset: Vec3,
    /// Slow sway of the whole body: amplitudes (m) and frequencies (Hz) in x and z, and phases.
    sway: [f64; 6],
}

impl View {
    fn sample(config: &SynthConfig, body: &Body, rng: &mut ChaCha8Rng) -> View {
        let yaw = uniform(rng, config.yaw_deg).to_radians();
        let tilt = uniform(rng, config.tilt_deg).to_radians();
        // Body frame (x left, y up, z forward) -> camera frame (x right, y up, z depth): a subject at
        // yaw 0 faces the camera, so its forward is -z and its left is +x as the camera sees it.
        let flip: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        let body_to_camera = mat_mul(&rotation(Axis::X, tilt), &mat_mul(&flip, &rotation(Axis::Y, yaw)));
        let hip_height = -body.ankle_rest_y + ANKLE_HEIGHT * body.scale;
        let camera_height = uniform(rng, config.camera_height);
        let offset =
            [uniform(rng, config.lateral), hip_height - camera_height, uniform(rng, config.distance)];
        let sway = [
            0.02 + 0.03 * rng.random::<f64>(),
            0.02 + 0.03 * rng.random::<f64>(),
            0.03 + 0.05 * rng.random::<f64>(),
            0.03 + 0.05 * rng.random::<f64>(),
            TAU * rng.random::<f64>(),
            TAU * rng.random::<f64>(),
        ];
        View { rotation: body_to_camera, offset, sway }
    }
}

fn uniform(rng: &mut ChaCha8Rng, (low, high): (f64, f64)) -> f64 {
    low + (high - low) * rng.random::<f64>()
}

/// Forward kinematics of a pose: body-frame joint positions with the lowest ankle on its rest
/// height (feet stay on the floor), lifted by `pose.lift`.
fn forward_kinematics(body: &Body, pose: &Pose, order: &[usize; N_JOINTS]) -> [Vec3; N_JOINTS] {
    let mut global: [Mat3; N_JOINTS] = [IDENTITY; N_JOINTS];
    let mut positions = [[0.0; 3]; N_JOINTS];
    for &joint_idx in order {
        let angles = pose.angles[joint_idx];
        let local = if angles == [0.0; 3] {
            IDENTITY
        } else {
            let ry = rotation(Axis::Y, angles[RY]);
            let rx = rotation(Axis::X, angles[RX]);
            let rz = rotation(Axis::Z, angles[RZ]);
            mat_mul(&ry, &mat_mul(&rx, &rz))
        };
        match PARENTS[joint_idx] {
            None => {
                global[joint_idx] = local;
                positions[joint_idx] = [0.0; 3];
            }
            Some(parent) => {
                global[joint_idx] = mat_mul(&global[parent], &local);
                positions[joint_idx] =
                    add(&positions[parent], &mat_vec(&global[parent], &body.offsets[joint_idx]));
            }
        }
    }
    let lowest = positions[j::L_ANKLE][1].min(positions[j::R_ANKLE][1]);
    let shift =
        [pose.lift[0] * body.scale, body.ankle_rest_y - lowest + pose.lift[1] * body.scale, pose.lift[2]];
    for p in positions.iter_mut() {
        *p = add(p, &shift);
    }
    positions
}

/// Writes frames into `(3, T, 25)` with the camera transform, noise and dropouts.
struct Renderer<'a> {
    body: &'a Body,
    view: &'a View,
    config: &'a SynthConfig,
    order: [usize; N_JOINTS],
    data: Array3<f32>,
    tracking: Array2<u8>,
}

impl<'a> Renderer<'a> {
    fn new(body: &'a Body, view: &'a View, config: &'a SynthConfig, n_frames: usize) -> Self {
        Renderer {
            body,
            view,
            config,
            order: ntu25::topological_order(),
            data: Array3::zeros((3, n_frames, N_JOINTS)),
            tracking: Array2::from_elem((n_frames, N_JOINTS), 2),
        }
    }

    fn frame(&mut self, frame_idx: usize, pose: &Pose) {
        let positions = forward_kinematics(self.body, pose, &self.order);
        let time_s = frame_idx as f64 / SYNTH_FPS;
        let sway = &self.view.sway;
        let sway_x = sway[0] * (TAU * sway[2] * time_s + sway[4]).sin();
        let sway_z = sway[1] * (TAU * sway[3] * time_s + sway[5]).sin();
        for (joint_idx, p) in positions.iter().enumerate() {
            let mut q = mat_vec(&self.view.rotation, p);
            q[0] += self.view.offset[0] + sway_x;
            q[1] += self.view.offset[1];
            q[2] += self.view.offset[2] + sway_z;
            for c in 0..3 {
                self.data[[c, frame_idx, joint_idx]] = q[c] as f32;
            }
        }
    }

    /// Adds sensor noise and dropouts, then returns the arrays.
    fn finish(mut self, rng: &mut ChaCha8Rng) -> (Array3<f32>, Array2<u8>) {
        let n_frames = self.data.shape()[1];
        if self.config.dropout_rate > 0.0 {
            let p_start = self.config.dropout_rate / SYNTH_FPS;
            for joint_idx in 0..N_JOINTS {
                let mut frame_idx = 0;
                while frame_idx < n_frames {
                    if rng.random::<f64>() < p_start {
                        let len = rng.random_range(2..=8usize);
                        let magnitude = 0.05 + 0.2 * rng.random::<f64>();
                        let direction: [f64; 3] = [
                            StandardNormal.sample(rng),
                            StandardNormal.sample(rng),
                            StandardNormal.sample(rng),
                        ];
                        let n = crate::geom::norm(&direction).max(1e-9);
                        for t in frame_idx..(frame_idx + len).min(n_frames) {
                            for c in 0..3 {
                                self.data[[c, t, joint_idx]] += (magnitude * direction[c] / n) as f32;
                            }
                            self.tracking[[t, joint_idx]] = 1;
                        }
                        frame_idx += len;
                    } else {
                        frame_idx += 1;
                    }
                }
            }
        }
        if self.config.noise_std > 0.0 {
            let std = self.config.noise_std as f32;
            for v in self.data.iter_mut() {
                let z: f32 = StandardNormal.sample(rng);
                *v += std * z;
            }
        }
        (self.data, self.tracking)
    }
}

impl SynthGenerator {
    /// A generator with settings `config` and master seed `seed`.
    pub fn new(config: SynthConfig, seed: u64) -> SynthGenerator {
        SynthGenerator { config, seed }
    }

    /// The settings.
    pub fn config(&self) -> &SynthConfig {
        &self.config
    }

    /// The master seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    fn rng(&self, kind: u64, index: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(mix(mix(self.seed ^ mix(kind)) ^ index))
    }

    /// The class of clip `index`: classes are assigned round-robin so every class is balanced.
    ///
    /// # Panics
    /// If the configuration has no classes.
    pub fn clip_action(&self, index: u64) -> SynthAction {
        assert!(!self.config.classes.is_empty(), "SynthGenerator: SynthConfig::classes is empty");
        self.config.classes[(index % self.config.classes.len() as u64) as usize]
    }

    /// Clip `index`, with a length drawn from `config.clip_frames`.
    pub fn clip(&self, index: u64) -> SynthClip {
        let mut rng = self.rng(1, index);
        let (low, high) = self.config.clip_frames;
        let n_frames = rng.random_range(low.max(1)..=high.max(low.max(1)));
        self.clip_with_len(index, n_frames)
    }

    /// Clip `index` with exactly `n_frames` frames.
    pub fn clip_with_len(&self, index: u64, n_frames: usize) -> SynthClip {
        self.clip_of(self.clip_action(index), index, n_frames)
    }

    /// Clips `first .. first + n_clips`, each with exactly `n_frames` frames, as positions and their
    /// labels: the labelled clip set that classifiers train and are tested on.
    ///
    /// ```
    /// use csgn_data::synth::{SynthConfig, SynthGenerator};
    /// let (clips, labels) = SynthGenerator::new(SynthConfig::default(), 7).labelled_clips(0, 3, 40);
    /// assert_eq!((clips.len(), clips[2].shape()), (3, &[3, 40, 25][..]));
    /// assert_eq!(labels, [0, 1, 2]);
    /// ```
    pub fn labelled_clips(
        &self,
        first: u64,
        n_clips: usize,
        n_frames: usize,
    ) -> (Vec<Array3<f32>>, Vec<usize>) {
        (first..first + n_clips as u64)
            .map(|index| {
                let clip = self.clip_with_len(index, n_frames);
                (clip.data, clip.label)
            })
            .unzip()
    }

    /// Clip `index` of a chosen class with exactly `n_frames` frames.
    pub fn clip_of(&self, action: SynthAction, index: u64, n_frames: usize) -> SynthClip {
        let mut rng = self.rng(2, index);
        let body = Body::sample(&self.config, &mut rng);
        let view = View::sample(&self.config, &body, &mut rng);
        let rest = rest_pose(&mut rng);
        let performance = Performance::sample(action, &self.config, &mut rng);
        let mut renderer = Renderer::new(&body, &view, &self.config, n_frames);
        for frame_idx in 0..n_frames {
            let mut pose = rest;
            pose.add_scaled(&performance.delta(frame_idx as f64 / SYNTH_FPS), performance.amplitude);
            renderer.frame(frame_idx, &pose);
        }
        let (data, tracking) = renderer.finish(&mut rng);
        SynthClip { data, tracking, label: action.label(), action }
    }

    /// Long sequence `index` of `n_frames` frames: segments of random actions (each different from
    /// the one before) lasting `config.segment_s`, blended over `config.transition_s` with a
    /// smoothstep weight on the joint angles; the body and camera stay fixed.
    pub fn sequence(&self, index: u64, n_frames: usize) -> SynthSequence {
        let mut rng = self.rng(3, index);
        let body = Body::sample(&self.config, &mut rng);
        let view = View::sample(&self.config, &body, &mut rng);
        let rest = rest_pose(&mut rng);
        let classes = &self.config.classes;
        assert!(!classes.is_empty(), "SynthGenerator: SynthConfig::classes is empty");

        // Segments: (start frame, performance), back to back until n_frames is covered.
        let mut segments: Vec<(usize, Performance)> = Vec::new();
        let mut start = 0usize;
        let mut previous: Option<usize> = None;
        while start < n_frames {
            let mut class_idx = rng.random_range(0..classes.len());
            if classes.len() > 1 && Some(class_idx) == previous {
                class_idx = (class_idx + 1 + rng.random_range(0..classes.len() - 1)) % classes.len();
            }
            previous = Some(class_idx);
            segments.push((start, Performance::sample(classes[class_idx], &self.config, &mut rng)));
            let duration = (uniform(&mut rng, self.config.segment_s) * SYNTH_FPS).round().max(2.0) as usize;
            start += duration;
        }
        // Blend windows never overlap: each is at most half the shortest segment.
        let shortest = segments.windows(2).map(|w| w[1].0 - w[0].0).min().unwrap_or(n_frames);
        let half_blend = (0.5 * self.config.transition_s * SYNTH_FPS).min(0.5 * shortest as f64).max(0.5);

        let mut renderer = Renderer::new(&body, &view, &self.config, n_frames);
        let mut labels = Vec::with_capacity(n_frames);
        let mut segment_idx = 0;
        for frame_idx in 0..n_frames {
            while segment_idx + 1 < segments.len() && frame_idx >= segments[segment_idx + 1].0 {
                segment_idx += 1;
            }
            let time_s = frame_idx as f64 / SYNTH_FPS;
            let (current_start, current) = segments[segment_idx];
            let mut pose = rest;
            labels.push(current.action.label());
            // Distance (frames) to the boundary before and after this frame's segment.
            let since_start = frame_idx as f64 - current_start as f64;
            let until_next = segments.get(segment_idx + 1).map(|(s, _)| *s as f64 - frame_idx as f64);
            let mut weights = vec![(current, 1.0)];
            if segment_idx > 0 && since_start < half_blend {
                let w_prev = 1.0 - smoothstep(0.5 + 0.5 * since_start / half_blend);
                weights = vec![(segments[segment_idx - 1].1, w_prev), (current, 1.0 - w_prev)];
            } else if let Some(until) = until_next.filter(|&u| u <= half_blend) {
                let w_next = smoothstep(0.5 - 0.5 * until / half_blend);
                weights = vec![(current, 1.0 - w_next), (segments[segment_idx + 1].1, w_next)];
            }
            for (performance, weight) in weights {
                pose.add_scaled(&performance.delta(time_s), weight * performance.amplitude);
            }
            renderer.frame(frame_idx, &pose);
        }
        let (data, tracking) = renderer.finish(&mut rng);
        let boundaries = segments.iter().skip(1).map(|(s, _)| *s).filter(|&s| s < n_frames).collect();
        SynthSequence { data, tracking, labels, boundaries }
    }
}

/// `3x^2 - 2x^3` on `[0, 1]`, clamped outside.
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
