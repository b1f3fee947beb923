// SPDX-License-Identifier: GPL-3.0-or-later
//! The dense per-face scratch every operator kernel writes into.
//!
//! A kernel sees one face at a time: its `n` corner positions, and it accumulates the face's
//! local stiffness (off-diagonal weights, `w[a·n + b]` for local corners `a < b`) and the
//! face's share of each corner's lumped mass. The assembler then copies the pairs its
//! [`PairLayout`](super::pattern::PairLayout) keeps into the global gather arrays.

use super::MassKind;
use crate::geometry::{TriangleCotan, Vec3};

#[derive(Debug, Default)]
pub(crate) struct Local {
    /// Number of corners of the current face.
    pub n: usize,
    /// Corner positions.
    pub x: Vec<Vec3>,
    /// Off-diagonal stiffness weights, `n × n`, upper triangle used.
    pub w: Vec<f64>,
    /// Per-corner mass.
    pub m: Vec<f64>,
    /// Scratch of the polygon kernel (virtual-vertex weights, spoke weights).
    pub lambda: Vec<f64>,
    pub spoke: Vec<f64>,
}

impl Local {
    /// Loads face corners and zeroes the accumulators.
    #[inline]
    pub fn load(&mut self, face: &[u32], positions: &[Vec3]) {
        let n = face.len();
        self.n = n;
        self.x.clear();
        self.x.extend(face.iter().map(|&v| positions[v as usize]));
        self.w.clear();
        self.w.resize(n * n, 0.0);
        self.m.clear();
        self.m.resize(n, 0.0);
    }

    /// Adds `v` to the weight of local pair `{a, b}`.
    #[inline]
    pub fn add_w(&mut self, a: usize, b: usize, v: f64) {
        let (a, b) = if a < b { (a, b) } else { (b, a) };
        self.w[a * self.n + b] += v;
    }

    /// Adds `weight ×` the cotangent stiffness of the triangle on local corners `(i, j, k)`,
    /// and `weight ×` its `mass` share (ring: a third of the area per corner; Voronoi: mixed
    /// Voronoi areas; barycentric is handled per polygon by the caller).
    #[inline]
    pub fn add_triangle(&mut self, i: usize, j: usize, k: usize, weight: f64, mass: MassKind) {
        let t = TriangleCotan::new(self.x[i], self.x[j], self.x[k]);
        let h = 0.5 * weight;
        self.add_w(j, k, h * t.cot[0]);
        self.add_w(i, k, h * t.cot[1]);
        self.add_w(i, j, h * t.cot[2]);
        match mass {
            MassKind::Ring => {
                let a = weight * t.area / 3.0;
                self.m[i] += a;
                self.m[j] += a;
                self.m[k] += a;
            }
            MassKind::Voronoi => {
                let v = t.voronoi();
                self.m[i] += weight * v[0];
                self.m[j] += weight * v[1];
                self.m[k] += weight * v[2];
            }
            MassKind::Barycentric => {}
        }
    }
}
