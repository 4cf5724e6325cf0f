//! Cameras: from 3D joint positions to 2D pixel coordinates, fitted to the data ([`ViewFit`]; see
//! [`crate::view`] for how the panels share or split the fit).

use crate::{Panel, VizError};

/// Which world axis points up in the data.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// +y is up: NTU RGB+D (Kinect camera space) and mmd46 (csgn-mmd's right-handed frame, +Y up, the
    /// model facing +Z).
    #[default]
    Y,
    /// +z is up (many motion-capture and robotics conventions).
    Z,
    /// -y is up (image-like coordinates, y growing downwards).
    NegY,
}

impl UpAxis {
    /// Maps a data point to the right-handed y-up frame the camera works in.
    pub fn to_y_up(self, p: [f32; 3]) -> [f64; 3] {
        let [x, y, z] = p.map(f64::from);
        match self {
            UpAxis::Y => [x, y, z],
            UpAxis::Z => [x, z, -y],
            UpAxis::NegY => [x, -y, -z],
        }
    }
}

/// Orthographic or perspective projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Parallel projection.
    Orthographic,
    /// Pinhole projection with the eye at `distance` times the radius of the data's bounding box from
    /// its centre (must be greater than 1, so that the eye is outside the box).
    Perspective {
        /// Eye distance in bounding-box radii.
        distance: f64,
    },
}

/// A camera orbiting the centre of the data.
///
/// At azimuth 0 and elevation 0 the viewer stands on the +z side looking towards -z: screen right is
/// world +x, screen up is world +y (after [`UpAxis`]). Azimuth turns the viewer about the up axis
/// (90 degrees: viewer on +x, screen right is world -z); elevation raises the viewer (90 degrees: looking
/// straight down). For NTU data (the Kinect looks along +z at subjects facing it) azimuth 180 shows the
/// Kinect's own view; mmd46 models face +z, so azimuth 0 shows them from the front.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Azimuth in degrees.
    pub azimuth_deg: f64,
    /// Elevation in degrees, in [-90, 90].
    pub elevation_deg: f64,
    /// The projection.
    pub projection: Projection,
    /// The data's up axis.
    pub up: UpAxis,
}

impl Default for Camera {
    /// Azimuth 0, elevation 10 degrees, perspective at 4 radii, +y up.
    fn default() -> Camera {
        Camera {
            azimuth_deg: 0.0,
            elevation_deg: 10.0,
            projection: Projection::Perspective { distance: 4.0 },
            up: UpAxis::Y,
        }
    }
}

impl Camera {
    /// A camera with the given azimuth and elevation, perspective at 4 radii, +y up.
    pub fn new(azimuth_deg: f64, elevation_deg: f64) -> Camera {
        Camera { azimuth_deg, elevation_deg, ..Camera::default() }
    }

    /// Checks the fields.
    pub fn validate(&self) -> Result<(), VizError> {
        if !self.azimuth_deg.is_finite() {
            return Err(VizError::option("Camera::azimuth_deg", "must be finite"));
        }
        if !(-90.0..=90.0).contains(&self.elevation_deg) {
            return Err(VizError::option(
                "Camera::elevation_deg",
                format!("{} is outside [-90, 90]", self.elevation_deg),
            ));
        }
        if let Projection::Perspective { distance } = self.projection
            && !(distance.is_finite() && distance > 1.0)
        {
            return Err(VizError::option(
                "Camera::projection",
                format!("perspective distance {distance} must be a finite number above 1"),
            ));
        }
        Ok(())
    }

    /// The camera basis in the y-up frame: (right, up, towards the viewer).
    fn basis(&self) -> [[f64; 3]; 3] {
        let (a, e) = (self.azimuth_deg.to_radians(), self.elevation_deg.to_radians());
        let towards = [a.sin() * e.cos(), e.sin(), a.cos() * e.cos()];
        let right = [a.cos(), 0.0, -a.sin()];
        // up = towards x right.
        let up = [
            towards[1] * right[2] - towards[2] * right[1],
            towards[2] * right[0] - towards[0] * right[2],
            towards[0] * right[1] - towards[1] * right[0],
        ];
        [right, up, towards]
    }
}

/// A camera fitted to data: the centre and radius of the 3D bounding box and the 2D scale and offset
/// that put every projected point of every panel inside a `width` x `height` pixel area.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewFit {
    camera: Camera,
    basis: [[f64; 3]; 3],
    centre: [f64; 3],
    radius: f64,
    scale: f64,
    offset: [f64; 2],
}

impl ViewFit {
    /// Fits `camera` to the frames `frames` of all `panels` (missing joints ignored), leaving `margin`
    /// pixels free on each side of a `width` x `height` area. Fails when no joint is finite.
    pub fn fit(
        camera: Camera,
        panels: &[Panel<'_>],
        frames: std::ops::Range<usize>,
        width: f64,
        height: f64,
        margin: f64,
    ) -> Result<ViewFit, VizError> {
        let points = || {
            panels.iter().flat_map(move |panel| {
                let n_joints = panel.skeleton().n_joints();
                let end = frames.end.min(panel.n_frames());
                (frames.start.min(end)..end).flat_map(move |frame| {
                    (0..n_joints).filter_map(move |joint_idx| panel.joint(frame, joint_idx))
                })
            })
        };
        ViewFit::fit_points(camera, || points().map(|p| camera.up.to_y_up(p)), width, height, margin)?
            .ok_or_else(|| VizError::Empty("no finite joint position in any panel".into()))
    }

    /// Fits `camera` to points already in the y-up frame (finite ones; `points` is called twice), or
    /// `None` when there is none.
    pub(crate) fn fit_points<I: Iterator<Item = [f64; 3]>>(
        camera: Camera,
        points: impl Fn() -> I,
        width: f64,
        height: f64,
        margin: f64,
    ) -> Result<Option<ViewFit>, VizError> {
        camera.validate()?;
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for q in points() {
            for c in 0..3 {
                lo[c] = lo[c].min(q[c]);
                hi[c] = hi[c].max(q[c]);
            }
        }
        if !lo[0].is_finite() {
            return Ok(None);
        }
        let centre = std::array::from_fn(|c| 0.5 * (lo[c] + hi[c]));
        let radius = (0..3).map(|c| (hi[c] - lo[c]).powi(2)).sum::<f64>().sqrt() * 0.5;
        let radius = radius.max(1e-6);
        let mut fit = ViewFit { camera, basis: camera.basis(), centre, radius, scale: 1.0, offset: [0.0; 2] };
        // Tight 2D box of the projected points at unit scale.
        let mut lo2 = [f64::INFINITY; 2];
        let mut hi2 = [f64::NEG_INFINITY; 2];
        for q in points() {
            if let Some(s) = fit.unit_projection_y_up(q) {
                for c in 0..2 {
                    lo2[c] = lo2[c].min(s[c]);
                    hi2[c] = hi2[c].max(s[c]);
                }
            }
        }
        let (avail_w, avail_h) = ((width - 2.0 * margin).max(1.0), (height - 2.0 * margin).max(1.0));
        let (span_w, span_h) = ((hi2[0] - lo2[0]).max(1e-9), (hi2[1] - lo2[1]).max(1e-9));
        let scale = (avail_w / span_w).min(avail_h / span_h);
        // Screen y grows downwards: pixel y = offset_y - scale * unit_y.
        fit.scale = scale;
        fit.offset =
            [0.5 * width - scale * 0.5 * (lo2[0] + hi2[0]), 0.5 * height + scale * 0.5 * (lo2[1] + hi2[1])];
        Ok(Some(fit))
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The centre of the data's bounding box (in the y-up frame).
    pub fn centre(&self) -> [f64; 3] {
        self.centre
    }

    /// Half the diagonal of the data's bounding box.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Pixels per unit of the projected plane.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Camera coordinates (right, up, towards the viewer) of a data point relative to the centre.
    pub fn view(&self, p: [f32; 3]) -> [f64; 3] {
        self.view_y_up(self.camera.up.to_y_up(p))
    }

    /// Camera coordinates of a point already in the y-up frame.
    fn view_y_up(&self, q: [f64; 3]) -> [f64; 3] {
        let d = [q[0] - self.centre[0], q[1] - self.centre[1], q[2] - self.centre[2]];
        self.basis.map(|axis| axis[0] * d[0] + axis[1] * d[1] + axis[2] * d[2])
    }

    /// Projection before the 2D fit of a point in the y-up frame: y up, data units at the centre's depth.
    pub(crate) fn unit_projection_y_up(&self, q: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = self.view_y_up(q);
        match self.camera.projection {
            Projection::Orthographic => Some([x, y]),
            Projection::Perspective { distance } => {
                let eye = distance * self.radius;
                let depth = eye - z;
                (depth > 1e-9 * eye).then(|| [x * eye / depth, y * eye / depth])
            }
        }
    }

    /// The pixel position (x right, y down, within the fitted area) of a data point, or `None` when it
    /// is not finite or behind the eye.
    pub fn project(&self, p: [f32; 3]) -> Option<[f32; 2]> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        self.project_y_up(self.camera.up.to_y_up(p))
    }

    /// The pixel position of a finite point already in the y-up frame.
    pub(crate) fn project_y_up(&self, q: [f64; 3]) -> Option<[f32; 2]> {
        let [u, v] = self.unit_projection_y_up(q)?;
        Some([(self.offset[0] + self.scale * u) as f32, (self.offset[1] - self.scale * v) as f32])
    }
}
