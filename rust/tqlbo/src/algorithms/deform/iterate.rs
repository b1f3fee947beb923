// SPDX-License-Identifier: GPL-3.0-or-later
//! A pose: the local/global iteration `u ← Φ(u)` = solve(ρ(rotations at u)) on the
//! displacements, from the guided (or warm-started) first solve, Anderson-accelerated
//! ([`crate::solve::Anderson`], memory [`ANDERSON_MEMORY`]); and the positions of every vertex
//! from the unknowns' displacements (anchors at their targets, followers after their
//! neighbours).

use rayon::prelude::*;

use super::{AnchorMode, Arap, Binding, Mat3, Role, Rotation, CHUNK, NONE};
use crate::error::{Error, Result};
use crate::geometry::mat3::mat_vec;
use crate::geometry::{add, scale, sub, Vec3};
use crate::mesh::check_positions;
use crate::solve::Anderson;
use crate::util::{try_collect, try_to_vec, try_vec};

/// Number of previous iterates Anderson acceleration combines.
const ANDERSON_MEMORY: usize = 5;

/// Progress of a running pose solve, reported before each linear solve (the first one
/// included); the hook returns `false` to cancel ([`Error::Cancelled`], nothing is returned).
/// `solve` counts the solves done so far, `solves` their number: `max(iterations, 1)` for the
/// ARAP energy (one per local/global step), `1 + iterations` for the Laplacian energy with
/// rotations, 1 without.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub solve: usize,
    pub solves: usize,
}

impl Binding {
    /// Positions of the whole mesh for new anchor positions (`#anchors`, in the order of
    /// [`Binding::anchors`]), with `iterations` rotation updates after the first solve.
    pub fn solve(&self, targets: &[Vec3], iterations: usize) -> Result<Vec<Vec3>> {
        self.solve_from(targets, iterations, None)
    }

    /// Like [`Binding::solve`], but when `guess` (`#V` positions, e.g. the previous pose) is
    /// given the first solve already uses rotations estimated from it: in an interactive
    /// session one solve per update then refines the pose continuously.
    pub fn solve_from(&self, targets: &[Vec3], iterations: usize, guess: Option<&[Vec3]>) -> Result<Vec<Vec3>> {
        self.solve_with(targets, iterations, guess, &mut |_| true)
    }

    /// [`Binding::solve_from`] with a hook called before each linear solve (see [`Progress`]):
    /// returning `false` stops the pose with [`Error::Cancelled`]. The hook runs on the calling
    /// thread, between solves (never inside the parallel steps), so a binding can check for
    /// interrupts there (`tqlbo-py` checks Python's signals and calls `progress=`).
    pub fn solve_with(
        &self,
        targets: &[Vec3],
        iterations: usize,
        guess: Option<&[Vec3]>,
        progress: &mut dyn FnMut(Progress) -> bool,
    ) -> Result<Vec<Vec3>> {
        let (tbar, rel) = self.relative_targets(targets)?;
        if let Some(g) = guess {
            if g.len() != self.n {
                return Err(Error::param(format!("guess has {} positions for a mesh of {} vertices", g.len(), self.n)));
            }
            check_positions(g).map_err(|e| Error::param(format!("guess: {e}")))?;
        }
        if iterations > 1000 {
            return Err(Error::param(format!("iterations must be at most 1000, got {iterations}")));
        }

        // g = −C_·A û_A (hard anchors' contribution to every row), computed once.
        let g = self.anchor_rows(&rel)?;

        let rotate = self.opts.rotation != Rotation::None || self.arap.is_some();
        let steps = match (&self.arap, rotate) {
            (Some(_), _) => iterations.saturating_sub(1),
            (None, true) => iterations,
            (None, false) => 0,
        };
        let solves = steps + 1;
        if !progress(Progress { solve: 0, solves }) {
            return Err(Error::Cancelled);
        }
        if let Some(a) = &self.arap {
            return self.solve_arap(a, targets, steps, guess, progress, (&g, &rel, tbar));
        }
        let mut rho = try_vec(self.n, [0.0; 3], "the rotated differential coordinates")?;
        // First solve: rotations from the guess, else blended from the anchor groups' rigid
        // fits, else none.
        if rotate {
            match guess {
                Some(cur) => self.rotated_change(cur, &mut rho)?,
                None => {
                    if let Some(rot) = self.guided_rotations(targets)? {
                        rho.par_iter_mut().enumerate().with_min_len(CHUNK).for_each(|(i, r)| {
                            let d = self.delta[i];
                            *r = sub(mat_vec(&rot[i], d), d);
                        });
                    }
                }
            }
        }
        let mut u = self.solve_displacement(&rho, &g, &rel)?;
        if !rotate || iterations == 0 {
            return finite_positions(self.assemble(&u, &self.unknown_of, tbar, targets)?);
        }
        // Rotation iterations u ← Φ(u) = solve(ρ(rotations at u)), Anderson-accelerated.
        let mut aa = Anderson::new(ANDERSON_MEMORY);
        let mut last = try_to_vec(&u, "the displacements")?;
        for k in 0..steps {
            if !progress(Progress { solve: k + 1, solves }) {
                return Err(Error::Cancelled);
            }
            let x = self.assemble(&u, &self.unknown_of, tbar, targets)?;
            self.rotated_change(&x, &mut rho)?;
            let v = self.solve_displacement(&rho, &g, &rel)?;
            let next = if self.opts.accelerate { aa.step(bytemuck::cast_slice(&u), bytemuck::cast_slice(&v))? } else { None };
            last = v;
            u = match next {
                Some(w) => try_to_vec(bytemuck::cast_slice(&w), "the displacements")?,
                None => try_to_vec(&last, "the displacements")?,
            };
        }
        finite_positions(self.assemble(&last, &self.unknown_of, tbar, targets)?)
    }

    /// [`Energy::Arap`](super::Energy::Arap): `steps + 1` local/global steps in all (libigl's
    /// `max_iter`; `iterations = 0` counts as 1). The first local step: a warm start's rotations
    /// are the guess's own (as the Laplacian energy's: a translation from a pose stays exact); a
    /// cold start with guidance uses the anchor groups' blended fits; without guidance, libigl's
    /// start — the rest pose with the anchors moved to their targets.
    ///
    /// Per step: positions, rotations (the local step) and the right-hand side of the unknowns
    /// go to buffers made once per call (no `#V` allocation, page faults or zeroing per step),
    /// and the right-hand side is summed for the unknowns' rows only, straight into the solve's
    /// vector (`Arap::step`). The arithmetic is that of one `ρ` array per step, in the same order.
    fn solve_arap(
        &self,
        a: &Arap,
        targets: &[Vec3],
        steps: usize,
        guess: Option<&[Vec3]>,
        progress: &mut dyn FnMut(Progress) -> bool,
        (g, rel, tbar): (&[Vec3], &[Vec3], Vec3),
    ) -> Result<Vec<Vec3>> {
        let solves = steps + 1;
        let mut rot: Vec<Mat3> = try_vec(self.n, [[0.0; 3]; 3], "the rotations")?;
        let mut u = match (guess, &self.guidance) {
            (Some(cur), _) => {
                a.rotations_into(cur, &mut rot);
                a.step(Some(&rot), g, rel)?
            }
            (None, Some(_)) => match self.guided_rotations(targets)? {
                Some(r) => a.step(Some(&r), g, rel)?,
                None => a.step(None, g, rel)?,
            },
            (None, None) => {
                let mut start = try_to_vec(&self.rest, "the start positions")?;
                for (&v, t) in self.anchors.iter().zip(targets) {
                    start[v as usize] = *t;
                }
                a.rotations_into(&start, &mut rot);
                a.step(Some(&rot), g, rel)?
            }
        };
        let slots = a.slot_of();
        if steps == 0 {
            return finite_positions(self.assemble(&u, slots, tbar, targets)?);
        }
        let accelerate = self.opts.accelerate;
        let mut aa = Anderson::new(ANDERSON_MEMORY);
        // With acceleration the last plain step is returned, not the extrapolated iterate.
        let mut last = if accelerate { try_to_vec(&u, "the displacements")? } else { Vec::new() };
        let mut x = try_to_vec(&self.rest, "the positions")?;
        for k in 0..steps {
            if !progress(Progress { solve: k + 1, solves }) {
                return Err(Error::Cancelled);
            }
            self.assemble_into(&u, slots, tbar, targets, &mut x);
            a.rotations_into(&x, &mut rot);
            let v = a.step(Some(&rot), g, rel)?;
            if accelerate {
                let next = aa.step(bytemuck::cast_slice(&u), bytemuck::cast_slice(&v))?;
                last = v;
                u = match next {
                    Some(w) => try_to_vec(bytemuck::cast_slice(&w), "the displacements")?,
                    None => try_to_vec(&last, "the displacements")?,
                };
            } else {
                u = v;
            }
        }
        finite_positions(self.assemble(if accelerate { &last } else { &u }, slots, tbar, targets)?)
    }

    /// Wall seconds of the phases of `steps` plain ARAP local/global steps (no acceleration,
    /// libigl's start: the rest pose with the anchors at `targets`), for the benchmarks' time
    /// breakdown (`scripts/bench_deform.py`, docs/performance.md): summed over the steps,
    /// `[positions from the displacements, covariances, polar decompositions, right-hand side,
    /// triangular solves]`. The steps are those of [`Binding::solve`] with
    /// `accelerate = false`, only timed apart; [`Error::Param`] for the Laplacian energy.
    #[doc(hidden)]
    pub fn arap_phase_seconds(&self, targets: &[Vec3], steps: usize) -> Result<[f64; 5]> {
        let Some(a) = &self.arap else {
            return Err(Error::param("the phase timings are for the ARAP energy"));
        };
        let (tbar, rel) = self.relative_targets(targets)?;
        let g = self.anchor_rows(&rel)?;
        let mut x = try_to_vec(&self.rest, "the positions")?;
        for (&v, t) in self.anchors.iter().zip(targets) {
            x[v as usize] = *t;
        }
        let mut rot: Vec<Mat3> = try_vec(self.n, [[0.0; 3]; 3], "the rotations")?;
        let mut secs = [0.0; 5];
        let mut u: Vec<Vec3> = Vec::new();
        for k in 0..steps {
            let mut clock = std::time::Instant::now();
            let mut lap = |i: usize, secs: &mut [f64; 5]| {
                let now = std::time::Instant::now();
                secs[i] += (now - clock).as_secs_f64();
                clock = now;
            };
            if k > 0 {
                self.assemble_into(&u, a.slot_of(), tbar, targets, &mut x);
            }
            lap(0, &mut secs);
            a.covariances_into(&x, &mut rot);
            lap(1, &mut secs);
            Arap::polar_in_place(&mut rot);
            lap(2, &mut secs);
            let mut b = a.step_rhs(Some(&rot), &g, &rel)?;
            lap(3, &mut secs);
            a.step_solve(&mut b)?;
            lap(4, &mut secs);
            u = b;
        }
        Ok(secs)
    }

    /// Checks the anchors' targets (one finite position per anchor) and returns the anchors'
    /// weighted mean displacement `t̄` and each anchor's displacement relative to it.
    fn relative_targets(&self, targets: &[Vec3]) -> Result<(Vec3, Vec<Vec3>)> {
        let na = self.anchors.len();
        if targets.len() != na {
            return Err(Error::param(format!("{} anchor positions given for {na} anchors", targets.len())));
        }
        check_positions(targets).map_err(|e| Error::param(format!("anchor positions: {e}")))?;
        let disp: Vec<Vec3> =
            try_collect(self.anchors.iter().zip(targets).map(|(&a, t)| sub(*t, self.rest[a as usize])), "the anchor displacements")?;
        let wsum: f64 = self.anchor_w.iter().sum();
        let mut tbar = [0.0; 3];
        for (d, w) in disp.iter().zip(&self.anchor_w) {
            tbar = add(tbar, scale(*d, *w));
        }
        tbar = scale(tbar, 1.0 / wsum);
        let rel: Vec<Vec3> = try_collect(disp.iter().map(|d| sub(*d, tbar)), "the anchor displacements")?;
        Ok((tbar, rel))
    }

    /// Full positions from the unknowns' displacement `u`, stored in the order `slot_of` gives
    /// (vertex → index into `u`, `NONE` if not an unknown): the binding's `unknown_of`, or the
    /// ARAP step's [`Arap::slot_of`].
    pub(super) fn assemble(&self, u: &[Vec3], slot_of: &[u32], tbar: Vec3, targets: &[Vec3]) -> Result<Vec<Vec3>> {
        let mut x: Vec<Vec3> = try_to_vec(&self.rest, "the positions")?;
        self.assemble_into(u, slot_of, tbar, targets, &mut x);
        Ok(x)
    }

    /// [`Binding::assemble`] into `x` (`#V`; its contents are replaced).
    fn assemble_into(&self, u: &[Vec3], slot_of: &[u32], tbar: Vec3, targets: &[Vec3], x: &mut [Vec3]) {
        x.copy_from_slice(&self.rest);
        x.par_iter_mut().zip(slot_of.par_iter()).zip(self.roles.par_iter()).for_each(|((xv, &uv), &role)| {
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
