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
//! the weights from a 3×3 pseudo-inverse, both well conditioned. Polygons thinner than 1e-6 of
//! their size (the rounding noise of OBJ files) count as planar. Consequences, measured on the
//! models in ../shared/models: for triangles λ = ⅓ exactly (libigl's weights are off by ~3e-11),
//! so the operator equals the cotangent Laplacian; on exactly planar quads (the penguin control
//! mesh) libigl returns non-minimal weights, up to 0.1 away from ours.

use super::local::Local;
use super::MassKind;
use crate::geometry::{add, cross, dot, scale, sub, sym3_pinv_apply, TriangleCotan, Vec3};

/// Relative eigenvalue cut-off of the 3×3 systems (the covariance one is squared lengths, so
/// this is a thickness ratio of 1e-6).
const PINV_TOL: f64 = 1e-12;

/// Minimum-norm affine weights of the squared-area-minimising virtual vertex of a polygon.
pub fn virtual_vertex_weights(x: &[Vec3], out: &mut Vec<f64>) {
    let n = x.len();
    out.clear();
    if n == 3 {
        out.extend_from_slice(&[1.0 / 3.0; 3]);
        return;
    }
    let inv_n = 1.0 / n as f64;
    let c = scale(x.iter().fold([0.0; 3], |s, &p| add(s, p)), inv_n);
    // Point: minimise Σ_k |(p − x_k) × d_k|², i.e. G p = g with G = Σ |d|² I − d dᵀ.
    let mut g_mat = [[0.0; 3]; 3];
    let mut g = [0.0; 3];
    let mut cov = [[0.0; 3]; 3];
    for k in 0..n {
        let xk = sub(x[k], c);
        let d = sub(x[(k + 1) % n], x[k]);
        let dd = dot(d, d);
        let dx = dot(d, xk);
        for r in 0..3 {
            for s in 0..3 {
                g_mat[r][s] -= d[r] * d[s];
                cov[r][s] += xk[r] * xk[s];
            }
            g_mat[r][r] += dd;
            g[r] += dd * xk[r] - d[r] * dx;
        }
    }
    let p = sym3_pinv_apply(g_mat, g, 1e-14);
    // Weights: λ = 1/n + X̃ (X̃ᵀX̃)⁺ p̃, the minimum-norm affine combination giving p.
    let q = sym3_pinv_apply(cov, p, PINV_TOL);
    out.extend(x.iter().map(|&xi| inv_n + dot(sub(xi, c), q)));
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
