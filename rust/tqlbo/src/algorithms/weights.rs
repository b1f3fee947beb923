// SPDX-License-Identifier: GPL-3.0-or-later
//! Automatic skinning weights on the TQ operator: one weight per vertex and bone, for linear
//! blend skinning by an armature (Blender's Armature modifier).
//!
//! # Method (docs/skeleton.md, *Weights*, has the measurements)
//!
//! Heat diffusion (Baran & Popović, "Automatic rigging and animation of 3D characters",
//! SIGGRAPH 2007 — what Blender's *Automatic Weights* does), but on the chosen operator of the
//! polygons as they are (TQLBO: no triangulation of quads and n-gons) and with one
//! factorisation for all bones. For every bone `b` the weights `w_b` solve
//!
//! ```text
//! (−C + M H) w_b = M H p_b
//! ```
//!
//! `C` the stiffness (NSD), `M` the lumped mass, `H = diag(h_i)` with `h_i = heat / d_i²`,
//! `d_i` the distance from vertex `i` to the nearest bone that *sees* it, and `p_b,i = 1` when
//! that bone is `b` (shared equally among bones within 10⁻⁶ of the nearest distance). The matrix
//! does not depend on the bone, so it is factored once ([`crate::solve::Cholesky`], supernodal,
//! three bones per pair of triangular sweeps). Because `C·1 = 0` and `Σ_b p_b = 1`, the raw
//! weights of a vertex sum to 1 (a partition of unity) before any post-processing.
//!
//! Then per vertex: negative values (from obtuse cotangents) are clamped to 0, the
//! `max_influences` largest kept *less the first one left out* (a continuous cut: a bone
//! leaves a vertex's top `k` with a weight already at 0, so there is no seam where bones swap
//! ranks; `prune` × the largest is the least subtracted), what the cut took handed back to the
//! kept bones *near* the bones it took it from (the **near cut**, `near_cut`: a bone's
//! neighbours along its chain move as it does, a bone of another limb does not), and the row
//! renormalised to 1 (in `f64`, then rounded to `f32` and corrected on the largest entry so the
//! `f32` row sums to 1 within one rounding).
//!
//! **Smoothing passes** (`smooth_passes`, default 1): the cut weights are the sources of the
//! same system once more, `(−C + M H) w'_b = M H w_b` — the factorisation reused — and the
//! result is cut again. The cut leaves a kink where a bone leaves a vertex's top `k`; the pass
//! spreads it over the heat's own length `d_i/√heat` (local: a finger's joint stays narrow, a
//! body's blends wider) and keeps the partition of unity (`C·1 = 0`, `Σ_b w_b = 1`).
//!
//! # Robust by construction
//!
//! * **Visibility** is the cheap half of Blender's ray test: a bone sees a vertex when the
//!   closest point of the bone lies behind every face around the vertex (face normals
//!   oriented outward per connected component by its signed volume). It rejects the classic
//!   mistakes (the inner thigh picking the other leg, the torso picking the arm) without a ray
//!   cast that can miss. When no bone passes, the test falls back to the vertex normal alone
//!   (saddle vertices), and a vertex no bone sees at all (a prop in front of the body, a bone
//!   entirely outside, a flat sheet) takes the nearest bone: there is no "failed to find a
//!   solution".
//! * **Every row of the system has a positive diagonal**: `h_i > 0` for every vertex, and the
//!   mass is floored at 10⁻⁶ of the mean mass, so loose vertices, vertices of zero-area faces
//!   only and islands no bone is near all get a well-posed row (`−C` is positive semi-definite:
//!   the matrix is SPD). A loose vertex gets exactly its nearest bone.
//! * **Scale.** `−C` is dimensionless and `m_i h_i` is too, so the weights do not depend on the
//!   model's units; every floor is relative (distances to 10⁻² of the vertex's own size
//!   `√m_i`, masses to 10⁻⁶ of the mean, a component's heat to 10⁻⁸ of the operator's scale:
//!   see `factor`).
//! * **Rounding.** Should the factorisation still fail (needle triangles give cotangents of
//!   ~10¹⁶), the uniform Laplacian takes the operator's place: `−C + M H` is then diagonally
//!   dominant. Found by the random polygon soups of `tests/bad_input.rs`.
//! * **Deterministic**: the distances are computed per vertex, the solves by the one Cholesky.
//!
//! The only errors: no vertices, no bones, non-finite bones or parameters, and those of the
//! mesh validation.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::{add, bbox_diagonal, cross, dot, norm2, polygon_vector_area, scale, sub, Vec3};
use crate::mesh::{check_geometry, unit_vertex_normals, DisjointSets, Mesh};
use crate::operators::{laplacian, Kind, MassKind};
use crate::solve::{Cholesky, CholeskyOptions, SymMatrix};
use crate::util::{try_collect, try_par_collect, try_to_vec, try_vec, try_with_capacity};

/// Options of [`skin_weights`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The operator (TQLBO by default; stiffness and ring mass).
    pub kind: Kind,
    /// Bones per vertex at most (≥ 1; default 4, what game engines take).
    pub max_influences: usize,
    /// The heat constant `c` of `h_i = c / d_i²` (> 0; default 6, Baran & Popović and Blender
    /// use 1). Larger: weights follow the nearest bone more closely (sharper joints); 6, with
    /// the near cut and one smoothing pass, met the most goals of scripts/bench_weights.py
    /// (docs/skeleton.md, *Weights*).
    pub heat: f64,
    /// Weights below `prune` × the vertex's largest are dropped before renormalising (0 … 0.5).
    pub prune: f64,
    /// Use the visibility test (a bone must lie behind the surface to see a vertex).
    pub visibility: bool,
    /// With `visibility`: prefer the bones whose segment from the vertex crosses no other face
    /// (Blender's ray test) among those the local test lets through.
    pub segment_test: bool,
    /// Subtract the first weight left out from those kept (continuous across rank swaps; see
    /// `normalise_row`) instead of dropping the rest.
    pub smooth_cut: bool,
    /// What the cut takes from a vertex's bones goes to the kept bones *near* each of them
    /// (affinity `1/(D/ℓ + near_cut)²`, `D` the distance between the bones, `ℓ` the median bone
    /// length; see `normalise_row`) instead of to all kept bones alike; 0 turns it off
    /// (0 … 10).
    pub near_cut: f64,
    /// Passes of the same heat system on the cut weights (each followed by the cut again):
    /// smooths the cut's kinks over the heat's own length, `d_i / √heat`, with the partition of
    /// unity kept (0 … 8).
    pub smooth_passes: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            kind: Kind::Tqlbo,
            max_influences: 4,
            heat: 6.0,
            prune: 1e-3,
            visibility: true,
            segment_test: false,
            smooth_cut: true,
            near_cut: 0.1,
            smooth_passes: 1,
        }
    }
}

impl Options {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        if self.max_influences == 0 || self.max_influences > 64 {
            return Err(Error::param(format!("max_influences must be 1 … 64, got {}", self.max_influences)));
        }
        if !(self.heat > 0.0 && self.heat <= 1e6) {
            return Err(Error::param(format!("heat must be in (0, 1e6], got {}", self.heat)));
        }
        if !(0.0..=0.5).contains(&self.prune) {
            return Err(Error::param(format!("prune must be in [0, 0.5], got {}", self.prune)));
        }
        if !(0.0..=10.0).contains(&self.near_cut) {
            return Err(Error::param(format!("near_cut must be in [0, 10], got {}", self.near_cut)));
        }
        if self.smooth_passes > 8 {
            return Err(Error::param(format!("smooth_passes must be 0 … 8, got {}", self.smooth_passes)));
        }

        Ok(())
    }
}

/// Which stage a [`Progress`] report comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Distances to the bones and the factorisation.
    Factor,
    /// The per-bone solves (`done` of `total` bones).
    Solve,
    /// Clamping, top-k and renormalisation.
    Normalise,
}

impl Stage {
    /// `"factor"`, `"solve"` or `"normalise"`.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Factor => "factor",
            Stage::Solve => "solve",
            Stage::Normalise => "normalise",
        }
    }
}

/// A progress report: `done` of `total` solves (three bones each: one pair of triangular
/// sweeps), `bones` of the bones solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub stage: Stage,
    pub done: usize,
    pub total: usize,
    pub bones: usize,
    pub fraction: f64,
}

/// The weights: `values[i * bones + b]` is the weight of bone `b` at vertex `i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    pub n: usize,
    pub bones: usize,
    /// `n × bones`, row-major, ≥ 0, each row summing to 1, at most `max_influences` non-zeros.
    pub values: Vec<f32>,
    /// The bone nearest to each vertex among those that see it (its heat source).
    pub nearest: Vec<u32>,
    /// Vertices that no bone sees (they took the nearest bone regardless).
    pub unseen: usize,
}

/// Closest point of segment `a–b` to `x` (a point for a zero-length bone).
fn closest_on_segment(x: Vec3, a: Vec3, b: Vec3) -> Vec3 {
    let ab = sub(b, a);
    let l2 = norm2(ab);
    if l2 <= 0.0 {
        return a;
    }
    let t = (dot(sub(x, a), ab) / l2).clamp(0.0, 1.0);
    add(a, scale(ab, t))
}

/// The connected components (vertices joined by faces): a root vertex per vertex.
fn component_roots(mesh: &Mesh) -> Result<Vec<u32>> {
    let n = mesh.n_vertices();
    let mut sets = DisjointSets::new(n)?;
    for f in mesh.faces() {
        for w in 1..f.len() {
            sets.union(f[0], f[w]);
        }
    }
    try_collect((0..n as u32).map(|v| sets.find(v)), "the components")
}

/// Per vertex, `+1` or `−1`: the sign of its component's enclosed signed volume (measured
/// from the component's root vertex), so that its normals can be turned outward.
fn component_orientation(mesh: &Mesh, x: &[Vec3], root: &[u32]) -> Result<Vec<f64>> {
    let mut vol = try_vec(x.len(), 0.0f64, "the components' volumes")?;
    for f in mesh.faces() {
        let r = root[f[0] as usize] as usize;
        let o = sub(x[f[0] as usize], x[r]);
        let mut v = 0.0;
        for w in 1..f.len() - 1 {
            v += dot(o, cross(sub(x[f[w] as usize], x[r]), sub(x[f[w + 1] as usize], x[r])));
        }
        vol[r] += v;
    }
    try_collect(root.iter().map(|&r| if vol[r as usize] < 0.0 { -1.0 } else { 1.0 }), "the components' orientation")
}

/// The visibility test: which side of the surface near vertex `i` a point lies on.
struct Sight {
    /// Unit face normals, turned outward per connected component.
    face_normals: Vec<Vec3>,
    /// Unit vertex normals (area-weighted), turned outward.
    vertex_normals: Vec<Vec3>,
    faces: crate::mesh::VertexFaces,
}

impl Sight {
    fn new(mesh: &Mesh, x: &[Vec3], root: &[u32]) -> Result<Sight> {
        let faces = mesh.vertex_faces()?;
        let sign = component_orientation(mesh, x, root)?;
        let mut vertex_normals = unit_vertex_normals(mesh, &faces, x)?;
        vertex_normals.iter_mut().zip(&sign).for_each(|(v, &s)| *v = scale(*v, s));
        let face_normals = try_collect(
            (0..mesh.n_faces()).map(|f| {
                let f = mesh.face(f);
                let corners: Vec<Vec3> = f.iter().map(|&v| x[v as usize]).collect();
                let a = polygon_vector_area(&corners);
                let l = norm2(a).sqrt();
                if l > 0.0 {
                    scale(a, sign[f[0] as usize] / l)
                } else {
                    [0.0; 3]
                }
            }),
            "the face normals",
        )?;
        Ok(Sight { face_normals, vertex_normals, faces })
    }

    /// 0: the point at offset `d` from vertex `i` lies behind every face around `i` (a bone
    /// there sees the vertex); 1: behind the vertex normal only; 2: in front.
    fn level(&self, i: usize, d: Vec3) -> usize {
        let tol = 1e-9 * norm2(d).sqrt();
        if self.faces.of(i).iter().all(|&f| dot(self.face_normals[f as usize], d) <= tol) {
            0
        } else if dot(self.vertex_normals[i], d) <= tol {
            1
        } else {
            2
        }
    }
}

/// Blender's half of the visibility test, for the bones the local test lets through: does the
/// segment from a vertex to a bone's closest point cross a face of the mesh (other than the
/// vertex's own)? Triangles (polygons as fans) in a uniform grid of about two cells per
/// triangle, the segment walked cell by cell (Amanatides & Woo), Möller–Trumbore per triangle.
struct SegmentGrid {
    lo: Vec3,
    h: f64,
    dims: [usize; 3],
    /// CSR: the triangles of each cell.
    ptr: Vec<u32>,
    items: Vec<u32>,
    /// Per triangle: its corners and its face.
    tris: Vec<([Vec3; 3], u32)>,
}

impl SegmentGrid {
    fn new(mesh: &Mesh, x: &[Vec3]) -> Result<SegmentGrid> {
        let total: usize = (0..mesh.n_faces()).map(|f| mesh.face(f).len().saturating_sub(2)).sum();
        let mut tris = try_with_capacity(total, "the face grid's triangles")?;
        for f in 0..mesh.n_faces() {
            let face = mesh.face(f);
            for w in 1..face.len().saturating_sub(1) {
                tris.push(([x[face[0] as usize], x[face[w] as usize], x[face[w + 1] as usize]], f as u32));
            }
        }
        let (lo, hi) = crate::geometry::bbox(x);
        let ext = sub(hi, lo);
        let volume = ext.iter().map(|e| e.max(1e-12 * (ext[0] + ext[1] + ext[2]).max(1e-300))).product::<f64>();
        let h = (volume / (2.0 * tris.len().max(1) as f64)).cbrt().max(1e-300);
        let dims = [0, 1, 2].map(|k| ((ext[k] / h).floor() as usize + 1).clamp(1, 512));
        let h = (0..3).map(|k| ext[k] / dims[k] as f64).fold(h, f64::max);
        let mut grid = SegmentGrid { lo, h, dims, ptr: Vec::new(), items: Vec::new(), tris: Vec::new() };
        let cells = dims[0] * dims[1] * dims[2];
        let mut count = try_vec(cells + 1, 0u32, "the face grid")?;
        let ranges: Vec<([usize; 3], [usize; 3])> = try_collect(
            tris.iter().map(|(c, _)| {
                let a = grid.cell(c.iter().fold([f64::INFINITY; 3], |m, p| [m[0].min(p[0]), m[1].min(p[1]), m[2].min(p[2])]));
                let b = grid.cell(c.iter().fold([f64::NEG_INFINITY; 3], |m, p| [m[0].max(p[0]), m[1].max(p[1]), m[2].max(p[2])]));
                (a, b)
            }),
            "the face grid",
        )?;
        let each = |(a, b): &([usize; 3], [usize; 3]), f: &mut dyn FnMut(usize)| {
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for k in a[2]..=b[2] {
                        f((i * dims[1] + j) * dims[2] + k);
                    }
                }
            }
        };
        for r in &ranges {
            each(r, &mut |c| count[c + 1] += 1);
        }
        for c in 0..cells {
            count[c + 1] += count[c];
        }
        let mut items = try_vec(count[cells] as usize, 0u32, "the face grid")?;
        let mut fill = try_to_vec(&count, "the face grid")?;
        for (t, r) in ranges.iter().enumerate() {
            each(r, &mut |c| {
                items[fill[c] as usize] = t as u32;
                fill[c] += 1;
            });
        }
        grid.ptr = count;
        grid.items = items;
        grid.tris = tris;
        Ok(grid)
    }

    fn cell(&self, p: Vec3) -> [usize; 3] {
        [0, 1, 2].map(|k| (((p[k] - self.lo[k]) / self.h).floor().max(0.0) as usize).min(self.dims[k] - 1))
    }

    /// Whether the open segment `a → b` crosses a triangle of a face not in `own` (sorted).
    fn blocked(&self, a: Vec3, b: Vec3, own: &[u32]) -> bool {
        let d = sub(b, a);
        let mut c = self.cell(a);
        let end = self.cell(b);
        let step = [0, 1, 2].map(|k| if d[k] > 0.0 { 1i64 } else { -1 });
        let mut t_max = [0.0f64; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for k in 0..3 {
            if d[k] != 0.0 {
                let next = self.lo[k] + (c[k] as f64 + if d[k] > 0.0 { 1.0 } else { 0.0 }) * self.h;
                t_max[k] = (next - a[k]) / d[k];
                t_delta[k] = self.h / d[k].abs();
            } else {
                t_max[k] = f64::INFINITY;
            }
        }
        let total = self.dims[0] + self.dims[1] + self.dims[2] + 3;
        for _ in 0..total {
            let id = (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2];
            for &t in &self.items[self.ptr[id] as usize..self.ptr[id + 1] as usize] {
                let (tri, f) = &self.tris[t as usize];
                if own.binary_search(f).is_err() && segment_hits_triangle(a, d, tri, 0.0) {
                    return true;
                }
            }
            if c == end {
                return false;
            }
            let k = if t_max[0] <= t_max[1] && t_max[0] <= t_max[2] {
                0
            } else if t_max[1] <= t_max[2] {
                1
            } else {
                2
            };
            if t_max[k] > 1.0 {
                return false;
            }
            let next = c[k] as i64 + step[k];
            if next < 0 || next >= self.dims[k] as i64 {
                return false;
            }
            c[k] = next as usize;
            t_max[k] += t_delta[k];
        }
        false
    }
}

/// Möller–Trumbore: whether `a + t·d`, `from < t < 1`, crosses the triangle (its edges included).
fn segment_hits_triangle(a: Vec3, d: Vec3, tri: &[Vec3; 3], from: f64) -> bool {
    let e1 = sub(tri[1], tri[0]);
    let e2 = sub(tri[2], tri[0]);
    let p = cross(d, e2);
    let det = dot(e1, p);
    if det.abs() <= 1e-14 * (norm2(e1) * norm2(d)).sqrt() * norm2(e2).sqrt() {
        return false;
    }
    let s = sub(a, tri[0]);
    let u = dot(s, p) / det;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = cross(s, e1);
    let v = dot(d, q) / det;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = dot(e2, q) / det;
    t > from.max(1e-9) && t < 1.0 - 1e-9
}

/// Skinning weights of `mesh` at `positions` for the bones `heads[b]–tails[b]` (same space).
///
/// `progress` is called after the factorisation and after every three bones; returning
/// `false` cancels with [`Error::Cancelled`].
pub fn skin_weights(
    mesh: &Mesh,
    positions: &[Vec3],
    heads: &[Vec3],
    tails: &[Vec3],
    options: &Options,
    progress: &mut dyn FnMut(Progress) -> bool,
) -> Result<Weights> {
    options.validate()?;
    check_geometry(mesh, positions)?;
    let n = positions.len();
    let nb = heads.len();
    if n == 0 {
        return Err(Error::mesh("the mesh has no vertices to weight"));
    }
    if nb == 0 {
        return Err(Error::param("no bones to weight the mesh to (the armature has no deform bones)"));
    }
    if tails.len() != nb {
        return Err(Error::param(format!("{} bone heads but {} bone tails", nb, tails.len())));
    }
    for (b, (h, t)) in heads.iter().zip(tails).enumerate() {
        if !h.iter().chain(t).all(|c| c.is_finite() && c.abs() <= crate::mesh::MAX_COORDINATE) {
            return Err(Error::param(format!("bone {b} has a non-finite or out-of-range head or tail ({h:?}, {t:?})")));
        }
    }
    let k = options.max_influences.min(nb);

    // Distances and heat sources.
    let all: Vec<Vec3> = positions.iter().chain(heads).chain(tails).copied().collect();
    let diag = bbox_diagonal(&all);
    // The model's length (1 for a single point): the floors below are relative to it.
    let length = if diag > 0.0 { diag } else { 1.0 };
    let root = component_roots(mesh)?;
    let sight = if options.visibility && mesh.n_faces() > 0 { Some(Sight::new(mesh, positions, &root)?) } else { None };
    // Per vertex: (squared distance to the nearest seeing bone, its index, whether none sees it).
    let grid = if sight.is_some() && options.segment_test { Some(SegmentGrid::new(mesh, positions)?) } else { None };
    // The level of bone `b` at vertex `i` (lower sees better): 0 behind every face around the
    // vertex and the segment to it crossing no other face; 1 behind those faces only; 2 behind
    // the vertex normal only; 3 in front. Without the segment test levels 0 and 1 are one.
    let level_of = |i: usize, q: Vec3| -> usize {
        let x = positions[i];
        match sight.as_ref().map_or(0, |s| s.level(i, sub(q, x))) {
            0 => match (&grid, &sight) {
                (Some(g), Some(s)) if g.blocked(x, q, s.faces.of(i)) => 1,
                _ => 0,
            },
            l => l + 1,
        }
    };
    // Per vertex: (squared distance to the nearest seeing bone, its index, whether none sees
    // it, its level). The segment test is run only on the bones the local test lets through,
    // nearest first, until one passes.
    let seeds: Vec<(f64, u32, bool, u8)> = try_par_collect(
        (0..n).into_par_iter().map(|i| {
            let x = positions[i];
            let mut best = [(f64::INFINITY, u32::MAX); 4];
            let mut local = Vec::new();
            for b in 0..nb {
                let q = closest_on_segment(x, heads[b], tails[b]);
                let d2 = norm2(sub(q, x));
                let level = sight.as_ref().map_or(0, |s| s.level(i, sub(q, x))) + 1;
                if level == 1 && grid.is_some() {
                    local.push((d2, b as u32, q));
                }
                for l in level..4 {
                    if d2 < best[l].0 {
                        best[l] = (d2, b as u32);
                    }
                }
            }
            local.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            match (&grid, &sight) {
                (Some(g), Some(s)) => {
                    if let Some(&(d2, b, _)) = local.iter().find(|c| !g.blocked(x, c.2, s.faces.of(i))) {
                        best[0] = (d2, b);
                    }
                }
                _ => best[0] = best[1],
            }
            let pick = best.iter().position(|b| b.1 != u32::MAX).unwrap_or(3);
            (best[pick].0, best[pick].1, pick == 3 && sight.is_some(), pick as u8)
        }),
        "the nearest bones",
    )?;

    // The system (−C + M H), factored once.
    let (chol, diag_h) = factor(mesh, positions, options, &seeds, &root, length)?;
    let per_pass = nb.div_ceil(3);
    let solves = per_pass * (1 + options.smooth_passes);
    if !progress(Progress { stage: Stage::Factor, done: 0, total: solves, bones: 0, fraction: 0.3 }) {
        return Err(Error::Cancelled);
    }

    // The sources' right-hand sides: p_b,i shared among the bones as near as the chosen one
    // that see the vertex as well.
    let sources: Vec<Vec<(u32, f64)>> = try_par_collect(
        (0..n).into_par_iter().map(|i| {
            let (d2, b0, _, level0) = seeds[i];
            let x = positions[i];
            let ties: Vec<u32> = (0..nb)
                .filter(|&b| {
                    let q = closest_on_segment(x, heads[b], tails[b]);
                    b == b0 as usize || (norm2(sub(q, x)) <= d2 * (1.0 + 2e-6) && level_of(i, q) <= level0 as usize)
                })
                .map(|b| b as u32)
                .collect();
            let share = 1.0 / ties.len() as f64;
            ties.into_iter().map(|b| (b, share)).collect()
        }),
        "the heat sources",
    )?;
    let affinity = if options.near_cut > 0.0 { Some(bone_affinity(heads, tails, options.near_cut)?) } else { None };
    let cut = Cut { k, prune: options.prune, smooth: options.smooth_cut, affinity: affinity.as_deref() };

    let mut raw = try_vec(n * nb, 0.0f64, "the raw weights")?;
    let mut values = try_vec(n * nb, 0.0f32, "the weights")?;
    let mut rhs = try_vec(n, [0.0f64; 3], "the weights' right-hand side")?;
    let total_bones = nb * (1 + options.smooth_passes);
    for pass in 0..=options.smooth_passes {
        for b0 in (0..nb).step_by(3) {
            rhs.iter_mut().for_each(|r| *r = [0.0; 3]);
            if pass == 0 {
                for (i, src) in sources.iter().enumerate() {
                    for &(b, s) in src {
                        let b = b as usize;
                        if b >= b0 && b < b0 + 3 {
                            rhs[i][b - b0] = diag_h[i] * s;
                        }
                    }
                }
            } else {
                // A pass of smoothing: the cut weights are the heat's sources.
                for (i, r) in rhs.iter_mut().enumerate() {
                    for c in 0..3.min(nb - b0) {
                        r[c] = diag_h[i] * values[i * nb + b0 + c] as f64;
                    }
                }
            }
            chol.solve_points(&mut rhs)?;
            for (i, r) in rhs.iter().enumerate() {
                for c in 0..3.min(nb - b0) {
                    raw[i * nb + b0 + c] = r[c];
                }
            }
            let bones = (b0 + 3).min(nb);
            let done = pass * per_pass + b0 / 3 + 1;
            let fraction = 0.3 + 0.65 * (pass * nb + bones) as f64 / total_bones as f64;
            if !progress(Progress { stage: Stage::Solve, done, total: solves, bones, fraction }) {
                return Err(Error::Cancelled);
            }
        }
        // Clamp, keep the k largest (cut continuously), renormalise.
        values.par_chunks_mut(nb).zip(raw.par_chunks(nb)).zip(sources.par_iter()).for_each(|((out, row), src)| {
            out.iter_mut().for_each(|w| *w = 0.0);
            normalise_row(row, src, &cut, out);
        });
    }
    let nearest = try_collect(seeds.iter().map(|s| s.1), "the nearest bones")?;
    let unseen = seeds.iter().filter(|s| s.2).count();
    if !progress(Progress { stage: Stage::Normalise, done: solves, total: solves, bones: nb, fraction: 1.0 }) {
        return Err(Error::Cancelled);
    }
    Ok(Weights { n, bones: nb, values, nearest, unseen })
}

/// The distance between segments `a0–a1` and `b0–b1`: the least over 33 points evenly along
/// each of the distance to the other (exact for touching bones, within 1/64 of the shorter
/// length otherwise — the affinity only ranks near bones).
fn segment_distance(a0: Vec3, a1: Vec3, b0: Vec3, b1: Vec3) -> f64 {
    let mut best = f64::INFINITY;
    for s in 0..=32 {
        let t = s as f64 / 32.0;
        let p = add(a0, scale(sub(a1, a0), t));
        let q = add(b0, scale(sub(b1, b0), t));
        best = best.min(norm2(sub(closest_on_segment(p, b0, b1), p))).min(norm2(sub(closest_on_segment(q, a0, a1), q)));
    }
    best.sqrt()
}

/// `A[j·B + i] = 1 / (D_ji / ℓ + δ)²` (`ℓ` the median bone length, or the model's scale when
/// every bone has zero length): how much of bone `j`'s weight the cut gives to a kept bone `i`.
fn bone_affinity(heads: &[Vec3], tails: &[Vec3], delta: f64) -> Result<Vec<f64>> {
    let nb = heads.len();
    let mut lengths: Vec<f64> = try_collect(heads.iter().zip(tails).map(|(h, t)| norm2(sub(*t, *h)).sqrt()), "the bones' lengths")?;
    lengths.sort_by(f64::total_cmp);
    let median = lengths[nb / 2];
    let ell = if median > 0.0 { median } else { bbox_diagonal(&heads.iter().chain(tails).copied().collect::<Vec<_>>()).max(1e-300) };
    try_par_collect(
        (0..nb * nb).into_par_iter().map(|ji| {
            let (j, i) = (ji / nb, ji % nb);
            let d = if i == j { 0.0 } else { segment_distance(heads[j], tails[j], heads[i], tails[i]) };
            1.0 / (d / ell + delta).powi(2)
        }),
        "the bones' affinity",
    )
}

/// Factors `−C + M H` (`seeds`: squared distance to each vertex's heat source), returning the
/// factor and the diagonal `M H`. Masses are floored at 10⁻⁶ of the mean (or of `length²` when
/// every face is degenerate), distances at 10⁻² of the vertex's own size `√m_i` (so
/// `h_i m_i ≤ 10⁴`: a vertex on a bone is nearly fixed, and the row stays well scaled next to
/// the dimensionless `C`). A component whose largest `m_i h_i` is below 10⁻⁸ (far from every
/// bone compared to its size) has its heat raised to that: with less, rounding in `C`
/// (~10⁻¹⁶) would swamp it; its vertices keep their sources. Should rounding make the matrix
/// indefinite (cotangents of needle triangles can be ~10¹⁶), the uniform Laplacian — a graph
/// Laplacian, so `−C + M H` is diagonally dominant — takes the operator's place.
fn factor(
    mesh: &Mesh,
    positions: &[Vec3],
    options: &Options,
    seeds: &[(f64, u32, bool, u8)],
    root: &[u32],
    length: f64,
) -> Result<(Cholesky, Vec<f64>)> {
    let n = positions.len();
    let mut last = None;
    for kind in [options.kind, Kind::Uniform] {
        let lap = laplacian(mesh, positions, kind, MassKind::Ring)?;
        let mass = lap.mass();
        let mean_mass = mass.iter().sum::<f64>() / n as f64;
        let m_floor = 1e-6 * if mean_mass > 0.0 { mean_mass } else { length * length };
        let mut diag_h: Vec<f64> = try_collect(
            (0..n).map(|i| {
                let m = mass[i].max(m_floor);
                let d2 = seeds[i].0.max(1e-4 * m);
                m * options.heat / d2
            }),
            "the heat",
        )?;
        let mut top = try_vec(n, 0.0f64, "the components' heat")?;
        for (i, &h) in diag_h.iter().enumerate() {
            let r = root[i] as usize;
            top[r] = top[r].max(h);
        }
        for (i, h) in diag_h.iter_mut().enumerate() {
            let t = top[root[i] as usize];
            if t < 1e-8 {
                *h = if t > 0.0 { *h * (1e-8 / t) } else { 1e-8 };
            }
        }
        let (pattern, values, _) = lap.into_parts();
        let mut a = SymMatrix { pattern: pattern.sym_pattern(), values };
        a.values.par_iter_mut().for_each(|v| *v = -*v);
        for (i, &h) in diag_h.iter().enumerate() {
            a.add_diag(i, h);
        }
        match Cholesky::new(&a, CholeskyOptions::solve_many()) {
            Ok(c) => return Ok((c, diag_h)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| Error::solver("the weights' system could not be factored")))
}

/// How a vertex's row is cut to its `k` largest weights (see [`normalise_row`]).
struct Cut<'a> {
    k: usize,
    prune: f64,
    smooth: bool,
    /// `B × B`, [`bone_affinity`]: with it, the cut's leftovers go to the kept bones near theirs.
    affinity: Option<&'a [f64]>,
}

/// One vertex's row: clamp at 0, keep the `k` largest, renormalise; the `f32` row sums to 1 (the
/// rounding put on the largest entry). A row with nothing positive (a solve that lost every
/// digit) takes its heat sources.
///
/// The cut: with `smooth`, the threshold `t = max(w₍ₖ₊₁₎, prune · w₍₁₎)` is *subtracted*
/// from the kept weights (`e_i = max(w_i − t, 0)`), so a bone leaves a vertex's top `k` with a
/// weight that has already fallen to 0 — the result is continuous where two bones swap ranks (a
/// plain cut jumps there by `w₍ₖ₎/Σ`). What is left, `min(w_j, t)` of every bone `j`, goes back
/// to the kept bones: all alike (renormalising), or with an affinity `A` in proportion to
/// `A_ji e_i` — mostly to the kept bones near bone `j` (its neighbours along the chain move
/// as it does), still continuous because every share is proportional to an `e_i` that is 0 at a
/// swap (with every `A_ji > 0`, as [`bone_affinity`] makes them: the top bone's `e` is then always
/// part of each denominator). Should the subtraction leave nothing (the kept weights all equal to `t`), the plain cut
/// is used. Without `smooth`, weights below `t` are dropped.
fn normalise_row(row: &[f64], sources: &[(u32, f64)], cut: &Cut, out: &mut [f32]) {
    let nb = out.len();
    let mut idx: Vec<(f64, usize)> = row.iter().enumerate().filter(|(_, &w)| w > 0.0 && w.is_finite()).map(|(b, &w)| (w, b)).collect();
    if idx.is_empty() {
        idx = sources.iter().map(|&(b, s)| (s, b as usize)).collect();
    }
    // Largest first; ties by bone index (deterministic).
    idx.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let next = idx.get(cut.k).map_or(0.0, |p| p.0);
    let top = idx[0].0;
    let t = next.max(cut.prune * top);
    let mut kept: Vec<(f64, usize)> =
        if cut.smooth { idx.iter().take(cut.k).filter(|p| p.0 > t).map(|&(w, b)| (w - t, b)).collect() } else { Vec::new() };
    if let (Some(a), false) = (cut.affinity, kept.is_empty()) {
        let mut extra = vec![0.0f64; kept.len()];
        for &(w, j) in &idx {
            let rest = w.min(t);
            let den: f64 = kept.iter().map(|&(e, i)| a[j * nb + i] * e).sum();
            if rest > 0.0 && den > 0.0 {
                for (x, &(e, i)) in extra.iter_mut().zip(&kept) {
                    *x += rest * a[j * nb + i] * e / den;
                }
            }
        }
        kept.iter_mut().zip(&extra).for_each(|(p, x)| p.0 += x);
    }
    if kept.is_empty() {
        idx.truncate(cut.k);
        idx.retain(|&(w, _)| w >= t);
        kept = idx;
    }
    if kept.is_empty() {
        kept.push((1.0, sources.first().map_or(0, |s| s.0 as usize)));
    }
    let sum: f64 = kept.iter().map(|p| p.0).sum();
    let mut s32 = 0.0f32;
    for &(w, b) in &kept {
        out[b] = (w / sum) as f32;
    }
    for &(_, b) in kept.iter().rev() {
        s32 += out[b];
    }
    let b0 = kept[0].1;
    out[b0] += 1.0 - s32;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cut(k: usize, prune: f64, smooth: bool) -> Cut<'static> {
        Cut { k, prune, smooth, affinity: None }
    }

    #[test]
    fn a_row_is_clamped_truncated_and_sums_to_one() {
        let row = [0.5, -0.01, 0.3, 0.1, 0.05, 0.06];
        let mut out = [0.0f32; 6];
        normalise_row(&row, &[(0, 1.0)], &cut(4, 1e-3, false), &mut out);
        assert_eq!(out[1], 0.0);
        assert_eq!(out[4], 0.0, "the fifth largest is dropped");
        assert_eq!(out.iter().filter(|&&w| w > 0.0).count(), 4);
        assert!((out.iter().map(|&w| w as f64).sum::<f64>() - 1.0).abs() < 1e-7);
        assert!((out[0] as f64 - 0.5 / 0.96).abs() < 1e-6);
        // Nothing positive: the heat sources.
        let mut out = [0.0f32; 3];
        normalise_row(&[-1.0, f64::NAN, 0.0], &[(2, 1.0)], &cut(4, 1e-3, true), &mut out);
        assert_eq!(out, [0.0, 0.0, 1.0]);
        // The smooth cut subtracts the fifth largest (0.05) from the four kept.
        let mut out = [0.0f32; 6];
        normalise_row(&row, &[(0, 1.0)], &cut(4, 1e-3, true), &mut out);
        let kept = [0.45, 0.0, 0.25, 0.05, 0.0, 0.01];
        for (o, w) in out.iter().zip(kept) {
            assert!((*o as f64 - w / 0.76).abs() < 1e-6, "{out:?}");
        }
        // Continuous: as the 5th and 4th swap ranks, the two rows agree.
        let (mut a, mut b) = ([0.0f32; 6], [0.0f32; 6]);
        normalise_row(&[0.5, 0.0, 0.3, 0.1, 0.06, 0.06 - 1e-9], &[(0, 1.0)], &cut(4, 0.0, true), &mut a);
        normalise_row(&[0.5, 0.0, 0.3, 0.1, 0.06 - 1e-9, 0.06], &[(0, 1.0)], &cut(4, 0.0, true), &mut b);
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6), "{a:?} {b:?}");
    }

    #[test]
    fn the_near_cut_hands_leftovers_to_the_near_kept_bones() {
        // Bones 0, 1, 2; bone 2 is dropped (k = 2), t = 0.2: e = (0.3, 0.1). Bone 2 is near
        // bone 1 (A₂₁ = 9, A₂₀ = 1); bones 0 and 1 mostly keep their own leftovers (every entry
        // positive, as `bone_affinity` makes them: that is what keeps the cut continuous).
        let a = [1.0, 0.01, 0.01, 0.01, 1.0, 0.01, 1.0, 9.0, 1.0];
        let near = Cut { k: 2, prune: 0.0, smooth: true, affinity: Some(&a) };
        let mut out = [0.0f32; 3];
        normalise_row(&[0.5, 0.3, 0.2], &[(0, 1.0)], &near, &mut out);
        // Each leftover of 0.2 splits as A_j0·0.3 : A_j1·0.1.
        let split = |a0: f64, a1: f64| (0.2 * a0 * 0.3 / (a0 * 0.3 + a1 * 0.1), 0.2 * a1 * 0.1 / (a0 * 0.3 + a1 * 0.1));
        let (l0, l1, l2) = (split(1.0, 0.01), split(0.01, 1.0), split(1.0, 9.0));
        assert!((l2.0 - 0.05).abs() < 1e-12 && (l2.1 - 0.15).abs() < 1e-12, "bone 2's share goes 1 : 3");
        let want = [0.3 + l0.0 + l1.0 + l2.0, 0.1 + l0.1 + l1.1 + l2.1, 0.0];
        for (o, w) in out.iter().zip(want) {
            assert!((*o as f64 - w).abs() < 1e-6, "{out:?} vs {want:?}");
        }
        // Plain renormalisation for comparison: (0.75, 0.25).
        normalise_row(&[0.5, 0.3, 0.2], &[(0, 1.0)], &cut(2, 0.0, true), &mut out);
        assert!((out[0] - 0.75).abs() < 1e-6);
        // Still continuous where two bones swap ranks.
        let (mut x, mut y) = ([0.0f32; 3], [0.0f32; 3]);
        normalise_row(&[0.5, 0.25, 0.25 - 1e-9], &[(0, 1.0)], &near, &mut x);
        normalise_row(&[0.5, 0.25 - 1e-9, 0.25], &[(0, 1.0)], &near, &mut y);
        assert!(x.iter().zip(&y).all(|(p, q)| (p - q).abs() < 1e-6), "{x:?} {y:?}");
    }

    #[test]
    fn bones_that_touch_are_near() {
        let a = bone_affinity(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 5.0, 0.0]], &[[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 5.0, 0.0]], 0.1)
            .unwrap();
        assert!((a[1] - 100.0).abs() < 1e-9 && (a[0] - 100.0).abs() < 1e-9, "touching: 1/δ²");
        assert!(a[2] < 0.05, "five lengths away: {}", a[2]);
        assert!(a.iter().all(|v| v.is_finite() && *v > 0.0));
    }

    #[test]
    fn segments_through_faces_are_blocked() {
        let tri = [[0.0, -1.0, -1.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]];
        assert!(segment_hits_triangle([-1.0, 0.0, 0.0], [2.0, 0.0, 0.0], &tri, 0.0));
        assert!(!segment_hits_triangle([-1.0, 0.0, 0.0], [0.5, 0.0, 0.0], &tri, 0.0), "stops short");
        assert!(!segment_hits_triangle([-1.0, 0.0, 0.0], [2.0, 0.0, 0.0], &tri, 0.6), "the hit at t = 0.5 is too near the start");
        assert!(!segment_hits_triangle([-1.0, 5.0, 0.0], [2.0, 0.0, 0.0], &tri, 0.0), "passes beside");
        // A wall of two quads in x = 0; a segment through it is blocked, one beside it, one
        // starting on the wall's own face, and one along the grid's diagonal are not / are.
        let pos = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0], [0.0, 2.0, 0.0], [0.0, 2.0, 1.0], [3.0, 3.0, 3.0]];
        let polys = vec![vec![0, 1, 2, 3], vec![1, 4, 5, 2]];
        let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
        let g = SegmentGrid::new(&mesh, &pos).unwrap();
        assert!(g.blocked([-1.0, 0.5, 0.5], [1.0, 1.5, 0.5], &[]));
        assert!(!g.blocked([-1.0, 2.5, 0.5], [1.0, 2.5, 0.5], &[]));
        assert!(!g.blocked([0.0, 0.5, 0.5], [1.0, 0.5, 0.5], &[0]), "its own face does not count");
        assert!(g.blocked([-1.0, 0.2, 0.2], [3.0, 1.0, 0.6], &[]), "across several cells");
    }

    #[test]
    fn closest_point_on_a_segment() {
        assert_eq!(closest_on_segment([0.5, 1.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0]), [0.5, 0.0, 0.0]);
        assert_eq!(closest_on_segment([-2.0, 1.0, 0.0], [0.0; 3], [1.0, 0.0, 0.0]), [0.0; 3]);
        assert_eq!(closest_on_segment([3.0, 1.0, 0.0], [1.0; 3], [1.0; 3]), [1.0; 3]);
    }
}
