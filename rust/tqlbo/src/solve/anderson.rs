// SPDX-License-Identifier: GPL-3.0-or-later
//! Anderson acceleration of a fixed-point iteration (the deformation's rotation iterations,
//! thesis ch. 5: "solve, rotate δ, solve" converges linearly, ~0.97 per step for a rigid 69°
//! turn; accelerated with memory 5, 16 iterations reach 1.4e-4 of the diagonal where plain
//! iterations stay at 1.4e-2).
//!
//! The iterate is a flat `f64` vector (a point field cast with `bytemuck`); the least-squares
//! problem of each step is `k × k` with `k ≤ m`, solved by [`super::dense::spd_solve`].

use std::collections::VecDeque;

use rayon::prelude::*;

use super::dense::spd_solve;
use super::dot::det_dot;
use crate::error::Result;
use crate::util::{try_par_collect, try_to_vec};

/// Anderson acceleration (type II, Walker & Ni 2011) of a fixed-point iteration `u ← Φ(u)`:
/// the next iterate combines the last `m` values of `Φ` so that the combined residual
/// `Φ(u) − u` is smallest in the least-squares sense. A plain step is taken (and the history
/// dropped) when the residual grows.
pub struct Anderson {
    m: usize,
    /// Differences of residuals and of `Φ` values, newest last.
    df: VecDeque<Vec<f64>>,
    dg: VecDeque<Vec<f64>>,
    prev: Option<(Vec<f64>, Vec<f64>)>,
    best: f64,
}

impl Anderson {
    /// Combines up to `m` previous iterates.
    pub fn new(m: usize) -> Anderson {
        Anderson { m, df: VecDeque::new(), dg: VecDeque::new(), prev: None, best: f64::INFINITY }
    }

    /// Given the current iterate `u` and `g = Φ(u)`, the next iterate (`None`: take `g`).
    pub fn step(&mut self, u: &[f64], g: &[f64]) -> Result<Option<Vec<f64>>> {
        let f: Vec<f64> = try_par_collect(g.par_iter().zip(u.par_iter()).map(|(a, b)| a - b), "the Anderson residual")?;
        let fnorm = det_dot(&f, &f).sqrt();
        if let Some((pf, pg)) = self.prev.take() {
            if fnorm > 2.0 * self.best {
                // Diverging: restart from the plain step.
                self.df.clear();
                self.dg.clear();
            } else {
                self.df.push_back(try_par_collect(f.par_iter().zip(pf.par_iter()).map(|(a, b)| a - b), "the Anderson history")?);
                self.dg.push_back(try_par_collect(g.par_iter().zip(pg.par_iter()).map(|(a, b)| a - b), "the Anderson history")?);
                if self.df.len() > self.m {
                    self.df.pop_front();
                    self.dg.pop_front();
                }
            }
        }
        self.best = self.best.min(fnorm);
        self.prev = Some((try_to_vec(&f, "the Anderson history")?, try_to_vec(g, "the Anderson history")?));
        let k = self.df.len();
        if k == 0 {
            return Ok(None);
        }
        // Normal equations of min ‖f − ΔF γ‖ (k ≤ m, tiny), Tikhonov-regularised.
        let mut a = vec![vec![0.0; k]; k];
        let mut rhs = vec![0.0; k];
        for i in 0..k {
            for j in 0..=i {
                let v = det_dot(&self.df[i], &self.df[j]);
                a[i][j] = v;
                a[j][i] = v;
            }
            rhs[i] = det_dot(&self.df[i], &f);
        }
        let tr: f64 = (0..k).map(|i| a[i][i]).sum();
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += 1e-10 * tr + f64::MIN_POSITIVE;
        }
        let Some(gamma) = spd_solve(a, rhs) else {
            return Ok(None);
        };
        let mut out = try_to_vec(g, "the Anderson iterate")?;
        for (i, gi) in gamma.iter().enumerate() {
            let dg = &self.dg[i];
            out.par_iter_mut().zip(dg.par_iter()).for_each(|(o, d)| *o -= gi * d);
        }
        if out.iter().all(|x| x.is_finite()) {
            Ok(Some(out))
        } else {
            self.df.clear();
            self.dg.clear();
            Ok(None)
        }
    }
}
