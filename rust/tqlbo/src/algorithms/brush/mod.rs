// SPDX-License-Identifier: GPL-3.0-or-later
//! The Enhance sculpt brush: the normalized Laplacian of the vertices inside the brush sphere
//! (thesis §3.5), solved implicitly like the whole-mesh shape inflation (thesis §3.4.2).
//!
//! # What one dab does
//!
//! Given positions `V`, one or more sphere centres `u_c` (several for mirrored symmetric dabs),
//! a radius `r`, a signed strength `λ` and a falloff `f`, the *free* vertices are those with
//! `‖v_i − u_c‖ < r` for some centre. Each gets a weight `W_i = max_c f(‖v_i − u_c‖ / r)`, with
//! `f(0) = 1` and `f(1) = 0`. Every other vertex — in particular the neighbours just outside
//! the sphere — is a fixed (Dirichlet) boundary. The step is eq. 3-8 of the thesis restricted to
//! the free vertices:
//!
//! ```text
//! (I − |λ| W L) V' = V          L = D⁻¹C, the normalized operator (eq. 3-7), on the free rows
//! V_new = V + sign(λ) (V' − V)  λ < 0 enhances / inflates, λ > 0 smooths
//! ```
//!
//! where `C` is the stiffness of the operator kind (TQLBO by default) and `D_i = −C_ii` its
//! weight sums. Multiplying row `i` by `D_i / W_i` gives the symmetric positive definite form
//! that is actually solved (`I` = free vertices, `B` = fixed neighbours):
//!
//! ```text
//! (diag(D/W) − |λ| C_II) V'_I = diag(D/W) V_I + |λ| C_IB V_B
//! ```
//!
//! `−C_II` is a principal block of a positive semi-definite matrix and `D/W > 0`, so the system
//! is SPD for every mesh and every `λ`; sparse Cholesky never needs a fallback.
//!
//! # Design decisions (measured by `scripts/bench_brush.py` and the Rust tests)
//!
//! * **Rim and falloff.** The falloff weight sits *inside* the implicit system, where the
//!   thesis puts its vertex weights `W_p`. Row `i` reads `(D_i/W_i)(v'_i − v_i) = |λ| Σ_j
//!   w_ij (v'_j − v'_i)`, so the displacement is `W_i · |λ| (L V')_i`: it is proportional to
//!   the falloff and goes to zero smoothly (for a smooth falloff) at the rim; vertices at or
//!   beyond the rim are not unknowns at all and stay bit-exactly where they were. No second
//!   blend of the displacement is needed.
//! * **The thesis's sculpting matrix.** Its printed form sets `L(i, j) = 0` for an outside
//!   neighbour `j` while keeping the normalization by the full weight sum, which would pull the
//!   rim rows toward the origin (the rows no longer sum to zero). The text says the outside
//!   neighbours "must be included in the matrix so that every vertex has its neighbours": we
//!   read that as a Dirichlet boundary and move their terms to the right-hand side, which is
//!   the same system with the identity rows eliminated. Translation invariant, as it must be.
//! * **Finding the vertices in the sphere.** By distance, not by a BFS from the hit vertex over
//!   the adjacency: a BFS would miss disconnected parts inside the sphere (eyes, teeth, loose
//!   pieces), which Blender's own brushes do affect. Two ways, with identical results:
//!   [`EnhanceBrush::dab`] scans every position (sequential below 200k vertices, parallel
//!   above; measured 0.6 ms at 187k, 5–7 ms at 937k vertices on this 2-core machine) — always
//!   right, also for positions the caller changed since the last dab; and a stroke
//!   ([`EnhanceBrush::begin_stroke`] / [`EnhanceBrush::stroke_dab`]), which copies the positions
//!   once and buckets them in a column grid, so each dab of a Drag Dot drag (which always dabs
//!   on the positions the stroke started from) finds its vertices in time proportional to the
//!   sphere. With a stroke, a dab costs O(vertices in the sphere) throughout.
//! * **Files.** `mod.rs` (this overview, the parameters and the brush's API), `system.rs` (the
//!   free rows and the SPD system of one dab, solved), `grid.rs` (the sphere test and the
//!   stroke's column grid). The linear algebra is [`crate::solve`]; the per-face weights are the
//!   operators' own kernel ([`crate::operators`]).
//! * **Cached topology.** [`EnhanceBrush::new`] builds, once per topology, the vertex → face
//!   map and the operator's neighbour pattern (each row's sorted neighbour list). A dab then
//!   evaluates the per-face weights only for faces touching a free vertex, and scatters them
//!   into the free rows found by binary search in the cached pattern. The local matrix is the
//!   cached rows restricted to free columns; since free vertices are numbered in increasing
//!   global order, the restriction stays sorted and needs no sort.
//! * **Solver.** Jacobi-PCG warm-started at the current positions, or sparse Cholesky (faer,
//!   AMD; simplicial below 1k unknowns, supernodal above), both on the calling thread for
//!   brush-sized systems (faer's high-level solver, and `solve::pcg` unless told otherwise,
//!   hand every operation to rayon, which from a foreign thread costs more than a 5k-vertex
//!   solve). Measured on a 187k
//!   mesh: at λ = −10 PCG needs ~24 iterations and is 1.5–3.5× faster than Cholesky from 500 to
//!   50k unknowns; at λ = −100 it needs 46–86 and Cholesky wins below ~20k. PCG's iterations
//!   grow like √|λ| until they saturate, Cholesky's cost does not depend on λ, hence
//!   [`BrushSolver::Auto`]: PCG up to |λ| = [`AUTO_PCG_UP_TO`], Cholesky above. PCG stops on a
//!   per-row, Jacobi-scaled residual (`solve::PcgStop::JacobiCorrection`, a position correction
//!   bound of 1e-7 of the radius), not on `‖r‖/‖b‖`, which the huge `D/W` rows near the rim
//!   would dominate. When two consecutive
//!   Cholesky dabs free exactly the same vertex set the symbolic analysis is reused.
//! * **Symmetry.** Mirrored dabs are one dab with several centres: one system over the union of
//!   the spheres, `W_i` the largest falloff weight over the centres. Overlapping mirrored spheres
//!   (a dab on the mirror plane) are therefore treated once, not twice, and on a mirror-symmetric
//!   mesh the result is mirror-symmetric to rounding — which two sequential dabs are not.
//! * **Fixed vertices** ([`EnhanceBrush::dab_with_fixed`]: hidden or fully masked vertices in
//!   the add-on). Taken out of the free set after the sphere test, so they are boundary like
//!   the vertices outside the sphere: not unknowns, bit-identical, and their free neighbours
//!   feel them as a Dirichlet constraint. Masking *after* the solve (scaling the displacement)
//!   cannot give that: a protected vertex would still pull its neighbours along as an unknown.
//! * **Vertices that cannot move.** A free vertex whose weight sum `D_i` is not positive (a loose
//!   vertex, or one whose faces are all degenerate) is kept fixed: it gets an identity row, and
//!   its couplings move to the right-hand side of its neighbours, so the pattern (and a kept
//!   symbolic analysis) does not change.

use std::time::Instant;

mod grid;
mod system;

use std::sync::Arc;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::mesh::{Mesh, VertexFaces};
use crate::operators::{Kind, PairLayout, Pattern};
use crate::solve::Symbolic;
use crate::util::{try_to_vec, try_vec};
use grid::{sphere_test, StrokeIndex};

/// How the displacement fades from the centre (`t = 0`) to the rim (`t = 1`) of the sphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Falloff {
    /// `1 − 3t² + 2t³` (smoothstep): zero slope at the centre and at the rim. The default.
    #[default]
    Smooth,
    /// `√(1 − t²)`: a spherical cap, steep at the rim.
    Sphere,
    /// `√(1 − t)`.
    Root,
    /// `(1 − t)²`: concentrated at the centre.
    Sharp,
    /// `1 − t`.
    Linear,
    /// `1`: full strength up to the rim (the displacement does not fade; rim vertices still stay fixed).
    Constant,
}

impl Falloff {
    /// All falloffs, in documentation order.
    pub const ALL: [Falloff; 6] = [Falloff::Smooth, Falloff::Sphere, Falloff::Root, Falloff::Sharp, Falloff::Linear, Falloff::Constant];

    /// Parses `"smooth"`, `"sphere"`, `"root"`, `"sharp"`, `"linear"` or `"constant"`.
    pub fn parse(s: &str) -> Result<Falloff> {
        Falloff::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| {
            Error::param(format!("unknown falloff {s:?}: expected \"smooth\", \"sphere\", \"root\", \"sharp\", \"linear\" or \"constant\""))
        })
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            Falloff::Smooth => "smooth",
            Falloff::Sphere => "sphere",
            Falloff::Root => "root",
            Falloff::Sharp => "sharp",
            Falloff::Linear => "linear",
            Falloff::Constant => "constant",
        }
    }
    /// The weight at relative distance `t = d / r` (1 at 0, 0 from 1 on; 0 for NaN).
    #[inline]
    pub fn eval(self, t: f64) -> f64 {
        if t.is_nan() || t >= 1.0 {
            return 0.0;
        }
        let t = t.max(0.0);
        match self {
            Falloff::Smooth => 1.0 - t * t * (3.0 - 2.0 * t),
            Falloff::Sphere => (1.0 - t * t).sqrt(),
            Falloff::Root => (1.0 - t).sqrt(),
            Falloff::Sharp => (1.0 - t) * (1.0 - t),
            Falloff::Linear => 1.0 - t,
            Falloff::Constant => 1.0,
        }
    }
}

/// Which linear solver a dab uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BrushSolver {
    /// PCG up to `|λ|` = [`AUTO_PCG_UP_TO`], Cholesky above.
    #[default]
    Auto,
    /// Sparse Cholesky (exact to rounding).
    Cholesky,
    /// Jacobi-PCG from the current positions, to [`PCG_TOLERANCE`] of the radius.
    Pcg,
}

impl BrushSolver {
    /// Parses `"auto"`, `"cholesky"` or `"pcg"`.
    pub fn parse(s: &str) -> Result<BrushSolver> {
        match s {
            "auto" => Ok(BrushSolver::Auto),
            "cholesky" => Ok(BrushSolver::Cholesky),
            "pcg" => Ok(BrushSolver::Pcg),
            _ => Err(Error::param(format!("unknown solver {s:?}: expected \"auto\", \"cholesky\" or \"pcg\""))),
        }
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            BrushSolver::Auto => "auto",
            BrushSolver::Cholesky => "cholesky",
            BrushSolver::Pcg => "pcg",
        }
    }
}

/// [`BrushSolver::Auto`] uses PCG up to this `|λ|` and Cholesky above (PCG's iteration count
/// grows like `√|λ|` until it saturates, Cholesky's cost does not depend on `λ`; measured
/// crossover on brush-sized dabs, see `docs/brush.md`).
pub const AUTO_PCG_UP_TO: f64 = 25.0;
/// PCG stops when its error bound is below this fraction of the radius (far below a float32
/// position's precision).
pub const PCG_TOLERANCE: f64 = 1e-7;
/// Largest accepted `|λ|`: beyond it the step has long saturated (the free region is replaced
/// by the harmonic membrane of its rim, reflected for enhancement).
pub const MAX_STRENGTH: f64 = 1e6;

/// Parameters of one dab.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DabParams {
    /// Sphere radius (> 0, finite), in the units of the positions.
    pub radius: f64,
    /// Signed strength `λ`: negative enhances / inflates, positive smooths, 0 does nothing.
    pub strength: f64,
    pub falloff: Falloff,
    pub solver: BrushSolver,
}

impl Default for DabParams {
    fn default() -> Self {
        DabParams { radius: 1.0, strength: -DEFAULT_ENHANCE, falloff: Falloff::Smooth, solver: BrushSolver::Auto }
    }
}

/// Default `|λ|` of the Blender tool (see `docs/brush.md` for the ranges an artist uses).
pub const DEFAULT_ENHANCE: f64 = 10.0;

/// Where one dab spent its time, and what it solved.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DabStats {
    /// Free vertices (unknowns of the system).
    pub free: usize,
    /// Faces whose weights were evaluated.
    pub faces: usize,
    /// Stored entries of the free system.
    pub nnz: usize,
    /// PCG iterations (0 for Cholesky).
    pub iterations: usize,
    /// Whether Cholesky reused the previous dab's symbolic analysis.
    pub reused_symbolic: bool,
    /// True when the system was solved with PCG.
    pub used_pcg: bool,
    /// Seconds: finding the free vertices, assembling, solving.
    pub t_find: f64,
    pub t_assemble: f64,
    pub t_solve: f64,
}

/// The result of a dab: the displaced vertices only.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Dab {
    /// Indices of the vertices that moved (the free vertices), increasing.
    pub indices: Vec<u32>,
    /// Their new positions, aligned with `indices`.
    pub positions: Vec<Vec3>,
    pub stats: DabStats,
}

/// The brush for one topology: adjacency and operator pattern cached, dabs O(free vertices).
#[derive(Debug)]
pub struct EnhanceBrush {
    mesh: Mesh<'static>,
    kind: Kind,
    layout: PairLayout,
    /// Vertex → faces.
    faces: VertexFaces,
    /// The operator's neighbour pattern (CSR, sorted, diagonal included).
    row_ptr: Vec<u32>,
    col_idx: Vec<u32>,
    /// `#F + 1` offsets of each face's pairs, and for every pair `(i, j)` the position of `j`
    /// within row `i` and of `i` within row `j` ([`NO_SLOT`] for rows longer than `u16`
    /// allows: binary search then). Saves a search per scattered weight.
    face_pairs: Vec<u32>,
    pair_slot: Vec<[u16; 2]>,
    /// Scratch kept between dabs: global → local index (u32::MAX = not free), face stamps.
    local: Vec<u32>,
    face_stamp: Vec<u32>,
    stamp: u32,
    /// The last Cholesky analysis and the free set it was made for.
    last_symbolic: Option<(Vec<u32>, Arc<Symbolic>)>,
    /// The active stroke's positions and their grid.
    stroke: Option<(Vec<Vec3>, StrokeIndex)>,
}

const NOT_FREE: u32 = u32::MAX;
const NO_SLOT: u16 = u16::MAX;
/// Below this many free vertices the solvers run on the calling thread: a rayon hand-off
/// from a foreign (Python, Blender) thread costs tens of microseconds per parallel call.
const PAR_ROWS: usize = 20_000;
/// Below this many vertices the sphere scan runs on the calling thread.
const PAR_SCAN: usize = 200_000;

impl EnhanceBrush {
    /// Caches the topology of `mesh` for brushing with operator `kind` (`Tqlbo`, `Cotan` or
    /// `Uniform`; the virtual-vertex `Polygon` operator is not offered for the brush).
    pub fn new(mesh: &Mesh, kind: Kind) -> Result<EnhanceBrush> {
        if kind == Kind::Polygon {
            return Err(Error::param("the brush supports the \"tqlbo\", \"cotan\" and \"uniform\" operators, not \"polygon\""));
        }
        let mesh = mesh.clone().into_owned()?;
        let n = mesh.n_vertices();
        let nf = mesh.n_faces();
        let faces = mesh.vertex_faces()?;
        let layout = kind.layout();
        let pattern = Pattern::new(&mesh, layout)?;
        let row_ptr = try_to_vec(pattern.row_ptr(), "the brush's operator pattern")?;
        let col_idx = try_to_vec(pattern.col_idx(), "the brush's operator pattern")?;
        let face_pairs = try_to_vec(pattern.face_pairs(), "the brush's operator pattern")?;
        drop(pattern);
        let slot = |i: u32, j: u32| -> u16 {
            let (s, e) = (row_ptr[i as usize] as usize, row_ptr[i as usize + 1] as usize);
            match col_idx[s..e].binary_search(&j) {
                Ok(p) if p < NO_SLOT as usize => p as u16,
                _ => NO_SLOT,
            }
        };
        let pair_slot: Vec<[u16; 2]> = (0..nf)
            .into_par_iter()
            .with_min_len(4096)
            .flat_map_iter(|f| {
                let face = mesh.face(f);
                let mut v = Vec::with_capacity(layout.count(face.len()));
                layout.for_each(face.len(), |a, b| v.push([slot(face[a], face[b]), slot(face[b], face[a])]));
                v
            })
            .collect();
        Ok(EnhanceBrush {
            mesh,
            kind,
            layout,
            faces,
            row_ptr,
            col_idx,
            face_pairs,
            pair_slot,
            local: try_vec(n, NOT_FREE, "the brush's vertex map")?,
            face_stamp: try_vec(nf, 0, "the brush's face marks")?,
            stamp: 0,
            last_symbolic: None,
            stroke: None,
        })
    }

    /// `#V` of the cached topology.
    pub fn n_vertices(&self) -> usize {
        self.mesh.n_vertices()
    }
    /// The cached connectivity.
    pub fn mesh(&self) -> &Mesh<'static> {
        &self.mesh
    }
    /// The operator kind.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// The free vertices of a dab and their falloff weights (`W_i > 0`), in increasing order:
    /// every vertex strictly inside one of the spheres (and with a positive weight).
    pub fn free_vertices(positions: &[Vec3], centers: &[Vec3], radius: f64, falloff: Falloff) -> Vec<(u32, f64)> {
        let test = sphere_test(centers, radius, falloff);
        if positions.len() < PAR_SCAN {
            positions.iter().enumerate().filter_map(|(i, p)| test(i, p)).collect()
        } else {
            positions.par_iter().enumerate().with_min_len(65_536).filter_map(|(i, p)| test(i, p)).collect()
        }
    }

    /// One dab with sphere centre(s) `centers` (one, or the mirrored copies of a symmetric dab).
    /// `positions` must have the cached topology's vertex count; only vertices inside a sphere
    /// move, and the result lists exactly those. A dab that frees no vertex (it hits nothing,
    /// or `strength` is 0) returns an empty result.
    pub fn dab(&mut self, positions: &[Vec3], centers: &[Vec3], params: &DabParams) -> Result<Dab> {
        self.dab_with_fixed(positions, centers, params, &[])
    }

    /// [`EnhanceBrush::dab`] with a fixed-vertex set: `fixed[i]` true keeps vertex `i` where it
    /// is even inside the sphere. A fixed vertex is not an unknown: it is a Dirichlet boundary of
    /// the dab like the neighbours outside the sphere (its couplings go to the right-hand side),
    /// so it keeps its coordinates bit for bit, is not listed in the result, and its free
    /// neighbours move as they would beside the rim. `fixed` is empty (nothing fixed) or has one
    /// entry per vertex. What the sculptor protected (hidden vertices, mask 1) is passed here.
    pub fn dab_with_fixed(&mut self, positions: &[Vec3], centers: &[Vec3], params: &DabParams, fixed: &[bool]) -> Result<Dab> {
        let n = self.mesh.n_vertices();
        if positions.len() != n {
            return Err(Error::mesh(format!(
                "{} positions given for a brush set up on a mesh of {n} vertices (the topology changed: make a new brush)",
                positions.len()
            )));
        }
        check_params(centers, params)?;
        self.check_fixed(fixed)?;
        let t0 = Instant::now();
        if params.strength == 0.0 || centers.is_empty() {
            return Ok(Dab::default());
        }
        let mut free = Self::free_vertices(positions, centers, params.radius, params.falloff);
        drop_fixed(&mut free, fixed);
        self.dab_free(positions, free, params, t0.elapsed().as_secs_f64())
    }

    /// Starts a stroke: dabs on fixed positions (a Drag Dot drag always dabs on the positions the
    /// stroke started from). Copies `positions` and builds a column grid over them (linear in
    /// `#V`), so that [`EnhanceBrush::stroke_dab`] finds the vertices in the sphere in time
    /// proportional to the sphere rather than to the mesh.
    pub fn begin_stroke(&mut self, positions: &[Vec3]) -> Result<()> {
        crate::mesh::check_geometry(&self.mesh, positions)?;
        let index = StrokeIndex::new(positions)?;
        self.stroke = Some((try_to_vec(positions, "the stroke's positions")?, index));
        Ok(())
    }

    /// Ends the stroke (frees its copy of the positions and its grid).
    pub fn end_stroke(&mut self) {
        self.stroke = None;
    }

    /// Whether a stroke is active.
    pub fn in_stroke(&self) -> bool {
        self.stroke.is_some()
    }

    /// A dab on the positions of the active stroke; the same result as [`EnhanceBrush::dab`]
    /// with those positions, bit for bit.
    pub fn stroke_dab(&mut self, centers: &[Vec3], params: &DabParams) -> Result<Dab> {
        self.stroke_dab_with_fixed(centers, params, &[])
    }

    /// [`EnhanceBrush::stroke_dab`] with a fixed-vertex set (see [`EnhanceBrush::dab_with_fixed`]);
    /// the same result as `dab_with_fixed` on the stroke's positions, bit for bit.
    pub fn stroke_dab_with_fixed(&mut self, centers: &[Vec3], params: &DabParams, fixed: &[bool]) -> Result<Dab> {
        check_params(centers, params)?;
        self.check_fixed(fixed)?;
        let Some((positions, index)) = self.stroke.take() else {
            return Err(Error::param("stroke_dab needs a stroke: call begin_stroke first"));
        };
        let t0 = Instant::now();
        let result = if params.strength == 0.0 || centers.is_empty() {
            Ok(Dab::default())
        } else {
            index.free_vertices(&positions, centers, params.radius, params.falloff).and_then(|mut free| {
                drop_fixed(&mut free, fixed);
                self.dab_free(&positions, free, params, t0.elapsed().as_secs_f64())
            })
        };
        self.stroke = Some((positions, index));
        result
    }

    fn check_fixed(&self, fixed: &[bool]) -> Result<()> {
        let n = self.mesh.n_vertices();
        if !fixed.is_empty() && fixed.len() != n {
            return Err(Error::param(format!("the fixed-vertex set has {} entries for a mesh of {n} vertices", fixed.len())));
        }
        Ok(())
    }

    fn dab_free(&mut self, positions: &[Vec3], free: Vec<(u32, f64)>, params: &DabParams, t_find: f64) -> Result<Dab> {
        if free.is_empty() {
            return Ok(Dab { stats: DabStats { t_find, ..Default::default() }, ..Default::default() });
        }
        let result = self.solve_free(positions, &free, params);
        // Always reset the scratch, also after an error.
        for &(v, _) in &free {
            self.local[v as usize] = NOT_FREE;
        }
        let mut dab = result?;
        dab.stats.t_find = t_find;
        Ok(dab)
    }
}

/// Removes the fixed vertices from the free set (they become boundary, like the rim).
fn drop_fixed(free: &mut Vec<(u32, f64)>, fixed: &[bool]) {
    if !fixed.is_empty() {
        free.retain(|&(v, _)| !fixed[v as usize]);
    }
}

fn check_params(centers: &[Vec3], p: &DabParams) -> Result<()> {
    if !(p.radius > 0.0 && p.radius.is_finite()) {
        return Err(Error::param(format!("the brush radius must be positive and finite, got {}", p.radius)));
    }
    if !p.strength.is_finite() || p.strength.abs() > MAX_STRENGTH {
        return Err(Error::param(format!("the brush strength must be finite and within ±{MAX_STRENGTH:e}, got {}", p.strength)));
    }
    if let Some(c) = centers.iter().find(|c| !(c[0].is_finite() && c[1].is_finite() && c[2].is_finite())) {
        return Err(Error::param(format!("center (the brush centre) must be finite, got ({}, {}, {})", c[0], c[1], c[2])));
    }
    Ok(())
}
