// SPDX-License-Identifier: GPL-3.0-or-later
//! Rotation guidance: the rotations of the first solve of a pose.
//!
//! Each connected group of anchors gets its rigid best fit (Kabsch, weighted, about the
//! centroids), and every `δᵢ` is rotated by the blend of the group rotations with the groups'
//! biharmonic weights, projected back onto the rotations — computed once at bind with the kept
//! factor (three groups per solve), in the spirit of Zayer et al. 2005 ("Harmonic guidance").
//! Rigid motions of the anchors then come out exact without any iteration, also on open meshes
//! where the plain iteration stalls. Skipped beyond [`MAX_GUIDANCE_GROUPS`] groups.

use rayon::prelude::*;

use super::{Binding, NONE};
use crate::geometry::mat3::add_outer;
use crate::geometry::{add, best_rotation, best_rotations_in_place, scale, sub, sym3_eigen, Mat3, Vec3, IDENTITY, POLAR_CHUNK};

/// Rotation guidance is skipped when the anchors form more connected groups than this.
pub const MAX_GUIDANCE_GROUPS: usize = 12;

/// Anchor groups and their biharmonic weights (see [`Binding::build_guidance`]).
pub(super) struct Guidance {
    pub(super) n_groups: usize,
    /// Anchor indices (into `Binding::anchors`) of each group, CSR.
    member_ptr: Vec<u32>,
    members: Vec<u32>,
    /// `#V × n_groups`, row-major.
    weights: Vec<f64>,
}

impl Binding {
    /// Initial per-vertex rotations: each anchor group's best rigid fit (Kabsch) blended with
    /// the groups' biharmonic weights (rotation guidance in the spirit of Zayer et al. 2005).
    /// `None` when there is no guidance or every group fit is the identity.
    pub(super) fn guided_rotations(&self, targets: &[Vec3]) -> crate::error::Result<Option<Vec<Mat3>>> {
        let Some(gd) = self.guidance.as_ref() else {
            return Ok(None);
        };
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
            return Ok(None);
        }
        let mut rot = crate::util::try_vec(self.n, IDENTITY, "the guided rotations")?;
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
        Ok(Some(rot))
    }

    /// Anchor groups (connected sets of anchors) and their biharmonic weights: for each group
    /// the solution of the system with that group's anchors displaced by 1 and the others by 0
    /// (three groups per solve). The weights sum to 1 at every vertex.
    pub(super) fn build_guidance(&mut self) -> crate::error::Result<()> {
        use crate::util::{try_collect, try_vec};
        let na = self.anchors.len();
        let mut anchor_index = try_vec(self.n, NONE, "the anchor groups")?;
        for (a, &v) in self.anchors.iter().enumerate() {
            anchor_index[v as usize] = a as u32;
        }
        let mut group = try_vec(na, NONE, "the anchor groups")?;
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
                return Ok(());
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
        let mut members = try_vec(na, 0u32, "the anchor groups' members")?;
        for (a, &g) in group.iter().enumerate() {
            members[fill[g as usize] as usize] = a as u32;
            fill[g as usize] += 1;
        }
        let mut weights = try_vec(self.n * ng, 0.0, "the guidance weights")?;
        for (a, &g) in group.iter().enumerate() {
            weights[self.anchors[a] as usize * ng + g as usize] = 1.0;
        }
        let zero = try_vec(self.n, [0.0; 3], "the guidance solve")?;
        for g0 in (0..ng).step_by(3) {
            let rel: Vec<Vec3> = try_collect(
                group.iter().map(|&g| std::array::from_fn(|k| if g as usize == g0 + k { 1.0 } else { 0.0 })),
                "the guidance targets",
            )?;
            let rows = self.anchor_rows(&rel)?;
            let u = self.solve_displacement(&zero, &rows, &rel)?;
            for (k, &v) in self.unknowns.iter().enumerate() {
                for c in 0..3 {
                    if g0 + c < ng {
                        weights[v as usize * ng + g0 + c] = u[k][c];
                    }
                }
            }
        }
        self.guidance = Some(Guidance { n_groups: ng, member_ptr, members, weights });
        Ok(())
    }
}
