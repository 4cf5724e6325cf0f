//! Small fixed-size 3-D geometry: vectors, rotation matrices, unit quaternions and Euler angles.
//!
//! Everything is `f64` and right-handed; rotations act on column vectors (`v' = R v`), so a product
//! `R = Ra * Rb` applies `Rb` first in the parent frame of `Ra`. These are the conventions of BVH
//! (Biovision BVH: channels apply in the order listed, so `Zrotation Xrotation Yrotation` means
//! `R = Rz * Rx * Ry`).

/// A 3-vector.
pub type Vec3 = [f64; 3];

/// A 3x3 matrix, row-major: `m[row][col]`.
pub type Mat3 = [[f64; 3]; 3];

/// The identity rotation.
pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The x axis.
    X,
    /// The y axis.
    Y,
    /// The z axis.
    Z,
}

impl Axis {
    /// The axis index: x = 0, y = 1, z = 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// The upper-case letter of the axis, as BVH channel names spell it.
    pub fn letter(self) -> char {
        match self {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        }
    }
}

/// Rotation by `angle` radians about `axis` (right-hand rule).
pub fn rotation(axis: Axis, angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    match axis {
        Axis::X => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        Axis::Y => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        Axis::Z => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

/// The matrix product `a * b`.
#[inline]
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            out[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
    out
}

/// The product `m * v`.
#[inline]
pub fn mat_vec(m: &Mat3, v: &Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// The transpose of `m` (the inverse of a rotation).
pub fn transpose(m: &Mat3) -> Mat3 {
    [[m[0][0], m[1][0], m[2][0]], [m[0][1], m[1][1], m[2][1]], [m[0][2], m[1][2], m[2][2]]]
}

/// `a + b`.
#[inline]
pub fn add(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[inline]
pub fn sub(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The Euclidean norm of `v`.
#[inline]
pub fn norm(v: &Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The rotation `R = R_a0(angles[0]) * R_a1(angles[1]) * R_a2(angles[2])` for the axis order
/// `order` (angles in radians): the BVH convention of applying channels in the order listed.
pub fn euler_to_mat(order: [Axis; 3], angles: [f64; 3]) -> Mat3 {
    let first = rotation(order[0], angles[0]);
    let second = rotation(order[1], angles[1]);
    let third = rotation(order[2], angles[2]);
    mat_mul(&mat_mul(&first, &second), &third)
}

/// Decomposes a rotation matrix into Euler angles (radians) for the axis order `order`, the inverse
/// of [`euler_to_mat`]. The three axes must be distinct (Tait-Bryan angles); the middle angle is
/// returned in `[-pi/2, pi/2]`.
///
/// # Panics
/// If two axes of `order` are equal (a programming error: BVH files with such orders are rejected
/// by the parser before this is called).
pub fn mat_to_euler(order: [Axis; 3], m: &Mat3) -> [f64; 3] {
    let (i, j, k) = (order[0].index(), order[1].index(), order[2].index());
    assert!(i != j && j != k && i != k, "mat_to_euler: axes of {order:?} must be distinct");
    // Even permutations of (x, y, z) have R[i][k] = sin(beta); odd ones have -sin(beta).
    let sign = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
    let cos_beta = m[i][i].hypot(m[i][j]);
    let beta = (sign * m[i][k]).atan2(cos_beta);
    if cos_beta > 1e-10 {
        let alpha = (-sign * m[j][k]).atan2(m[k][k]);
        let gamma = (-sign * m[i][j]).atan2(m[i][i]);
        [alpha, beta, gamma]
    } else {
        // Gimbal lock: only alpha +- gamma is determined; put it all into alpha.
        let alpha = (sign * m[k][j]).atan2(m[j][j]);
        [alpha, beta, 0.0]
    }
}

/// A unit quaternion `w + x i + y j + z k` representing a rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quat {
    /// The scalar part.
    pub w: f64,
    /// The i component.
    pub x: f64,
    /// The j component.
    pub y: f64,
    /// The k component.
    pub z: f64,
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat { w: 1.0, x: 0.0, y: 0.0, z: 0.0 };

    /// The rotation by `angle` radians about the unit vector `axis`.
    pub fn from_axis_angle(axis: Vec3, angle: f64) -> Quat {
        let (s, c) = (0.5 * angle).sin_cos();
        Quat { w: c, x: axis[0] * s, y: axis[1] * s, z: axis[2] * s }
    }

    /// The quaternion of a rotation matrix (Shepperd's method), with `w >= 0`.
    pub fn from_mat(m: &Mat3) -> Quat {
        let trace = m[0][0] + m[1][1] + m[2][2];
        let q = if trace > 0.0 {
            let s = (trace + 1.0).sqrt() * 2.0;
            Quat {
                w: 0.25 * s,
                x: (m[2][1] - m[1][2]) / s,
                y: (m[0][2] - m[2][0]) / s,
                z: (m[1][0] - m[0][1]) / s,
            }
        } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
            let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
            Quat {
                w: (m[2][1] - m[1][2]) / s,
                x: 0.25 * s,
                y: (m[0][1] + m[1][0]) / s,
                z: (m[0][2] + m[2][0]) / s,
            }
        } else if m[1][1] > m[2][2] {
            let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
            Quat {
                w: (m[0][2] - m[2][0]) / s,
                x: (m[0][1] + m[1][0]) / s,
                y: 0.25 * s,
                z: (m[1][2] + m[2][1]) / s,
            }
        } else {
            let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
            Quat {
                w: (m[1][0] - m[0][1]) / s,
                x: (m[0][2] + m[2][0]) / s,
                y: (m[1][2] + m[2][1]) / s,
                z: 0.25 * s,
            }
        };
        let q = q.normalized();
        if q.w < 0.0 { Quat { w: -q.w, x: -q.x, y: -q.y, z: -q.z } } else { q }
    }

    /// The rotation matrix of this (unit) quaternion.
    pub fn to_mat(&self) -> Mat3 {
        let Quat { w, x, y, z } = *self;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    /// The Hamilton product `self * other` (apply `other` first).
    pub fn mul(&self, other: &Quat) -> Quat {
        let (a, b) = (self, other);
        Quat {
            w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        }
    }

    /// The conjugate, which is the inverse rotation of a unit quaternion.
    pub fn conjugate(&self) -> Quat {
        Quat { w: self.w, x: -self.x, y: -self.y, z: -self.z }
    }

    /// This quaternion scaled to unit norm.
    pub fn normalized(&self) -> Quat {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        Quat { w: self.w / n, x: self.x / n, y: self.y / n, z: self.z / n }
    }

    /// Rotates the vector `v`.
    pub fn rotate(&self, v: &Vec3) -> Vec3 {
        mat_vec(&self.to_mat(), v)
    }

    /// The rotation angle (radians, in `[0, pi]`) between two rotations: `2 acos |<a, b>|`.
    pub fn angle_to(&self, other: &Quat) -> f64 {
        let dot = self.w * other.w + self.x * other.x + self.y * other.y + self.z * other.z;
        2.0 * dot.abs().min(1.0).acos()
    }

    /// The components as `[w, x, y, z]`.
    pub fn to_array(&self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_diff(a: &Mat3, b: &Mat3) -> f64 {
        let mut d: f64 = 0.0;
        for r in 0..3 {
            for c in 0..3 {
                d = d.max((a[r][c] - b[r][c]).abs());
            }
        }
        d
    }

    const ORDERS: [[Axis; 3]; 6] = [
        [Axis::X, Axis::Y, Axis::Z],
        [Axis::X, Axis::Z, Axis::Y],
        [Axis::Y, Axis::X, Axis::Z],
        [Axis::Y, Axis::Z, Axis::X],
        [Axis::Z, Axis::X, Axis::Y],
        [Axis::Z, Axis::Y, Axis::X],
    ];

    #[test]
    fn euler_round_trip_every_order() {
        let angles = [
            [0.3, -0.7, 1.9],
            [-2.5, 1.2, 0.1],
            [3.0, -1.5, -3.0],
            [0.0, std::f64::consts::FRAC_PI_2 - 3e-8, 0.4],
            [0.2, std::f64::consts::FRAC_PI_2, 0.4],
            [0.2, -std::f64::consts::FRAC_PI_2, -0.7],
        ];
        for order in ORDERS {
            for a in angles {
                let m = euler_to_mat(order, a);
                let back = euler_to_mat(order, mat_to_euler(order, &m));
                assert!(max_diff(&m, &back) < 1e-9, "order {order:?} angles {a:?}");
            }
        }
    }

    #[test]
    fn quaternion_matches_matrix() {
        for order in ORDERS {
            let m = euler_to_mat(order, [0.4, -1.1, 2.8]);
            let q = Quat::from_mat(&m);
            assert!(max_diff(&m, &q.to_mat()) < 1e-12);
            let v = [0.3, -0.2, 0.9];
            let (a, b) = (mat_vec(&m, &v), q.rotate(&v));
            assert!(norm(&sub(&a, &b)) < 1e-12);
        }
        let qa = Quat::from_axis_angle([0.0, 0.0, 1.0], 0.5);
        let qb = Quat::from_axis_angle([1.0, 0.0, 0.0], -0.8);
        let prod = Quat::from_mat(&mat_mul(&qa.to_mat(), &qb.to_mat()));
        assert!(prod.angle_to(&qa.mul(&qb)) < 1e-9);
        assert!((qa.angle_to(&Quat::IDENTITY) - 0.5).abs() < 1e-12);
    }
}
