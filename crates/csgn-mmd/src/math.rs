//! Small 3-vector, quaternion and rigid-transform helpers in `f64` (Hamilton products, (x, y, z, w)).

/// A 3-vector.
pub type Vec3 = [f64; 3];

/// Sum of two vectors.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Difference of two vectors.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Vector times a scalar.
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Dot product.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product.
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Euclidean norm.
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// A unit quaternion (x, y, z, w) as a rotation, composed by the Hamilton product.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat {
    /// The vector part, x.
    pub x: f64,
    /// The vector part, y.
    pub y: f64,
    /// The vector part, z.
    pub z: f64,
    /// The scalar part.
    pub w: f64,
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// The quaternion with components (x, y, z, w).
    pub fn new(x: f64, y: f64, z: f64, w: f64) -> Quat {
        Quat { x, y, z, w }
    }

    /// From an (x, y, z, w) array.
    pub fn from_xyzw(q: [f64; 4]) -> Quat {
        Quat { x: q[0], y: q[1], z: q[2], w: q[3] }
    }

    /// As an (x, y, z, w) array.
    pub fn to_xyzw(self) -> [f64; 4] {
        [self.x, self.y, self.z, self.w]
    }

    /// The rotation by `angle` radians about the unit vector `axis`.
    pub fn from_axis_angle(axis: Vec3, angle: f64) -> Quat {
        let (s, c) = (0.5 * angle).sin_cos();
        Quat { x: axis[0] * s, y: axis[1] * s, z: axis[2] * s, w: c }
    }

    /// The Hamilton product `self * other` (apply `other` first, then `self`).
    pub fn compose(self, o: Quat) -> Quat {
        Quat {
            x: self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            y: self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            z: self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
            w: self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
        }
    }

    /// The conjugate, the inverse of a unit quaternion.
    pub fn conj(self) -> Quat {
        Quat { x: -self.x, y: -self.y, z: -self.z, w: self.w }
    }

    /// The four-dimensional dot product.
    pub fn dot(self, o: Quat) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z + self.w * o.w
    }

    /// The same rotation with all signs flipped.
    pub fn negated(self) -> Quat {
        Quat { x: -self.x, y: -self.y, z: -self.z, w: -self.w }
    }

    /// Scaled to unit length; the identity when the norm is zero or not finite.
    pub fn normalized(self) -> Quat {
        let n = self.dot(self).sqrt();
        if n > 0.0 && n.is_finite() {
            Quat { x: self.x / n, y: self.y / n, z: self.z / n, w: self.w / n }
        } else {
            Quat::IDENTITY
        }
    }

    /// Rotates the vector `v`.
    pub fn rotate(self, v: Vec3) -> Vec3 {
        // v' = v + 2 w (u x v) + 2 u x (u x v), with u the vector part.
        let u = [self.x, self.y, self.z];
        let t = scale(cross(u, v), 2.0);
        add(add(v, scale(t, self.w)), cross(u, t))
    }

    /// Spherical linear interpolation from `self` (t = 0) to `other` (t = 1) along the shorter arc.
    pub fn slerp(self, other: Quat, t: f64) -> Quat {
        let mut cos_theta = self.dot(other);
        let mut end = other;
        if cos_theta < 0.0 {
            cos_theta = -cos_theta;
            end = other.negated();
        }
        let (a, b) = if cos_theta > 1.0 - 1e-10 {
            (1.0 - t, t)
        } else {
            let theta = cos_theta.min(1.0).acos();
            let sin_theta = theta.sin();
            (((1.0 - t) * theta).sin() / sin_theta, (t * theta).sin() / sin_theta)
        };
        Quat {
            x: a * self.x + b * end.x,
            y: a * self.y + b * end.y,
            z: a * self.z + b * end.z,
            w: a * self.w + b * end.w,
        }
        .normalized()
    }

    /// The 3x3 rotation matrix, row major.
    pub fn to_matrix(self) -> [[f64; 3]; 3] {
        let Quat { x, y, z, w } = self;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    /// The X angle of the Euler decomposition R = Rz(z) Ry(y) Rx(x) (Bullet's `getEulerZYX` roll).
    pub fn euler_zyx_x(self) -> f64 {
        let m = self.to_matrix();
        m[2][1].atan2(m[2][2])
    }

    /// The mirror image of this rotation under z -> -z: (-x, -y, z, w). It converts between MMD's native
    /// left-handed frame and the right-handed frame of the crate, in both directions.
    pub fn mirror_z(self) -> Quat {
        Quat { x: -self.x, y: -self.y, z: self.z, w: self.w }
    }
}

/// Mirrors a position under z -> -z (native left-handed <-> right-handed).
pub fn mirror_z(v: Vec3) -> Vec3 {
    [v[0], v[1], -v[2]]
}

/// A rigid transform: rotate, then translate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// The rotation.
    pub rotation: Quat,
    /// The translation.
    pub translation: Vec3,
}

impl Transform {
    /// The identity transform.
    pub const IDENTITY: Transform = Transform { rotation: Quat::IDENTITY, translation: [0.0; 3] };

    /// `self * other`: apply `other`, then `self`.
    pub fn compose(&self, other: &Transform) -> Transform {
        Transform {
            rotation: self.rotation.compose(other.rotation),
            translation: add(self.translation, self.rotation.rotate(other.translation)),
        }
    }

    /// Maps a point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        add(self.translation, self.rotation.rotate(p))
    }

    /// Maps a point by the inverse transform.
    pub fn apply_inverse(&self, p: Vec3) -> Vec3 {
        self.rotation.conj().rotate(sub(p, self.translation))
    }
}
