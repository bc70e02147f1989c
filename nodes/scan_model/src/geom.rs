//! Rigid transforms in metres: rotation matrices, unit quaternions and poses named by their
//! frames (`world_from_probe` maps probe coordinates to world coordinates).

use serde::{Deserialize, Serialize};

pub type Vec3 = [f64; 3];

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
pub fn normalize(a: Vec3) -> Vec3 {
    scale(a, 1.0 / norm(a))
}

/// A unit quaternion (w, x, y, z), Hamilton convention, as in geometry_msgs/Quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Quat {
    pub const IDENTITY: Quat = Quat { w: 1.0, x: 0.0, y: 0.0, z: 0.0 };

    pub fn normalized(self) -> Quat {
        let n = (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt();
        Quat { w: self.w / n, x: self.x / n, y: self.y / n, z: self.z / n }
    }

    pub fn dot(self, o: Quat) -> f64 {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The rotation matrix of this (normalised) quaternion.
    pub fn to_matrix(self) -> Mat3 {
        let Quat { w, x, y, z } = self.normalized();
        Mat3([
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ])
    }
}

/// A 3×3 matrix, row-major: `m.0[row][col]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mat3(pub [[f64; 3]; 3]);

impl Mat3 {
    pub const IDENTITY: Mat3 = Mat3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    /// The matrix whose columns are `x`, `y`, `z`.
    pub fn from_columns(x: Vec3, y: Vec3, z: Vec3) -> Mat3 {
        Mat3([[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]])
    }

    pub fn col(&self, j: usize) -> Vec3 {
        [self.0[0][j], self.0[1][j], self.0[2][j]]
    }

    pub fn mul(&self, o: &Mat3) -> Mat3 {
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.0[i][k] * o.0[k][j]).sum();
            }
        }
        Mat3(m)
    }

    pub fn apply(&self, v: Vec3) -> Vec3 {
        [dot(self.0[0], v), dot(self.0[1], v), dot(self.0[2], v)]
    }

    pub fn transpose(&self) -> Mat3 {
        Mat3::from_columns(self.0[0], self.0[1], self.0[2])
    }

    /// Rotation by `angle` radians about the unit `axis` (Rodrigues).
    pub fn from_axis_angle(axis: Vec3, angle: f64) -> Mat3 {
        let [x, y, z] = normalize(axis);
        let (s, c) = angle.sin_cos();
        let t = 1.0 - c;
        Mat3([
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
        ])
    }

    /// The unit quaternion of this rotation matrix (Shepperd's method), with w ≥ 0.
    pub fn to_quat(&self) -> Quat {
        let m = &self.0;
        let tr = m[0][0] + m[1][1] + m[2][2];
        let q = if tr > 0.0 {
            let s = (tr + 1.0).sqrt() * 2.0;
            Quat { w: 0.25 * s, x: (m[2][1] - m[1][2]) / s, y: (m[0][2] - m[2][0]) / s, z: (m[1][0] - m[0][1]) / s }
        } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
            let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
            Quat { w: (m[2][1] - m[1][2]) / s, x: 0.25 * s, y: (m[0][1] + m[1][0]) / s, z: (m[0][2] + m[2][0]) / s }
        } else if m[1][1] > m[2][2] {
            let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
            Quat { w: (m[0][2] - m[2][0]) / s, x: (m[0][1] + m[1][0]) / s, y: 0.25 * s, z: (m[1][2] + m[2][1]) / s }
        } else {
            let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
            Quat { w: (m[1][0] - m[0][1]) / s, x: (m[0][2] + m[2][0]) / s, y: (m[1][2] + m[2][1]) / s, z: 0.25 * s }
        };
        let q = q.normalized();
        if q.w < 0.0 { Quat { w: -q.w, x: -q.x, y: -q.y, z: -q.z } } else { q }
    }

    /// Re-orthonormalises (Gram–Schmidt on the columns), keeping z then y.
    pub fn orthonormalized(&self) -> Mat3 {
        let z = normalize(self.col(2));
        let y = normalize(sub(self.col(1), scale(z, dot(self.col(1), z))));
        Mat3::from_columns(cross(y, z), y, z)
    }
}

/// A rigid transform `target_from_source`: p_target = rotation · p_source + translation (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub rotation: Mat3,
    pub translation: Vec3,
}

/// A pose with NaN or infinite components, or a rotation that is not one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("pose has a non-finite component (NaN or infinity)")]
    NonFinite,
    #[error("orientation quaternion has norm {0}, not 1")]
    NotUnit(f64),
}

impl Pose {
    pub const IDENTITY: Pose = Pose { rotation: Mat3::IDENTITY, translation: [0.0; 3] };

    pub fn new(rotation: Mat3, translation: Vec3) -> Pose {
        Pose { rotation, translation }
    }

    /// From a position and a quaternion, refusing NaN and clearly non-unit quaternions
    /// (|q| outside 1 ± 1e-3); near-unit ones are normalised.
    pub fn from_position_quat(p: Vec3, q: Quat) -> Result<Pose, PoseError> {
        let all = [p[0], p[1], p[2], q.w, q.x, q.y, q.z];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite);
        }
        let n = q.dot(q).sqrt();
        if (n - 1.0).abs() > 1e-3 {
            return Err(PoseError::NotUnit(n));
        }
        Ok(Pose { rotation: q.to_matrix(), translation: p })
    }

    pub fn quat(&self) -> Quat {
        self.rotation.to_quat()
    }

    pub fn is_finite(&self) -> bool {
        self.translation.iter().chain(self.rotation.0.iter().flatten()).all(|v| v.is_finite())
    }

    /// `self · other` (apply `other` first).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation.mul(&other.rotation),
            translation: add(self.rotation.apply(other.translation), self.translation),
        }
    }

    pub fn inverse(&self) -> Pose {
        let rt = self.rotation.transpose();
        Pose { rotation: rt, translation: scale(rt.apply(self.translation), -1.0) }
    }

    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        add(self.rotation.apply(p), self.translation)
    }

    /// Tilt α = arccos(−R₃₃): the angle between the probe's z axis and world −z (radians).
    pub fn tilt(&self) -> f64 {
        (-self.rotation.0[2][2]).clamp(-1.0, 1.0).acos()
    }

    /// Paper eq. 3: (d = ‖p − p_g‖ in metres, θ = 2·arccos|⟨q, q_g⟩| in radians).
    pub fn distance(&self, goal: &Pose) -> (f64, f64) {
        let d = norm(sub(self.translation, goal.translation));
        let c = self.quat().dot(goal.quat()).abs().min(1.0);
        (d, 2.0 * c.acos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_round_trip_and_axis_angle() {
        for (axis, ang) in
            [([1.0, 0.0, 0.0], 0.3), ([0.2, -0.5, 0.8], 2.9), ([0.0, 0.0, 1.0], -1.0), ([1.0, 1.0, 0.0], 3.1)]
        {
            let r = Mat3::from_axis_angle(axis, ang);
            let back = r.to_quat().to_matrix();
            for i in 0..3 {
                for j in 0..3 {
                    assert!((r.0[i][j] - back.0[i][j]).abs() < 1e-12);
                }
            }
            let (_, theta) = Pose::new(r, [0.0; 3]).distance(&Pose::IDENTITY);
            assert!((theta - ang.abs()).abs() < 1e-9, "{theta} vs {ang}");
        }
    }

    #[test]
    fn compose_inverse_is_identity() {
        let p = Pose::new(Mat3::from_axis_angle([0.3, 0.4, 0.5], 0.7), [0.1, -0.2, 0.3]);
        let i = p.compose(&p.inverse());
        assert!(norm(i.translation) < 1e-12);
        assert!(i.distance(&Pose::IDENTITY).1 < 1e-7);
    }

    #[test]
    fn nan_and_non_unit_poses_are_refused() {
        let q = Quat::IDENTITY;
        assert_eq!(Pose::from_position_quat([f64::NAN, 0.0, 0.0], q), Err(PoseError::NonFinite));
        assert!(matches!(Pose::from_position_quat([0.0; 3], Quat { w: 2.0, ..q }), Err(PoseError::NotUnit(_))));
    }
}
