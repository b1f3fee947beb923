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

use rayon::prelude::*;

use crate::mesh::Mesh;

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

/// Sparsity pattern of a symmetric `#V × #V` Laplacian plus the gather maps that fill it.
#[derive(Debug, Clone)]
pub struct Pattern {
    n: usize,
    layout: PairLayout,
    /// `#F + 1` offsets: face `f`'s pairs are `face_pairs[f]..face_pairs[f + 1]`.
    face_pairs: Vec<u32>,
    /// CSR row pointers (`#V + 1`).
    row_ptr: Vec<u32>,
    /// CSR column indices, sorted within each row, diagonal included.
    col_idx: Vec<u32>,
    /// Position of each row's diagonal entry in `col_idx`.
    diag: Vec<u32>,
    /// `nnz + 1` offsets into `gather`: the pairs that add up to each entry (empty on the
    /// diagonal, which is minus the row sum).
    gather_ptr: Vec<u32>,
    gather: Vec<u32>,
    /// Vertex → corners map (`#V + 1` offsets and corner ids), to sum per-corner masses.
    v2c_ptr: Vec<u32>,
    v2c: Vec<u32>,
}

impl Pattern {
    /// Builds the pattern of `mesh` for a layout. Cost: linear in the number of face pairs.
    pub fn new(mesh: &Mesh, layout: PairLayout) -> Pattern {
        let n = mesh.n_vertices();
        let nf = mesh.n_faces();

        // Pairs per face.
        let mut face_pairs = Vec::with_capacity(nf + 1);
        face_pairs.push(0u32);
        let mut total = 0usize;
        for face in mesh.faces() {
            total += layout.count(face.len());
            face_pairs.push(total as u32);
        }

        // Counting sort of directed half-pairs by row.
        let mut bucket_ptr = vec![0u32; n + 1];
        for_each_pair(mesh, layout, |_, i, j| {
            bucket_ptr[i as usize + 1] += 1;
            bucket_ptr[j as usize + 1] += 1;
        });
        for r in 0..n {
            bucket_ptr[r + 1] += bucket_ptr[r];
        }
        let mut fill: Vec<u32> = bucket_ptr[..n].to_vec();
        let mut bucket: Vec<(u32, u32)> = vec![(0, 0); 2 * total];
        for_each_pair(mesh, layout, |p, i, j| {
            let (i, j) = (i as usize, j as usize);
            bucket[fill[i] as usize] = (j as u32, p);
            fill[i] += 1;
            bucket[fill[j] as usize] = (i as u32, p);
            fill[j] += 1;
        });
        drop(fill);

        // Sort each row's bucket by column; count distinct columns (+1 for the diagonal).
        let row_blocks: Vec<usize> = (0..=n.div_ceil(BLOCK)).map(|b| (b * BLOCK).min(n)).collect();
        let bucket_bounds: Vec<usize> = row_blocks.iter().map(|&r| bucket_ptr[r] as usize).collect();
        let mut row_nnz = vec![0u32; n];
        {
            let bucket_parts = split_mut_at(&mut bucket, &bucket_bounds);
            let nnz_parts = split_mut_at(&mut row_nnz, &row_blocks);
            bucket_parts.into_par_iter().zip(nnz_parts).enumerate().for_each(|(b, (bk, nz))| {
                let r0 = row_blocks[b];
                let base = bucket_bounds[b];
                for (k, nz) in nz.iter_mut().enumerate() {
                    let r = r0 + k;
                    let s = bucket_ptr[r] as usize - base;
                    let e = bucket_ptr[r + 1] as usize - base;
                    let row = &mut bk[s..e];
                    row.sort_unstable_by_key(|&(c, _)| c);
                    let distinct = row.windows(2).filter(|w| w[0].0 != w[1].0).count() + usize::from(!row.is_empty());
                    *nz = distinct as u32 + 1;
                }
            });
        }

        let mut row_ptr = Vec::with_capacity(n + 1);
        row_ptr.push(0u32);
        let mut acc = 0u64;
        for &k in &row_nnz {
            acc += k as u64;
            row_ptr.push(acc as u32);
        }
        assert!(acc < u32::MAX as u64, "more than 4e9 Laplacian entries");
        let nnz = acc as usize;

        // Fill columns, diagonal positions and gather offsets.
        let mut col_idx = vec![0u32; nnz];
        let mut gather_ptr = vec![0u32; nnz + 1];
        let mut diag = vec![0u32; n];
        {
            let entry_bounds: Vec<usize> = row_blocks.iter().map(|&r| row_ptr[r] as usize).collect();
            let cols = split_mut_at(&mut col_idx, &entry_bounds);
            let gps = split_mut_at(&mut gather_ptr[..nnz], &entry_bounds);
            let diags = split_mut_at(&mut diag, &row_blocks);
            let bucket = &bucket;
            let row_ptr = &row_ptr;
            let bucket_ptr = &bucket_ptr;
            cols.into_par_iter().zip(gps).zip(diags).enumerate().for_each(|(b, ((cols, gps), diags))| {
                let r0 = row_blocks[b];
                let e0 = row_ptr[r0] as usize;
                let mut e = 0usize;
                for (k, d) in diags.iter_mut().enumerate() {
                    let r = r0 + k;
                    let s = bucket_ptr[r] as usize;
                    let t = bucket_ptr[r + 1] as usize;
                    let mut q = s;
                    let mut diag_done = false;
                    while q < t || !diag_done {
                        let next_col = if q < t { bucket[q].0 } else { u32::MAX };
                        if !diag_done && (r as u32) < next_col {
                            cols[e] = r as u32;
                            gps[e] = q as u32; // empty range
                            *d = (e0 + e) as u32;
                            diag_done = true;
                            e += 1;
                            continue;
                        }
                        cols[e] = next_col;
                        gps[e] = q as u32;
                        while q < t && bucket[q].0 == next_col {
                            q += 1;
                        }
                        e += 1;
                    }
                }
            });
        }
        // A diagonal entry starts where the next column group starts, so its range is empty.
        gather_ptr[nnz] = bucket.len() as u32;
        let gather: Vec<u32> = bucket.into_par_iter().map(|(_, p)| p).collect();

        // Vertex → corner map.
        let (v2c_ptr, v2c) = vertex_corners(mesh);

        Pattern { n, layout, face_pairs, row_ptr, col_idx, diag, gather_ptr, gather, v2c_ptr, v2c }
    }

    /// `#V`.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of stored entries (diagonal included).
    pub fn nnz(&self) -> usize {
        self.col_idx.len()
    }
    /// The pair layout the pattern was built for.
    pub fn layout(&self) -> PairLayout {
        self.layout
    }
    /// CSR row pointers.
    pub fn row_ptr(&self) -> &[u32] {
        &self.row_ptr
    }
    /// CSR column indices.
    pub fn col_idx(&self) -> &[u32] {
        &self.col_idx
    }
    /// Diagonal entry positions.
    pub fn diag(&self) -> &[u32] {
        &self.diag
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
        let bounds: Vec<usize> = row_blocks.iter().map(|&r| self.row_ptr[r] as usize).collect();
        let parts = split_mut_at(values, &bounds);
        parts.into_par_iter().enumerate().for_each(|(b, vals)| {
            let e0 = bounds[b];
            for r in row_blocks[b]..row_blocks[b + 1] {
                let (s, t) = (self.row_ptr[r] as usize, self.row_ptr[r + 1] as usize);
                let d = self.diag[r] as usize;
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

    /// Number of faces around each vertex (`#V`).
    pub fn vertex_face_count(&self, v: usize) -> usize {
        (self.v2c_ptr[v + 1] - self.v2c_ptr[v]) as usize
    }
}

/// Calls `f(pair_id, i, j)` for every face pair, with global vertex indices.
fn for_each_pair(mesh: &Mesh, layout: PairLayout, mut f: impl FnMut(u32, u32, u32)) {
    let mut p = 0u32;
    for face in mesh.faces() {
        layout.for_each(face.len(), |a, b| {
            f(p, face[a], face[b]);
            p += 1;
        });
    }
}

fn vertex_corners(mesh: &Mesh) -> (Vec<u32>, Vec<u32>) {
    let n = mesh.n_vertices();
    let cv = mesh.corner_verts();
    let mut ptr = vec![0u32; n + 1];
    for &v in cv {
        ptr[v as usize + 1] += 1;
    }
    for v in 0..n {
        ptr[v + 1] += ptr[v];
    }
    let mut fill = ptr[..n].to_vec();
    let mut out = vec![0u32; cv.len()];
    for (c, &v) in cv.iter().enumerate() {
        out[fill[v as usize] as usize] = c as u32;
        fill[v as usize] += 1;
    }
    (ptr, out)
}

/// Splits `slice` into the consecutive parts `bounds[k]..bounds[k + 1]` (bounds start at 0 and
/// end at `slice.len()`), so that parallel workers get disjoint mutable parts without unsafe code.
pub(crate) fn split_mut_at<'s, T>(slice: &'s mut [T], bounds: &[usize]) -> Vec<&'s mut [T]> {
    let mut parts = Vec::with_capacity(bounds.len().saturating_sub(1));
    let mut rest = slice;
    for w in bounds.windows(2) {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        parts.push(head);
        rest = tail;
    }
    parts
}
