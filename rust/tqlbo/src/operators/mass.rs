// SPDX-License-Identifier: GPL-3.0-or-later
//! Lumped mass choices.
//!
//! * `Ring` — the thesis's ring area (eq. 3-4), divided by 3 so masses sum to the surface area:
//!   each triangle of the operator's triangulation(s) gives a third of its area to each corner.
//!   On triangle meshes this equals libigl's barycentric mass.
//! * `Barycentric` — the polygon's area (norm of its vector area) split evenly among its corners.
//! * `Voronoi` — mixed Voronoi areas (Meyer et al. 2003) of the operator's triangulation(s);
//!   on triangle meshes libigl's `MASSMATRIX_TYPE_VORONOI`, for the polygon Laplacian libigl's
//!   polygon `cotmatrix` mass.

use super::local::Local;
use crate::geometry::{norm, polygon_vector_area};

/// Lumped mass kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MassKind {
    Ring,
    Barycentric,
    Voronoi,
}

impl MassKind {
    /// Parses `"ring"`, `"barycentric"` or `"voronoi"`.
    pub fn parse(s: &str) -> crate::Result<MassKind> {
        match s {
            "ring" => Ok(MassKind::Ring),
            "barycentric" => Ok(MassKind::Barycentric),
            "voronoi" => Ok(MassKind::Voronoi),
            _ => Err(crate::Error::param(format!("unknown mass {s:?}: expected \"ring\", \"barycentric\" or \"voronoi\""))),
        }
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            MassKind::Ring => "ring",
            MassKind::Barycentric => "barycentric",
            MassKind::Voronoi => "voronoi",
        }
    }
}

/// Sets each corner's mass to the polygon's area over its corner count.
#[inline]
pub(crate) fn barycentric(l: &mut Local) {
    let a = norm(polygon_vector_area(&l.x)) / l.n as f64;
    l.m.iter_mut().for_each(|m| *m = a);
}
