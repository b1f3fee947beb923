// SPDX-License-Identifier: GPL-3.0-or-later
//! The options of a binding and what bind reports (see the module documentation of
//! [`super`] for what each choice does and why the defaults are what they are).

use crate::error::{Error, Result};
use crate::operators::Kind;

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
pub(super) fn check_scale_factor(name: &str, v: f64) -> Result<()> {
    let (lo, hi) = SCALE_FACTOR_RANGE;
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Error::param(format!("{name} must be between {lo:e} and {hi:e}, got {v}")))
    }
}

/// Which energy a [`Binding`](super::Binding) minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Energy {
    /// Rotated differential coordinates (thesis eq. 5-2, Sorkine et al. 2004).
    Laplacian,
    /// As-rigid-as-possible, spokes and rims (Chao et al. 2010), TQLBO-extended to polygons.
    Arap,
}

impl Energy {
    /// Parses `"laplacian"` or `"arap"`.
    pub fn parse(s: &str) -> Result<Energy> {
        match s {
            "laplacian" => Ok(Energy::Laplacian),
            "arap" => Ok(Energy::Arap),
            _ => Err(Error::param(format!("unknown energy {s:?}: expected \"arap\" or \"laplacian\""))),
        }
    }
    /// The name `parse` accepts.
    pub fn name(self) -> &'static str {
        match self {
            Energy::Laplacian => "laplacian",
            Energy::Arap => "arap",
        }
    }
}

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
    /// [`super::super::arap`]). `kind`, `rotation` and `weighting` apply to [`Energy::Laplacian`]
    /// only.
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
