// SPDX-License-Identifier: GPL-3.0-or-later
//! The sparsity pattern of a Laplacian and the maps that fill it, built from connectivity only.
//!
//! Assembly is split the way faer splits symbolic from numeric factorisation: the pattern
//! (which vertex pairs interact, where each face's contribution lands) depends on topology
//! alone and is built once; every later assembly — each smoothing iteration, each contraction
//! step, each brush dab — only recomputes per-face weights and *gathers* them into the fixed
//! pattern. The gather is race-free (each matrix entry sums its own list of contributions), so
//! it runs in parallel without atomics and is deterministic.
//!
//! Layout: a symmetric matrix stored as CSR with sorted columns and an explicit diagonal.
//! Because it is symmetric, the same arrays are also its CSC form (faer's `SparseColMat`).

use std::sync::Arc;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::solve::SymPattern;
use crate::util::split_mut_at;

/// The most corners one face may have (every operator kind).
///
/// TQLBO and the polygon Laplacian couple every pair of a face's corners — inherent to
/// averaging all fan triangulations, and to the polygon Laplacian's prolongation — so a face of
/// `n` corners costs `n(n−1)/2` matrix entries and a dense clique in the Cholesky factor
/// (`n³/3` flops); and every kernel today (cotan and uniform included: uniform's ring mass
/// averages all fans) fills a dense `n × n` local matrix per worker thread. At this limit one
/// face needs about 2.1 M pairs (≈ 150 MB of pattern and gather arrays, a 33 MB local matrix, a
/// 3·10⁹-flop clique); a 12000-gon would need 575 MB for its pair weights alone and 1.2 GB of
/// local matrix per thread, which aborted the process. Rather than silently switching huge faces
/// to a cheaper, different operator (the fan of one corner breaks the rotation symmetry and
/// linear precision that make TQLBO what it is), such faces are refused up front, before any
/// allocation, with an [`Error::InvalidMesh`] that names the face and its corner count; the user
/// can triangulate or split it (Blender: Face ▸ Triangulate / Poke). A later kernel that is
/// linear in the corner count for the `Edges` and `Fan` layouts could lift the limit for those.
pub const MAX_COMPLETE_CORNERS: usize = 2048;

/// The error of a failed allocation of one of the Laplacian's buffers (see [`crate::util`]).
fn out_of_memory(bytes: usize, what: &str) -> Error {
    crate::util::out_of_memory(bytes, &format!("the Laplacian's {what}"))
}

/// [`crate::util::try_with_capacity`] for one of the Laplacian's buffers.
pub(crate) fn try_with_capacity<T>(len: usize, what: &str) -> Result<Vec<T>> {
    crate::util::try_with_capacity(len, &format!("the Laplacian's {what}"))
}

/// [`crate::util::try_zeroed`] for one of the Laplacian's buffers.
pub(crate) fn try_zeroed<T: bytemuck::Zeroable>(len: usize, what: &str) -> Result<Vec<T>> {
    crate::util::try_zeroed(len, &format!("the Laplacian's {what}"))
}

/// [`crate::util::try_vec`] for one of the Laplacian's buffers.
pub(crate) fn try_filled<T: Clone>(len: usize, value: T, what: &str) -> Result<Vec<T>> {
    crate::util::try_vec(len, value, &format!("the Laplacian's {what}"))
}

/// Which vertex pairs of one face can carry a weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairLayout {
    /// The face's edges only (uniform Laplacian).
    Edges,
    /// Edges plus the diagonals of the fan from corner 0 (cotangent of a fan triangulation).
    Fan,
    /// Every pair of corners (TQLBO averages all fans; the polygon Laplacian's prolongation
    /// couples every corner with every other).
    Complete,
}

impl PairLayout {
    /// Number of pairs of a face with `n` corners.
    #[inline]
    pub fn count(self, n: usize) -> usize {
        match self {
            _ if n == 3 => 3,
            PairLayout::Edges => n,
            PairLayout::Fan => 2 * n - 3,
            PairLayout::Complete => n * (n - 1) / 2,
        }
    }

    /// Position of local pair `(a, b)`, `a < b`, in [`PairLayout::for_each`]'s order.
    #[inline]
    pub fn index(self, n: usize, a: usize, b: usize) -> usize {
        debug_assert!(a < b && b < n);
        match self {
            PairLayout::Complete => a * n - a * (a + 1) / 2 + (b - a - 1),
            PairLayout::Edges | PairLayout::Fan => {
                if b == a + 1 {
                    a
                } else if a == 0 && b == n - 1 {
                    n - 1
                } else {
                    n + (b - 2)
                }
            }
        }
    }

    /// Calls `f(b)` for every corner `b` that local corner `a` is paired with.
    #[inline]
    pub fn partners(self, n: usize, a: usize, mut f: impl FnMut(usize)) {
        let prev = (a + n - 1) % n;
        let next = (a + 1) % n;
        match self {
            PairLayout::Complete => (0..n).filter(|&b| b != a).for_each(f),
            PairLayout::Fan if a == 0 => (1..n).for_each(f),
            PairLayout::Edges | PairLayout::Fan => {
                f(prev);
                if next != prev {
                    f(next);
                }
                if self == PairLayout::Fan && prev != 0 && next != 0 {
                    f(0);
                }
            }
        }
    }

    /// Calls `f(a, b)` with `a < b` for each local pair, in the layout's canonical order.
    #[inline]
    pub fn for_each(self, n: usize, mut f: impl FnMut(usize, usize)) {
        match self {
            PairLayout::Complete => {
                for a in 0..n {
                    for b in a + 1..n {
                        f(a, b);
                    }
                }
            }
            PairLayout::Edges | PairLayout::Fan => {
                for a in 0..n - 1 {
                    f(a, a + 1);
                }
                f(0, n - 1);
                if self == PairLayout::Fan {
                    for b in 2..n.saturating_sub(1) {
                        f(0, b);
                    }
                }
            }
        }
    }
}

/// Blocks of this many rows / faces are the unit of parallel work.
pub(crate) const BLOCK: usize = 2048;

/// One block of rows after pass 1: the sorted entries of all its rows, one after the other, and
/// per row `(entries with duplicates, distinct columns + the diagonal)`.
type RowBlock = (Vec<(u32, u32)>, Vec<(u32, u32)>);

/// Sparsity pattern of a symmetric `#V × #V` Laplacian plus the gather maps that fill it.
#[derive(Debug, Clone)]
pub struct Pattern {
    n: usize,
    layout: PairLayout,
    /// `#F + 1` offsets: face `f`'s pairs are `face_pairs[f]..face_pairs[f + 1]`.
    face_pairs: Vec<u32>,
    /// The structure — CSR row pointers (`#V + 1`), column indices sorted within each row with
    /// the diagonal included, each row's diagonal position — held as the solver pattern itself,
    /// so that [`Pattern::sym_pattern`] shares it instead of copying it (issue 23: the copy was
    /// ~60 MB of fresh memory on a first smoothing call at 1.4M vertices).
    sym: Arc<SymPattern>,
    /// `nnz + 1` offsets into `gather`: the pairs that add up to each entry (empty on the
    /// diagonal, which is minus the row sum).
    gather_ptr: Vec<u32>,
    gather: Vec<u32>,
    /// Vertex → corners map (`#V + 1` offsets and corner ids), to sum per-corner masses.
    v2c_ptr: Vec<u32>,
    v2c: Vec<u32>,
    /// For each entry, how many faces have it as an edge (0 for a diagonal pair or the
    /// diagonal entry; 1 on a boundary, 2 inside a manifold, ≥ 3 non-manifold; saturating).
    edge_faces: Vec<u8>,
}

/// Marks a gathered pair as a polygon edge (as opposed to a diagonal) during construction.
const EDGE_BIT: u32 = 1 << 31;

impl Pattern {
    /// Builds the pattern of `mesh` for a layout.
    ///
    /// Row-parallel: every vertex walks its own corners (the vertex → corner map), lists the
    /// partners its faces pair it with, sorts them and merges duplicates. A first pass counts,
    /// a second writes into the now-known row ranges, so no global scatter or sort is needed.
    /// Cost: linear in the number of face pairs.
    ///
    /// Errors ([`Error::InvalidMesh`]): a face with more than [`MAX_COMPLETE_CORNERS`] corners,
    /// more than 10⁹ face pairs in total, or an
    /// allocation that fails (reported, never an abort).
    pub fn new(mesh: &Mesh, layout: PairLayout) -> Result<Pattern> {
        let n = mesh.n_vertices();
        let nf = mesh.n_faces();
        let fo = mesh.face_offsets();
        let cv = mesh.corner_verts();

        // Pairs per face, the work bounded before anything is allocated.
        check_face_sizes(fo)?;
        let mut face_pairs = try_with_capacity(nf + 1, "face offsets")?;
        face_pairs.push(0u32);
        let mut total = 0usize;
        for w in fo.windows(2) {
            total += layout.count((w[1] - w[0]) as usize);
            if 2 * total >= EDGE_BIT as usize {
                return Err(Error::mesh(format!(
                    "the mesh's faces have more than {} corner pairs in total: more than this build supports",
                    EDGE_BIT / 2
                )));
            }
            face_pairs.push(total as u32);
        }

        let c2f = mesh.corner_faces()?;
        let (v2c_ptr, v2c) = mesh.vertex_corners()?;

        // The (column, pair) entries of row v, sorted by column.
        let row_entries = |v: usize, out: &mut Vec<(u32, u32)>| -> Result<()> {
            out.clear();
            for &c in &v2c[v2c_ptr[v] as usize..v2c_ptr[v + 1] as usize] {
                let f = c2f[c as usize] as usize;
                let s = fo[f] as usize;
                let k = fo[f + 1] as usize - s;
                let a = c as usize - s;
                let partners = if layout == PairLayout::Complete { k - 1 } else { 3 };
                out.try_reserve(partners).map_err(|_| out_of_memory(8 * (out.len() + partners), "row entries"))?;
                let (verts, base) = (&cv[s..s + k], face_pairs[f]);
                if layout == PairLayout::Complete {
                    // The same entries in the same order as `partners` and `index` give (tested
                    // against them), without the per-pair layout dispatch and bounds checks:
                    // pair (lo, hi) of a complete face sits at `lo·k − lo(lo+1)/2 + hi − lo − 1`.
                    for (b, &vb) in verts.iter().enumerate() {
                        if b == a {
                            continue;
                        }
                        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                        let edge = if hi == lo + 1 || (lo == 0 && hi == k - 1) { EDGE_BIT } else { 0 };
                        let idx = lo * k - lo * (lo + 1) / 2 + (hi - lo - 1);
                        out.push((vb, (base + idx as u32) | edge));
                    }
                    continue;
                }
                layout.partners(k, a, |b| {
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    let edge = if hi == lo + 1 || (lo == 0 && hi == k - 1) { EDGE_BIT } else { 0 };
                    out.push((verts[b], (base + layout.index(k, lo, hi) as u32) | edge));
                });
            }
            // Lexicographic (column, pair) order as one u64 key: one compare per step.
            out.sort_unstable_by_key(|&(c, p)| (u64::from(c) << 32) | u64::from(p));
            Ok(())
        };

        // Pass 1, per block of rows: the sorted entries of every row (kept for pass 2), and per
        // row the number of entries (with duplicates) and of distinct columns (+ the diagonal).
        let row_blocks: Vec<usize> = (0..=n.div_ceil(BLOCK)).map(|b| (b * BLOCK).min(n)).collect();
        let blocks: Vec<RowBlock> = (0..row_blocks.len() - 1)
            .into_par_iter()
            .map(|b| {
                let mut buf = Vec::new();
                let mut ents: Vec<(u32, u32)> = Vec::new();
                let mut counts = try_with_capacity(row_blocks[b + 1] - row_blocks[b], "row counts")?;
                for v in row_blocks[b]..row_blocks[b + 1] {
                    row_entries(v, &mut buf)?;
                    let distinct = buf.windows(2).filter(|w| w[0].0 != w[1].0).count() + usize::from(!buf.is_empty());
                    counts.push((buf.len() as u32, distinct as u32 + 1));
                    ents.try_reserve(buf.len()).map_err(|_| out_of_memory(8 * (ents.len() + buf.len()), "row entries"))?;
                    ents.extend_from_slice(&buf);
                }
                Ok((ents, counts))
            })
            .collect::<Result<_>>()?;
        let counts = blocks.iter().flat_map(|(_, c)| c.iter().copied());
        let mut row_ptr = try_with_capacity(n + 1, "row pointers")?;
        let mut gather_row = try_with_capacity(n + 1, "gather offsets")?;
        row_ptr.push(0u32);
        gather_row.push(0u32);
        let (mut acc, mut gacc) = (0u64, 0u64);
        for (g, k) in counts {
            acc += k as u64;
            gacc += g as u64;
            row_ptr.push(acc as u32);
            gather_row.push(gacc as u32);
        }
        if acc >= u32::MAX as u64 {
            return Err(Error::mesh(format!("the Laplacian would have {acc} entries: more than this build supports")));
        }
        let nnz = acc as usize;

        // Pass 2: columns, diagonal positions, gather offsets and gathered pair ids.
        let mut col_idx = try_zeroed(nnz, "column indices")?;
        let mut gather_ptr = try_zeroed(nnz + 1, "gather offsets")?;
        let mut gather = try_zeroed(gacc as usize, "gather map")?;
        let mut diag = try_zeroed(n, "diagonal positions")?;
        let mut edge_faces = try_zeroed(nnz, "edge counts")?;
        {
            let entry_bounds: Vec<usize> = row_blocks.iter().map(|&r| row_ptr[r] as usize).collect();
            let gather_bounds: Vec<usize> = row_blocks.iter().map(|&r| gather_row[r] as usize).collect();
            let cols = split_mut_at(&mut col_idx, &entry_bounds);
            let gps = split_mut_at(&mut gather_ptr[..nnz], &entry_bounds);
            let gs = split_mut_at(&mut gather, &gather_bounds);
            let ds = split_mut_at(&mut diag, &row_blocks);
            let efs = split_mut_at(&mut edge_faces, &entry_bounds);
            let (row_ptr, gather_row) = (&row_ptr, &gather_row);
            cols.into_par_iter().zip(gps).zip(gs.into_par_iter().zip(ds).zip(efs)).zip(blocks.par_iter()).enumerate().for_each(
                |(b, (((cols, gps), ((gs, ds), efs)), (ents, _)))| {
                    let (e0, g0) = (entry_bounds[b], gather_bounds[b]);
                    for (k, d) in ds.iter_mut().enumerate() {
                        let r = row_blocks[b] + k;
                        let gbase = gather_row[r] as usize;
                        let buf = &ents[gbase - g0..gather_row[r + 1] as usize - g0];
                        let mut e = row_ptr[r] as usize - e0;
                        let mut diag_done = false;
                        let mut q = 0usize;
                        loop {
                            let next_col = if q < buf.len() { buf[q].0 } else { u32::MAX };
                            if !diag_done && (r as u32) < next_col {
                                cols[e] = r as u32;
                                gps[e] = (gbase + q) as u32; // empty range
                                *d = (e0 + e) as u32;
                                diag_done = true;
                                e += 1;
                                continue;
                            }
                            if q == buf.len() {
                                break;
                            }
                            cols[e] = next_col;
                            gps[e] = (gbase + q) as u32;
                            let mut edges = 0u8;
                            while q < buf.len() && buf[q].0 == next_col {
                                gs[gbase + q - g0] = buf[q].1 & !EDGE_BIT;
                                if buf[q].1 & EDGE_BIT != 0 {
                                    edges = edges.saturating_add(1);
                                }
                                q += 1;
                            }
                            efs[e] = edges;
                            e += 1;
                        }
                    }
                },
            );
        }
        // A diagonal entry starts where the next column group starts, so its range is empty.
        gather_ptr[nnz] = gacc as u32;

        let sym = Arc::new(SymPattern { n, col_ptr: row_ptr, row_idx: col_idx, diag });
        Ok(Pattern { n, layout, face_pairs, sym, gather_ptr, gather, v2c_ptr, v2c, edge_faces })
    }

    /// `#V`.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of stored entries (diagonal included).
    pub fn nnz(&self) -> usize {
        self.sym.row_idx.len()
    }
    /// The pair layout the pattern was built for.
    pub fn layout(&self) -> PairLayout {
        self.layout
    }
    /// CSR row pointers.
    pub fn row_ptr(&self) -> &[u32] {
        &self.sym.col_ptr
    }
    /// CSR column indices.
    pub fn col_idx(&self) -> &[u32] {
        &self.sym.row_idx
    }
    /// Diagonal entry positions.
    pub fn diag(&self) -> &[u32] {
        &self.sym.diag
    }
    /// Face pair offsets (`#F + 1`).
    pub fn face_pairs(&self) -> &[u32] {
        &self.face_pairs
    }
    /// Number of face pairs.
    pub fn n_pairs(&self) -> usize {
        *self.face_pairs.last().unwrap() as usize
    }

    /// Fills `values` (length nnz) from per-pair weights: each off-diagonal entry is the sum of
    /// its pairs' weights (or 1 if `unit` and it has any), each diagonal is minus its row's sum.
    pub fn gather_values(&self, pair_w: &[f64], unit: bool, values: &mut [f64]) {
        debug_assert_eq!(values.len(), self.nnz());
        let row_blocks: Vec<usize> = (0..=self.n.div_ceil(BLOCK)).map(|b| (b * BLOCK).min(self.n)).collect();
        let bounds: Vec<usize> = row_blocks.iter().map(|&r| self.sym.col_ptr[r] as usize).collect();
        let parts = split_mut_at(values, &bounds);
        parts.into_par_iter().enumerate().for_each(|(b, vals)| {
            let e0 = bounds[b];
            for r in row_blocks[b]..row_blocks[b + 1] {
                let (s, t) = (self.sym.col_ptr[r] as usize, self.sym.col_ptr[r + 1] as usize);
                let d = self.sym.diag[r] as usize;
                let mut sum = 0.0;
                for e in s..t {
                    if e == d {
                        continue;
                    }
                    let (gs, ge) = (self.gather_ptr[e] as usize, self.gather_ptr[e + 1] as usize);
                    let v = if unit {
                        if ge > gs {
                            1.0
                        } else {
                            0.0
                        }
                    } else {
                        self.gather[gs..ge].iter().map(|&p| pair_w[p as usize]).sum()
                    };
                    vals[e - e0] = v;
                    sum += v;
                }
                vals[d - e0] = -sum;
            }
        });
    }

    /// Sums per-corner values into per-vertex values (`#C` → `#V`).
    pub fn gather_corners(&self, corner_values: &[f64], out: &mut [f64]) {
        out.par_chunks_mut(BLOCK).enumerate().for_each(|(b, chunk)| {
            for (k, o) in chunk.iter_mut().enumerate() {
                let v = b * BLOCK + k;
                let (s, t) = (self.v2c_ptr[v] as usize, self.v2c_ptr[v + 1] as usize);
                *o = self.v2c[s..t].iter().map(|&c| corner_values[c as usize]).sum();
            }
        });
    }

    /// For each entry (aligned with `col_idx`), the number of faces using it as an edge:
    /// 0 for a diagonal pair and the diagonal, 1 on a boundary, 2 in a manifold, ≥ 3 on a
    /// non-manifold fan (saturating at 255).
    pub fn edge_faces(&self) -> &[u8] {
        &self.edge_faces
    }

    /// Edges used by a number of faces other than two (boundary and non-manifold edges),
    /// each once as `(a, b)` with `a < b`.
    ///
    /// Most entries are interior edges (2 faces) or diagonals (0), so the rows are scanned in
    /// blocks first — one branch-free pass over a block's bytes (`k & !2` is zero exactly for 0
    /// and 2) — and only blocks with an open edge are walked row by row: on a closed mesh the
    /// whole call is that scan (issue 23: the row-by-row walk of every entry was the largest
    /// serial part of the smoothing's set-up, ~13M instructions at 90k quads).
    pub fn open_edges(&self) -> Vec<[u32; 2]> {
        let mut out = Vec::new();
        for b in (0..self.n).step_by(BLOCK) {
            let (r0, r1) = (b, (b + BLOCK).min(self.n));
            let bytes = &self.edge_faces[self.sym.col_ptr[r0] as usize..self.sym.col_ptr[r1] as usize];
            if bytes.iter().fold(0u8, |acc, &k| acc | (k & !2)) == 0 {
                continue;
            }
            self.open_edges_of_rows(r0, r1, &mut out);
        }
        out
    }

    /// [`Pattern::open_edges`] of rows `r0..r1`, appended to `out` in row order.
    fn open_edges_of_rows(&self, r0: usize, r1: usize, out: &mut Vec<[u32; 2]>) {
        for r in r0..r1 {
            for e in self.sym.col_ptr[r] as usize..self.sym.col_ptr[r + 1] as usize {
                let c = self.sym.row_idx[e];
                let k = self.edge_faces[e];
                if (r as u32) < c && k != 0 && k != 2 {
                    out.push([r as u32, c]);
                }
            }
        }
    }

    /// The pattern as a solver pattern (shared, not copied), for systems `S + s·C` on all rows
    /// and for mat-vecs with the operator.
    pub fn sym_pattern(&self) -> Arc<SymPattern> {
        self.sym.clone()
    }

    /// Number of faces around each vertex (`#V`).
    pub fn vertex_face_count(&self, v: usize) -> usize {
        (self.v2c_ptr[v + 1] - self.v2c_ptr[v]) as usize
    }
}

/// Refuses a face with more than [`MAX_COMPLETE_CORNERS`] corners, naming the first one.
pub(crate) fn check_face_sizes(face_offsets: &[u32]) -> Result<()> {
    let big = |w: &[u32]| (w[1] - w[0]) as usize > MAX_COMPLETE_CORNERS;
    if !face_offsets.par_windows(2).any(big) {
        return Ok(());
    }
    let f = face_offsets.windows(2).position(big).unwrap_or(0);
    let n = (face_offsets[f + 1] - face_offsets[f]) as usize;
    Err(Error::mesh(format!(
        "face {f} has {n} corners: the Laplacian supports at most {MAX_COMPLETE_CORNERS} corners per face (its cost grows \
         with the square of a face's corner count: this face alone would couple {} corner pairs); triangulate or split the face",
        n * (n - 1) / 2
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every entry gathers exactly the face pairs that join its row and column (by
    /// [`PairLayout::for_each`] and [`PairLayout::index`]), in ascending pair order, and its edge
    /// count is the number of those pairs that are polygon edges — for every layout, on a mesh
    /// of triangles, quads, a pentagon and a hexagon (the Complete layout has its own row loop).
    #[test]
    fn entries_gather_the_pairs_that_join_them() {
        let faces: Vec<Vec<u32>> =
            vec![vec![0, 1, 2], vec![0, 2, 3, 4], vec![2, 5, 6, 3], vec![3, 6, 7, 8, 4], vec![6, 9, 10, 11, 12, 7], vec![1, 5, 2]];
        let mesh = Mesh::from_polygons(13, &faces).unwrap();
        for layout in [PairLayout::Complete, PairLayout::Fan, PairLayout::Edges] {
            let p = Pattern::new(&mesh, layout).unwrap();
            let mut want: std::collections::BTreeMap<(u32, u32), (Vec<u32>, u8)> = Default::default();
            let mut base = 0u32;
            for f in &faces {
                let k = f.len();
                layout.for_each(k, |a, b| {
                    let id = base + layout.index(k, a, b) as u32;
                    let edge = u8::from(b == a + 1 || (a == 0 && b == k - 1));
                    for (r, c) in [(f[a], f[b]), (f[b], f[a])] {
                        let w = want.entry((r, c)).or_default();
                        w.0.push(id);
                        w.1 += edge;
                    }
                });
                base += layout.count(k) as u32;
            }
            let mut got: std::collections::BTreeMap<(u32, u32), (Vec<u32>, u8)> = Default::default();
            for r in 0..p.n() {
                for e in p.row_ptr()[r] as usize..p.row_ptr()[r + 1] as usize {
                    let c = p.col_idx()[e];
                    let g = p.gather[p.gather_ptr[e] as usize..p.gather_ptr[e + 1] as usize].to_vec();
                    if c as usize == r {
                        assert!(g.is_empty() && p.edge_faces()[e] == 0 && p.diag()[r] as usize == e);
                    } else {
                        got.insert((r as u32, c), (g, p.edge_faces()[e]));
                    }
                }
            }
            for w in want.values_mut() {
                w.0.sort_unstable();
            }
            assert_eq!(got, want, "{layout:?}");
        }
    }
}
