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
