// SPDX-License-Identifier: GPL-3.0-or-later
//! 3×3 matrices, row-major (`m[row][col]`): the products the rotation fits need.

use super::{dot, norm, scale, Vec3};

/// A 3×3 matrix, row-major (`m[row][col]`).
pub type Mat3 = [[f64; 3]; 3];

/// The identity.
pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `M v`.
#[inline]
pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// `A Bᵀ`.
#[inline]
pub fn mat_mul_bt(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = dot(a[i], b[j]);
        }
    }
    r
}

/// `a bᵀ`.
#[inline]
pub fn outer(a: Vec3, b: Vec3) -> Mat3 {
    [scale(b, a[0]), scale(b, a[1]), scale(b, a[2])]
}

/// `M += a bᵀ`.
#[inline]
pub fn add_outer(m: &mut Mat3, a: Vec3, b: Vec3) {
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] += a[i] * b[j];
        }
    }
}

/// `v / |v|` (unchanged when zero).
#[inline]
pub fn normalize(v: Vec3) -> Vec3 {
    let l = norm(v);
    if l > 0.0 {
        scale(v, 1.0 / l)
    } else {
        v
    }
}
