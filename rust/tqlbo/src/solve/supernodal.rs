// SPDX-License-Identifier: GPL-3.0-or-later
//! Tree-parallel supernodal triangular solves with three right-hand sides: `L Lᵀ X = B` for a
//! point field, given faer's supernodal factor.
//!
//! faer computes the fill-reducing ordering (AMD) and the supernodal numeric factor; its solve
//! runs one supernode after the other on one thread and works on a column-major `n × 3` matrix.
//! A pose of the deformation (thesis ch. 5), a brush dab or a contraction step needs `K⁻¹`
//! applied to three columns, often many times on one factor, and the solve is then the whole
//! cost: here the supernodal elimination tree is cut into independent subtrees (balanced by
//! their number of factor entries) that are swept in parallel; only the few supernodes above
//! the cut (the top separators) run serially. Of the cuts the greedy split passes through, the
//! plan takes the one with the shortest critical path (serial top + heaviest bin, in factor
//! entries): at 47k vertices (spot, Loop ×2, 1.89M entries, two threads) 1.088M instead of the
//! 1.131M of the last cut (the top: 6 supernodes with 276k entries instead of 14 with 374k). Each supernode is handled like faer does (dense
//! triangular block, then the off-diagonal block as a product into a contiguous buffer that is
//! scattered once), with the right-hand side stored as points and the three coordinates
//! processed together by kernels compiled for AVX-512 / AVX2 ([`crate::util::dispatch`]).
//!
//! The layout ([`Supernodal`]) depends on the symbolic
//! analysis only and is built once per analysis; factors with fewer than
//! [`PARALLEL_MIN_ENTRIES`] entries, or a serial [`faer::Par`], get a serial plan (no rayon
//! call at all, which matters on foreign threads).

use faer::sparse::linalg::cholesky::{SymbolicCholesky, SymbolicCholeskyRaw};
use faer::Par;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::{add, Vec3};
use crate::util::{try_collect, try_par_collect, try_to_vec, try_vec, try_with_capacity};

/// Factors with fewer entries are solved serially (the parallel sweep does not pay).
pub(crate) const PARALLEL_MIN_ENTRIES: u64 = 1_000_000;

/// Rows per parallel task of the permutations.
const PERMUTE_PER_TASK: usize = 4096;

const NONE: u32 = u32::MAX;

/// The layout of a supernodal factor for [`Supernodal::solve_points`]: supernodes, their row
/// patterns, the permutation and the plan of the parallel sweep.
#[derive(Debug, Clone)]
pub(crate) struct Supernodal {
    /// `fwd[i]` = original index of permuted row `i`; `inv` its inverse.
    fwd: Vec<u32>,
    inv: Vec<u32>,
    sn: Vec<Supernode>,
    /// Off-diagonal row indices of all supernodes.
    rows: Vec<u32>,
    max_rows: usize,
    max_cols: usize,
    plan: TreePlan,
    /// Permute on rayon's pool (a parallel [`Par`]).
    parallel: bool,
}

#[derive(Debug, Clone, Copy)]
struct Supernode {
    /// First column and number of columns.
    col: u32,
    nc: u32,
    /// Range of its off-diagonal rows in `Supernodal::rows`.
    r0: u32,
    r1: u32,
    /// Offset of its column-major block (`nc + rows` × `nc`) in the factor's values.
    val: usize,
}

/// Independent subtrees of the supernodal tree, grouped into one bin per thread.
#[derive(Debug, Clone, Default)]
struct TreePlan {
    /// Per bin, its subtrees as (range of `order`, column range).
    bins: Vec<Vec<Subtree>>,
    /// `0, 1, …, #supernodes − 1` (subtrees are contiguous ranges of it).
    order: Vec<u32>,
    /// Supernodes processed serially, ascending: above the cut, or all of them.
    top: Vec<u32>,
    /// Columns of the top supernodes, ascending, and the compact index of each column (NONE
    /// when not a top column).
    top_cols: Vec<u32>,
    top_of: Vec<u32>,
}

#[derive(Debug, Clone, Copy)]
struct Subtree {
    s0: u32,
    s1: u32,
    c0: u32,
    c1: u32,
}

/// Per-thread buffers of a sweep.
struct Scratch {
    t: [Vec<f64>; 3],
    d: [Vec<f64>; 3],
}

impl Scratch {
    fn new(m: usize, nc: usize) -> Scratch {
        Scratch { t: [vec![0.0; m], vec![0.0; m], vec![0.0; m]], d: [vec![0.0; nc], vec![0.0; nc], vec![0.0; nc]] }
    }
}

/// A sweep over one numeric factor.
struct Sweep<'a> {
    s: &'a Supernodal,
    values: &'a [f64],
}

impl Supernodal {
    /// The layout of `symbolic`, `None` when it is simplicial. `par` decides the plan: serial
    /// for [`Par::Seq`], otherwise one bin per thread (when the factor is big enough).
    pub(crate) fn new(symbolic: &SymbolicCholesky<u32>, par: Par) -> Result<Option<Supernodal>> {
        let SymbolicCholeskyRaw::Supernodal(sym) = symbolic.raw() else {
            return Ok(None);
        };
        let n = symbolic.nrows();
        let (fwd, inv) = match symbolic.perm() {
            Some(p) => {
                let (f, i) = p.arrays();
                (try_to_vec(f, "the factor's permutation")?, try_to_vec(i, "the factor's inverse permutation")?)
            }
            None => (try_collect(0..n as u32, "the factor's permutation")?, try_collect(0..n as u32, "the factor's inverse permutation")?),
        };
        let ns = sym.n_supernodes();
        let mut sn = try_with_capacity(ns, "the factor's supernodes")?;
        let n_rows = (0..ns).map(|s| sym.supernode(s).pattern().len()).sum();
        let mut rows = try_with_capacity(n_rows, "the factor's supernode rows")?;
        let mut max_rows = 0;
        let mut max_cols = 0;
        for s in 0..ns {
            let pat = sym.supernode(s).pattern();
            let (b, e) = (sym.supernode_begin()[s], sym.supernode_end()[s]);
            // The sweeps split a pattern at the end of a subtree's column range.
            if !pat.windows(2).all(|w| w[0] < w[1]) || pat.first().is_some_and(|&p| p < e) {
                return Err(Error::solver("internal: a supernode's rows are not ascending below it"));
            }
            let r0 = rows.len() as u32;
            rows.extend_from_slice(pat);
            max_rows = max_rows.max(pat.len());
            max_cols = max_cols.max((e - b) as usize);
            sn.push(Supernode { col: b, nc: e - b, r0, r1: rows.len() as u32, val: sym.col_ptr_for_val()[s] as usize });
        }
        let threads = match par {
            Par::Seq => 1,
            Par::Rayon(t) => t.get(),
        };
        let plan = TreePlan::new(&sn, &rows, n, threads, PARALLEL_MIN_ENTRIES)?;
        Ok(Some(Supernodal { fwd, inv, sn, rows, max_rows, max_cols, plan, parallel: par != Par::Seq }))
    }

    /// Solves `L Lᵀ X = B` (with the fill-reducing permutation) for a point field, in place;
    /// `values` are the numeric factor of the symbolic analysis this layout was made from.
    pub(crate) fn solve_points(&self, values: &[f64], b: &mut [Vec3]) -> Result<()> {
        let mut x: Vec<Vec3> = if self.parallel {
            try_par_collect(self.fwd.par_iter().with_min_len(PERMUTE_PER_TASK).map(|&i| b[i as usize]), "the permuted right-hand side")?
        } else {
            try_collect(self.fwd.iter().map(|&i| b[i as usize]), "the permuted right-hand side")?
        };
        self.solve_points_permuted(values, &mut x)?;
        if self.parallel {
            b.par_iter_mut().with_min_len(PERMUTE_PER_TASK).zip(self.inv.par_iter()).for_each(|(bj, &i)| *bj = x[i as usize]);
        } else {
            b.iter_mut().zip(&self.inv).for_each(|(bj, &i)| *bj = x[i as usize]);
        }
        Ok(())
    }

    /// The factor's row order: `order()[k]` is the row of the factored matrix at position `k`
    /// of [`Supernodal::solve_points_permuted`]'s vector.
    pub(crate) fn order(&self) -> &[u32] {
        &self.fwd
    }

    /// [`Supernodal::solve_points`] for a right-hand side already in the factor's order
    /// ([`Supernodal::order`]), in place and in that order: the sweeps alone, without the two
    /// permutation passes and the permuted copy (the same arithmetic, so the same bits).
    pub(crate) fn solve_points_permuted(&self, values: &[f64], x: &mut [Vec3]) -> Result<()> {
        let sw = Sweep { s: self, values };
        let n = x.len();
        let plan = &self.plan;
        let scratch = || Scratch::new(self.max_rows, self.max_cols);
        if plan.bins.is_empty() {
            let mut sc = scratch();
            sw.forward(&plan.top, x, 0, n as u32, &mut [], &plan.top_of, &mut sc);
            sw.backward(&plan.top, x, 0, n as u32, &[], &plan.top_of, &mut sc);
        } else {
            let nt = plan.top_cols.len();
            // Forward: subtrees in parallel (their updates of top rows into private buffers).
            let bufs: Vec<Vec<Vec3>> = self
                .split(x)
                .into_par_iter()
                .map(|parts| -> Result<Vec<Vec3>> {
                    let mut buf = try_vec(nt, [0.0; 3], "the sweep's top rows")?;
                    let mut sc = scratch();
                    for (st, xs) in parts {
                        sw.forward(&plan.order[st.s0 as usize..st.s1 as usize], xs, st.c0, st.c1, &mut buf, &plan.top_of, &mut sc);
                    }
                    Ok(buf)
                })
                .collect::<Result<_>>()?;
            for buf in &bufs {
                for (t, &c) in plan.top_cols.iter().enumerate() {
                    x[c as usize] = add(x[c as usize], buf[t]);
                }
            }
            // Top supernodes, serially, both sweeps.
            let mut sc = scratch();
            sw.forward(&plan.top, x, 0, n as u32, &mut [], &plan.top_of, &mut sc);
            sw.backward(&plan.top, x, 0, n as u32, &[], &plan.top_of, &mut sc);
            // Backward: subtrees in parallel, reading the finished top rows.
            let top_x: Vec<Vec3> = try_collect(plan.top_cols.iter().map(|&c| x[c as usize]), "the sweep's top rows")?;
            self.split(x).into_par_iter().for_each(|parts| {
                let mut sc = scratch();
                for (st, xs) in parts {
                    sw.backward(&plan.order[st.s0 as usize..st.s1 as usize], xs, st.c0, st.c1, &top_x, &plan.top_of, &mut sc);
                }
            });
        }
        Ok(())
    }

    /// The same layout with a plan for `threads` workers and a parallel threshold of
    /// `min_entries` (tests force parallel plans on small factors).
    #[cfg(test)]
    pub(crate) fn with_plan(mut self, threads: usize, min_entries: u64) -> Supernodal {
        self.plan = TreePlan::new(&self.sn, &self.rows, self.fwd.len(), threads, min_entries).unwrap();
        self.parallel = threads > 1;
        self
    }

    /// Whether the sweeps run subtrees in parallel.
    #[cfg(test)]
    pub(crate) fn is_parallel(&self) -> bool {
        !self.plan.bins.is_empty() && self.plan.top.len() < self.sn.len()
    }

    /// Splits `x` into the column ranges of each bin's subtrees.
    fn split<'x>(&self, x: &'x mut [Vec3]) -> Vec<Vec<(Subtree, &'x mut [Vec3])>> {
        let mut all: Vec<(usize, Subtree)> =
            self.plan.bins.iter().enumerate().flat_map(|(b, v)| v.iter().map(move |&st| (b, st))).collect();
        all.sort_by_key(|(_, st)| st.c0);
        let mut out: Vec<Vec<(Subtree, &'x mut [Vec3])>> = (0..self.plan.bins.len()).map(|_| Vec::new()).collect();
        let mut rest = x;
        let mut at = 0usize;
        for (b, st) in all {
            let (_, tail) = std::mem::take(&mut rest).split_at_mut(st.c0 as usize - at);
            let (mine, tail) = tail.split_at_mut((st.c1 - st.c0) as usize);
            out[b].push((st, mine));
            rest = tail;
            at = st.c1 as usize;
        }
        out
    }
}

impl Sweep<'_> {
    /// Forward sweeps of the supernodes `sns` (ascending) on `xs` = columns `c0..c1`; updates of
    /// rows at or past `c1` (top rows) go to `tb` through `top_of`.
    #[allow(clippy::too_many_arguments)]
    fn forward(&self, sns: &[u32], xs: &mut [Vec3], c0: u32, c1: u32, tb: &mut [Vec3], top_of: &[u32], sc: &mut Scratch) {
        struct Forward<'a, 'b> {
            sw: &'a Sweep<'a>,
            sns: &'a [u32],
            xs: &'b mut [Vec3],
            cols: (u32, u32),
            tb: &'b mut [Vec3],
            top_of: &'a [u32],
            sc: &'b mut Scratch,
        }
        impl crate::util::Kernel for Forward<'_, '_> {
            type Output = ();
            #[inline(always)]
            fn run(self) {
                self.sw.forward_generic(self.sns, self.xs, self.cols.0, self.cols.1, self.tb, self.top_of, self.sc)
            }
        }
        crate::util::dispatch(Forward { sw: self, sns, xs, cols: (c0, c1), tb, top_of, sc })
    }

    /// Backward sweeps of `sns` (descending order is applied here); rows at or past `c1` are
    /// read from `tx` (the compact top rows).
    #[allow(clippy::too_many_arguments)]
    fn backward(&self, sns: &[u32], xs: &mut [Vec3], c0: u32, c1: u32, tx: &[Vec3], top_of: &[u32], sc: &mut Scratch) {
        struct Backward<'a, 'b> {
            sw: &'a Sweep<'a>,
            sns: &'a [u32],
            xs: &'b mut [Vec3],
            cols: (u32, u32),
            tx: &'a [Vec3],
            top_of: &'a [u32],
            sc: &'b mut Scratch,
        }
        impl crate::util::Kernel for Backward<'_, '_> {
            type Output = ();
            #[inline(always)]
            fn run(self) {
                self.sw.backward_generic(self.sns, self.xs, self.cols.0, self.cols.1, self.tx, self.top_of, self.sc)
            }
        }
        crate::util::dispatch(Backward { sw: self, sns, xs, cols: (c0, c1), tx, top_of, sc })
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn forward_generic(&self, sns: &[u32], xs: &mut [Vec3], c0: u32, c1: u32, tb: &mut [Vec3], top_of: &[u32], sc: &mut Scratch) {
        for &s in sns {
            let sn = self.s.sn[s as usize];
            let nc = sn.nc as usize;
            let pat = &self.s.rows[sn.r0 as usize..sn.r1 as usize];
            let m = pat.len();
            let nr = nc + m;
            let vals = &self.values[sn.val..sn.val + nr * nc];
            let first = (sn.col - c0) as usize;
            let [d0, d1, d2] = &mut sc.d;
            let (d0, d1, d2) = (&mut d0[..nc], &mut d1[..nc], &mut d2[..nc]);
            for (j, x) in xs[first..first + nc].iter().enumerate() {
                d0[j] = x[0];
                d1[j] = x[1];
                d2[j] = x[2];
            }
            // Diagonal block: L₁₁ y = x_top (column axpys).
            for j in 0..nc {
                let col = &vals[j * nr..j * nr + nc];
                let inv = 1.0 / col[j];
                let y = [d0[j] * inv, d1[j] * inv, d2[j] * inv];
                d0[j] = y[0];
                d1[j] = y[1];
                d2[j] = y[2];
                axpy3(&col[j + 1..], y, &mut d0[j + 1..], &mut d1[j + 1..], &mut d2[j + 1..]);
            }
            for (j, x) in xs[first..first + nc].iter_mut().enumerate() {
                *x = [d0[j], d1[j], d2[j]];
            }
            if m == 0 {
                continue;
            }
            // Off-diagonal block: t = L₂₁ y, four columns at a time.
            let [t0, t1, t2] = &mut sc.t;
            let (t0, t1, t2) = (&mut t0[..m], &mut t1[..m], &mut t2[..m]);
            t0.fill(0.0);
            t1.fill(0.0);
            t2.fill(0.0);
            let mut j = 0;
            while j + 4 <= nc {
                let l = [
                    &vals[j * nr + nc..(j + 1) * nr],
                    &vals[(j + 1) * nr + nc..(j + 2) * nr],
                    &vals[(j + 2) * nr + nc..(j + 3) * nr],
                    &vals[(j + 3) * nr + nc..(j + 4) * nr],
                ];
                let y = [
                    [d0[j], d0[j + 1], d0[j + 2], d0[j + 3]],
                    [d1[j], d1[j + 1], d1[j + 2], d1[j + 3]],
                    [d2[j], d2[j + 1], d2[j + 2], d2[j + 3]],
                ];
                gemv3x4(l, y, t0, t1, t2);
                j += 4;
            }
            while j < nc {
                axpy3(&vals[j * nr + nc..(j + 1) * nr], [-d0[j], -d1[j], -d2[j]], t0, t1, t2);
                j += 1;
            }
            // The rows are ascending: those of this range first, then the top rows.
            let own = pat.partition_point(|&p| p < c1);
            let (t0, t1, t2) = (&t0[..m], &t1[..m], &t2[..m]);
            for (idx, &p) in pat[..own].iter().enumerate() {
                let dst = &mut xs[(p - c0) as usize];
                dst[0] -= t0[idx];
                dst[1] -= t1[idx];
                dst[2] -= t2[idx];
            }
            for (idx, &p) in pat.iter().enumerate().skip(own) {
                let dst = &mut tb[top_of[p as usize] as usize];
                dst[0] -= t0[idx];
                dst[1] -= t1[idx];
                dst[2] -= t2[idx];
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn backward_generic(&self, sns: &[u32], xs: &mut [Vec3], c0: u32, c1: u32, tx: &[Vec3], top_of: &[u32], sc: &mut Scratch) {
        for &s in sns.iter().rev() {
            let sn = self.s.sn[s as usize];
            let nc = sn.nc as usize;
            let pat = &self.s.rows[sn.r0 as usize..sn.r1 as usize];
            let m = pat.len();
            let nr = nc + m;
            let vals = &self.values[sn.val..sn.val + nr * nc];
            let first = (sn.col - c0) as usize;
            let [d0, d1, d2] = &mut sc.d;
            let (d0, d1, d2) = (&mut d0[..nc], &mut d1[..nc], &mut d2[..nc]);
            for (j, x) in xs[first..first + nc].iter().enumerate() {
                d0[j] = x[0];
                d1[j] = x[1];
                d2[j] = x[2];
            }
            if m > 0 {
                let [t0, t1, t2] = &mut sc.t;
                let (t0, t1, t2) = (&mut t0[..m], &mut t1[..m], &mut t2[..m]);
                // The rows are ascending: those of this range first, then the top rows.
                let own = pat.partition_point(|&p| p < c1);
                for (idx, &p) in pat[..own].iter().enumerate() {
                    let v = xs[(p - c0) as usize];
                    t0[idx] = v[0];
                    t1[idx] = v[1];
                    t2[idx] = v[2];
                }
                for (idx, &p) in pat.iter().enumerate().skip(own) {
                    let v = tx[top_of[p as usize] as usize];
                    t0[idx] = v[0];
                    t1[idx] = v[1];
                    t2[idx] = v[2];
                }
                // x_top −= L₂₁ᵀ t, four columns at a time.
                let mut j = 0;
                while j + 4 <= nc {
                    let l = [
                        &vals[j * nr + nc..(j + 1) * nr],
                        &vals[(j + 1) * nr + nc..(j + 2) * nr],
                        &vals[(j + 2) * nr + nc..(j + 3) * nr],
                        &vals[(j + 3) * nr + nc..(j + 4) * nr],
                    ];
                    let acc = dot3x4(l, t0, t1, t2);
                    for q in 0..4 {
                        d0[j + q] -= acc[q][0];
                        d1[j + q] -= acc[q][1];
                        d2[j + q] -= acc[q][2];
                    }
                    j += 4;
                }
                while j < nc {
                    let acc = dot3(&vals[j * nr + nc..(j + 1) * nr], t0, t1, t2);
                    d0[j] -= acc[0];
                    d1[j] -= acc[1];
                    d2[j] -= acc[2];
                    j += 1;
                }
            }
            // Diagonal block: L₁₁ᵀ y = x_top (column dots).
            for j in (0..nc).rev() {
                let col = &vals[j * nr..j * nr + nc];
                let acc = dot3(&col[j + 1..], &d0[j + 1..], &d1[j + 1..], &d2[j + 1..]);
                let inv = 1.0 / col[j];
                d0[j] = (d0[j] - acc[0]) * inv;
                d1[j] = (d1[j] - acc[1]) * inv;
                d2[j] = (d2[j] - acc[2]) * inv;
            }
            for (j, x) in xs[first..first + nc].iter_mut().enumerate() {
                *x = [d0[j], d1[j], d2[j]];
            }
        }
    }
}

/// `t_k −= l · y_k` for the three coordinates.
#[inline(always)]
fn axpy3(l: &[f64], y: Vec3, t0: &mut [f64], t1: &mut [f64], t2: &mut [f64]) {
    let m = l.len();
    let (t0, t1, t2) = (&mut t0[..m], &mut t1[..m], &mut t2[..m]);
    for i in 0..m {
        t0[i] -= l[i] * y[0];
        t1[i] -= l[i] * y[1];
        t2[i] -= l[i] * y[2];
    }
}

/// Lanes of the unrolled reductions (independent partial sums the compiler can vectorise).
const LANES: usize = 8;

/// `(l·t0, l·t1, l·t2)`.
#[inline(always)]
fn dot3(l: &[f64], t0: &[f64], t1: &[f64], t2: &[f64]) -> Vec3 {
    let m = l.len();
    let (t0, t1, t2) = (&t0[..m], &t1[..m], &t2[..m]);
    let (mut a0, mut a1, mut a2) = ([0.0f64; LANES], [0.0f64; LANES], [0.0f64; LANES]);
    let full = m - m % LANES;
    for i in (0..full).step_by(LANES) {
        let lc: &[f64; LANES] = l[i..i + LANES].try_into().unwrap();
        let u0: &[f64; LANES] = t0[i..i + LANES].try_into().unwrap();
        let u1: &[f64; LANES] = t1[i..i + LANES].try_into().unwrap();
        let u2: &[f64; LANES] = t2[i..i + LANES].try_into().unwrap();
        for k in 0..LANES {
            a0[k] += lc[k] * u0[k];
            a1[k] += lc[k] * u1[k];
            a2[k] += lc[k] * u2[k];
        }
    }
    let mut out = [hsum(&a0), hsum(&a1), hsum(&a2)];
    for i in full..m {
        out[0] += l[i] * t0[i];
        out[1] += l[i] * t1[i];
        out[2] += l[i] * t2[i];
    }
    out
}

#[inline(always)]
fn hsum(a: &[f64; LANES]) -> f64 {
    ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]))
}

/// [`dot3`] for four columns at once (the right-hand side is loaded once).
#[inline(always)]
fn dot3x4(l: [&[f64]; 4], t0: &[f64], t1: &[f64], t2: &[f64]) -> [Vec3; 4] {
    let m = t0.len();
    let (t1, t2) = (&t1[..m], &t2[..m]);
    let l = [&l[0][..m], &l[1][..m], &l[2][..m], &l[3][..m]];
    let mut acc = [[0.0f64; LANES]; 12];
    let full = m - m % LANES;
    for i in (0..full).step_by(LANES) {
        let u0: &[f64; LANES] = t0[i..i + LANES].try_into().unwrap();
        let u1: &[f64; LANES] = t1[i..i + LANES].try_into().unwrap();
        let u2: &[f64; LANES] = t2[i..i + LANES].try_into().unwrap();
        for q in 0..4 {
            let lc: &[f64; LANES] = l[q][i..i + LANES].try_into().unwrap();
            for k in 0..LANES {
                acc[3 * q][k] += lc[k] * u0[k];
                acc[3 * q + 1][k] += lc[k] * u1[k];
                acc[3 * q + 2][k] += lc[k] * u2[k];
            }
        }
    }
    let mut out = [[0.0; 3]; 4];
    for q in 0..4 {
        out[q] = [hsum(&acc[3 * q]), hsum(&acc[3 * q + 1]), hsum(&acc[3 * q + 2])];
        for i in full..m {
            out[q][0] += l[q][i] * t0[i];
            out[q][1] += l[q][i] * t1[i];
            out[q][2] += l[q][i] * t2[i];
        }
    }
    out
}

/// `t_k += Σ_q l_q · y_k[q]` for four columns (forward off-diagonal product).
#[inline(always)]
fn gemv3x4(l: [&[f64]; 4], y: [[f64; 4]; 3], t0: &mut [f64], t1: &mut [f64], t2: &mut [f64]) {
    let m = t0.len();
    let (t1, t2) = (&mut t1[..m], &mut t2[..m]);
    let l = [&l[0][..m], &l[1][..m], &l[2][..m], &l[3][..m]];
    let full = m - m % LANES;
    for i in (0..full).step_by(LANES) {
        let l0: &[f64; LANES] = l[0][i..i + LANES].try_into().unwrap();
        let l1: &[f64; LANES] = l[1][i..i + LANES].try_into().unwrap();
        let l2: &[f64; LANES] = l[2][i..i + LANES].try_into().unwrap();
        let l3: &[f64; LANES] = l[3][i..i + LANES].try_into().unwrap();
        let u0: &mut [f64; LANES] = (&mut t0[i..i + LANES]).try_into().unwrap();
        for k in 0..LANES {
            u0[k] += l0[k] * y[0][0] + l1[k] * y[0][1] + l2[k] * y[0][2] + l3[k] * y[0][3];
        }
        let u1: &mut [f64; LANES] = (&mut t1[i..i + LANES]).try_into().unwrap();
        for k in 0..LANES {
            u1[k] += l0[k] * y[1][0] + l1[k] * y[1][1] + l2[k] * y[1][2] + l3[k] * y[1][3];
        }
        let u2: &mut [f64; LANES] = (&mut t2[i..i + LANES]).try_into().unwrap();
        for k in 0..LANES {
            u2[k] += l0[k] * y[2][0] + l1[k] * y[2][1] + l2[k] * y[2][2] + l3[k] * y[2][3];
        }
    }
    for i in full..m {
        let (a, b, c, d) = (l[0][i], l[1][i], l[2][i], l[3][i]);
        t0[i] += a * y[0][0] + b * y[0][1] + c * y[0][2] + d * y[0][3];
        t1[i] += a * y[1][0] + b * y[1][1] + c * y[1][2] + d * y[1][3];
        t2[i] += a * y[2][0] + b * y[2][1] + c * y[2][2] + d * y[2][3];
    }
}

impl TreePlan {
    /// Cuts the supernodal tree into subtrees for `threads` workers (serial plan when that does
    /// not pay: one thread, a small factor, or a numbering that is not a postorder).
    fn new(sn: &[Supernode], rows: &[u32], n: usize, threads: usize, min_entries: u64) -> Result<TreePlan> {
        let ns = sn.len();
        let work: Vec<u64> = try_collect(sn.iter().map(|s| s.nc as u64 * (s.nc as u64 + (s.r1 - s.r0) as u64)), "the supernodes' work")?;
        let total: u64 = work.iter().sum();
        let serial = TreePlan {
            top_of: try_vec(n, NONE, "the sweep plan's column map")?,
            top: try_collect(0..ns as u32, "the sweep plan's top supernodes")?,
            ..Default::default()
        };
        if threads < 2 || total < min_entries {
            return Ok(serial);
        }
        let mut sn_of_col = try_vec(n, 0u32, "the column → supernode map")?;
        for (s, x) in sn.iter().enumerate() {
            sn_of_col[x.col as usize..(x.col + x.nc) as usize].iter_mut().for_each(|c| *c = s as u32);
        }
        let mut parent = try_vec(ns, NONE, "the supernodal tree")?;
        let mut children: Vec<Vec<u32>> = try_vec(ns, Vec::new(), "the supernodal tree's children")?;
        for (s, x) in sn.iter().enumerate() {
            if x.r1 > x.r0 {
                let p = sn_of_col[rows[x.r0 as usize] as usize];
                parent[s] = p;
                children[p as usize].push(s as u32);
            }
        }
        // Subtree work and first descendant; a postorder has contiguous subtrees.
        let mut sub = try_to_vec(&work, "the subtree work")?;
        let mut first: Vec<u32> = try_collect(0..ns as u32, "the subtrees' first supernodes")?;
        let mut count = try_vec(ns, 1u32, "the subtree sizes")?;
        for s in 0..ns {
            let p = parent[s];
            if p != NONE {
                if (p as usize) <= s {
                    return Ok(serial);
                }
                let p = p as usize;
                sub[p] += sub[s];
                first[p] = first[p].min(first[s]);
                count[p] += count[s];
            }
        }
        if (0..ns).any(|s| s as u32 - first[s] + 1 != count[s]) {
            return Ok(serial);
        }
        // Greedy cut: split the heaviest subtree (its root goes to the top) while the top stays
        // light; of the cuts on the way, keep the one with the shortest critical path — the
        // top's work (serial) plus the heaviest bin of the subtrees' assignment below.
        let makespan = |roots: &[u32]| -> u64 {
            let mut w: Vec<u64> = roots.iter().map(|&r| sub[r as usize]).collect();
            w.sort_unstable_by(|a, b| b.cmp(a));
            let mut load = vec![0u64; threads];
            for x in w {
                *load.iter_mut().min().unwrap() += x;
            }
            load.into_iter().max().unwrap_or(0)
        };
        let start: Vec<u32> = (0..ns as u32).filter(|&s| parent[s as usize] == NONE).collect();
        let mut roots = start.clone();
        let mut cuts = Vec::new();
        let mut top_work = 0u64;
        let mut best = (makespan(&roots), 0usize);
        let floor = total / (64 * threads as u64);
        while let Some((i, &r)) = roots.iter().enumerate().max_by_key(|(_, &r)| sub[r as usize]) {
            if sub[r as usize] <= floor || top_work + work[r as usize] > total / 5 {
                break;
            }
            roots.swap_remove(i);
            cuts.push(r);
            top_work += work[r as usize];
            roots.extend_from_slice(&children[r as usize]);
            let cost = top_work + makespan(&roots);
            if cost < best.0 {
                best = (cost, cuts.len());
            }
        }
        // Replay the best cut.
        let mut roots = start;
        let mut top: Vec<u32> = cuts[..best.1].to_vec();
        for &r in &top {
            if let Some(i) = roots.iter().position(|&x| x == r) {
                roots.swap_remove(i);
                roots.extend_from_slice(&children[r as usize]);
            }
        }
        if top.is_empty() && roots.len() < 2 {
            return Ok(serial);
        }
        // Longest-processing-time assignment of subtrees to bins.
        roots.sort_by_key(|&r| std::cmp::Reverse(sub[r as usize]));
        let mut bins: Vec<Vec<Subtree>> = vec![Vec::new(); threads];
        let mut load = vec![0u64; threads];
        for r in roots {
            let b = (0..threads).min_by_key(|&b| load[b]).unwrap();
            load[b] += sub[r as usize];
            let s0 = first[r as usize];
            let c0 = sn[s0 as usize].col;
            let c1 = sn[r as usize].col + sn[r as usize].nc;
            bins[b].push(Subtree { s0, s1: r + 1, c0, c1 });
        }
        bins.retain(|b| !b.is_empty());
        top.sort_unstable();
        let mut top_cols = Vec::new();
        for &s in &top {
            let x = sn[s as usize];
            top_cols.extend(x.col..x.col + x.nc);
        }
        top_cols.sort_unstable();
        let mut top_of = try_vec(n, NONE, "the sweep plan's column map")?;
        for (t, &c) in top_cols.iter().enumerate() {
            top_of[c as usize] = t as u32;
        }
        Ok(TreePlan { bins, order: try_collect(0..ns as u32, "the sweep plan's order")?, top, top_cols, top_of })
    }
}
