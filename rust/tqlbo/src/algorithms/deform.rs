// SPDX-License-Identifier: GPL-3.0-or-later
//! Laplacian deformation: bind once, re-solve for moved anchors (thesis ch. 5, eq. 5-2;
//! Sorkine et al. 2004; Blender's LAPLACIANDEFORM modifier by the thesis author).
//!
//! # The problem
//!
//! A [`Binding`] is built from rest positions `x₀` (`#V × 3`), the connectivity and one weight
//! per vertex (a vertex group: weight `> 0` makes the vertex an *anchor*). It records the
//! differential coordinates `δ = L x₀` and factors the least-squares system of eq. 5-2
//!
//! ```text
//!     [ w_l √D L ]        [ w_l √D R(δ) ]
//!     [   W_c    ]  X  ≈  [   W_c C     ]          (#V + #anchors rows, #V × 3 unknowns)
//! ```
//!
//! once. [`Binding::solve`] takes the anchors' new positions `C` and re-uses the factor: a
//! pose costs a pair of triangular solves per iteration, never a factorisation (Blender's
//! modifier refactors the whole system every time an anchor moves). Between iterations each
//! `δᵢ` is rotated by a rotation `Rᵢ` estimated from the previous solution, so details turn
//! with the surface instead of staying aligned with the world axes.
//!
//! # Choices and why
//!
//! * **Which energy** ([`Options::energy`]). [`Energy::Arap`] (default): as-rigid-as-possible,
//!   spokes and rims, TQLBO-extended to polygons — its weights, local step and factor live in
//!   [`super::arap`]; the binding only dispatches to it (`bind_arap`, `solve_displacement`,
//!   the first and per-iteration right-hand sides in `solve_from`, `rotations`) and shares the
//!   rest (roles, displacement unknowns, hard-anchor columns, guidance, Anderson acceleration).
//!   [`Energy::Laplacian`]: the rotated differential coordinates of eq. 5-2 described below.
//!   The default was chosen by the quality table of docs/deform.md (lower p99 edge strain on
//!   every bend, cheaper factor).
//! * **Which `L`.** The stiffness `C` of the selected operator (TQLBO by default), no mass:
//!   `Cᵢ·x` is the *integrated* mean-curvature normal, in units of length like the anchor rows,
//!   so the balance between Laplacian and soft-anchor rows does not depend on the model's scale,
//!   and tiny or zero-area vertices cannot blow up a row (`M⁻¹C` divides by the vertex area).
//!   Row weighting is a family `D = diag(d)`: [`RowWeighting::Stiffness`] (`d = 1`, Blender's
//!   choice) or [`RowWeighting::Area`] (`dᵢ = M̄ / Mᵢ`, which makes `Σ dᵢ |(Cx)ᵢ − δᵢ|²` the
//!   mesh-independent `∫|Δx − Δx₀|² dA` scaled to length units; use it on meshes whose density
//!   varies a lot). `M⁻¹C` itself would be `dᵢ = (M̄/Mᵢ)²`: it over-weights dense regions and is
//!   not offered.
//! * **Normal equations + Cholesky**, with a sparse QR fallback. `AᵀA = w_l² Cᵀ D C (+ W_c²)` is
//!   symmetric positive definite when every connected part has an anchor; LLᵀ is 2–3× cheaper
//!   than QR and its solves are two triangular sweeps. Squaring the condition number is the
//!   price: at bind a solve is checked on a known answer (`K z = b`, pseudo-random `z`) and if the
//!   relative error exceeds [`ACCURACY_LIMIT`] (or Cholesky fails) the binding switches to the QR
//!   of `A` itself ([`Method`] says which one was used).
//! * **Displacements, not positions.** The unknown is `u = X − x₀ − t̄`, where `t̄` is the mean
//!   anchor displacement, so the right-hand side is exactly zero for a pure translation or an
//!   unchanged pose: those come out exact to rounding (≤ 1e-15 relative), independent of the
//!   system's conditioning.
//! * **Hard anchors** (default, [`AnchorMode::Hard`]) are eliminated: only the free block
//!   `(Cᵀ D C)_FF` is factored (smaller, and anchors land exactly where the artist put them).
//!   **Soft anchors** ([`AnchorMode::Soft`]) are weighted rows `s·wᵥ (xᵥ − cᵥ)` as in the
//!   thesis and in Blender (Blender uses `s = 1` and ignores the weight's value).
//! * **Rotations.** Two estimators, both giving a rotation `Rᵢ` per vertex from the previous
//!   solution ([`Rotation`]):
//!   - [`Rotation::TangentEdge`] — Blender's: a frame from the vertex normal and the neighbour
//!     edge that is "most tangent" at rest, rebuilt on the deformed surface;
//!   - [`Rotation::BestFit`] — the local step of as-rigid-as-possible (Sorkine & Alexa 2007):
//!     `Rᵢ = argmax tr(Rᵀ Sᵢ)` over rotations, `Sᵢ = Σⱼ eᵢⱼ e⁰ᵢⱼᵀ/|e⁰ᵢⱼ|² + nᵢ n⁰ᵢᵀ`, the
//!     rotation factor of the polar decomposition of the 3×3 covariance (scaled Newton
//!     iteration, eight matrices at a time in SIMD lanes; the eigen route with the determinant
//!     fixed for reflections and rank-2 rings).
//!
//!   The default is [`Rotation::BestFit`], chosen by `rotation_estimators_compared` in
//!   `tests/deform.rs`: the two agree within ~1 % on a clean bend (cactus, 70°: |δ| change
//!   0.0549 vs 0.0555) and on rigid rotations, and the best fit is better where one edge is a
//!   poor witness of its ring's rotation — a jittered cactus (0.0205 vs 0.0211) and a strongly
//!   sheared in-plane bend of a polygon patch (corner angles change 0.166 vs 0.183 rad). It
//!   costs ~65 ns more per vertex and iteration.
//! * **Starting the iterations well.** The plain iteration "solve, rotate δ, solve" converges
//!   slowly (linearly, ~0.97 per step for a rigid 69° turn of the cactus; Blender runs one or a
//!   few steps). Two measures, both default:
//!   - *rotation guidance*: each connected group of anchors gets its rigid best fit (Kabsch),
//!     and the first solve already rotates every `δᵢ` by the blend of the group rotations with
//!     the groups' biharmonic weights (computed once at bind with the kept factor; in the
//!     spirit of Zayer et al. 2005, "Harmonic guidance"). Rigid motions of the anchors then come
//!     out exact without any iteration, also on open meshes where the iteration stalls;
//!   - *Anderson acceleration* (memory 5) of the fixed-point iteration on the displacements:
//!     16 iterations reach 1.4e-4 of the diagonal where plain iterations stay at 1.4e-2.
//!
//!   [`Binding::solve_from`] also takes a previous pose as a warm start: an interactive session
//!   re-solves once per update and converges over a few updates.
//! * **Our own triangular solves.** faer computes the AMD ordering and the supernodal numeric
//!   factor; the solves with three right-hand sides are ours (`Llt`): the supernodal tree is
//!   cut into independent subtrees swept in parallel, and the per-supernode kernels work on the
//!   three coordinates at once with AVX-512/AVX2 dispatch. A pose is never refactored.
//! * **Degenerate and loose vertices.** A vertex without faces that is not an anchor stays where
//!   it was. A vertex all of whose faces are degenerate has an empty Laplacian row: it is not an
//!   unknown but *follows* its neighbours (moves by the mean displacement of its already placed
//!   neighbours, in breadth-first order).
//! * **Errors before work.** No anchors, every vertex an anchor, a connected part without an
//!   anchor, non-finite data or wrong lengths are [`Error`]s with counts and a vertex to look at;
//!   nothing is factored then.
//!
//! The binding is `Send + Sync` (the factor is plain data) and never changes after it is built;
//! [`Binding::solve`] takes `&self`, so one binding can serve several threads.

// Index loops mirror the formulas (3×3 blocks, CSR rows, SIMD lanes), and `!(x > y)` is how
// NaN is treated as a failure throughout.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use std::collections::VecDeque;

use faer::sparse::Triplet;
use rayon::prelude::*;

use super::arap::Arap;
pub use super::arap::Energy;
use crate::error::{Error, Result};
use crate::geometry::mat3::{add_outer, mat_mul_bt, mat_vec, outer};
use crate::geometry::{add, best_rotations_in_place, cross, dot, norm, norm2, scale, sub, sym3_eigen, Vec3, IDENTITY};
pub use crate::geometry::{best_rotation, Mat3};
use crate::mesh::{check_geometry, check_positions, unit_vertex_normals, Mesh, VertexFaces};
use crate::operators::{Assembler, Kind, MassKind, PairLayout, Pattern};
use crate::solve::{normal_eq, Anderson, Cholesky, CholeskyOptions, LeastSquares, SymMatrix};

/// Largest relative error of the bind-time check solve before the QR fallback is used.
pub const ACCURACY_LIMIT: f64 = 1e-6;

/// The accepted range of the deform scale factors: `laplacian_weight`, the soft anchors'
/// `strength` and every anchor weight (at most; weights ≤ 0 mark non-anchors).
///
/// They enter the normal equations squared (`w_l² CᵀDC + (s·w)²`), so magnitudes beyond
/// ~1e77 overflow to infinity and the solve returns NaN (issue 15: `strength = 1e160` gave 486
/// NaN vertices, `laplacian_weight = 1e300` 396). Only the ratio of the Laplacian rows to the
/// anchor rows matters to the result, and beyond ratios of ~1e8 the squared system has lost
/// every digit anyway; `[1e-12, 1e12]` keeps every product far from overflow and underflow with
/// room for the tests' deliberately ill-conditioned 1e-9 strengths (caught by the check solve).
pub const SCALE_FACTOR_RANGE: (f64, f64) = (1e-12, 1e12);

/// Refuses a scale factor outside [`SCALE_FACTOR_RANGE`], by name.
fn check_scale_factor(name: &str, v: f64) -> Result<()> {
    let (lo, hi) = SCALE_FACTOR_RANGE;
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Error::param(format!("{name} must be between {lo:e} and {hi:e}, got {v}")))
    }
}

/// The solve's positions, or [`Error::Solver`] if any is not finite: a pose with NaN must never
/// reach the caller.
fn finite_positions(x: Vec<Vec3>) -> Result<Vec<Vec3>> {
    match x.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        None => Ok(x),
        Some(v) => Err(Error::solver(format!(
            "the deform solve gave a non-finite position (vertex {v}): the system is too badly scaled; \
             bring laplacian_weight, strength and the anchor weights closer to 1"
        ))),
    }
}

/// Rotation guidance is skipped when the anchors form more connected groups than this.
pub const MAX_GUIDANCE_GROUPS: usize = 12;

/// Number of previous iterates Anderson acceleration combines.
const ANDERSON_MEMORY: usize = 5;

/// Rows per parallel task.
const CHUNK: usize = 1024;

/// Vertices per parallel task of the vectorised polar decompositions.
pub(crate) const POLAR_CHUNK: usize = 512;

const NONE: u32 = u32::MAX;

/// How anchors enter the system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnchorMode {
    /// Anchors are exactly at their targets (eliminated unknowns).
    Hard,
    /// Anchors are least-squares rows of weight `strength · weight` (`strength` within
    /// [`SCALE_FACTOR_RANGE`]).
    Soft { strength: f64 },
}

/// How each differential coordinate is rotated between iterations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rotation {
    /// No rotation (iterations then change nothing).
    None,
    /// Blender's frame from the normal and the "most tangent" rest edge.
    TangentEdge,
    /// Per-vertex best-fit rotation of the one-ring (ARAP local step).
    BestFit,
}

impl Rotation {
    /// Parses `"none"`, `"tangent_edge"` or `"best_fit"`.
    pub fn parse(s: &str) -> Result<Rotation> {
        match s {
            "none" => Ok(Rotation::None),
            "tangent_edge" => Ok(Rotation::TangentEdge),
            "best_fit" => Ok(Rotation::BestFit),
            _ => Err(Error::param(format!("unknown rotation {s:?}: expected \"best_fit\", \"tangent_edge\" or \"none\""))),
        }
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            Rotation::None => "none",
            Rotation::TangentEdge => "tangent_edge",
            Rotation::BestFit => "best_fit",
        }
    }
}

/// Weights of the Laplacian rows (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowWeighting {
    /// `d = 1`: rows of the stiffness matrix (Blender).
    Stiffness,
    /// `dᵢ = M̄ / Mᵢ`: the area-consistent energy `∫|Δx − Δx₀|² dA`.
    Area,
}

impl RowWeighting {
    /// Parses `"stiffness"` or `"area"`.
    pub fn parse(s: &str) -> Result<RowWeighting> {
        match s {
            "stiffness" => Ok(RowWeighting::Stiffness),
            "area" => Ok(RowWeighting::Area),
            _ => Err(Error::param(format!("unknown row weighting {s:?}: expected \"stiffness\" or \"area\""))),
        }
    }
}

/// Which factorisation to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverChoice {
    /// Cholesky of the normal equations, QR if that is inaccurate.
    Auto,
    /// Cholesky only (fails instead of falling back).
    Cholesky,
    /// Sparse QR of the least-squares matrix.
    Qr,
}

impl SolverChoice {
    /// Parses `"auto"`, `"cholesky"` or `"qr"`.
    pub fn parse(s: &str) -> Result<SolverChoice> {
        match s {
            "auto" => Ok(SolverChoice::Auto),
            "cholesky" => Ok(SolverChoice::Cholesky),
            "qr" => Ok(SolverChoice::Qr),
            _ => Err(Error::param(format!("unknown solver {s:?}: expected \"auto\", \"cholesky\" or \"qr\""))),
        }
    }
}

/// The factorisation a binding uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Cholesky,
    Qr,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Cholesky => "cholesky",
            Method::Qr => "qr",
        }
    }
}

/// Options of [`Binding::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The Laplacian (default [`Kind::Tqlbo`]).
    pub kind: Kind,
    /// Hard (default) or soft anchors.
    pub anchors: AnchorMode,
    /// `w_l`, the weight of the Laplacian rows against soft anchors (default 1; within
    /// [`SCALE_FACTOR_RANGE`]).
    pub laplacian_weight: f64,
    /// The rotation estimator (default [`Rotation::BestFit`]).
    pub rotation: Rotation,
    /// Row weighting (default [`RowWeighting::Stiffness`]).
    pub weighting: RowWeighting,
    /// Factorisation (default [`SolverChoice::Auto`]).
    pub solver: SolverChoice,
    /// Anderson acceleration of the rotation iterations (default on).
    pub accelerate: bool,
    /// Start the rotations from the anchor groups' rigid fits (default on).
    pub guidance: bool,
    /// The energy (default [`Energy::Arap`], chosen by the quality table of docs/deform.md; see
    /// [`super::arap`]). `kind`, `rotation` and `weighting` apply to [`Energy::Laplacian`] only.
    pub energy: Energy,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            kind: Kind::Tqlbo,
            anchors: AnchorMode::Hard,
            laplacian_weight: 1.0,
            rotation: Rotation::BestFit,
            weighting: RowWeighting::Stiffness,
            solver: SolverChoice::Auto,
            accelerate: true,
            guidance: true,
            energy: Energy::Arap,
        }
    }
}

/// What happened at bind (for reports and benchmarks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BindInfo {
    pub method: Method,
    /// Number of unknown vertices (rows of the factored matrix).
    pub unknowns: usize,
    /// Stored entries of the normal matrix `AᵀA` (0 with a forced QR).
    pub matrix_nnz: usize,
    /// Entries of the Cholesky factor (0 when Cholesky was not attempted).
    pub factor_nnz: usize,
    /// Relative error of the bind-time check solve of the Cholesky factor (NaN if it failed).
    pub check_error: f64,
    /// Anchor groups used for rotation guidance (0: none).
    pub anchor_groups: usize,
    /// Wall time of the bind phases: operator and rest data, normal matrix, factorisation
    /// (ordering + numeric; QR when used), check solve.
    pub seconds: [f64; 4],
}

/// Role of each vertex in the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Anchor,
    Free,
    Follower,
    Loose,
}

enum Factor {
    /// Only between the struct's construction and [`Binding::factorise`].
    Pending,
    Cholesky(Cholesky),
    Qr(LeastSquares),
}

/// A bound mesh: rest data and a kept factorisation. See the module documentation.
pub struct Binding {
    opts: Options,
    n: usize,
    n_faces: usize,
    n_corners: usize,
    hash: u64,
    rest: Vec<Vec3>,
    /// The bound connectivity (for normals).
    mesh: Mesh<'static>,
    anchors: Vec<u32>,
    anchor_w: Vec<f64>,
    roles: Vec<Role>,
    /// Vertex → unknown index (or NONE); unknown → vertex.
    unknown_of: Vec<u32>,
    unknowns: Vec<u32>,
    /// Followers in placement order, each with the neighbours it averages.
    follow_order: Vec<u32>,
    follow_ptr: Vec<u32>,
    follow_src: Vec<u32>,
    /// The operator `C` and the row weights `w_l² dᵢ`.
    lap: SymMatrix,
    row_w: Vec<f64>,
    /// Soft anchor row weights squared (`(s wᵥ)²`), per anchor.
    soft_w2: Vec<f64>,
    delta: Vec<Vec3>,
    /// Edge neighbours (CSR) for rotations.
    nb_ptr: Vec<u32>,
    nb_idx: Vec<u32>,
    /// Rest edge of each neighbour entry divided by its squared length (`e⁰/|e⁰|²`, zero for
    /// zero-length edges): the best-fit covariance is `Σ (xⱼ − xᵢ) ⊗ this`.
    nb_w: Vec<Vec3>,
    /// Vertex → faces (CSR) for normals.
    vf: VertexFaces,
    rest_normals: Vec<Vec3>,
    /// Tangent-edge estimator: the chosen neighbour and the rest frame (columns n, t, n×t).
    tangent_nb: Vec<u32>,
    rest_frames: Vec<Mat3>,
    factor: Factor,
    /// Rotation guidance from the anchor groups (None: too many groups or disabled).
    guidance: Option<Guidance>,
    /// The ARAP energy's data and factor (`Energy::Arap`; `factor` then stays `Pending`).
    arap: Option<Arap>,
    info: BindInfo,
}

/// Anchor groups and their biharmonic weights (see [`Binding::build_guidance`]).
struct Guidance {
    n_groups: usize,
    /// Anchor indices (into `Binding::anchors`) of each group, CSR.
    member_ptr: Vec<u32>,
    members: Vec<u32>,
    /// `#V × n_groups`, row-major.
    weights: Vec<f64>,
}

// The factor holds only owned plain data (Vec, Arc); keep the guarantee checked.
const _: () = {
    const fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Binding>();
};

impl std::fmt::Debug for Binding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Binding")
            .field("vertices", &self.n)
            .field("faces", &self.n_faces)
            .field("anchors", &self.anchors.len())
            .field("options", &self.opts)
            .field("info", &self.info)
            .finish()
    }
}

impl Binding {
    /// Binds `mesh` at rest positions `positions` with one anchor weight per vertex
    /// (`> 0`: anchor). Fails with a clear message (and does no factorisation) when there is
    /// no anchor, every vertex is an anchor, or a connected part has no anchor.
    pub fn new(mesh: &Mesh, positions: &[Vec3], anchor_weights: &[f64], opts: Options) -> Result<Binding> {
        check_geometry(mesh, positions)?;
        let n = mesh.n_vertices();
        if anchor_weights.len() != n {
            return Err(Error::param(format!("{} anchor weights given for a mesh of {n} vertices", anchor_weights.len())));
        }
        if let Some(v) = anchor_weights.iter().position(|w| !w.is_finite()) {
            return Err(Error::param(format!("anchor weight of vertex {v} is not finite ({})", anchor_weights[v])));
        }
        if let Some(v) = anchor_weights.iter().position(|&w| w > SCALE_FACTOR_RANGE.1) {
            return Err(Error::param(format!(
                "anchor weight of vertex {v} is {}: anchor weights must be at most {:e}",
                anchor_weights[v], SCALE_FACTOR_RANGE.1
            )));
        }
        if !(opts.laplacian_weight.is_finite() && opts.laplacian_weight > 0.0) {
            return Err(Error::param(format!("laplacian_weight must be positive and finite, got {}", opts.laplacian_weight)));
        }
        check_scale_factor("laplacian_weight", opts.laplacian_weight)?;
        if let AnchorMode::Soft { strength } = opts.anchors {
            if !(strength.is_finite() && strength > 0.0) {
                return Err(Error::param(format!("soft anchor strength must be positive and finite, got {strength}")));
            }
            check_scale_factor("soft anchor strength", strength)?;
        }
        let anchors: Vec<u32> = (0..n as u32).filter(|&v| anchor_weights[v as usize] > 0.0).collect();
        if anchors.is_empty() {
            return Err(Error::param(
                "no anchors: give at least one vertex an anchor weight above 0 (assign vertices to the anchor vertex group)",
            ));
        }
        // ARAP has its own weights, the TQLBO fans (its global matrix is the TQLBO stiffness);
        // `kind`, like `rotation` and `weighting`, only selects the Laplacian energy's.
        let mut opts = opts;
        if opts.energy == Energy::Arap {
            opts.kind = Kind::Tqlbo;
        }
        let n_faces = mesh.n_faces();
        if n_faces == 0 {
            return Err(Error::mesh("the mesh has no faces: nothing to deform"));
        }

        // Operator, its row weights and the differential coordinates.
        let clock = std::time::Instant::now();
        let asm = Assembler::new(mesh, opts.kind)?;
        let lap = asm.assemble(mesh, positions, MassKind::Ring)?;
        let (pattern, lap_values, mass) = lap.into_parts();
        let lap = SymMatrix { pattern: pattern.sym_pattern(), values: lap_values };
        drop((pattern, asm));
        let mut delta = vec![[0.0; 3]; n];
        lap.mul_points(positions, &mut delta);

        // Roles.
        let mut has_face = vec![false; n];
        for &v in mesh.corner_verts() {
            has_face[v as usize] = true;
        }
        let row_scale: Vec<f64> = lap.diagonal().iter().map(|d| -d).collect();
        let roles: Vec<Role> = (0..n)
            .map(|v| {
                if anchor_weights[v] > 0.0 {
                    Role::Anchor
                } else if !has_face[v] {
                    Role::Loose
                } else if row_scale[v] > 0.0 {
                    Role::Free
                } else {
                    Role::Follower
                }
            })
            .collect();
        let n_free = roles.iter().filter(|&&r| r == Role::Free).count();
        let n_follow = roles.iter().filter(|&&r| r == Role::Follower).count();
        if n_free + n_follow == 0 {
            return Err(Error::param(format!(
                "every vertex with faces is an anchor ({} anchors of {n} vertices): nothing is left to deform; \
                 remove some vertices from the anchor group",
                anchors.len()
            )));
        }
        check_components(&lap, &roles, &row_scale)?;
        let (follow_order, follow_ptr, follow_src) = follower_order(mesh, &roles)?;

        // Row weights.
        let wl2 = opts.laplacian_weight * opts.laplacian_weight;
        let row_w: Vec<f64> = match opts.weighting {
            RowWeighting::Stiffness => vec![wl2; n],
            RowWeighting::Area => {
                let active: Vec<f64> = mass.iter().copied().filter(|&m| m > 0.0).collect();
                let mean = active.iter().sum::<f64>() / active.len().max(1) as f64;
                mass.iter().map(|&m| if m > 0.0 { wl2 * mean / m } else { 0.0 }).collect()
            }
        };

        // Unknowns.
        let is_unknown = |r: Role| match opts.anchors {
            AnchorMode::Hard => r == Role::Free,
            AnchorMode::Soft { .. } => r == Role::Free || r == Role::Anchor,
        };
        let mut unknown_of = vec![NONE; n];
        let mut unknowns = Vec::new();
        for v in 0..n {
            if is_unknown(roles[v]) {
                unknown_of[v] = unknowns.len() as u32;
                unknowns.push(v as u32);
            }
        }
        let anchor_w: Vec<f64> = anchors.iter().map(|&a| anchor_weights[a as usize]).collect();
        let soft_w2: Vec<f64> = match opts.anchors {
            AnchorMode::Hard => Vec::new(),
            AnchorMode::Soft { strength } => anchor_w.iter().map(|w| (strength * w).powi(2)).collect(),
        };

        // Rotation data.
        let edges = Pattern::new(mesh, PairLayout::Edges)?;
        let (nb_ptr, nb_idx) = neighbours(&edges);
        let nb_w: Vec<Vec3> = (0..n)
            .into_par_iter()
            .flat_map_iter(|i| {
                let (nb_idx, positions) = (&nb_idx, positions);
                (nb_ptr[i] as usize..nb_ptr[i + 1] as usize).map(move |e| {
                    let e0 = sub(positions[nb_idx[e] as usize], positions[i]);
                    let l2 = norm2(e0);
                    if l2 > 0.0 {
                        scale(e0, 1.0 / l2)
                    } else {
                        [0.0; 3]
                    }
                })
            })
            .collect();
        drop(edges);
        let vf = mesh.vertex_faces();
        let rest_normals = unit_vertex_normals(mesh, &vf, positions);
        let (tangent_nb, rest_frames) = if opts.rotation == Rotation::TangentEdge {
            tangent_frames(positions, &rest_normals, &nb_ptr, &nb_idx)
        } else {
            (Vec::new(), Vec::new())
        };

        let mut b = Binding {
            opts,
            n,
            n_faces,
            n_corners: mesh.n_corners(),
            hash: mesh.connectivity_hash(),
            rest: positions.to_vec(),
            mesh: mesh.clone().into_owned(),
            anchors,
            anchor_w,
            roles,
            unknown_of,
            unknowns,
            follow_order,
            follow_ptr,
            follow_src,
            lap,
            row_w,
            soft_w2,
            delta,
            nb_ptr,
            nb_idx,
            nb_w,
            vf,
            rest_normals,
            tangent_nb,
            rest_frames,
            factor: Factor::Pending,
            guidance: None,
            arap: None,
            info: BindInfo {
                method: Method::Qr,
                unknowns: 0,
                matrix_nnz: 0,
                factor_nnz: 0,
                check_error: f64::NAN,
                anchor_groups: 0,
                seconds: [0.0; 4],
            },
        };
        b.info.unknowns = b.unknowns.len();
        b.info.seconds[0] = clock.elapsed().as_secs_f64();
        if b.opts.energy == Energy::Arap {
            b.bind_arap(mesh)?;
        } else {
            b.factorise()?;
        }
        if (b.opts.rotation != Rotation::None || b.opts.energy == Energy::Arap) && b.opts.guidance {
            let clock = std::time::Instant::now();
            b.build_guidance();
            b.info.seconds[3] += clock.elapsed().as_secs_f64();
        }
        b.info.anchor_groups = b.guidance.as_ref().map_or(0, |g| g.n_groups);
        Ok(b)
    }

    /// [`Energy::Arap`]: the energy's rest data and the factor of its global step.
    fn bind_arap(&mut self, mesh: &Mesh) -> Result<()> {
        let clock = std::time::Instant::now();
        let soft: Vec<(u32, f64)> = self.soft_w2.iter().zip(&self.anchors).map(|(&w2, &v)| (v, w2)).collect();
        let a = Arap::new(mesh, &self.rest, &self.lap, &self.unknown_of, &self.unknowns, &soft, self.opts.laplacian_weight)?;
        self.info.method = Method::Cholesky;
        self.info.matrix_nnz = a.matrix_nnz;
        self.info.factor_nnz = a.factor_nnz;
        self.info.check_error = a.check_error;
        self.info.seconds[2] = clock.elapsed().as_secs_f64();
        self.arap = Some(a);
        Ok(())
    }

    fn factorise(&mut self) -> Result<()> {
        let choice = self.opts.solver;
        if choice != SolverChoice::Qr {
            let clock = std::time::Instant::now();
            let k = self.normal_matrix();
            self.info.matrix_nnz = k.values.len();
            self.info.seconds[1] = clock.elapsed().as_secs_f64();
            let clock = std::time::Instant::now();
            let llt = Cholesky::new(&k, CholeskyOptions::solve_many());
            self.info.seconds[2] = clock.elapsed().as_secs_f64();
            match llt {
                Ok(ch) => {
                    self.info.factor_nnz = ch.factor_nnz();
                    let clock = std::time::Instant::now();
                    let err = check_solve(&k, &ch);
                    self.info.seconds[3] = clock.elapsed().as_secs_f64();
                    self.info.check_error = err;
                    if !err.is_finite() {
                        // Overflow or NaN in the factor: QR on the same numbers would not fare better.
                        return Err(Error::solver(
                            "the Cholesky factor's check solve is not finite: the system is too badly scaled \
                             (bring laplacian_weight, strength and the anchor weights closer to 1)",
                        ));
                    }
                    if err <= ACCURACY_LIMIT || choice == SolverChoice::Cholesky {
                        self.factor = Factor::Cholesky(ch);
                        self.info.method = Method::Cholesky;
                        return Ok(());
                    }
                }
                Err(e) => {
                    if choice == SolverChoice::Cholesky {
                        return Err(e);
                    }
                }
            }
        }
        let clock = std::time::Instant::now();
        self.factor = Factor::Qr(self.lstsq_factor()?);
        self.info.method = Method::Qr;
        self.info.seconds[2] += clock.elapsed().as_secs_f64();
        Ok(())
    }

    /// `K = (Cᵀ D C)_UU (+ soft anchor weights on the diagonal)` on the unknowns `U`
    /// ([`normal_eq::restricted_product`]).
    fn normal_matrix(&self) -> SymMatrix {
        let mut k = normal_eq::restricted_product(&self.lap, &self.row_w, &self.unknowns, &self.unknown_of);
        if let AnchorMode::Soft { .. } = self.opts.anchors {
            for (a, &v) in self.anchors.iter().enumerate() {
                let u = self.unknown_of[v as usize];
                if u != NONE {
                    k.add_diag(u as usize, self.soft_w2[a]);
                }
            }
        }
        k
    }

    /// The QR of `A = [√(w_l² D) C_·U ; √W² on the soft anchors]`, `(#V + #soft rows) × #U`.
    fn lstsq_factor(&self) -> Result<LeastSquares> {
        let p = &*self.lap.pattern;
        let (rp, ci) = (&p.col_ptr, &p.row_idx);
        let sq: Vec<f64> = self.row_w.iter().map(|w| w.sqrt()).collect();
        let mut trip = Vec::new();
        for (u, &v) in self.unknowns.iter().enumerate() {
            let v = v as usize;
            // Column v of C = row v (symmetric).
            for e in rp[v] as usize..rp[v + 1] as usize {
                let i = ci[e] as usize;
                let val = self.lap.values[e] * sq[i];
                if val != 0.0 {
                    trip.push(Triplet::new(i as u32, u as u32, val));
                }
            }
        }
        let mut nrows = self.n;
        if let AnchorMode::Soft { .. } = self.opts.anchors {
            for (a, &v) in self.anchors.iter().enumerate() {
                let u = self.unknown_of[v as usize];
                trip.push(Triplet::new((self.n + a) as u32, u, self.soft_w2[a].sqrt()));
            }
            nrows += self.anchors.len();
        }
        LeastSquares::new(nrows, self.unknowns.len(), &trip)
    }

    /// `#V`.
    pub fn n_vertices(&self) -> usize {
        self.n
    }
    /// `#F`.
    pub fn n_faces(&self) -> usize {
        self.n_faces
    }
    /// `#C`.
    pub fn n_corners(&self) -> usize {
        self.n_corners
    }
    /// [`Mesh::connectivity_hash`] of the bound mesh.
    pub fn connectivity_hash(&self) -> u64 {
        self.hash
    }
    /// The anchor vertices, ascending.
    pub fn anchors(&self) -> &[u32] {
        &self.anchors
    }
    /// The rest positions.
    pub fn rest_positions(&self) -> &[Vec3] {
        &self.rest
    }
    /// The differential coordinates `δ = C x₀` (rest).
    pub fn differential_coordinates(&self) -> &[Vec3] {
        &self.delta
    }
    /// The options the binding was built with.
    pub fn options(&self) -> &Options {
        &self.opts
    }
    /// Bind-time facts.
    pub fn info(&self) -> &BindInfo {
        &self.info
    }

    /// Checks that `mesh` is the bound topology (vertex, face and corner counts and the
    /// connectivity hash); the message names what changed.
    pub fn check_topology(&self, mesh: &Mesh) -> Result<()> {
        let (n, f, c, h) = (mesh.n_vertices(), mesh.n_faces(), mesh.n_corners(), mesh.connectivity_hash());
        if n == self.n && f == self.n_faces && c == self.n_corners && h == self.hash {
            return Ok(());
        }
        let mut what = Vec::new();
        if n != self.n {
            what.push(format!("vertices {} → {n}", self.n));
        }
        if f != self.n_faces {
            what.push(format!("faces {} → {f}", self.n_faces));
        }
        if c != self.n_corners {
            what.push(format!("corners {} → {c}", self.n_corners));
        }
        if what.is_empty() {
            what.push(format!(
                "same counts ({n} vertices, {f} faces, {c} corners) but different faces (connectivity hash {:016x} → {h:016x})",
                self.hash
            ));
        }
        Err(Error::mesh(format!("the mesh topology changed since bind ({}); bind again", what.join(", "))))
    }

    /// Positions of the whole mesh for new anchor positions (`#anchors`, in the order of
    /// [`Binding::anchors`]), with `iterations` rotation updates after the first solve.
    pub fn solve(&self, targets: &[Vec3], iterations: usize) -> Result<Vec<Vec3>> {
        self.solve_from(targets, iterations, None)
    }

    /// Like [`Binding::solve`], but when `guess` (`#V` positions, e.g. the previous pose) is
    /// given the first solve already uses rotations estimated from it: in an interactive
    /// session one solve per update then refines the pose continuously.
    pub fn solve_from(&self, targets: &[Vec3], iterations: usize, guess: Option<&[Vec3]>) -> Result<Vec<Vec3>> {
        let na = self.anchors.len();
        if targets.len() != na {
            return Err(Error::param(format!("{} anchor positions given for {na} anchors", targets.len())));
        }
        check_positions(targets).map_err(|e| Error::param(format!("anchor positions: {e}")))?;
        if let Some(g) = guess {
            if g.len() != self.n {
                return Err(Error::param(format!("guess has {} positions for a mesh of {} vertices", g.len(), self.n)));
            }
            check_positions(g).map_err(|e| Error::param(format!("guess: {e}")))?;
        }
        if iterations > 1000 {
            return Err(Error::param(format!("iterations must be at most 1000, got {iterations}")));
        }

        // Anchor displacements and their weighted mean.
        let disp: Vec<Vec3> = self.anchors.iter().zip(targets).map(|(&a, t)| sub(*t, self.rest[a as usize])).collect();
        let wsum: f64 = self.anchor_w.iter().sum();
        let mut tbar = [0.0; 3];
        for (d, w) in disp.iter().zip(&self.anchor_w) {
            tbar = add(tbar, scale(*d, *w));
        }
        tbar = scale(tbar, 1.0 / wsum);
        let rel: Vec<Vec3> = disp.iter().map(|d| sub(*d, tbar)).collect();

        // g = −C_·A û_A (hard anchors' contribution to every row), computed once.
        let g = self.anchor_rows(&rel);

        let mut rho = vec![[0.0; 3]; self.n];
        let rotate = self.opts.rotation != Rotation::None || self.arap.is_some();
        // First solve: rotations from the guess, else blended from the anchor groups' rigid
        // fits, else none.
        if let Some(a) = &self.arap {
            // ARAP: `iterations` local/global steps in all (libigl's `max_iter`; 0 counts as 1).
            // The first local step: a warm start's rotations are the guess's own (as the
            // Laplacian energy's: a translation from a pose stays exact); a cold start with
            // guidance uses the anchor groups' blended fits; without guidance, libigl's start —
            // the rest pose with the anchors moved to their targets.
            match (guess, &self.guidance) {
                (Some(cur), _) => a.local_rho(cur, &mut rho),
                (None, Some(_)) => {
                    if let Some(rot) = self.guided_rotations(targets) {
                        a.rho(&rot, &mut rho);
                    }
                }
                (None, None) => {
                    let mut start = self.rest.clone();
                    for (&v, t) in self.anchors.iter().zip(targets) {
                        start[v as usize] = *t;
                    }
                    a.local_rho(&start, &mut rho);
                }
            }
        } else if rotate {
            match guess {
                Some(cur) => self.rotated_change(cur, &mut rho),
                None => {
                    if let Some(rot) = self.guided_rotations(targets) {
                        rho.par_iter_mut().enumerate().with_min_len(CHUNK).for_each(|(i, r)| {
                            let d = self.delta[i];
                            *r = sub(mat_vec(&rot[i], d), d);
                        });
                    }
                }
            }
        }
        let mut u = self.solve_displacement(&rho, &g, &rel);
        if !rotate || iterations == 0 {
            return finite_positions(self.assemble(&u, tbar, targets));
        }
        // Rotation iterations u ← Φ(u) = solve(ρ(rotations at u)), Anderson-accelerated.
        let mut aa = Anderson::new(ANDERSON_MEMORY);
        let mut last = u.clone();
        let steps = if self.arap.is_some() { iterations - 1 } else { iterations };
        for _ in 0..steps {
            let x = self.assemble(&u, tbar, targets);
            match &self.arap {
                Some(a) => a.local_rho(&x, &mut rho),
                None => self.rotated_change(&x, &mut rho),
            }
            let v = self.solve_displacement(&rho, &g, &rel);
            let next = if self.opts.accelerate { aa.step(bytemuck::cast_slice(&u), bytemuck::cast_slice(&v)) } else { None };
            last = v;
            u = match next {
                Some(w) => bytemuck::cast_slice(&w).to_vec(),
                None => last.clone(),
            };
        }
        finite_positions(self.assemble(&last, tbar, targets))
    }

    /// `g = −C_·A û_A`: the hard anchors' displacement moved to the right-hand side (zero for
    /// soft anchors, whose targets enter through their own rows).
    ///
    /// Scattered from the anchors' own rows (`C` is symmetric, so column `a` is row `a`): the
    /// work is the anchors' entries only, not a product with the whole matrix.
    fn anchor_rows(&self, rel: &[Vec3]) -> Vec<Vec3> {
        let mut g = vec![[0.0; 3]; self.n];
        if self.opts.anchors == AnchorMode::Hard {
            let (rp, ci) = (&self.lap.pattern.col_ptr, &self.lap.pattern.row_idx);
            for (&a, r) in self.anchors.iter().zip(rel) {
                let a = a as usize;
                for e in rp[a] as usize..rp[a + 1] as usize {
                    let c = self.lap.values[e];
                    let gk = &mut g[ci[e] as usize];
                    gk[0] -= c * r[0];
                    gk[1] -= c * r[1];
                    gk[2] -= c * r[2];
                }
            }
        }
        g
    }

    /// Initial per-vertex rotations: each anchor group's best rigid fit (Kabsch) blended with
    /// the groups' biharmonic weights (rotation guidance in the spirit of Zayer et al. 2005).
    /// `None` when there is no guidance or every group fit is the identity.
    fn guided_rotations(&self, targets: &[Vec3]) -> Option<Vec<Mat3>> {
        let gd = self.guidance.as_ref()?;
        let ng = gd.n_groups;
        // Kabsch fit of a set of anchors (weighted, about their centroids); None when the set
        // does not determine a rotation (fewer than three non-collinear anchors).
        let fit = |members: &mut dyn Iterator<Item = usize>| -> Option<Mat3> {
            let members: Vec<usize> = members.collect();
            let (mut c0, mut c1, mut wsum) = ([0.0; 3], [0.0; 3], 0.0);
            for &a in &members {
                let w = self.anchor_w[a];
                c0 = add(c0, scale(self.rest[self.anchors[a] as usize], w));
                c1 = add(c1, scale(targets[a], w));
                wsum += w;
            }
            let (c0, c1) = (scale(c0, 1.0 / wsum), scale(c1, 1.0 / wsum));
            let mut cov = [[0.0; 3]; 3];
            let mut spread = [[0.0; 3]; 3];
            for &a in &members {
                let w = self.anchor_w[a];
                let e0 = sub(self.rest[self.anchors[a] as usize], c0);
                add_outer(&mut cov, scale(sub(targets[a], c1), w), e0);
                add_outer(&mut spread, scale(e0, w), e0);
            }
            // The rest configuration must span a plane at least.
            let (ev, _) = sym3_eigen(spread);
            if !(ev[1] > 1e-12 * ev[2]) {
                return None;
            }
            Some(best_rotation(&cov))
        };
        let global = fit(&mut (0..self.anchors.len())).unwrap_or(IDENTITY);
        let fits: Vec<Mat3> = (0..ng)
            .map(|g| {
                let members = &gd.members[gd.member_ptr[g] as usize..gd.member_ptr[g + 1] as usize];
                fit(&mut members.iter().map(|&a| a as usize)).unwrap_or(global)
            })
            .collect();
        let moved = fits.iter().any(|r| (0..3).any(|i| (0..3).any(|j| (r[i][j] - IDENTITY[i][j]).abs() > 1e-12)));
        if !moved {
            return None;
        }
        let mut rot = vec![IDENTITY; self.n];
        rot.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| {
            for (k, m) in part.iter_mut().enumerate() {
                let v = c * POLAR_CHUNK + k;
                let w = &gd.weights[v * ng..(v + 1) * ng];
                *m = [[0.0; 3]; 3];
                for (g, &wg) in w.iter().enumerate() {
                    for i in 0..3 {
                        for j in 0..3 {
                            m[i][j] += wg * fits[g][i][j];
                        }
                    }
                }
            }
            best_rotations_in_place(part);
        });
        Some(rot)
    }

    /// Anchor groups (connected sets of anchors) and their biharmonic weights: for each group
    /// the solution of the system with that group's anchors displaced by 1 and the others by 0
    /// (three groups per solve). The weights sum to 1 at every vertex.
    fn build_guidance(&mut self) {
        let na = self.anchors.len();
        let mut anchor_index = vec![NONE; self.n];
        for (a, &v) in self.anchors.iter().enumerate() {
            anchor_index[v as usize] = a as u32;
        }
        let mut group = vec![NONE; na];
        let mut ng = 0usize;
        let mut stack = Vec::new();
        for a0 in 0..na {
            if group[a0] != NONE {
                continue;
            }
            group[a0] = ng as u32;
            stack.push(a0);
            while let Some(a) = stack.pop() {
                let v = self.anchors[a] as usize;
                for &w in &self.nb_idx[self.nb_ptr[v] as usize..self.nb_ptr[v + 1] as usize] {
                    let b = anchor_index[w as usize];
                    if b != NONE && group[b as usize] == NONE {
                        group[b as usize] = ng as u32;
                        stack.push(b as usize);
                    }
                }
            }
            ng += 1;
            if ng > MAX_GUIDANCE_GROUPS {
                return;
            }
        }
        let mut member_ptr = vec![0u32; ng + 1];
        for &g in &group {
            member_ptr[g as usize + 1] += 1;
        }
        for g in 0..ng {
            member_ptr[g + 1] += member_ptr[g];
        }
        let mut fill = member_ptr[..ng].to_vec();
        let mut members = vec![0u32; na];
        for (a, &g) in group.iter().enumerate() {
            members[fill[g as usize] as usize] = a as u32;
            fill[g as usize] += 1;
        }
        let mut weights = vec![0.0; self.n * ng];
        for (a, &g) in group.iter().enumerate() {
            weights[self.anchors[a] as usize * ng + g as usize] = 1.0;
        }
        let zero = vec![[0.0; 3]; self.n];
        for g0 in (0..ng).step_by(3) {
            let rel: Vec<Vec3> = group.iter().map(|&g| std::array::from_fn(|k| if g as usize == g0 + k { 1.0 } else { 0.0 })).collect();
            let rows = self.anchor_rows(&rel);
            let u = self.solve_displacement(&zero, &rows, &rel);
            for (k, &v) in self.unknowns.iter().enumerate() {
                for c in 0..3 {
                    if g0 + c < ng {
                        weights[v as usize * ng + g0 + c] = u[k][c];
                    }
                }
            }
        }
        self.guidance = Some(Guidance { n_groups: ng, member_ptr, members, weights });
    }

    /// One linear solve for the displacement of the unknowns given `ρ = Rδ − δ`.
    fn solve_displacement(&self, rho: &[Vec3], g: &[Vec3], rel: &[Vec3]) -> Vec<Vec3> {
        if let Some(a) = &self.arap {
            return a.solve(rho, g, rel);
        }
        // r = D (ρ + g) per row.
        let r: Vec<Vec3> = rho.par_iter().zip(g.par_iter()).zip(self.row_w.par_iter()).map(|((a, b), w)| scale(add(*a, *b), *w)).collect();
        match &self.factor {
            Factor::Pending => unreachable!("a Binding is only handed out once factorised"),
            Factor::Cholesky(ch) => {
                // b = (C r)_U (+ soft anchors).
                let mut cr = vec![[0.0; 3]; self.n];
                self.lap.mul_points(&r, &mut cr);
                let mut b: Vec<Vec3> = self.unknowns.par_iter().map(|&v| cr[v as usize]).collect();
                if let AnchorMode::Soft { .. } = self.opts.anchors {
                    for (a, &v) in self.anchors.iter().enumerate() {
                        let u = self.unknown_of[v as usize] as usize;
                        b[u] = add(b[u], scale(rel[a], self.soft_w2[a]));
                    }
                }
                ch.solve_points(&mut b);
                b
            }
            Factor::Qr(qr) => {
                // Right-hand side rows: √w (ρ + g) / and √(soft) û_A.
                qr.solve_points(|i| {
                    if i < self.n {
                        scale(add(rho[i], g[i]), self.row_w[i].sqrt())
                    } else {
                        scale(rel[i - self.n], self.soft_w2[i - self.n].sqrt())
                    }
                })
            }
        }
    }

    /// Full positions from the unknowns' displacement `u`.
    fn assemble(&self, u: &[Vec3], tbar: Vec3, targets: &[Vec3]) -> Vec<Vec3> {
        let mut x: Vec<Vec3> = self.rest.clone();
        x.par_iter_mut().zip(self.unknown_of.par_iter()).zip(self.roles.par_iter()).for_each(|((xv, &uv), &role)| {
            if uv != NONE {
                *xv = add(add(*xv, tbar), u[uv as usize]);
            } else if role == Role::Follower {
                *xv = add(*xv, tbar);
            }
        });
        if self.opts.anchors == AnchorMode::Hard {
            for (&a, t) in self.anchors.iter().zip(targets) {
                x[a as usize] = *t;
            }
        }
        // Followers: mean displacement of their placed neighbours, in order.
        for (k, &v) in self.follow_order.iter().enumerate() {
            let src = &self.follow_src[self.follow_ptr[k] as usize..self.follow_ptr[k + 1] as usize];
            let mut d = [0.0; 3];
            for &s in src {
                d = add(d, sub(x[s as usize], self.rest[s as usize]));
            }
            x[v as usize] = add(self.rest[v as usize], scale(d, 1.0 / src.len() as f64));
        }
        x
    }

    /// `ρᵢ = Rᵢ δᵢ − δᵢ` with rotations estimated from the current positions.
    fn rotated_change(&self, cur: &[Vec3], rho: &mut [Vec3]) {
        if self.opts.rotation == Rotation::BestFit {
            // As `rotations`, but each chunk's rotations are used at once (no `#V` matrices).
            let normals = unit_vertex_normals(&self.mesh, &self.vf, cur);
            rho.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| {
                let i0 = c * POLAR_CHUNK;
                let mut rot = vec![IDENTITY; part.len()];
                self.best_fit_rotations(i0, &mut rot, cur, &normals);
                for (k, (r, m)) in part.iter_mut().zip(&rot).enumerate() {
                    let d = self.delta[i0 + k];
                    *r = sub(mat_vec(m, d), d);
                }
            });
            return;
        }
        let rot = self.rotations(cur);
        rho.par_iter_mut().zip(rot.par_iter()).zip(self.delta.par_iter()).with_min_len(CHUNK).for_each(|((r, m), &d)| {
            *r = sub(mat_vec(m, d), d);
        });
    }

    /// Per-vertex rotations (rest → `cur`) with the binding's estimator.
    pub fn rotations(&self, cur: &[Vec3]) -> Vec<Mat3> {
        if let Some(a) = &self.arap {
            return a.rotations(cur);
        }
        let normals = unit_vertex_normals(&self.mesh, &self.vf, cur);
        if self.opts.rotation == Rotation::BestFit {
            // Covariances first, then their polar factors four at a time (vectorised).
            let mut out = vec![IDENTITY; self.n];
            out.par_chunks_mut(POLAR_CHUNK).enumerate().for_each(|(c, part)| self.best_fit_rotations(c * POLAR_CHUNK, part, cur, &normals));
            return out;
        }
        (0..self.n).into_par_iter().with_min_len(CHUNK).map(|i| self.rotation_at(i, cur, &normals)).collect()
    }

    /// Best-fit rotations of the vertices `i0..i0 + out.len()`: their covariances, then the
    /// polar factors, vectorised over the chunk.
    fn best_fit_rotations(&self, i0: usize, out: &mut [Mat3], cur: &[Vec3], normals: &[Vec3]) {
        for (k, m) in out.iter_mut().enumerate() {
            *m = self.covariance(i0 + k, cur, normals);
        }
        best_rotations_in_place(out);
    }

    /// The best-fit covariance `Sᵢ = nᵢ n⁰ᵢᵀ + Σⱼ (xⱼ − xᵢ) e⁰ᵢⱼᵀ/|e⁰ᵢⱼ|²` (zero without neighbours).
    #[inline]
    fn covariance(&self, i: usize, cur: &[Vec3], normals: &[Vec3]) -> Mat3 {
        let (s, e) = (self.nb_ptr[i] as usize, self.nb_ptr[i + 1] as usize);
        if s == e {
            return [[0.0; 3]; 3];
        }
        let mut cov = outer(normals[i], self.rest_normals[i]);
        let xi = cur[i];
        for (&j, &w) in self.nb_idx[s..e].iter().zip(&self.nb_w[s..e]) {
            add_outer(&mut cov, sub(cur[j as usize], xi), w);
        }
        cov
    }

    #[inline]
    fn rotation_at(&self, i: usize, cur: &[Vec3], normals: &[Vec3]) -> Mat3 {
        match self.opts.rotation {
            Rotation::None => IDENTITY,
            Rotation::TangentEdge => {
                let k = self.tangent_nb[i];
                if k == NONE {
                    return IDENTITY;
                }
                match frame(normals[i], sub(cur[k as usize], cur[i])) {
                    Some(f) => mat_mul_bt(&f, &self.rest_frames[i]),
                    None => IDENTITY,
                }
            }
            Rotation::BestFit => {
                let cov = self.covariance(i, cur, normals);
                if cov.iter().flatten().all(|&x| x == 0.0) {
                    IDENTITY
                } else {
                    best_rotation(&cov)
                }
            }
        }
    }
}

/// Relative error (max norm) of a solve with a known pseudo-random answer.
pub(crate) fn check_solve(k: &SymMatrix, ch: &Cholesky) -> f64 {
    let n = k.n();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let z: Vec<Vec3> = (0..n).map(|_| [next(), next(), next()]).collect();
    let mut b = vec![[0.0; 3]; n];
    k.mul_points(&z, &mut b);
    ch.solve_points(&mut b);
    let err = b.iter().zip(&z).fold(0.0f64, |m, (x, y)| m.max(norm(sub(*x, *y))));
    let top = z.iter().fold(0.0f64, |m, y| m.max(norm(*y)));
    if err.is_finite() {
        err / top
    } else {
        f64::INFINITY
    }
}

/// Every part of the operator's graph that contains a free vertex must contain an anchor.
fn check_components(c: &SymMatrix, roles: &[Role], row_scale: &[f64]) -> Result<()> {
    let n = c.n();
    let (rp, ci, values) = (&c.pattern.col_ptr, &c.pattern.row_idx, &c.values);
    let mut comp = vec![NONE; n];
    let mut queue = VecDeque::new();
    let mut bad_parts = 0usize;
    let mut bad_vertices = 0usize;
    let mut example = None;
    let mut n_comp = 0u32;
    for s in 0..n {
        if comp[s] != NONE || !matches!(roles[s], Role::Free | Role::Anchor) {
            continue;
        }
        comp[s] = n_comp;
        queue.push_back(s);
        let (mut size, mut has_anchor, mut has_free) = (0usize, false, false);
        while let Some(v) = queue.pop_front() {
            size += 1;
            has_anchor |= roles[v] == Role::Anchor;
            has_free |= roles[v] == Role::Free;
            for e in rp[v] as usize..rp[v + 1] as usize {
                let w = ci[e] as usize;
                if w == v || comp[w] != NONE || !matches!(roles[w], Role::Free | Role::Anchor) {
                    continue;
                }
                // Couplings at rounding level (e.g. the diagonals of a perfect square) do not count.
                if values[e].abs() > 1e-12 * row_scale[v].max(row_scale[w]) {
                    comp[w] = n_comp;
                    queue.push_back(w);
                }
            }
        }
        if has_free && !has_anchor {
            bad_parts += 1;
            bad_vertices += size;
            example.get_or_insert((s, size));
        }
        n_comp += 1;
    }
    if let Some((v, size)) = example {
        let parts = if bad_parts == 1 {
            format!("a connected part of {size} vertices (the one containing vertex {v}) has no anchor")
        } else {
            format!("{bad_parts} connected parts ({bad_vertices} vertices; one contains vertex {v}) have no anchor")
        };
        return Err(Error::param(format!(
            "{parts}: every connected part needs at least one anchor vertex, otherwise its position is undetermined"
        )));
    }
    Ok(())
}

/// Breadth-first placement order of the followers (zero-row vertices with faces): each averages
/// the displacement of its already placed edge neighbours.
fn follower_order(mesh: &Mesh, roles: &[Role]) -> Result<(Vec<u32>, Vec<u32>, Vec<u32>)> {
    let n = roles.len();
    let pending: Vec<usize> = (0..n).filter(|&v| roles[v] == Role::Follower).collect();
    if pending.is_empty() {
        return Ok((Vec::new(), vec![0], Vec::new()));
    }
    let edges = Pattern::new(mesh, PairLayout::Edges)?;
    let (ptr, idx) = neighbours(&edges);
    let mut placed: Vec<bool> = roles.iter().map(|&r| matches!(r, Role::Anchor | Role::Free)).collect();
    let mut order = Vec::new();
    let mut fptr = vec![0u32];
    let mut src = Vec::new();
    let mut frontier: Vec<usize> = pending.clone();
    loop {
        let mut next = Vec::new();
        let mut layer = Vec::new();
        for &v in &frontier {
            let nb: Vec<u32> = idx[ptr[v] as usize..ptr[v + 1] as usize].iter().copied().filter(|&w| placed[w as usize]).collect();
            if nb.is_empty() {
                next.push(v);
            } else {
                layer.push((v, nb));
            }
        }
        if layer.is_empty() {
            if let Some(&v) = next.first() {
                return Err(Error::param(format!(
                    "{} vertices (e.g. vertex {v}) touch only degenerate (zero-area) faces and are not connected to any anchor",
                    next.len()
                )));
            }
            break;
        }
        for (v, nb) in layer {
            placed[v] = true;
            order.push(v as u32);
            src.extend(nb);
            fptr.push(src.len() as u32);
        }
        if next.is_empty() {
            break;
        }
        frontier = next;
    }
    Ok((order, fptr, src))
}

/// Off-diagonal neighbours per row of a pattern (CSR).
fn neighbours(p: &Pattern) -> (Vec<u32>, Vec<u32>) {
    let (rp, ci, d) = (p.row_ptr(), p.col_idx(), p.diag());
    let mut ptr = Vec::with_capacity(p.n() + 1);
    ptr.push(0u32);
    let mut idx = Vec::with_capacity(p.nnz() - p.n());
    for v in 0..p.n() {
        for e in rp[v] as usize..rp[v + 1] as usize {
            if e != d[v] as usize {
                idx.push(ci[e]);
            }
        }
        ptr.push(idx.len() as u32);
    }
    (ptr, idx)
}

/// The orthonormal frame (columns `n`, `t`, `n × t`) of a normal and an edge projected into
/// the tangent plane; `None` when either degenerates.
fn frame(n: Vec3, edge: Vec3) -> Option<Mat3> {
    if norm2(n) == 0.0 {
        return None;
    }
    let t = sub(edge, scale(n, dot(edge, n)));
    let l = norm(t);
    if !(l > 1e-12 * norm(edge)) {
        return None;
    }
    let t = scale(t, 1.0 / l);
    let b = cross(n, t);
    Some([[n[0], t[0], b[0]], [n[1], t[1], b[1]], [n[2], t[2], b[2]]])
}

/// Blender's choice: per vertex the neighbour whose edge is most orthogonal to the normal.
fn tangent_frames(x: &[Vec3], normals: &[Vec3], nb_ptr: &[u32], nb_idx: &[u32]) -> (Vec<u32>, Vec<Mat3>) {
    (0..x.len())
        .into_par_iter()
        .map(|i| {
            let mut best = (NONE, f64::INFINITY);
            for &j in &nb_idx[nb_ptr[i] as usize..nb_ptr[i + 1] as usize] {
                let e = sub(x[j as usize], x[i]);
                let l = norm(e);
                if l > 0.0 {
                    let c = (dot(e, normals[i]) / l).abs();
                    if c < best.1 {
                        best = (j, c);
                    }
                }
            }
            match (best.0, best.0 != NONE) {
                (j, true) => match frame(normals[i], sub(x[j as usize], x[i])) {
                    Some(f) => (j, f),
                    None => (NONE, IDENTITY),
                },
                _ => (NONE, IDENTITY),
            }
        })
        .unzip()
}
