// SPDX-License-Identifier: GPL-3.0-or-later
//! The uniform ("umbrella", graph) Laplacian: `C_ij = 1` for every edge `ij`, `C_ii = −deg(i)`.
//!
//! It ignores geometry: on irregular meshes it moves vertices tangentially (it also regularises
//! the sampling). Its entries are set by the assembler from the edge pattern (an edge shared
//! by two faces still weighs 1); the mass is TQLBO's, so `M⁻¹C` has units of 1/area like the
//! other operators.

use super::local::Local;
use super::MassKind;

/// Mass of one face for the uniform operator (the edge weights come from the pattern).
#[inline]
pub(crate) fn mass_only(l: &mut Local, mass: MassKind) {
    if mass != MassKind::Barycentric {
        super::tqlbo::average_of_fans(l, mass);
    }
}
