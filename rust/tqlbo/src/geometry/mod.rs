// SPDX-License-Identifier: GPL-3.0-or-later
//! Small fixed-size geometry: 3-vectors, the per-triangle cotangent kernel, triangle masses, a
//! symmetric 3×3 eigensolver, 3×3 matrices ([`mat3`]) and best-fit rotations ([`polar`]).
//!
//! Degeneracy is decided relative to each element's own size, never with an absolute epsilon:
//! cotangents are scale-invariant, so a well-shaped triangle with 1e-9 long edges is as good as
//! one with 1e+9 long edges, and a collinear triangle is degenerate at every scale.

pub mod mat3;
pub mod polar;

pub use mat3::{Mat3, IDENTITY};
pub(crate) use polar::POLAR_CHUNK;
pub use polar::{best_rotation, best_rotations_in_place};

/// A point or vector in R³.
pub type Vec3 = [f64; 3];

#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub fn norm2(a: Vec3) -> f64 {
    dot(a, a)
}
#[inline]
pub fn norm(a: Vec3) -> f64 {
    norm2(a).sqrt()
}

/// A triangle is degenerate when twice its area is at most this fraction of the sum of its
/// squared edge lengths: its smallest angle is then within rounding noise of zero (the cross
/// product itself carries a relative error of ~1e-16). Equivalently, `sin θ_min ≲ 1e-14`.
pub const DEGENERATE_TRIANGLE: f64 = 1e-14;

/// The cotangents of a triangle's three angles and its area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriangleCotan {
    /// `cot[k]` is the cotangent of the angle at corner `k`; the cotangent-Laplacian weight of
    /// the edge opposite corner `k` is `cot[k] / 2`.
    pub cot: [f64; 3],
    /// The triangle's area (0 when degenerate).
    pub area: f64,
    /// Squared lengths of the edges opposite each corner.
    pub l2: [f64; 3],
}

impl TriangleCotan {
    /// The degenerate triangle: contributes no stiffness and no mass.
    pub const ZERO: TriangleCotan = TriangleCotan { cot: [0.0; 3], area: 0.0, l2: [0.0; 3] };

    /// Cotangents of the triangle `(a, b, c)`. A degenerate triangle (zero area, collinear or
    /// coincident corners, up to [`DEGENERATE_TRIANGLE`]) gives [`TriangleCotan::ZERO`], so no
    /// NaN or infinity can leave this function for finite input.
    ///
    /// Areas are unsigned. (Signing the triangles of a concave polygon's fans against the
    /// polygon's normal would make the operator exact on linear functions over concave planar
    /// polygons, but on non-planar polygons it flips twisted triangles and the operator loses
    /// negative semi-definiteness, which every solver here relies on.)
    #[inline]
    pub fn new(a: Vec3, b: Vec3, c: Vec3) -> TriangleCotan {
        let ab = sub(b, a);
        let ac = sub(c, a);
        let bc = sub(c, b);
        let l2 = [norm2(bc), norm2(ac), norm2(ab)];
        let dbl = norm(cross(ab, ac));
        // `!(x > t)` also catches NaN.
        if !(dbl > DEGENERATE_TRIANGLE * (l2[0] + l2[1] + l2[2])) {
            return TriangleCotan::ZERO;
        }
        let inv = 1.0 / dbl;
        TriangleCotan { cot: [dot(ab, ac) * inv, -dot(ab, bc) * inv, dot(ac, bc) * inv], area: 0.5 * dbl, l2 }
    }

    /// Mixed Voronoi areas of the three corners (Meyer, Desbrun, Schröder, Barr 2003): the
    /// Voronoi region for a non-obtuse triangle, otherwise half the area to the obtuse corner
    /// and a quarter to each other one. They sum to the triangle's area.
    #[inline]
    pub fn voronoi(&self) -> [f64; 3] {
        let a = self.area;
        if a == 0.0 {
            return [0.0; 3];
        }
        // Obtuse at corner k ⇔ cot[k] < 0.
        for k in 0..3 {
            if self.cot[k] < 0.0 {
                let mut m = [0.25 * a; 3];
                m[k] = 0.5 * a;
                return m;
            }
        }
        let [l0, l1, l2] = self.l2;
        let [c0, c1, c2] = self.cot;
        // Corner 0 touches edges opposite 1 and 2, whose opposite angles are 1 and 2.
        [(l1 * c1 + l2 * c2) / 8.0, (l0 * c0 + l2 * c2) / 8.0, (l0 * c0 + l1 * c1) / 8.0]
    }
}

/// Vector area of a polygon: half the sum of `x_i × x_{i+1}` (independent of the origin).
/// Its norm is the area of a planar polygon and the projected area of a non-planar one.
pub fn polygon_vector_area(corners: &[Vec3]) -> Vec3 {
    let n = corners.len();
    let o = corners[0];
    let mut s = [0.0; 3];
    for i in 1..n.saturating_sub(1) {
        s = add(s, cross(sub(corners[i], o), sub(corners[i + 1], o)));
    }
    scale(s, 0.5)
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations.
/// Returns eigenvalues (ascending) and the matching unit eigenvectors as the columns of the
/// second value (`v[row][col]`).
pub fn sym3_eigen(m: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if !(off > 1e-40 * diag) {
            break;
        }
        for &(p, q) in &[(0usize, 1usize), (0, 2), (1, 2)] {
            let apq = a[p][q];
            if apq == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A <- Jᵀ A J with the rotation in the (p, q) plane.
            for k in 0..3 {
                let akp = a[k][p];
                let akq = a[k][q];
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let apk = a[p][k];
                let aqk = a[q][k];
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let vkp = row[p];
                let vkq = row[q];
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let vals = [a[order[0]][order[0]], a[order[1]][order[1]], a[order[2]][order[2]]];
    let mut vecs = [[0.0; 3]; 3];
    for (col, &o) in order.iter().enumerate() {
        for row in 0..3 {
            vecs[row][col] = v[row][o];
        }
    }
    (vals, vecs)
}

/// Moore–Penrose pseudo-inverse of a symmetric positive semi-definite 3×3 matrix applied to
/// `b`; eigenvalues below `rel_tol` times the largest are treated as zero.
pub fn sym3_pinv_apply(m: [[f64; 3]; 3], b: Vec3, rel_tol: f64) -> Vec3 {
    let (vals, vecs) = sym3_eigen(m);
    let top = vals[2].abs();
    let mut out = [0.0; 3];
    if !(top > 0.0) {
        return out;
    }
    for k in 0..3 {
        if vals[k] > rel_tol * top {
            let u = [vecs[0][k], vecs[1][k], vecs[2][k]];
            out = add(out, scale(u, dot(u, b) / vals[k]));
        }
    }
    out
}

/// Axis-aligned bounding box `(lo, hi)` (infinities for no points).
pub fn bbox(positions: &[Vec3]) -> (Vec3, Vec3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Length of the diagonal of the axis-aligned bounding box (0 for no points).
pub fn bbox_diagonal(positions: &[Vec3]) -> f64 {
    let (lo, hi) = bbox(positions);
    if positions.is_empty() {
        0.0
    } else {
        norm(sub(hi, lo))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_isoceles_cotangents() {
        let t = TriangleCotan::new([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert!((t.cot[0] - 0.0).abs() < 1e-15);
        assert!((t.cot[1] - 1.0).abs() < 1e-15);
        assert!((t.cot[2] - 1.0).abs() < 1e-15);
        assert!((t.area - 0.5).abs() < 1e-15);
        let m = t.voronoi();
        assert!((m.iter().sum::<f64>() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn degenerate_triangles_are_zero() {
        let z = [0.0; 3];
        assert_eq!(TriangleCotan::new(z, z, z), TriangleCotan::ZERO);
        let t = TriangleCotan::new([0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert_eq!(t, TriangleCotan::ZERO);
        let t = TriangleCotan::new([0.0; 3], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert_eq!(t, TriangleCotan::ZERO);
    }

    #[test]
    fn scale_invariant_cotangents() {
        let a = TriangleCotan::new([0.0; 3], [1.0, 0.2, 0.0], [0.3, 0.9, 0.1]);
        let s = 1e-9;
        let b = TriangleCotan::new([0.0; 3], [s, 0.2 * s, 0.0], [0.3 * s, 0.9 * s, 0.1 * s]);
        for k in 0..3 {
            assert!((a.cot[k] - b.cot[k]).abs() < 1e-12 * a.cot[k].abs().max(1.0));
        }
    }

    #[test]
    fn eigen_reconstructs() {
        let m = [[4.0, 1.0, -2.0], [1.0, 3.0, 0.5], [-2.0, 0.5, 1.0]];
        let (vals, v) = sym3_eigen(m);
        for i in 0..3 {
            for j in 0..3 {
                let r: f64 = (0..3).map(|k| v[i][k] * vals[k] * v[j][k]).sum();
                assert!((r - m[i][j]).abs() < 1e-12, "{r} vs {}", m[i][j]);
            }
        }
        assert!(vals[0] <= vals[1] && vals[1] <= vals[2]);
    }
}
