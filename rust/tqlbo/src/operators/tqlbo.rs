// SPDX-License-Identifier: GPL-3.0-or-later
//! TQLBO, the triangle–quad Laplace–Beltrami operator of Pinzón & Romero (SIBGRAPI 2013;
//! thesis eq. 3-4 to 3-6), extended to n-gons.
//!
//! * A triangle contributes its cotangent stiffness (case a of eq. 3-5).
//! * A quad contributes the *average* of the cotangent operators of its two triangulations
//!   (Xiong et al. 2011): weight on its four edges and on both diagonals, so diagonal vertices
//!   are neighbours (cases b–e). Its ring area is averaged the same way (eq. 3-4).
//! * An n-gon contributes the average over the `n` fan triangulations, one from each corner.
//!   For `n = 4` that is the two triangulations, each twice; for `n = 5` the five fans are all
//!   five triangulations of a pentagon; beyond that it is a rotation-symmetric subset.
//!
//! Every term is a cotangent operator of a genuine triangulation of the polygon, so the
//! average keeps their properties: symmetric, rows summing to zero, negative semi-definite,
//! exact on linear functions over planar regions (linear precision), and it does not depend on
//! which corner a face starts at.
//!
//! Blender's Laplacian Smooth instead adds a "corner triangle" (prev, curr, next) at every
//! corner of every polygon: a triangle is then counted three times and a quad's two
//! triangulations once each, so triangles weigh 3:2 against quads and linear precision is lost
//! on mixed meshes. Here each face carries unit total weight.
//!
//! The mass is the thesis's ring area A_i (eq. 3-4: the area of the faces around vertex i,
//! quads averaged over their triangulations) divided by 3, so the lumped masses sum to the
//! surface area and `M⁻¹C` approximates Δ rather than Δ/3.

use super::local::Local;
use super::MassKind;
use crate::geometry::{norm, polygon_vector_area, TriangleCotan, Vec3};

/// TQLBO stiffness and mass of one face.
#[inline]
pub(crate) fn average_of_fans(l: &mut Local, mass: MassKind) {
    match l.n {
        3 => l.add_triangle(0, 1, 2, 1.0, mass),
        4 => {
            // The two triangulations, diagonal 0–2 and diagonal 1–3.
            l.add_triangle(0, 1, 2, 0.5, mass);
            l.add_triangle(0, 2, 3, 0.5, mass);
            l.add_triangle(0, 1, 3, 0.5, mass);
            l.add_triangle(1, 2, 3, 0.5, mass);
        }
        n => {
            let wt = 1.0 / n as f64;
            for r in 0..n {
                for k in 1..n - 1 {
                    l.add_triangle(r, (r + k) % n, (r + k + 1) % n, wt, mass);
                }
            }
        }
    }
}

/// The two commonest faces without the dense local scratch: weights written straight into the
/// face's pair slots (in [`PairLayout::Complete`](super::PairLayout) order) and masses into its
/// corner slots. Same values as [`average_of_fans`] (up to the order of additions).
#[inline]
pub(crate) fn triangle_into(x: [Vec3; 3], mass: MassKind, pw: &mut [f64], cm: &mut [f64]) {
    let t = TriangleCotan::new(x[0], x[1], x[2]);
    pw[0] = 0.5 * t.cot[2]; // (0, 1)
    pw[1] = 0.5 * t.cot[1]; // (0, 2)
    pw[2] = 0.5 * t.cot[0]; // (1, 2)
    match mass {
        MassKind::Ring | MassKind::Barycentric => cm.iter_mut().for_each(|m| *m = t.area / 3.0),
        MassKind::Voronoi => cm.copy_from_slice(&t.voronoi()),
    }
}

/// See [`triangle_into`]: a quad, the mean of its two triangulations.
#[inline]
pub(crate) fn quad_into(x: [Vec3; 4], mass: MassKind, pw: &mut [f64], cm: &mut [f64]) {
    let a = TriangleCotan::new(x[0], x[1], x[2]); // diagonal 0–2
    let b = TriangleCotan::new(x[0], x[2], x[3]);
    let c = TriangleCotan::new(x[0], x[1], x[3]); // diagonal 1–3
    let d = TriangleCotan::new(x[1], x[2], x[3]);
    pw[0] = 0.25 * (a.cot[2] + c.cot[2]); // (0, 1)
    pw[1] = 0.25 * (a.cot[1] + b.cot[2]); // (0, 2)
    pw[2] = 0.25 * (b.cot[1] + c.cot[1]); // (0, 3)
    pw[3] = 0.25 * (a.cot[0] + d.cot[2]); // (1, 2)
    pw[4] = 0.25 * (c.cot[0] + d.cot[1]); // (1, 3)
    pw[5] = 0.25 * (b.cot[0] + d.cot[0]); // (2, 3)
    match mass {
        MassKind::Ring => {
            let s = 1.0 / 6.0;
            cm[0] = s * (a.area + b.area + c.area);
            cm[1] = s * (a.area + c.area + d.area);
            cm[2] = s * (a.area + b.area + d.area);
            cm[3] = s * (b.area + c.area + d.area);
        }
        MassKind::Voronoi => {
            let (va, vb, vc, vd) = (a.voronoi(), b.voronoi(), c.voronoi(), d.voronoi());
            cm[0] = 0.5 * (va[0] + vb[0] + vc[0]);
            cm[1] = 0.5 * (va[1] + vc[1] + vd[0]);
            cm[2] = 0.5 * (va[2] + vb[1] + vd[1]);
            cm[3] = 0.5 * (vb[2] + vc[2] + vd[2]);
        }
        MassKind::Barycentric => {
            let area = norm(polygon_vector_area(&x)) / 4.0;
            cm.iter_mut().for_each(|m| *m = area);
        }
    }
}
