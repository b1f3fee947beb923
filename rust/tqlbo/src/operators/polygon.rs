// SPDX-License-Identifier: GPL-3.0-or-later
//! The polygon Laplacian of Bunge, Herholz, Kazhdan & Botsch, "Polygon Laplacian Made Simple"
//! (Eurographics 2020), as in libigl's `cotmatrix(V, I, C)` and pmp-library.
//!
//! Each polygon `x_0 … x_{n−1}` gets a virtual vertex `x_f = Σ λ_i x_i`, the point minimising
//! the sum of squared areas of the fan triangles `(x_i, x_{i+1}, x_f)`. The cotangent operator
//! `K` of that refined fan is pulled back with the prolongation `P = [I; λᵀ]`: `C_f = Pᵀ K P`.
//! The lumped mass is the prolongated refined mass, `m_i + λ_i m_f`.
//!
//! The point `x_f` is unique, but for a planar polygon with more than three corners its affine
//! weights are not; following the paper (and geometry-central) we take the weights of minimum
//! norm. We compute them directly rather than through the `(n+1) × n` least-squares system of
//! the reference code, which works with absolute positions and loses about `cond ≈ 1e6–1e9`
//! of precision: here the point comes from a 3×3 system centred on the polygon's centroid and
//! the weights from a regularised 3×3 solve in the polygon's normal frame (see
//! [`virtual_vertex_weights`]). Consequences, measured on the models in ../shared/models: for
//! triangles λ = ⅓ exactly (libigl's weights are off by ~3e-11), so the operator equals the
//! cotangent Laplacian; on exactly planar quads (the penguin control mesh) libigl returns
//! non-minimal weights, up to 0.1 away from ours; elsewhere the two agree to ~1e-11.

use super::local::Local;
use super::MassKind;
use crate::geometry::{add, cross, dot, norm, polygon_vector_area, scale, sub, sym3_eigen, sym3_pinv_apply, TriangleCotan, Vec3};

/// Regularisation of the weights' 3×3 solve, relative to the covariance's largest eigenvalue
/// (a squared thickness ratio: polygons thinner than 1e-7 of their size are blended towards
/// the planar, minimum-norm answer).
const TIKHONOV: f64 = 1e-14;

/// Minimum-norm affine weights of the squared-area-minimising virtual vertex of a polygon.
///
/// The point comes from the 3×3 normal equations of Σ_k |(p − x_k) × d_k|² (centred on the
/// polygon's centroid, so well conditioned). The weights are `λ_i = 1/n + y_i · z` with `y_i`
/// the centred corners and `z` the regularised solution of `(Σ y yᵀ) z = p − c`, computed in
/// a frame aligned with the polygon's normal: there the tiny off-plane eigenvalue of a nearly
/// planar polygon is computed from the corners' heights directly, to full relative precision,
/// instead of being lost in the rounding of the in-plane entries. The filter
/// `λ / (λ² + τ²)` (τ = [`TIKHONOV`] · λ_max) equals `1/λ` for genuinely non-planar polygons,
/// tends to the minimum-norm answer for planar ones, and is continuous in between, so the
/// operator never jumps under a tiny perturbation of the geometry.
pub fn virtual_vertex_weights(x: &[Vec3], out: &mut Vec<f64>) {
    let n = x.len();
    out.clear();
    if n == 3 {
        out.extend_from_slice(&[1.0 / 3.0; 3]);
        return;
    }
    let inv_n = 1.0 / n as f64;
    let c = scale(x.iter().fold([0.0; 3], |s, &p| add(s, p)), inv_n);
    // Point: G p = g with G = Σ |d|² I − d dᵀ, centred coordinates.
    let mut g_mat = [[0.0; 3]; 3];
    let mut g = [0.0; 3];
    for k in 0..n {
        let xk = sub(x[k], c);
        let d = sub(x[(k + 1) % n], x[k]);
        let dd = dot(d, d);
        let dx = dot(d, xk);
        for r in 0..3 {
            for s in 0..3 {
                g_mat[r][s] -= d[r] * d[s];
            }
            g_mat[r][r] += dd;
            g[r] += dd * xk[r] - d[r] * dx;
        }
    }
    let p = sym3_pinv_apply(g_mat, g, 1e-14);
    // Frame (e1, e2, u) with u the polygon's normal.
    let frame = normal_frame(polygon_vector_area(x));
    let to_frame = |v: Vec3| [dot(v, frame[0]), dot(v, frame[1]), dot(v, frame[2])];
    let mut cov = [[0.0; 3]; 3];
    for &xi in x {
        let y = to_frame(sub(xi, c));
        for r in 0..3 {
            for s in 0..3 {
                cov[r][s] += y[r] * y[s];
            }
        }
    }
    let q = to_frame(p);
    let (vals, vecs) = sym3_eigen(cov);
    let top = vals[2].max(0.0);
    let tau2 = (TIKHONOV * top).powi(2);
    let mut z = [0.0; 3];
    for k in 0..3 {
        let lam = vals[k].max(0.0);
        let denom = lam * lam + tau2;
        if denom > 0.0 {
            let e = [vecs[0][k], vecs[1][k], vecs[2][k]];
            z = add(z, scale(e, dot(e, q) * lam / denom));
        }
    }
    out.extend(x.iter().map(|&xi| inv_n + dot(to_frame(sub(xi, c)), z)));
}

/// An orthonormal frame whose third axis is along `normal` (world axes if it vanishes).
fn normal_frame(normal: Vec3) -> [Vec3; 3] {
    let len = norm(normal);
    if !(len > 0.0) {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let u = scale(normal, 1.0 / len);
    let helper = if u[0].abs() < 0.6 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let e1 = cross(helper, u);
    let e1 = scale(e1, 1.0 / norm(e1));
    let e2 = cross(u, e1);
    [e1, e2, u]
}

/// Polygon-Laplacian stiffness and mass of one face.
pub(crate) fn virtual_refinement(l: &mut Local, mass: MassKind) {
    let n = l.n;
    if n == 3 && mass != MassKind::Voronoi {
        // λ = ⅓ makes the refined fan's pull-back exactly the triangle's cotangent operator,
        // and its ring mass exactly a third of the area per corner.
        l.add_triangle(0, 1, 2, 1.0, mass);
        return;
    }
    let mut lambda = std::mem::take(&mut l.lambda);
    let mut spoke = std::mem::take(&mut l.spoke);
    virtual_vertex_weights(&l.x, &mut lambda);
    let xf = l.x.iter().zip(&lambda).fold([0.0; 3], |s, (&p, &w)| add(s, scale(p, w)));
    // Refined fan: triangle i = (x_i, x_{i+1}, x_f); spoke[i] is the weight of edge i–f.
    spoke.clear();
    spoke.resize(n, 0.0);
    let mut mf = 0.0;
    for i in 0..n {
        let j = (i + 1) % n;
        let t = TriangleCotan::new(l.x[i], l.x[j], xf);
        // Corner 0 = x_i (opposite edge j–f), 1 = x_j (opposite i–f), 2 = x_f (opposite i–j).
        spoke[j] += 0.5 * t.cot[0];
        spoke[i] += 0.5 * t.cot[1];
        l.add_w(i, j, 0.5 * t.cot[2]);
        let tm = match mass {
            MassKind::Ring => [t.area / 3.0; 3],
            MassKind::Voronoi => t.voronoi(),
            MassKind::Barycentric => [0.0; 3],
        };
        l.m[i] += tm[0];
        l.m[j] += tm[1];
        mf += tm[2];
    }
    let spoke_sum: f64 = spoke.iter().sum();
    // Pull back: C_ab = K_ab + λ_a K_fb + λ_b K_af − λ_a λ_b Σ_i K_fi  (a ≠ b).
    for a in 0..n {
        for b in a + 1..n {
            l.add_w(a, b, lambda[a] * spoke[b] + lambda[b] * spoke[a] - lambda[a] * lambda[b] * spoke_sum);
        }
        l.m[a] += lambda[a] * mf;
    }
    l.lambda = lambda;
    l.spoke = spoke;
}

/// Σ of squared fan-triangle areas for the virtual vertex `p` (used by tests).
pub fn fan_squared_area(x: &[Vec3], p: Vec3) -> f64 {
    let n = x.len();
    (0..n)
        .map(|i| {
            let c = cross(sub(x[i], p), sub(x[(i + 1) % n], p));
            0.25 * dot(c, c)
        })
        .sum()
}
