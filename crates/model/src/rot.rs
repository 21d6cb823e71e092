//! Rotations: Hamilton quaternions (scalar first), rotation matrices, small angles.

use nalgebra::{Matrix3, Vector3};

/// Unit quaternion, Hamilton convention, scalar first: `[w, x, y, z]`.
pub type Quat = [f64; 4];

/// Hamilton product `p ⊗ q`.
#[inline]
pub fn quat_mul(p: &Quat, q: &Quat) -> Quat {
    [
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
    ]
}

/// Normalise a quaternion, keeping the scalar part non-negative.
#[inline]
pub fn quat_normalize(q: &Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let s = if q[0] < 0.0 { -1.0 / n } else { 1.0 / n };
    [q[0] * s, q[1] * s, q[2] * s, q[3] * s]
}

/// Rotation matrix of a unit quaternion: `R(q) v` rotates `v` actively by `q`.
/// For `q_bi` this is `R_BI`, mapping inertial components to body components.
#[inline]
pub fn quat_to_dcm(q: &Quat) -> Matrix3<f64> {
    let [w, x, y, z] = *q;
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Unit quaternion of a rotation matrix (Shepperd's method).
pub fn dcm_to_quat(r: &Matrix3<f64>) -> Quat {
    let tr = r[(0, 0)] + r[(1, 1)] + r[(2, 2)];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (r[(2, 1)] - r[(1, 2)]) / s,
            (r[(0, 2)] - r[(2, 0)]) / s,
            (r[(1, 0)] - r[(0, 1)]) / s,
        ]
    } else if r[(0, 0)] > r[(1, 1)] && r[(0, 0)] > r[(2, 2)] {
        let s = (1.0 + r[(0, 0)] - r[(1, 1)] - r[(2, 2)]).sqrt() * 2.0;
        [
            (r[(2, 1)] - r[(1, 2)]) / s,
            0.25 * s,
            (r[(0, 1)] + r[(1, 0)]) / s,
            (r[(0, 2)] + r[(2, 0)]) / s,
        ]
    } else if r[(1, 1)] > r[(2, 2)] {
        let s = (1.0 + r[(1, 1)] - r[(0, 0)] - r[(2, 2)]).sqrt() * 2.0;
        [
            (r[(0, 2)] - r[(2, 0)]) / s,
            (r[(0, 1)] + r[(1, 0)]) / s,
            0.25 * s,
            (r[(1, 2)] + r[(2, 1)]) / s,
        ]
    } else {
        let s = (1.0 + r[(2, 2)] - r[(0, 0)] - r[(1, 1)]).sqrt() * 2.0;
        [
            (r[(1, 0)] - r[(0, 1)]) / s,
            (r[(0, 2)] + r[(2, 0)]) / s,
            (r[(1, 2)] + r[(2, 1)]) / s,
            0.25 * s,
        ]
    };
    quat_normalize(&q)
}

/// Rotation matrix `exp([phi×])` of a rotation vector `phi` (Rodrigues).
pub fn rotvec_to_dcm(phi: &Vector3<f64>) -> Matrix3<f64> {
    let th = phi.norm();
    let k = phi.cross_matrix();
    if th < 1e-8 {
        return Matrix3::identity() + k + 0.5 * k * k;
    }
    let a = th.sin() / th;
    let b = (1.0 - th.cos()) / (th * th);
    Matrix3::identity() + a * k + b * k * k
}

/// `R_IO(t)`: orbit frame to inertial, a rotation by `w0·t` about `+y`.
#[inline]
pub fn r_io(w0_t_rad: f64) -> Matrix3<f64> {
    let (s, c) = w0_t_rad.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Small angles `a = ½·(R23 − R32, R31 − R13, R12 − R21)` of `R_BO ≈ I − [a×]`
/// (method.md §3): `[roll, pitch, yaw]` in rad.
#[inline]
pub fn small_angles(r_bo: &Matrix3<f64>) -> [f64; 3] {
    [
        0.5 * (r_bo[(1, 2)] - r_bo[(2, 1)]),
        0.5 * (r_bo[(2, 0)] - r_bo[(0, 2)]),
        0.5 * (r_bo[(0, 1)] - r_bo[(1, 0)]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_and_matrix_round_trip() {
        let phi = Vector3::new(0.3, -1.1, 2.0);
        let r = rotvec_to_dcm(&phi);
        let q = dcm_to_quat(&r);
        let r2 = quat_to_dcm(&q);
        assert!((r - r2).abs().max() < 1e-14);
        assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-14);
    }

    #[test]
    fn small_angles_of_small_rotation() {
        // R_BO = I − [a×] to first order, for R_BO = exp(−[a×]).
        let a = Vector3::new(0.01, -0.02, 0.015);
        let r_bo = rotvec_to_dcm(&(-a));
        let s = small_angles(&r_bo);
        for i in 0..3 {
            // the antisymmetric part is exactly sin(θ)/θ·a: error ≤ θ²/6·|a|
            assert!(
                (s[i] - a[i]).abs() <= a.norm().powi(2) / 6.0 * a[i].abs() * 1.01,
                "axis {i}"
            );
        }
    }
}
