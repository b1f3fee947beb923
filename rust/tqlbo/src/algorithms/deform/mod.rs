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
//!   [`super::arap`]; the binding only dispatches to it (`bind_arap` in `bind.rs`,
//!   `solve_displacement` in `system.rs`, the first and per-iteration right-hand sides in
//!   `iterate.rs`, `rotations` in `rotations.rs`) and shares the rest (roles, displacement
//!   unknowns, hard-anchor columns, guidance, Anderson acceleration). [`Energy::Laplacian`]: the
//!   rotated differential coordinates of eq. 5-2 described below. The default was chosen by the
//!   quality table of docs/deform.md (lower p99 edge strain on every bend, cheaper factor).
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
//! * **Rotations** ([`Rotation`], the local step, `rotations.rs`): a rotation `Rᵢ` per vertex
//!   from the previous solution — [`Rotation::BestFit`] (default), the local step of
//!   as-rigid-as-possible (Sorkine & Alexa 2007) on the one-ring and the normal, or
//!   [`Rotation::TangentEdge`], Blender's frame from the normal and the "most tangent" rest
//!   edge. Why the default, with the measurements: `rotations.rs`.
//! * **Starting the iterations well.** The plain iteration "solve, rotate δ, solve" converges
//!   slowly (linearly, ~0.97 per step for a rigid 69° turn of the cactus; Blender runs one or a
//!   few steps). Two measures, both default: *rotation guidance* (`guidance.rs`: the first solve
//!   already rotates every `δᵢ` by a blend of the anchor groups' rigid fits, so rigid motions of
//!   the anchors come out exact without any iteration) and *Anderson acceleration*
//!   ([`crate::solve::Anderson`], memory 5, `iterate.rs`: 16 iterations reach 1.4e-4 of the
//!   diagonal where plain iterations stay at 1.4e-2). [`Binding::solve_from`] also takes a
//!   previous pose as a warm start: an interactive session re-solves once per update and
//!   converges over a few updates.
//! * **One factor, many poses.** The normal matrix is factored once at bind by
//!   [`crate::solve::Cholesky`] in its "factor once, solve many" configuration
//!   ([`crate::solve::CholeskyOptions::solve_many`]): faer's AMD ordering and supernodal numeric
//!   factor, and the crate's tree-parallel triangular sweeps with three right-hand sides (a pose
//!   at ~90k vertices in ~25 ms on two cores). A pose is never refactored.
//! * **Degenerate and loose vertices.** A vertex without faces that is not an anchor stays where
//!   it was. A vertex all of whose faces are degenerate has an empty Laplacian row: it is not an
//!   unknown but *follows* its neighbours (moves by the mean displacement of its already placed
//!   neighbours, in breadth-first order; `components.rs`).
//! * **Errors before work.** No anchors, every vertex an anchor, a connected part without an
//!   anchor, non-finite data or wrong lengths are [`Error`]s with counts and a vertex to look at;
//!   nothing is factored then.
//!
//! The binding is `Send + Sync` (the factor is plain data) and never changes after it is built;
//! [`Binding::solve`] takes `&self`, so one binding can serve several threads.
//!
//! # Files
//!
//! One concept each, the tool's logic only (the linear algebra is [`crate::solve`], the 3×3
//! rotation math [`crate::geometry::polar`]):
//!
//! | file | what |
//! |---|---|
//! | `mod.rs` | this overview, [`Binding`]'s data and accessors |
//! | `options.rs` | [`Options`] and its enums (also [`Energy`]), [`BindInfo`] |
//! | `bind.rs` | [`Binding::new`]: checks, operator, roles, unknowns, row weights, rest data of the local step |
//! | `components.rs` | the connected-part check and the followers of degenerate vertices |
//! | `system.rs` | the global step: the normal matrix and its factor (Cholesky, QR fallback), right-hand sides, one solve |
//! | `rotations.rs` | the local step: per-vertex rotations from the current pose |
//! | `guidance.rs` | anchor groups, their biharmonic weights and the rotations of the first solve |
//! | `iterate.rs` | [`Binding::solve`]: the local/global iteration, accelerated, with a cancel hook ([`Progress`]); positions from displacements |
//!
//! The as-rigid-as-possible energy (its weights, local step, right-hand side and factor) is
//! [`super::arap`], a sibling module driven from `bind.rs`, `system.rs`, `iterate.rs` and
//! `rotations.rs`. The dependency runs one way, `deform → arap`: `arap` takes what it needs as
//! arguments and imports only the shared layers ([`crate::geometry`], [`crate::solve`],
//! [`crate::mesh`]); what both use — `Mat3`, the polar decompositions' task size, the factor's
//! [`ACCURACY_LIMIT`] — lives there.

// Index loops mirror the formulas (3×3 blocks, CSR rows, SIMD lanes), and `!(x > y)` is how
// NaN is treated as a failure throughout.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

mod bind;
mod components;
mod guidance;
mod iterate;
mod options;
mod rotations;
mod system;

pub use crate::geometry::{best_rotation, Mat3};
/// Largest relative error of the bind-time check solve before the QR fallback is used (the
/// Laplacian energy) or the binding is refused (the ARAP energy); defined in [`crate::solve`].
pub use crate::solve::ACCURACY_LIMIT;
pub use guidance::MAX_GUIDANCE_GROUPS;
pub use iterate::Progress;
pub use options::{AnchorMode, BindInfo, Energy, Method, Options, Rotation, RowWeighting, SolverChoice, SCALE_FACTOR_RANGE};

use super::arap::Arap;
use crate::error::{Error, Result};
use crate::geometry::Vec3;
use crate::mesh::{Mesh, VertexFaces};
use crate::solve::SymMatrix;
use guidance::Guidance;
use system::Factor;

/// Rows per parallel task.
const CHUNK: usize = 1024;

const NONE: u32 = u32::MAX;

/// Role of each vertex in the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Anchor,
    Free,
    Follower,
    Loose,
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
}
