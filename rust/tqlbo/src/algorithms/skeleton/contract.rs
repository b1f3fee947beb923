//! Iterative Laplacian contraction (thesis eq. 6-1 and 6-3; Au et al. 2008 §3).
//!
//! Each iteration solves, in least squares,
//!
//! ```text
//! [ W_L L        ]            [ 0            ]
//! [ W_H          ] X(t+1)  =  [ W_H X(t)     ]
//! [ W_D Π1, W_D Π2 ]          [ W_D Π X(t)   ]   (only with W_D > 0)
//! ```
//!
//! through the normal equations `(W_L² LᵀL + W_H² + W_D² P) X = W_H² X(t) + W_D² P X(t)`,
//! where `P_i = I − n_i n_iᵀ` projects onto the tangent plane of vertex `i` (the two planes of
//! eq. 6-3 both contain the normal line, so `Π1ᵀΠ1 + Π2ᵀΠ2 = I − n nᵀ` for orthonormal plane
//! normals): the plane constraint makes the attraction anisotropic — weak along the normal,
//! strong across it. `W_D` is given relative to `W_H,i`, so the anisotropy keeps its meaning
//! as the attraction grows.
//!
//! The sparsity of `LᵀL` (the 2-ring) depends on connectivity only: the pattern, its Cholesky
//! symbolic analysis (AMD) and the transposition map are built once; every iteration
//! re-assembles the operator, refills values and refactors numerically.

use std::sync::Arc;

use rayon::prelude::*;

use super::{vertex_normals, Options, Stop};
use crate::error::{Error, Result};
use crate::geometry::{cross, dot, norm, sub, Vec3};
use crate::mesh::Mesh;
use crate::operators::pattern::split_mut_at;
use crate::operators::{Assembler, MassKind, Pattern};
use crate::solve::{Cholesky, SquarePlan, SymMatrix, SymPattern};

const ROWS: usize = 1024;

/// Signed volume (divergence theorem over the fan triangles) and area of polygons.
pub fn volume_and_area(mesh: &Mesh, pos: &[Vec3]) -> (f64, f64) {
    let mut vol = 0.0;
    let mut area = 0.0;
    for f in mesh.faces() {
        let o = pos[f[0] as usize];
        for k in 1..f.len() - 1 {
            let (a, b) = (pos[f[k] as usize], pos[f[k + 1] as usize]);
            vol += dot(o, cross(a, b)) / 6.0;
            area += 0.5 * norm(cross(sub(a, o), sub(b, o)));
        }
    }
    (vol, area)
}

/// The per-component contraction state.
pub(crate) struct Contractor {
    mesh: Mesh<'static>,
    assembler: Assembler,
    pub pos: Vec<Vec3>,
    area0: Vec<f64>,
    ref_sum: Vec<f64>,
    wl: f64,
    measure0: f64,
    pub use_volume: bool,
    pub ratio: f64,
    pub iteration: usize,
    pub stop: Option<Stop>,
    plan: NormalPlan,
    block: Option<Arc<SymPattern>>,
    chol: Option<Cholesky>,
    opts: Options,
    /// Per-iteration history: (W_L, ratio).
    pub history: Vec<(f64, f64)>,
}

impl Contractor {
    pub fn new(mesh: Mesh<'static>, pos: Vec<Vec3>, n_faces: usize, opts: &Options) -> Result<Contractor> {
        let assembler = Assembler::new(&mesh, opts.kind);
        let lap = assembler.assemble(&mesh, &pos, MassKind::Ring)?;
        let area0: Vec<f64> = lap.mass().iter().map(|m| 3.0 * m).collect();
        let mut ref_sum = lap.weight_sums();
        let mut valid: Vec<f64> = ref_sum.iter().copied().filter(|s| s.is_finite() && *s > 0.0).collect();
        let median = if valid.is_empty() {
            1.0
        } else {
            let k = valid.len() / 2;
            *valid.select_nth_unstable_by(k, f64::total_cmp).1
        };
        for s in ref_sum.iter_mut() {
            if !(s.is_finite() && *s > 0.0) {
                *s = median;
            }
        }
        let (vol, area) = volume_and_area(&mesh, &pos);
        // Unit area after normalisation: a closed component of any sensible shape encloses far
        // more than 1e-6; below that it is flat (or open and degenerate): measure area instead.
        let use_volume = vol.abs() > 1e-6 * area.powf(1.5);
        let measure0 = if use_volume { vol.abs() } else { area };
        let wl0 = opts.wl0.unwrap_or_else(|| default_wl0(n_faces));
        let plan = NormalPlan::new(assembler.pattern());
        let block = if opts.wd > 0.0 { Some(Arc::new(block_pattern(&plan.product))) } else { None };
        let stop = if measure0 > 0.0 && opts.max_iterations > 0 { None } else { Some(Stop::MaxIterations) };
        Ok(Contractor {
            mesh,
            assembler,
            pos,
            area0,
            ref_sum,
            wl: wl0.min(opts.wl_max),
            measure0,
            use_volume,
            ratio: 1.0,
            iteration: 0,
            stop,
            plan,
            block,
            chol: None,
            opts: opts.clone(),
            history: Vec::new(),
        })
    }

    /// One iteration; sets `stop` when done.
    pub fn step(&mut self) -> Result<()> {
        if self.stop.is_some() {
            return Ok(());
        }
        let o = self.opts.clone();
        let n = self.pos.len();
        let lap = self.assembler.assemble(&self.mesh, &self.pos, MassKind::Ring)?;
        let wh: Vec<f64> = lap
            .mass()
            .iter()
            .zip(&self.area0)
            .map(|(&m, &a0)| {
                let a = 3.0 * m;
                let w = if a > 0.0 && a0 > 0.0 { o.wh0 * (a0 / a).sqrt() } else if a0 > 0.0 { o.wh_max } else { o.wh0 };
                if w.is_finite() {
                    w.min(o.wh_max)
                } else {
                    o.wh_max
                }
            })
            .collect();
        let (_, mut lv, _) = lap.into_parts();
        condition_rows(self.assembler.pattern(), &mut lv, &self.ref_sum, o.row_cap);
        let mut ltl = vec![0.0; self.plan.product.nnz()];
        self.plan.compute(&lv, &mut ltl);
        drop(lv);
        let wl2 = self.wl * self.wl;
        let new_pos = if let Some(bp) = self.block.clone() {
            let normals = vertex_normals(&self.mesh, &self.pos);
            let proj: Vec<[[f64; 3]; 3]> = normals
                .iter()
                .map(|nv| {
                    let l = norm(*nv);
                    if !(l > 0.0 && l.is_finite()) {
                        return [[0.0; 3]; 3];
                    }
                    let u = [nv[0] / l, nv[1] / l, nv[2] / l];
                    std::array::from_fn(|a| std::array::from_fn(|b| if a == b { 1.0 } else { 0.0 } - u[a] * u[b]))
                })
                .collect();
            let wd2: Vec<f64> = wh.iter().map(|w| (o.wd * w).powi(2)).collect();
            let a = SymMatrix { pattern: bp.clone(), values: fill_block(&self.plan.product, &bp, &ltl, wl2, &wh, &wd2, &proj) };
            drop(ltl);
            let mut b = vec![0.0; 3 * n];
            for i in 0..n {
                let x = self.pos[i];
                for r in 0..3 {
                    b[3 * i + r] = wh[i] * wh[i] * x[r] + wd2[i] * (0..3).map(|c| proj[i][r][c] * x[c]).sum::<f64>();
                }
            }
            let x = self.solve_scalar(&a, &b)?;
            (0..n).map(|i| [x[3 * i], x[3 * i + 1], x[3 * i + 2]]).collect::<Vec<Vec3>>()
        } else {
            let mut values = ltl;
            values.par_iter_mut().for_each(|v| *v *= wl2);
            let mut a = SymMatrix { pattern: self.plan.product.clone(), values };
            for (i, w) in wh.iter().enumerate() {
                a.add_diag(i, w * w);
            }
            let b: Vec<Vec3> = self.pos.iter().zip(&wh).map(|(x, w)| [w * w * x[0], w * w * x[1], w * w * x[2]]).collect();
            self.solve_points(&a, &b)?
        };
        if let Some(v) = new_pos.iter().position(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
            return Err(Error::solver(format!(
                "contraction iteration {} produced a non-finite position at vertex {v}",
                self.iteration + 1
            )));
        }
        self.iteration += 1;
        let (vol, area) = volume_and_area(&self.mesh, &new_pos);
        let m = if self.use_volume { vol.abs() } else { area };
        let ratio = m / self.measure0;
        self.history.push((self.wl, ratio));
        if ratio > self.ratio {
            // Growing again: keep the previous, smaller state.
            self.stop = Some(Stop::Stalled);
            return Ok(());
        }
        self.pos = new_pos;
        self.ratio = ratio;
        self.wl = (self.wl * o.sl).min(o.wl_max);
        if ratio <= o.volume_ratio {
            self.stop = Some(Stop::VolumeRatio);
        } else if self.iteration >= o.max_iterations {
            self.stop = Some(Stop::MaxIterations);
        }
        Ok(())
    }

    fn factor(&mut self, a: &SymMatrix) -> Result<()> {
        match &mut self.chol {
            Some(c) => c.refactor(a),
            None => {
                self.chol = Some(Cholesky::new(a)?);
                Ok(())
            }
        }
    }

    /// Cholesky solve of three right-hand sides plus one step of iterative refinement.
    fn solve_points(&mut self, a: &SymMatrix, b: &[Vec3]) -> Result<Vec<Vec3>> {
        self.factor(a)?;
        let chol = self.chol.as_ref().unwrap();
        let mut x = b.to_vec();
        chol.solve_points(&mut x);
        let mut r = vec![[0.0; 3]; x.len()];
        a.mul_points(&x, &mut r);
        r.par_iter_mut().zip(b.par_iter()).for_each(|(ri, bi)| *ri = [bi[0] - ri[0], bi[1] - ri[1], bi[2] - ri[2]]);
        chol.solve_points(&mut r);
        x.par_iter_mut().zip(r.par_iter()).for_each(|(xi, ri)| *xi = [xi[0] + ri[0], xi[1] + ri[1], xi[2] + ri[2]]);
        Ok(x)
    }

    fn solve_scalar(&mut self, a: &SymMatrix, b: &[f64]) -> Result<Vec<f64>> {
        self.factor(a)?;
        let chol = self.chol.as_ref().unwrap();
        let mut x = b.to_vec();
        chol.solve(&mut x);
        let mut r = vec![0.0; x.len()];
        a.mul(&x, &mut r);
        r.par_iter_mut().zip(b.par_iter()).for_each(|(ri, bi)| *ri = bi - *ri);
        chol.solve(&mut r);
        x.par_iter_mut().zip(r.par_iter()).for_each(|(xi, ri)| *xi += ri);
        Ok(x)
    }
}

/// Makes every Laplacian row usable: non-finite entries become 0; a row whose weight sum
/// exceeds `cap` × its reference sum is scaled down to that bound; a row with a non-positive
/// weight sum (all faces degenerate, or obtuse angles dominating) becomes the umbrella row of
/// its neighbours with the reference magnitude. Rows of `C` are non-positive on the diagonal.
fn condition_rows(p: &Pattern, v: &mut [f64], ref_sum: &[f64], cap: f64) {
    let n = p.n();
    let rp = p.row_ptr();
    let bounds: Vec<usize> = (0..=n.div_ceil(ROWS)).map(|b| rp[(b * ROWS).min(n)] as usize).collect();
    let diag = p.diag();
    split_mut_at(v, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
        let e0 = bounds[b];
        for i in b * ROWS..((b + 1) * ROWS).min(n) {
            let (s, t) = (rp[i] as usize - e0, rp[i + 1] as usize - e0);
            let d = diag[i] as usize - e0;
            let row = &mut part[s..t];
            let dl = d - s;
            let mut sum = 0.0;
            for (k, x) in row.iter_mut().enumerate() {
                if k == dl {
                    continue;
                }
                if !x.is_finite() {
                    *x = 0.0;
                }
                sum += *x;
            }
            let deg = row.len() - 1;
            if deg == 0 {
                row[dl] = 0.0;
                continue;
            }
            let r = ref_sum[i];
            // `!(a > b)` also catches NaN.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            let broken = !(sum > 1e-12 * r);
            if broken {
                // Umbrella row. (For quads under TQLBO the pattern also holds the diagonals;
                // they count as neighbours, as in the uniform operator of the same pattern.)
                let u = r / deg as f64;
                for (k, x) in row.iter_mut().enumerate() {
                    *x = if k == dl { -r } else { u };
                }
                continue;
            }
            let f = if sum > cap * r { cap * r / sum } else { 1.0 };
            for (k, x) in row.iter_mut().enumerate() {
                if k != dl {
                    *x *= f;
                }
            }
            row[dl] = -sum * f;
        }
    });
}

/// `LᵀL` for a square `L` with a symmetric *pattern* but arbitrary values, with the product's
/// pattern (the 2-ring) and the transposition map computed once.
struct NormalPlan {
    lap: Arc<Pattern>,
    /// For every entry `(i, k)` of `L`, the position of `(k, i)`.
    tpos: Vec<u32>,
    product: Arc<SymPattern>,
}

impl NormalPlan {
    fn new(p: &Arc<Pattern>) -> NormalPlan {
        let sym = Arc::new(SymPattern::from_laplacian(p));
        let product = SquarePlan::new(sym.clone()).product;
        let (rp, ci) = (p.row_ptr(), p.col_idx());
        let tpos: Vec<u32> = (0..p.n())
            .into_par_iter()
            .flat_map_iter(|i| {
                (rp[i] as usize..rp[i + 1] as usize).map(move |e| {
                    let k = ci[e] as usize;
                    let (s, t) = (rp[k] as usize, rp[k + 1] as usize);
                    (s + ci[s..t].binary_search(&(i as u32)).expect("symmetric pattern")) as u32
                })
            })
            .collect();
        NormalPlan { lap: p.clone(), tpos, product }
    }

    /// `out = LᵀL`, `(LᵀL)_ij = Σ_k L_ki L_kj`.
    fn compute(&self, l: &[f64], out: &mut [f64]) {
        let p = &*self.lap;
        let (rp, ci) = (p.row_ptr(), p.col_idx());
        let pr = &*self.product;
        let n = pr.n;
        let bounds: Vec<usize> = (0..=n.div_ceil(ROWS)).map(|b| pr.col_ptr[(b * ROWS).min(n)] as usize).collect();
        split_mut_at(out, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
            let e0 = bounds[b];
            for i in b * ROWS..((b + 1) * ROWS).min(n) {
                let (s, t) = (pr.col_ptr[i] as usize, pr.col_ptr[i + 1] as usize);
                let row = &pr.row_idx[s..t];
                let dst = &mut part[s - e0..t - e0];
                dst.iter_mut().for_each(|v| *v = 0.0);
                for e in rp[i] as usize..rp[i + 1] as usize {
                    let k = ci[e] as usize;
                    let lki = l[self.tpos[e] as usize];
                    if lki == 0.0 {
                        continue;
                    }
                    for f in rp[k] as usize..rp[k + 1] as usize {
                        let pos = row.binary_search(&ci[f]).expect("2-ring pattern");
                        dst[pos] += lki * l[f];
                    }
                }
            }
        });
    }
}

/// The `3n × 3n` pattern of `LᵀL ⊗ I₃ + block-diagonal 3×3`: row `3i + a` holds `3j + a` for
/// every off-diagonal `j` of row `i`, and `3i, 3i+1, 3i+2`.
fn block_pattern(p: &SymPattern) -> SymPattern {
    let n = p.n;
    let mut col_ptr = Vec::with_capacity(3 * n + 1);
    col_ptr.push(0u32);
    let mut row_idx = Vec::new();
    let mut diag = Vec::with_capacity(3 * n);
    for i in 0..n {
        let cols = &p.row_idx[p.col_ptr[i] as usize..p.col_ptr[i + 1] as usize];
        for a in 0..3u32 {
            for &j in cols {
                if j as usize == i {
                    for c in 0..3u32 {
                        if c == a {
                            diag.push(row_idx.len() as u32);
                        }
                        row_idx.push(3 * j + c);
                    }
                } else {
                    row_idx.push(3 * j + a);
                }
            }
            col_ptr.push(row_idx.len() as u32);
        }
    }
    SymPattern { n: 3 * n, col_ptr, row_idx, diag }
}

/// Values of the block system, in the order [`block_pattern`] lays them out.
fn fill_block(p: &SymPattern, bp: &SymPattern, ltl: &[f64], wl2: f64, wh: &[f64], wd2: &[f64], proj: &[[[f64; 3]; 3]]) -> Vec<f64> {
    let n = p.n;
    let mut out = vec![0.0; bp.nnz()];
    let bounds: Vec<usize> = (0..=n.div_ceil(ROWS)).map(|b| bp.col_ptr[(3 * b * ROWS).min(3 * n)] as usize).collect();
    split_mut_at(&mut out, &bounds).into_par_iter().enumerate().for_each(|(b, part)| {
        let mut k = 0usize;
        for i in b * ROWS..((b + 1) * ROWS).min(n) {
            let (s, t) = (p.col_ptr[i] as usize, p.col_ptr[i + 1] as usize);
            for a in 0..3 {
                for q in s..t {
                    let j = p.row_idx[q] as usize;
                    if j == i {
                        for c in 0..3 {
                            let mut v = wd2[i] * proj[i][a][c];
                            if c == a {
                                v += wl2 * ltl[q] + wh[i] * wh[i];
                            }
                            part[k] = v;
                            k += 1;
                        }
                    } else {
                        part[k] = wl2 * ltl[q];
                        k += 1;
                    }
                }
            }
        }
    });
    out
}

/// Default `W_L,0` for a component of `n_faces` faces at unit area: `10⁻³ / Ā` with `Ā = 1/F`
/// the mean face area. A tube of radius `r` sampled with vertex area `A_v` first contracts by
/// `1 / (1 + (W_L A_v / r²)²)`; with `W_L ∝ 1/Ā` that rate, and so the number of iterations,
/// does not depend on the resolution. (Au's `1/(10√Ā)` agrees at F ≈ 10⁴ and loses about one
/// iteration per factor 4 in faces beyond.)
pub(crate) fn default_wl0(n_faces: usize) -> f64 {
    1e-3 * n_faces.max(1) as f64
}
