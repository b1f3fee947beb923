// SPDX-License-Identifier: GPL-3.0-or-later
//! Discrete Laplace–Beltrami operators on polygon meshes: each is a symmetric, negative
//! semi-definite stiffness matrix `C` (`#V × #V`, rows summing to zero) and a lumped mass
//! `M` (`#V`), so that `M⁻¹ C ≈ Δ`. Sign convention as libigl's `cotmatrix`: `C_ii ≤ 0`.
//!
//! | [`Kind`]   | triangles | quads and n-gons                                   | file          |
//! |------------|-----------|-----------------------------------------------------|---------------|
//! | `Tqlbo`    | cotangent | average of the fans from every corner (thesis 3-5)   | `tqlbo.rs`    |
//! | `Cotan`    | cotangent | cotangent of the fan from the first corner           | `cotan.rs`    |
//! | `Uniform`  | 1 per edge| 1 per edge                                           | `uniform.rs`  |
//! | `Polygon`  | cotangent | virtual-vertex refinement (Bunge et al. 2020)        | `polygon.rs`  |
//!
//! Assembly is parallel over blocks of faces: each face's kernel fills a small dense local
//! matrix, the kept pairs are copied out, and the fixed [`Pattern`] gathers them per entry.
//! An [`Assembler`] keeps the pattern so that repeated assemblies on one topology (smoothing
//! iterations, contraction steps) skip the symbolic work.
//!
//! Degenerate elements (zero-area faces, zero-length edges, coincident or collinear corners)
//! contribute nothing instead of NaN or infinity; the test is relative to each triangle's own
//! size ([`crate::geometry::DEGENERATE_TRIANGLE`]). A vertex all of whose faces are degenerate
//! has an all-zero row and zero mass; algorithms treat it as fixed.

mod cotan;
mod local;
mod mass;
pub mod pattern;
pub mod polygon;
mod tqlbo;
mod uniform;

use std::sync::Arc;

use rayon::prelude::*;

pub use mass::MassKind;
pub use pattern::{PairLayout, Pattern};

use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::mesh::{check_geometry, Mesh};
use crate::solve::sym::{csr_mul, csr_mul_points};
use crate::util::split_mut_at;
use local::Local;
use pattern::BLOCK;

/// Which discrete Laplacian.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The thesis operator (TQLBO), extended to n-gons by averaging all fan triangulations.
    Tqlbo,
    /// Cotangent Laplacian of the fan triangulation from each face's first corner.
    Cotan,
    /// Uniform (umbrella / graph) Laplacian.
    Uniform,
    /// Bunge et al. 2020 virtual-vertex polygon Laplacian.
    Polygon,
}

impl Kind {
    /// All kinds, in documentation order.
    pub const ALL: [Kind; 4] = [Kind::Tqlbo, Kind::Cotan, Kind::Uniform, Kind::Polygon];

    /// Parses `"tqlbo"`, `"cotan"`, `"uniform"` or `"polygon"`.
    pub fn parse(s: &str) -> Result<Kind> {
        match s {
            "tqlbo" => Ok(Kind::Tqlbo),
            "cotan" => Ok(Kind::Cotan),
            "uniform" => Ok(Kind::Uniform),
            "polygon" => Ok(Kind::Polygon),
            _ => Err(Error::param(format!("unknown Laplacian kind {s:?}: expected \"tqlbo\", \"cotan\", \"uniform\" or \"polygon\""))),
        }
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Tqlbo => "tqlbo",
            Kind::Cotan => "cotan",
            Kind::Uniform => "uniform",
            Kind::Polygon => "polygon",
        }
    }
    /// The vertex pairs a face of this kind couples.
    pub fn layout(self) -> PairLayout {
        match self {
            Kind::Tqlbo | Kind::Polygon => PairLayout::Complete,
            Kind::Cotan => PairLayout::Fan,
            Kind::Uniform => PairLayout::Edges,
        }
    }
}

/// An assembled operator: stiffness `C` on a shared [`Pattern`] and lumped mass `M`.
#[derive(Debug, Clone)]
pub struct Laplacian {
    pattern: Arc<Pattern>,
    values: Vec<f64>,
    mass: Vec<f64>,
}

impl Laplacian {
    /// `#V`.
    pub fn n(&self) -> usize {
        self.pattern.n()
    }
    /// The sparsity pattern (CSR = CSC, sorted, diagonal included).
    pub fn pattern(&self) -> &Arc<Pattern> {
        &self.pattern
    }
    /// The stiffness values, aligned with `pattern().col_idx()`.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
    /// Lumped mass per vertex.
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }
    /// Diagonal of `C` (non-positive).
    pub fn diagonal(&self) -> Vec<f64> {
        self.pattern.diag().iter().map(|&d| self.values[d as usize]).collect()
    }
    /// Row weight sums `Σ_{j≠i} C_ij = −C_ii`, the denominators of the normalized operator.
    pub fn weight_sums(&self) -> Vec<f64> {
        self.pattern.diag().iter().map(|&d| -self.values[d as usize]).collect()
    }
    /// Values of the normalized operator `D⁻¹ C` (thesis eq. 3-7; diagonal −1, rows sum to 0,
    /// not symmetric). Rows whose weight sum is not positive (isolated or fully degenerate
    /// vertices) stay zero.
    pub fn normalized_values(&self) -> Result<Vec<f64>> {
        let p = &self.pattern;
        let mut out = crate::util::try_to_vec(&self.values, "the normalized operator")?;
        let rp = p.row_ptr();
        let bounds: Vec<usize> = (0..=p.n().div_ceil(BLOCK)).map(|b| rp[(b * BLOCK).min(p.n())] as usize).collect();
        split_mut_at(&mut out, &bounds).into_par_iter().enumerate().for_each(|(b, vals)| {
            let e0 = bounds[b];
            for r in b * BLOCK..((b + 1) * BLOCK).min(p.n()) {
                let d = p.diag()[r] as usize;
                let s = -self.values[d];
                let inv = if s > 0.0 && s.is_finite() { 1.0 / s } else { 0.0 };
                for e in rp[r] as usize..rp[r + 1] as usize {
                    vals[e - e0] *= inv;
                }
            }
        });
        Ok(out)
    }
    /// `y = C x` for one scalar field.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        let p = &self.pattern;
        csr_mul(p.row_ptr(), p.col_idx(), &self.values, x, y, BLOCK);
    }
    /// `Y = C X` for a field of points.
    pub fn mul_points(&self, x: &[Vec3], y: &mut [Vec3]) {
        let p = &self.pattern;
        csr_mul_points(p.row_ptr(), p.col_idx(), &self.values, x, y, BLOCK);
    }
    /// Row indices of every stored entry (COO), matching `pattern().col_idx()`.
    pub fn coo_rows(&self) -> Result<Vec<i32>> {
        let rp = self.pattern.row_ptr();
        let mut rows = crate::util::try_vec(self.pattern.nnz(), 0i32, "the operator's row indices")?;
        let bounds: Vec<usize> = (0..=self.n().div_ceil(BLOCK)).map(|b| rp[(b * BLOCK).min(self.n())] as usize).collect();
        split_mut_at(&mut rows, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
            let e0 = bounds[b];
            for r in b * BLOCK..((b + 1) * BLOCK).min(self.n()) {
                for e in rp[r] as usize..rp[r + 1] as usize {
                    part[e - e0] = r as i32;
                }
            }
        });
        Ok(rows)
    }
    /// Consumes the operator into its values and mass.
    pub fn into_parts(self) -> (Arc<Pattern>, Vec<f64>, Vec<f64>) {
        (self.pattern, self.values, self.mass)
    }
}

/// Assembles one kind of operator repeatedly on one topology.
#[derive(Debug, Clone)]
pub struct Assembler {
    kind: Kind,
    pattern: Arc<Pattern>,
    n_faces: usize,
    n_corners: usize,
}

impl Assembler {
    /// Builds the sparsity pattern of `kind` on `mesh`. Fails on a face with more than
    /// [`pattern::MAX_COMPLETE_CORNERS`] corners or when memory runs out (see [`Pattern::new`]).
    pub fn new(mesh: &Mesh, kind: Kind) -> Result<Assembler> {
        Ok(Assembler { kind, pattern: Arc::new(Pattern::new(mesh, kind.layout())?), n_faces: mesh.n_faces(), n_corners: mesh.n_corners() })
    }

    /// The operator kind.
    pub fn kind(&self) -> Kind {
        self.kind
    }
    /// The shared sparsity pattern.
    pub fn pattern(&self) -> &Arc<Pattern> {
        &self.pattern
    }

    /// Assembles `C` and `M` for `positions` (`#V`, finite) on the mesh the assembler was
    /// built for.
    pub fn assemble(&self, mesh: &Mesh, positions: &[Vec3], mass: MassKind) -> Result<Laplacian> {
        self.assemble_with(mesh, positions, mass, true)
    }

    /// [`Assembler::assemble`], or with `keep_mass = false` the stiffness alone: no corner
    /// masses stored and no gather of them, [`Laplacian::mass`] then empty. For callers that
    /// never read the mass — the normalized smoothing (`D⁻¹C`, Blender's default): at ~90k
    /// quads the mixed Voronoi areas and their gather were a good part of the assembly (issue
    /// 23). The stiffness is that of `assemble(…, mass)` bit for bit: the kinds whose kernels
    /// compute it independently of the mass (all but [`Kind::Polygon`], whose triangles take
    /// another route with Voronoi masses) then use the cheapest mass, the polygon Laplacian
    /// keeps `mass`.
    pub(crate) fn assemble_with(&self, mesh: &Mesh, positions: &[Vec3], mass: MassKind, keep_mass: bool) -> Result<Laplacian> {
        check_geometry(mesh, positions)?;
        if mesh.n_faces() != self.n_faces || mesh.n_corners() != self.n_corners || mesh.n_vertices() != self.pattern.n() {
            return Err(Error::mesh(format!(
                "the mesh changed since the operator was set up ({} vertices, {} faces, {} corners; now {}, {}, {})",
                self.pattern.n(),
                self.n_faces,
                self.n_corners,
                mesh.n_vertices(),
                mesh.n_faces(),
                mesh.n_corners()
            )));
        }
        let nf = mesh.n_faces();
        let kind = self.kind;
        let layout = kind.layout();
        let fp = self.pattern.face_pairs();
        let fo = mesh.face_offsets();
        let face_blocks: Vec<usize> = (0..=nf.div_ceil(BLOCK)).map(|b| (b * BLOCK).min(nf)).collect();
        let pair_bounds: Vec<usize> = face_blocks.iter().map(|&f| fp[f] as usize).collect();
        let with_mass = keep_mass;
        // Without masses the kernels still write a face's corner shares: into a per-task
        // scratch of one face, with the cheapest kind where the stiffness allows it.
        let mass = if with_mass || kind == Kind::Polygon { mass } else { MassKind::Ring };
        let corner_bounds: Vec<usize> = face_blocks.iter().map(|&f| if with_mass { fo[f] as usize } else { 0 }).collect();

        let mut pair_w = pattern::try_zeroed::<f64>(self.pattern.n_pairs(), "pair weights")?;
        let mut corner_m = pattern::try_filled(if with_mass { mesh.n_corners() } else { 0 }, 0.0f64, "corner masses")?;
        let pw_parts = split_mut_at(&mut pair_w, &pair_bounds);
        let cm_parts = split_mut_at(&mut corner_m, &corner_bounds);
        let init = || (Local::default(), Vec::new());
        pw_parts.into_par_iter().zip(cm_parts).enumerate().for_each_init(init, |(l, one), (b, (pw, cm))| {
            let mut k = 0usize;
            let mut c = 0usize;
            for f in face_blocks[b]..face_blocks[b + 1] {
                let face = mesh.face(f);
                let (n, np) = (face.len(), layout.count(face.len()));
                if with_mass {
                    face_into(kind, mass, face, positions, l, &mut pw[k..k + np], &mut cm[c..c + n]);
                    c += n;
                } else {
                    one.resize(n, 0.0);
                    face_into(kind, mass, face, positions, l, &mut pw[k..k + np], &mut one[..n]);
                }
                k += np;
            }
        });

        let mut values = pattern::try_zeroed::<f64>(self.pattern.nnz(), "stiffness values")?;
        self.pattern.gather_values(&pair_w, kind == Kind::Uniform, &mut values);
        drop(pair_w);
        let mut m = pattern::try_filled(if with_mass { mesh.n_vertices() } else { 0 }, 0.0f64, "masses")?;
        if with_mass {
            self.pattern.gather_corners(&corner_m, &mut m);
        }
        Ok(Laplacian { pattern: self.pattern.clone(), values, mass: m })
    }
}

/// One face's contribution to the operator `kind`: its pair weights in the canonical order of
/// `kind.layout()` (`pw`, [`PairLayout::count`] entries) and its corners' share of the lumped
/// `mass` (`cm`, one per corner). The one per-face kernel: the assembler gathers its output
/// into the global pattern, the brush into the rows of a dab. (For [`Kind::Uniform`] the
/// weights are ignored: the gather puts 1 on every edge.)
#[inline]
pub(crate) fn face_into(kind: Kind, mass: MassKind, face: &[u32], positions: &[Vec3], l: &mut Local, pw: &mut [f64], cm: &mut [f64]) {
    if kind == Kind::Tqlbo && face.len() <= 4 {
        // The two commonest faces without the dense scratch (same values).
        let p = |i: usize| positions[face[i] as usize];
        if face.len() == 3 {
            tqlbo::triangle_into([p(0), p(1), p(2)], mass, pw, cm);
        } else {
            tqlbo::quad_into([p(0), p(1), p(2), p(3)], mass, pw, cm);
        }
        return;
    }
    l.load(face, positions);
    match kind {
        Kind::Tqlbo => tqlbo::average_of_fans(l, mass),
        Kind::Cotan => cotan::fan(l, mass),
        Kind::Uniform => uniform::mass_only(l, mass),
        Kind::Polygon => polygon::virtual_refinement(l, mass),
    }
    if mass == MassKind::Barycentric {
        mass::barycentric(l);
    }
    let n = l.n;
    let mut k = 0;
    kind.layout().for_each(n, |a, b| {
        pw[k] = l.w[a * n + b];
        k += 1;
    });
    cm.copy_from_slice(&l.m);
}

/// Scratch for evaluating one face's stiffness weights at a time (outside the assembler).
#[derive(Debug, Default)]
pub(crate) struct FaceWeights {
    local: Local,
    mass: Vec<f64>,
}

impl FaceWeights {
    /// The stiffness weights of `face` for `kind`'s pairs, in its layout's canonical order —
    /// the terms [`Assembler::assemble`] sums ([`face_into`]), so rows built from them equal
    /// the whole-mesh operator's. [`Kind::Uniform`]: 1 per pair (an edge).
    #[inline]
    pub(crate) fn eval(&mut self, kind: Kind, face: &[u32], positions: &[Vec3], out: &mut [f64]) {
        if kind == Kind::Uniform {
            out.fill(1.0);
            return;
        }
        self.mass.clear();
        self.mass.resize(face.len(), 0.0);
        face_into(kind, MassKind::Ring, face, positions, &mut self.local, out, &mut self.mass);
    }
}

/// One-shot assembly of `kind` with lumped `mass` on `mesh` at `positions`.
pub fn laplacian(mesh: &Mesh, positions: &[Vec3], kind: Kind, mass: MassKind) -> Result<Laplacian> {
    check_geometry(mesh, positions)?;
    Assembler::new(mesh, kind)?.assemble(mesh, positions, mass)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stiffness-only assembly (`keep_mass = false`, the normalized smoothing's) gives the
    /// stiffness of the full assembly bit for bit, for every kind and every face size, and no
    /// mass.
    #[test]
    fn stiffness_alone_equals_the_full_assembly() {
        // A triangle, a quad, a pentagon and a hexagon sharing edges, slightly non-planar.
        let polys: Vec<Vec<u32>> = vec![vec![0, 1, 2], vec![1, 3, 4, 2], vec![3, 5, 6, 7, 4], vec![0, 2, 8, 9, 10, 11]];
        let mesh = Mesh::from_polygons(12, &polys).unwrap();
        let x: Vec<Vec3> = (0..12)
            .map(|i| [(i as f64 * 0.7).cos() * (1.0 + 0.1 * i as f64), (i as f64 * 0.7).sin(), 0.05 * ((i * i) % 5) as f64])
            .collect();
        for kind in [Kind::Tqlbo, Kind::Cotan, Kind::Uniform, Kind::Polygon] {
            let a = Assembler::new(&mesh, kind).unwrap();
            for mass in [MassKind::Ring, MassKind::Barycentric, MassKind::Voronoi] {
                let alone = a.assemble_with(&mesh, &x, mass, false).unwrap();
                assert!(alone.mass().is_empty());
                let full = a.assemble(&mesh, &x, mass).unwrap();
                assert_eq!(full.mass().len(), 12);
                assert!(full.values().iter().zip(alone.values()).all(|(p, q)| p.to_bits() == q.to_bits()), "{kind:?} {mass:?}");
                assert!(full.values().iter().any(|&v| v != 0.0));
            }
        }
    }
}

/// Side-by-side timing of the assembly with and without the masses (run with `--ignored
/// --nocapture`; the mesh is the OBJ at `$TQ_SMOOTH_MESH`): best of 9 each, interleaved.
#[cfg(test)]
#[test]
#[ignore]
fn zz_assembly_with_and_without_masses() {
    let Ok(path) = std::env::var("TQ_SMOOTH_MESH") else {
        return;
    };
    let text = std::fs::read_to_string(path).unwrap();
    let (mut x, mut polys) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.map(|t| t.parse().unwrap()).collect();
                x.push([c[0], c[1], c[2]]);
            }
            Some("f") => polys.push(it.map(|t| t.split('/').next().unwrap().parse::<u32>().unwrap() - 1).collect::<Vec<u32>>()),
            _ => {}
        }
    }
    let mesh = Mesh::from_polygons(x.len(), &polys).unwrap();
    let a = Assembler::new(&mesh, Kind::Tqlbo).unwrap();
    let (mut with, mut without) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..9 {
        let t = std::time::Instant::now();
        let _ = a.assemble(&mesh, &x, MassKind::Voronoi).unwrap();
        with = with.min(t.elapsed().as_secs_f64());
        let t = std::time::Instant::now();
        let _ = a.assemble_with(&mesh, &x, MassKind::Voronoi, false).unwrap();
        without = without.min(t.elapsed().as_secs_f64());
    }
    println!("{} vertices: assembly with Voronoi masses {:.2} ms, stiffness alone {:.2} ms", x.len(), 1e3 * with, 1e3 * without);
}
