// SPDX-License-Identifier: GPL-3.0-or-later
//! Implicit Laplacian smoothing and Enhance/Inflate (thesis ch. 3–4: eq. 3-7, 3-8, 4-2, 4-3).
//!
//! One iteration solves the implicit diffusion step
//!
//! ```text
//!     (I − |λ| W L) V' = V,        V_new = V + sign(λ) (V' − V)
//! ```
//!
//! with `L` the normalized operator `D⁻¹C` (eq. 3-7, `use_normalized`) or the area-weighted
//! one `M⁻¹C`, `W` the per-vertex weights (a vertex group; weight 0 pins a vertex), and `λ`
//! the signed `lambda_factor`: positive smooths, negative inflates / enhances (the step is
//! taken backwards, away from the smoothed shape).
//!
//! **Boundary** vertices (on an edge used by one face, or by three or more) have no curvature
//! to flow along; following eq. 4-3 they are smoothed as a 1-D curve: the inverse-edge-length
//! weighted average of their boundary neighbours, with factor `2 |λ_border|` (and the sign of
//! `lambda_border`). Interior rows couple to boundary vertices but not the other way round, so
//! the system is block triangular: the boundary curve is solved first, then the interior with
//! the new boundary as data. Both blocks are solved in symmetric positive definite form —
//! each row multiplied by `D_i / (|λ| w_i)` (or `M_i / (|λ| w_i)`) gives `S − C` with
//! `S = diag(D / (|λ| W))` — by faer's sparse Cholesky (symbolic analysis kept across
//! iterations and across calls with the same free vertices) or by Jacobi-preconditioned CG.
//!
//! **Solver choice** (`Solver::Auto`): the Jacobi-scaled matrix has, by Gershgorin, a condition
//! number at most `κ = 1 + 2 |λ| max_i(w_i D_i / S_i-part)` — `1 + 2|λ|` for the normalized
//! operator. CG then needs about `½ √κ ln(2/tol)` iterations of one mat-vec each; a sparse
//! Cholesky costs a (super-linear) factorisation. Auto picks CG when its estimated cost is
//! below the factorisation's (big meshes, mild λ — the common "remove a bit of noise" case)
//! and Cholesky otherwise (large |λ|, families of shapes, small meshes); CG that does not
//! converge within three times its estimate falls back to Cholesky.
//!
//! **Iterations** rebuild the operator from the current positions (true curvature flow).
//! Blender's built-in factors once and re-solves with new right-hand sides, so its repeats
//! never update the curvature; `update_operator = false` reproduces that.
//!
//! **Volume preservation** rescales the moved vertices about the centroid of the original
//! surface so the enclosed volume (signed volume of the cones from that centroid to every
//! face) returns to its initial value. With every vertex free and every axis enabled that is
//! the thesis's uniform scale by `(V0/V1)^⅓`; with pinned vertices or masked axes the scale
//! factor is found exactly (the volume is a cubic in it) so the volume is still preserved and
//! pinned vertices and masked coordinates stay bit-identical. On an open mesh the "volume" is
//! that cone volume, which depends on the centroid: preservation then keeps the surface from
//! shrinking towards the centroid on average, but is not a physical volume — prefer
//! `lambda_border` and weights to control open meshes.
//!
//! **Differences from Blender's Laplacian Smooth** (MOD_laplaciansmooth.cc): Blender adds a
//! corner triangle at every polygon corner (triangles count 3×, quads 2×, so mixed meshes are
//! weighted 3:2 and lose linear precision — TQLBO averages each face with unit weight); it locks
//! vertices next to edges shorter than, or corner triangles smaller than, an absolute 1e-5
//! (6% of a 100k-vertex unit sphere is frozen; here nothing is locked by size — degenerate
//! faces simply contribute nothing, and vertices left with no weight stay put); it moves loose
//! vertices (they stay put here); its non-normalized mode is still divided by the weight sums
//! and then by 4× the ring area (here it is the area-weighted Laplace–Beltrami operator
//! `M⁻¹C`, whose step on the unit sphere has the closed form radius `1/(1 + 2|λ|)`); it
//! classifies boundary edges by vertex edge/face counts (here: edges not shared by exactly
//! two faces). On pure-triangle and pure-quad meshes with `use_normalized` the two agree.
//!
//! Files: `mod.rs` (this overview, the parameters, the iteration), `system.rs` (the boundary
//! and interior systems in SPD form), `volume.rs` (signed volume and its preservation); the
//! solvers and the CG-or-Cholesky estimates are [`crate::solve`].

pub mod family;
pub mod krylov;
mod system;
mod volume;

use std::sync::Arc;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::mesh::{check_geometry, Mesh, Reordering};
use crate::operators::{Assembler, Kind, Laplacian, MassKind};
use crate::scratch;
use crate::solve::{pcg, spectrum, Cholesky, CholeskyOptions, PcgOptions, PcgStop, SymMatrix};
use crate::util::{try_collect, try_to_vec, try_vec};
use system::{build_interior_block, interior_system, row_scale, Block};
pub use volume::signed_volume;
use volume::{face_centroid, preserve_volume};

/// Meshes with at least this many vertices are renumbered for locality before smoothing.
const REORDER_MIN_VERTICES: usize = 200_000;

/// Largest |λ| accepted. Beyond it one step already projects the mesh onto its centroid
/// (smoothing) or doubles it about it (inflation); nothing useful remains to control.
pub const MAX_LAMBDA: f64 = 1e5;
/// Largest number of iterations accepted in one call.
pub const MAX_ITERATIONS: usize = 10_000;
/// CG stops when its position error is about this fraction of the mesh's bounding-box
/// diagonal: below what Blender's float32 positions resolve (6e-8 of a coordinate, ~3e-8 of
/// the diagonal for a centred mesh).
const CG_TOL: f64 = 1e-8;

/// Linear solver selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// Cholesky or CG, by estimated cost (see the module docs).
    Auto,
    Cholesky,
    ConjugateGradient,
}

impl Solver {
    /// Parses `"auto"`, `"cholesky"` or `"cg"`.
    pub fn parse(s: &str) -> Result<Solver> {
        match s {
            "auto" => Ok(Solver::Auto),
            "cholesky" => Ok(Solver::Cholesky),
            "cg" => Ok(Solver::ConjugateGradient),
            _ => Err(Error::param(format!("unknown solver {s:?}: expected \"auto\", \"cholesky\" or \"cg\""))),
        }
    }
}

/// Parameters of [`Smoother::smooth`]. Defaults are Blender's Laplacian Smooth defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothParams {
    /// Signed diffusion factor: > 0 smooths, < 0 inflates / enhances.
    pub lambda_factor: f64,
    /// Signed factor of the boundary-curve smoothing (eq. 4-3); 0 keeps boundaries fixed.
    pub lambda_border: f64,
    /// Number of implicit steps.
    pub iterations: usize,
    /// `true`: normalized operator `D⁻¹C` (eq. 3-7); `false`: area-weighted `M⁻¹C`.
    pub use_normalized: bool,
    /// Rescale after every step so the enclosed volume stays the initial one.
    pub use_volume_preserve: bool,
    /// Which coordinates are written back.
    pub axes: [bool; 3],
    /// Rebuild the operator from the current positions at every iteration (`false`: keep
    /// the first one, as Blender's built-in does).
    pub update_operator: bool,
    pub solver: Solver,
    /// Lumped mass of the area-weighted operator (unused when normalized).
    pub mass: MassKind,
    /// Centroid and signed volume to preserve (default: those of the input positions). Lets a
    /// caller run iterations one call at a time (a cancellable modal operator) and still
    /// preserve the volume of the original shape about its original centroid.
    pub volume_reference: Option<(Vec3, f64)>,
    /// Solve through the Smoother's kept λ-family (see [`family`]): for many calls that differ
    /// only in `lambda_factor` (an animated λ). Used when `iterations == 1` and λ ≠ 0; the
    /// ordinary path otherwise. Results are within ~1e-7 of the bounding-box diagonal of the
    /// ordinary solve and depend only on this call's inputs. `solver` is then not used (the
    /// family's exact solves are Cholesky).
    pub family: bool,
    /// Solve through the Smoother's kept Krylov basis (see [`krylov`]): for calls that differ
    /// only in `lambda_factor` on a big mesh (a λ slider). Used when `iterations == 1`, λ ≠ 0
    /// and `use_normalized` (the area-weighted operator's mass is a poor preconditioner on
    /// meshes of uneven density, and the only one the basis can share); the ordinary path
    /// otherwise. Results are those of the ordinary CG to its
    /// tolerance (float32 rounding included) and depend only on this call's inputs. `solver`
    /// is then not used. Not with `family`.
    pub krylov: bool,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams {
            lambda_factor: 0.01,
            lambda_border: 0.01,
            iterations: 1,
            use_normalized: true,
            use_volume_preserve: true,
            axes: [true; 3],
            update_operator: true,
            solver: Solver::Auto,
            mass: MassKind::Voronoi,
            volume_reference: None,
            family: false,
            krylov: false,
        }
    }
}

impl SmoothParams {
    fn validate(&self) -> Result<()> {
        for (name, v) in [("lambda_factor", self.lambda_factor), ("lambda_border", self.lambda_border)] {
            if !v.is_finite() {
                return Err(Error::param(format!("{name} must be a finite number, got {v}")));
            }
            if v.abs() > MAX_LAMBDA {
                return Err(Error::param(format!(
                    "{name} = {v:e} is outside the supported range ±{MAX_LAMBDA:e}: one step at that \
                     strength collapses the mesh onto its centroid (or doubles it); use a smaller \
                     factor and more iterations"
                )));
            }
        }
        if let Some((c, v)) = self.volume_reference {
            if !(c.iter().all(|x| x.is_finite()) && v.is_finite()) {
                return Err(Error::param("volume_reference must be a finite (centroid, volume) pair"));
            }
        }
        if self.family && self.krylov {
            return Err(Error::param("family and krylov are two kinds of λ-family: choose one"));
        }
        if self.iterations > MAX_ITERATIONS {
            return Err(Error::param(format!("iterations = {} is more than {MAX_ITERATIONS}", self.iterations)));
        }
        Ok(())
    }
}

/// Progress of a running smooth: called before each iteration; return `false` to cancel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub iteration: usize,
    pub iterations: usize,
}

/// What a smooth did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SmoothReport {
    pub iterations: usize,
    /// `"cholesky"`, `"cg"`, `"family"` (the λ-family's reduced solve, [`SmoothParams::family`]),
    /// `"krylov"` (the kept Krylov basis, [`SmoothParams::krylov`])
    /// or `"none"` (nothing to solve).
    pub solver: &'static str,
    /// CG iterations summed over all solves.
    pub cg_iterations: usize,
    /// Vertices that could move (weight > 0, with faces, not degenerate).
    pub free_vertices: usize,
    /// Free vertices on a boundary or non-manifold edge.
    pub boundary_vertices: usize,
    /// The centroid volumes are measured from (see `SmoothParams::volume_reference`).
    pub centroid: Vec3,
    /// Signed cone volume from the centroid, before (or the reference) and after.
    pub volume_before: f64,
    pub volume_after: f64,
    /// Edges used by three or more faces (treated as boundary) and vertices without faces (left
    /// in place) of the Smoother's topology: the add-on's warnings, counted once at
    /// [`Smoother::new`] instead of from Blender's edges after every run (issue 23).
    pub non_manifold_edges: usize,
    pub loose_vertices: usize,
}

/// Smoothing state for one topology: the operator's pattern, boundary classification and the
/// symbolic factorisations, reused across iterations and calls.
pub struct Smoother {
    /// The mesh, renumbered for memory locality when large (see [`Mesh::locality_order`]).
    mesh: Mesh<'static>,
    reorder: Option<Reordering>,
    assembler: Assembler,
    is_boundary: Vec<bool>,
    has_face: Vec<bool>,
    /// Edges not shared by exactly two faces.
    boundary_edges: Vec<[u32; 2]>,
    /// See [`SmoothReport::non_manifold_edges`], [`SmoothReport::loose_vertices`].
    non_manifold_edges: usize,
    loose_vertices: usize,
    interior_cache: Option<(Vec<u32>, Arc<Block>)>,
    /// Bounding-box diagonal of the positions being smoothed (CG's stopping scale).
    scale: f64,
    /// The kept λ-family ([`SmoothParams::family`]) and its check's tolerance.
    family: Option<Box<family::Family>>,
    family_tol: f64,
    /// Most bytes the Krylov basis may keep ([`Smoother::set_krylov_budget`]).
    krylov_bytes: usize,
    /// Wall seconds of the phases of the last [`Smoother::smooth`] (see [`Smoother::phase_seconds`]).
    seconds: [f64; PHASES],
    /// The operator of the last call's first step, with the positions it was assembled from
    /// (see [`Smoother::operator_at`]).
    kept_operator: Option<KeptOperator>,
}

/// An assembled operator and what it is a function of besides the Smoother's topology.
struct KeptOperator {
    positions: Vec<Vec3>,
    mass: MassKind,
    /// Whether the mass was assembled too (the normalized operator never reads it).
    with_mass: bool,
    op: Arc<Laplacian>,
}

/// Number of phases [`Smoother::phase_seconds`] reports.
pub const PHASES: usize = 5;

impl Smoother {
    /// Prepares smoothing of `mesh` with the operator `kind`. Fails on a face with more than
    /// [`MAX_COMPLETE_CORNERS`](crate::operators::pattern::MAX_COMPLETE_CORNERS) corners or when
    /// memory for the operator's pattern runs out.
    pub fn new(mesh: Mesh<'_>, kind: Kind) -> Result<Smoother> {
        let (mesh, reorder) = if mesh.n_vertices() >= REORDER_MIN_VERTICES {
            let r = mesh.locality_order()?;
            (mesh.reordered(&r)?, Some(r))
        } else {
            (mesh.into_owned()?, None)
        };
        let assembler = Assembler::new(&mesh, kind)?;
        let n = mesh.n_vertices();
        let boundary_edges = assembler.pattern().open_edges();
        let mut is_boundary = try_vec(n, false, "the boundary flags")?;
        for e in &boundary_edges {
            is_boundary[e[0] as usize] = true;
            is_boundary[e[1] as usize] = true;
        }
        let has_face: Vec<bool> = try_collect((0..n).map(|v| assembler.pattern().vertex_face_count(v) > 0), "the vertex flags")?;
        let loose_vertices = has_face.iter().filter(|&&f| !f).count();
        let non_manifold_edges = {
            let p = assembler.pattern();
            let (rp, ci, ef) = (p.row_ptr(), p.col_idx(), p.edge_faces());
            boundary_edges
                .iter()
                .filter(|e| {
                    let (s, t) = (rp[e[0] as usize] as usize, rp[e[0] as usize + 1] as usize);
                    ci[s..t].binary_search(&e[1]).is_ok_and(|k| ef[s + k] >= 3)
                })
                .count()
        };
        Ok(Smoother {
            mesh,
            reorder,
            assembler,
            is_boundary,
            has_face,
            boundary_edges,
            non_manifold_edges,
            loose_vertices,
            interior_cache: None,
            scale: 1.0,
            family: None,
            family_tol: family::FAMILY_TOL,
            krylov_bytes: krylov::MAX_BASIS_BYTES,
            kept_operator: None,
            seconds: [0.0; PHASES],
        })
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.mesh.n_vertices()
    }

    /// Wall seconds of the phases of the last [`Smoother::smooth`] on the ordinary path, summed
    /// over its iterations, for the benchmarks' time breakdown (`scripts/bench_smooth.py`,
    /// docs/performance.md): `[start (copy, centroid, volume), assembly of the operator and mass,
    /// the systems (row scales, blocks, right-hand sides, the boundary curve), the interior
    /// solve (CG or Cholesky, with the solver's estimate), the step (moving the vertices, volume
    /// preservation, the final volume)]`. Zeros before the first call; the λ-family path
    /// ([`SmoothParams::family`]) leaves them at zero.
    pub fn phase_seconds(&self) -> [f64; PHASES] {
        self.seconds
    }

    /// Drops the kept λ-family (its snapshots and Gram matrices; see [`family`]).
    pub fn clear_family(&mut self) {
        self.family = None;
    }

    /// Number of snapshots the kept λ-family holds (0 without one).
    pub fn family_snapshots(&self) -> usize {
        self.family.as_ref().map_or(0, |f| f.snapshots())
    }

    /// Sets the most memory the Krylov basis may keep (bytes; default
    /// [`krylov::MAX_BASIS_BYTES`]). A λ that needs more is solved by the ordinary CG. For
    /// tests, and for callers short of memory.
    pub fn set_krylov_budget(&mut self, bytes: usize) {
        self.krylov_bytes = bytes;
    }

    /// Lanczos steps the kept Krylov basis holds ([`SmoothParams::krylov`]; 0 without one).
    pub fn krylov_steps(&self) -> usize {
        self.family.as_ref().map_or(0, |f| f.krylov_steps())
    }

    /// Makes the λ-family's snapshots and small matrices for `lambdas` ahead of the calls that
    /// will ask for them (e.g. the keyed λs of an animation, in a background thread): one
    /// `family` smooth per λ with these inputs, its result discarded. `lambda_factor` and
    /// `iterations` of `params` are ignored (the family is for one iteration); λ = 0 is skipped.
    /// More λs than [`family::MAX_SNAPSHOTS`] snapshots cover evict the earliest ones' (results
    /// never depend on it). The options are validated as [`Smoother::smooth`] does, and every λ
    /// must be finite and within ±[`MAX_LAMBDA`]. `progress` is called before each λ (`iteration` = its index).
    /// Returns the number of snapshots kept.
    pub fn prepare_family(
        &mut self,
        positions: &[Vec3],
        weights: Option<&[f64]>,
        params: &SmoothParams,
        lambdas: &[f64],
        progress: &mut dyn FnMut(Progress) -> bool,
    ) -> Result<usize> {
        params.validate()?;
        if let Some((i, lam)) = lambdas.iter().enumerate().find(|(_, l)| !(l.is_finite() && l.abs() <= MAX_LAMBDA)) {
            return Err(Error::param(format!("lambdas[{i}] = {lam} is not a finite number within ±{MAX_LAMBDA:e}")));
        }
        for (i, &lam) in lambdas.iter().enumerate() {
            if !progress(Progress { iteration: i, iterations: lambdas.len() }) {
                return Err(Error::Cancelled);
            }
            let p = SmoothParams { lambda_factor: lam, iterations: 1, family: true, ..params.clone() };
            self.smooth(positions, weights, &p, &mut |_| true)?;
        }
        Ok(self.family_snapshots())
    }

    /// Sets the λ-family's accepted error estimate (a fraction of the bounding-box diagonal;
    /// default [`family::FAMILY_TOL`]). For tests: 0 forces the exact fallback.
    #[doc(hidden)]
    pub fn set_family_tolerance(&mut self, tol: f64) {
        self.family_tol = tol;
    }

    /// Smooths (or inflates) `positions`. `weights` (`#V`, clamped to [0, 1]; `None` = all 1)
    /// scale λ per vertex. Returns the new positions; `positions` is not modified.
    pub fn smooth(
        &mut self,
        positions: &[Vec3],
        weights: Option<&[f64]>,
        params: &SmoothParams,
        progress: &mut dyn FnMut(Progress) -> bool,
    ) -> Result<(Vec<Vec3>, SmoothReport)> {
        params.validate()?;
        check_geometry(&self.mesh, positions)?;
        if let Some(w) = weights {
            if w.len() != positions.len() {
                return Err(Error::param(format!("{} weights given for {} vertices", w.len(), positions.len())));
            }
        }
        match self.reorder.take() {
            None => self.smooth_in_order(positions, weights, params, progress),
            Some(r) => {
                let mut run = || {
                    let p = r.to_new(positions)?;
                    let w = weights.map(|w| r.to_new(w)).transpose()?;
                    let (x, rep) = self.smooth_in_order(&p, w.as_deref(), params, progress)?;
                    Ok((r.to_old(&x)?, rep))
                };
                let out = run();
                self.reorder = Some(r);
                out
            }
        }
    }

    fn smooth_in_order(
        &mut self,
        positions: &[Vec3],
        weights: Option<&[f64]>,
        params: &SmoothParams,
        progress: &mut dyn FnMut(Progress) -> bool,
    ) -> Result<(Vec<Vec3>, SmoothReport)> {
        let n = self.mesh.n_vertices();
        self.seconds = [0.0; PHASES];
        let mut clock = std::time::Instant::now();
        let mut lap = |phase: usize, seconds: &mut [f64; PHASES]| {
            let now = std::time::Instant::now();
            seconds[phase] += (now - clock).as_secs_f64();
            clock = now;
        };
        self.scale = crate::geometry::bbox_diagonal(positions).max(f64::MIN_POSITIVE);
        if self.mesh.n_faces() == 0 {
            return Err(Error::mesh("nothing to smooth: the mesh has no faces (only loose vertices or edges)"));
        }
        let w = clamp_weights(weights, n)?;
        let lam = params.lambda_factor.abs();
        let lam_b = params.lambda_border.abs();
        let mut report = SmoothReport {
            solver: "none",
            non_manifold_edges: self.non_manifold_edges,
            loose_vertices: self.loose_vertices,
            ..Default::default()
        };
        let mut x: Vec<Vec3> = try_to_vec(positions, "the smoothed positions")?;
        let (centroid, v0) = match params.volume_reference {
            Some((c, v)) => (c, v),
            None => {
                let c = face_centroid(&x, &self.has_face);
                (c, signed_volume(&self.mesh, &x, c))
            }
        };
        report.centroid = centroid;
        report.volume_before = v0;
        report.volume_after = v0;
        if params.iterations == 0 || (lam == 0.0 && lam_b == 0.0) || !params.axes.iter().any(|&a| a) {
            return Ok((x, report));
        }

        // Free sets. Interior vertices need a positive weight and λ ≠ 0; boundary vertices
        // a positive weight and λ_border ≠ 0. Degenerate ones are dropped per assembly.
        let interior_free =
            try_collect((0..n).map(|i| self.has_face[i] && !self.is_boundary[i] && w[i] > 0.0 && lam > 0.0), "the free-vertex flags")?;
        let boundary_free =
            try_collect((0..n).map(|i| self.has_face[i] && self.is_boundary[i] && w[i] > 0.0 && lam_b > 0.0), "the free-vertex flags")?;

        if (params.family || (params.krylov && params.use_normalized)) && params.iterations == 1 && lam > 0.0 {
            if !progress(Progress { iteration: 0, iterations: 1 }) {
                return Err(Error::Cancelled);
            }
            let mut fam = self.family_for(&x, &w, params, &interior_free, &boundary_free)?;
            let solved = if !params.krylov {
                fam.solve(lam, self.family_tol * self.scale)
            } else if fam.bf.is_empty() {
                Ok(family::Solved::Nothing)
            } else {
                let cfg = krylov::KrylovCfg { cg_tol: CG_TOL * self.scale, max_bytes: self.krylov_bytes };
                fam.krylov_solve(lam, cfg).map(|(y, solver)| family::Solved::Exact(y, solver))
            };
            report.cg_iterations = fam.krylov_steps();
            let out = solved.and_then(|solved| {
                let (y, solver) = match solved {
                    family::Solved::Reduced(y) => (y, "family"),
                    family::Solved::Exact(y, solver) => (y, solver),
                    family::Solved::Nothing => (Vec::new(), "none"),
                };
                let mut sol = try_to_vec(&fam.base, "the smoothed positions")?;
                for (k, &v) in fam.block.vertices.iter().enumerate() {
                    sol[v as usize] = y[k];
                }
                self.apply_step(&mut x, &sol, &fam.block.vertices, &fam.b_free, params, (centroid, v0))?;
                if let Some(nb) = fam.boundary_vertices {
                    report.boundary_vertices = nb;
                }
                report.free_vertices = fam.block.vertices.len() + report.boundary_vertices;
                report.solver = solver;
                report.iterations = 1;
                Ok(())
            });
            self.family = Some(fam);
            out?;
            report.volume_after = signed_volume(&self.mesh, &x, centroid);
            return Ok((x, report));
        }

        lap(0, &mut self.seconds);
        // The normalized operator never reads the mass: assemble the stiffness alone.
        let (mass_kind, keep_mass) = (params.mass, !params.use_normalized);
        let mut op: Option<Arc<Laplacian>> = None;
        let mut chol: Option<Cholesky> = None;
        let mut boundary_chol: Option<Cholesky> = None;
        for it in 0..params.iterations {
            if !progress(Progress { iteration: it, iterations: params.iterations }) {
                return Err(Error::Cancelled);
            }
            let rebuild = params.update_operator || op.is_none();
            if rebuild {
                op = Some(self.operator_at(&x, mass_kind, keep_mass, it == 0)?);
            }
            lap(1, &mut self.seconds);
            let l = op.as_deref().unwrap();
            // Work buffers come from (and go back to) `scratch`: no page faults per call.
            let mut b = scratch::take_vec3(n, "the smoothing right-hand side")?;
            b.copy_from_slice(&x);
            let mut sol = scratch::take_vec3(n, "the smoothed positions")?;
            sol.copy_from_slice(&x);

            // Stage 1: the boundary curve.
            let mut b_free = boundary_free.clone();
            if let Some(nb) = self.boundary_stage(&b, &w, lam_b, &mut b_free, &mut sol, rebuild, &mut boundary_chol)? {
                report.boundary_vertices = nb;
            }

            // Stage 2: the interior, with the solved boundary as data.
            let (d, block) = self.interior_setup(l, &interior_free, params.use_normalized)?;
            if !block.vertices.is_empty() {
                let (mut a, rhs) = interior_system(&block, l, &d, &w, lam, &b, &sol)?;
                lap(2, &mut self.seconds);
                // CG's iteration estimate, computed only if it is needed (at most once).
                let estimate = std::cell::OnceCell::new();
                let cg_its = || *estimate.get_or_init(|| spectrum::cg_iterations(&a, CG_TOL));
                let choice = match params.solver {
                    Solver::Auto if a.n() < AUTO_CHOLESKY_BELOW => Solver::Cholesky,
                    Solver::Auto => choose_solver(&a, cg_its(), params),
                    s => s,
                };
                let mut y = scratch::take_vec3(block.vertices.len(), "the free vertices' solution")?;
                y.iter_mut().zip(&block.vertices).for_each(|(yk, &v)| *yk = b[v as usize]);
                let mut rhs = Some(rhs);
                let mut solved = false;
                if choice == Solver::ConjugateGradient {
                    let budget = 3 * cg_its().max(50);
                    // Position error ≲ CG_TOL × the mesh's size (see `PcgStop::JacobiCorrection`).
                    let tol = CG_TOL * self.scale / (1.0 + lam);
                    match pcg(&a, rhs.as_ref().unwrap(), &mut y, PcgOptions::new(PcgStop::JacobiCorrection(tol), budget, a.n())) {
                        Ok(r) => {
                            report.cg_iterations += r.iterations;
                            report.solver = "cg";
                            solved = true;
                        }
                        Err(_) => y.iter_mut().zip(&block.vertices).for_each(|(yk, &v)| *yk = b[v as usize]),
                    }
                }
                if !solved {
                    if rebuild || chol.is_none() {
                        chol = Some(block.cholesky(&a)?);
                    }
                    scratch::keep_vec3(std::mem::replace(&mut y, rhs.take().unwrap()));
                    chol.as_ref().unwrap().solve_points(&mut y)?;
                    report.solver = "cholesky";
                }
                for (k, &v) in block.vertices.iter().enumerate() {
                    sol[v as usize] = y[k];
                }
                scratch::keep_vec3(y);
                if let Some(rhs) = rhs {
                    scratch::keep_vec3(rhs);
                }
                scratch::keep_f64(std::mem::take(&mut a.values));
                lap(3, &mut self.seconds);
            }
            report.free_vertices = block.vertices.len() + report.boundary_vertices;

            self.apply_step(&mut x, &sol, &block.vertices, &b_free, params, (centroid, v0))?;
            scratch::keep_vec3(b);
            scratch::keep_vec3(sol);
            report.iterations = it + 1;
            lap(4, &mut self.seconds);
        }
        report.volume_after = signed_volume(&self.mesh, &x, centroid);
        lap(4, &mut self.seconds);
        Ok((x, report))
    }

    /// The operator assembled at `x` with `mass`: the kept one when it was assembled from the
    /// same positions (bit for bit) and mass, so calls that change only `lambda_factor` (a TQ
    /// step's λ slider, a redo-panel tweak) skip the assembly — the part of a mild-λ smooth that
    /// does not depend on λ (~¾ of it at 358k vertices, docs/smooth.md). Assembly is a pure
    /// function of the positions, so the result is bit-identical to a fresh assembly whatever
    /// came before. `with_mass`: assemble the mass too (the normalized operator never reads it;
    /// a kept operator with its mass serves a call without). `keep`: remember this one (the first
    /// step of a call; later iterations start from moved positions). Costs one operator (values and mass, ~2× the pattern's indices)
    /// and a copy of the positions while the Smoother lives.
    fn operator_at(&mut self, x: &[Vec3], mass: MassKind, with_mass: bool, keep: bool) -> Result<Arc<Laplacian>> {
        if let Some(k) = &self.kept_operator {
            let same =
                k.positions.len() == x.len() && k.positions.iter().zip(x).all(|(a, b)| (0..3).all(|c| a[c].to_bits() == b[c].to_bits()));
            if k.mass == mass && (k.with_mass || !with_mass) && same {
                return Ok(k.op.clone());
            }
        }
        if keep {
            self.kept_operator = None; // freed before the new one is made
        }
        let op = Arc::new(self.assembler.assemble_with(&self.mesh, x, mass, with_mass)?);
        if keep {
            self.kept_operator =
                Some(KeptOperator { positions: try_to_vec(x, "the kept operator's positions")?, mass, with_mass, op: op.clone() });
        }
        Ok(op)
    }

    /// Stage 1 of a step: solves the boundary curve of `b` (the positions the step starts from)
    /// into `sol` (its free boundary vertices); `b_free` enters as the boundary vertices that
    /// may move and leaves as those that did. Returns their number, or `None` when none moved.
    /// The factor is kept in `chol` and re-made when `refactor` (a new operator) or absent.
    #[allow(clippy::too_many_arguments)]
    fn boundary_stage(
        &self,
        b: &[Vec3],
        w: &[f64],
        lam_b: f64,
        b_free: &mut [bool],
        sol: &mut [Vec3],
        refactor: bool,
        chol: &mut Option<Cholesky>,
    ) -> Result<Option<usize>> {
        let Some((bblock, a, mut y)) = self.boundary_system(b, w, lam_b, b_free)? else {
            return Ok(None);
        };
        if refactor || chol.is_none() {
            *chol = Some(Cholesky::new(&a, CholeskyOptions::default())?);
        }
        chol.as_ref().unwrap().solve_points(&mut y)?;
        for (k, &v) in bblock.vertices.iter().enumerate() {
            sol[v as usize] = y[k];
        }
        Ok(Some(bblock.vertices.len()))
    }

    /// Set-up of stage 2: the row scale of `l` (`D` or `M`) and the interior block of the
    /// vertices of `interior_free` whose rows can move.
    fn interior_setup(&mut self, l: &Laplacian, interior_free: &[bool], normalized: bool) -> Result<(Vec<f64>, Arc<Block>)> {
        let (d, usable) = row_scale(l, normalized)?;
        let i_free = try_collect(interior_free.iter().zip(&usable).map(|(&f, &u)| f && u), "the free-vertex flags")?;
        let block = self.interior_block(l, &i_free)?;
        Ok((d, block))
    }

    /// Applies a solved step to `x`: the interior vertices move by `sign(λ) (sol − x)`, the
    /// free boundary vertices by `sign(λ_border) (sol − x)`, only on the enabled axes; then the
    /// volume is restored about `reference` (centroid, volume) when asked.
    fn apply_step(
        &self,
        x: &mut [Vec3],
        sol: &[Vec3],
        interior: &[u32],
        b_free: &[bool],
        params: &SmoothParams,
        reference: (Vec3, f64),
    ) -> Result<()> {
        let n = x.len();
        let s_in = params.lambda_factor.signum();
        let s_bd = params.lambda_border.signum();
        // The interior vertices are marked, then every vertex steps in parallel (interior and
        // free boundary vertices are disjoint; each vertex's own arithmetic, so the result does
        // not depend on the split).
        let mut moved = try_vec(n, false, "the moved-vertex flags")?;
        for &v in interior {
            moved[v as usize] = true;
        }
        let axes = params.axes;
        let finite = x
            .par_iter_mut()
            .zip(moved.par_iter_mut())
            .zip(sol.par_iter().zip(b_free.par_iter()))
            .with_min_len(4096)
            .map(|((p, m), (&s, &bf))| {
                if *m {
                    step(p, s, s_in, axes);
                } else if bf {
                    *m = true;
                    step(p, s, s_bd, axes);
                }
                p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
            })
            .all(|ok| ok);
        if !finite {
            return Err(Error::solver("the solve produced non-finite positions; the mesh is left unchanged"));
        }
        if params.use_volume_preserve {
            preserve_volume(&self.mesh, x, &moved, &self.has_face, params.axes, reference.0, reference.1)?;
        }
        Ok(())
    }

    /// The interior block for a free mask (cached: families of shapes and repeated calls with
    /// the same selection re-use its symbolic factorisation).
    fn interior_block(&mut self, l: &Laplacian, free: &[bool]) -> Result<Arc<Block>> {
        let mut key: Vec<u32> = crate::util::try_with_capacity(free.iter().filter(|&&f| f).count(), "the free vertices")?;
        key.extend((0..free.len()).filter(|&i| free[i]).map(|i| i as u32));
        if let Some((k, b)) = &self.interior_cache {
            if *k == key {
                return Ok(b.clone());
            }
        }
        let block = Arc::new(build_interior_block(l, &key)?);
        self.interior_cache = Some((key, block.clone()));
        Ok(block)
    }
}

/// One-shot smoothing (see [`Smoother::smooth`]).
pub fn smooth(
    mesh: &Mesh,
    positions: &[Vec3],
    weights: Option<&[f64]>,
    kind: Kind,
    params: &SmoothParams,
    progress: &mut dyn FnMut(Progress) -> bool,
) -> Result<(Vec<Vec3>, SmoothReport)> {
    params.validate()?;
    check_geometry(mesh, positions)?;
    Smoother::new(mesh.clone(), kind)?.smooth(positions, weights, params, progress)
}

fn clamp_weights(weights: Option<&[f64]>, n: usize) -> Result<Vec<f64>> {
    match weights {
        None => try_vec(n, 1.0, "the weights"),
        Some(w) => {
            if w.len() != n {
                return Err(Error::param(format!("{} weights given for {n} vertices", w.len())));
            }
            if let Some(i) = w.iter().position(|x| x.is_nan()) {
                return Err(Error::param(format!("the weight of vertex {i} is NaN")));
            }
            try_collect(w.iter().map(|x| x.clamp(0.0, 1.0)), "the weights")
        }
    }
}

/// Below this many unknowns `Auto` factors (a few milliseconds either way).
const AUTO_CHOLESKY_BELOW: usize = 20_000;

/// Auto solver choice: CG when its estimated cost is below a factorisation's.
fn choose_solver(a: &SymMatrix, cg_its: usize, params: &SmoothParams) -> Solver {
    let n = a.n();
    let its = cg_its as f64;
    let nnz = a.pattern.nnz() as f64;
    // Measured on this machine (2 cores, 2026-12-12, the fused two-pass PCG): one CG iteration
    // on 3 right-hand sides costs 0.7–1.4 ns per stored entry (1.4 at 10k vertices, 0.8 at 90k);
    // the numeric Cholesky factorisation and solve of these systems 7.5 ms at 10k, 22 ms at 22k
    // and ~0.3 s at 1e5 (quad meshes, whose TQLBO rows have 17 entries), about n^1.7. The
    // iteration estimate is ~1.5× pessimistic (17 for 11 at λ = 1), which keeps the choice on
    // the safe side near break-even. A kept factor is re-used across iterations when the
    // operator is not updated.
    let t_cg = its * 1.2e-9 * nnz;
    let t_chol = 0.3 * (n as f64 / 1e5).powf(1.7);
    let solves = if params.update_operator { 1.0 } else { params.iterations as f64 };
    if t_cg * solves < t_chol + solves * 0.1 * t_chol.min(0.5) {
        Solver::ConjugateGradient
    } else {
        Solver::Cholesky
    }
}

#[inline]
fn step(x: &mut Vec3, sol: Vec3, sign: f64, axes: [bool; 3]) {
    for k in 0..3 {
        if axes[k] {
            x[k] += sign * (sol[k] - x[k]);
        }
    }
}
