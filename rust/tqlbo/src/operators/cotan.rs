// SPDX-License-Identifier: GPL-3.0-or-later
//! The cotangent Laplacian of a fan triangulation (Pinkall & Polthier 1993; Desbrun et al. 1999).
//!
//! A triangle `(a, b, c)` adds `½ cot θ_c` to the weight of edge `ab` (and likewise for the
//! other two edges), so `C_ij = ½ (cot α_ij + cot β_ij)` and `C_ii = −Σ_j C_ij`: libigl's
//! `cotmatrix` convention, negative semi-definite. A polygon is split into the fan from its
//! first corner, which makes the result depend on where each face "starts" — the reason the
//! TQLBO averages over all fans instead.

use super::local::Local;
use super::MassKind;

/// Cotangent stiffness of the fan triangulation from corner 0.
#[inline]
pub(crate) fn fan(l: &mut Local, mass: MassKind) {
    for k in 1..l.n - 1 {
        l.add_triangle(0, k, k + 1, 1.0, mass);
    }
}
