// SPDX-License-Identifier: GPL-3.0-or-later
//! Bind: everything a pose needs that does not depend on the pose — checks (errors before any
//! work), the operator and the differential coordinates, the role of every vertex, the
//! unknowns, the row weights, the rest data of the local step, the factor and the guidance.

use rayon::prelude::*;

use super::components::{check_components, follower_order};
use super::options::{check_scale_factor, SCALE_FACTOR_RANGE};
use super::rotations::tangent_frames;
use super::system::Factor;
use super::{AnchorMode, Arap, BindInfo, Binding, Energy, Method, Options, Role, Rotation, RowWeighting, NONE};
use crate::error::{Error, Result};
use crate::geometry::{norm2, scale, sub, Vec3};
use crate::mesh::{check_geometry, unit_vertex_normals, Mesh};
use crate::operators::{Assembler, Kind, MassKind, PairLayout, Pattern};
use crate::solve::SymMatrix;
use crate::util::{try_collect, try_to_vec, try_vec, try_with_capacity};

impl Binding {
    /// Binds `mesh` at rest positions `positions` with one anchor weight per vertex
    /// (`> 0`: anchor). Fails with a clear message (and does no factorisation) when there is
    /// no anchor, every vertex is an anchor, or a connected part has no anchor.
    pub fn new(mesh: &Mesh, positions: &[Vec3], anchor_weights: &[f64], opts: Options) -> Result<Binding> {
        check_geometry(mesh, positions)?;
        let n = mesh.n_vertices();
        if anchor_weights.len() != n {
            return Err(Error::param(format!("{} anchor weights given for a mesh of {n} vertices", anchor_weights.len())));
        }
        if let Some(v) = anchor_weights.iter().position(|w| !w.is_finite()) {
            return Err(Error::param(format!("anchor weight of vertex {v} is not finite ({})", anchor_weights[v])));
        }
        if let Some(v) = anchor_weights.iter().position(|&w| w > SCALE_FACTOR_RANGE.1) {
            return Err(Error::param(format!(
                "anchor weight of vertex {v} is {}: anchor weights must be at most {:e}",
                anchor_weights[v], SCALE_FACTOR_RANGE.1
            )));
        }
        if !(opts.laplacian_weight.is_finite() && opts.laplacian_weight > 0.0) {
            return Err(Error::param(format!("laplacian_weight must be positive and finite, got {}", opts.laplacian_weight)));
        }
        check_scale_factor("laplacian_weight", opts.laplacian_weight)?;
        if let AnchorMode::Soft { strength } = opts.anchors {
            if !(strength.is_finite() && strength > 0.0) {
                return Err(Error::param(format!("soft anchor strength must be positive and finite, got {strength}")));
            }
            check_scale_factor("soft anchor strength", strength)?;
        }
        let mut anchors: Vec<u32> = try_with_capacity(anchor_weights.iter().filter(|&&w| w > 0.0).count(), "the anchors")?;
        anchors.extend((0..n as u32).filter(|&v| anchor_weights[v as usize] > 0.0));
        if anchors.is_empty() {
            return Err(Error::param(
                "no anchors: give at least one vertex an anchor weight above 0 (assign vertices to the anchor vertex group)",
            ));
        }
        // ARAP has its own weights, the TQLBO fans (its global matrix is the TQLBO stiffness);
        // `kind`, like `rotation` and `weighting`, only selects the Laplacian energy's.
        let mut opts = opts;
        if opts.energy == Energy::Arap {
            opts.kind = Kind::Tqlbo;
        }
        let n_faces = mesh.n_faces();
        if n_faces == 0 {
            return Err(Error::mesh("the mesh has no faces: nothing to deform"));
        }

        // Operator, its row weights and the differential coordinates.
        let clock = std::time::Instant::now();
        let asm = Assembler::new(mesh, opts.kind)?;
        let lap = asm.assemble(mesh, positions, MassKind::Ring)?;
        let (pattern, lap_values, mass) = lap.into_parts();
        let lap = SymMatrix { pattern: pattern.sym_pattern(), values: lap_values };
        drop((pattern, asm));
        let mut delta = try_vec(n, [0.0; 3], "the differential coordinates")?;
        lap.mul_points(positions, &mut delta);

        // Roles.
        let mut has_face = try_vec(n, false, "the vertex roles")?;
        for &v in mesh.corner_verts() {
            has_face[v as usize] = true;
        }
        let row_scale = try_collect(lap.diagonal()?.iter().map(|d| -d), "the row scales")?;
        let roles = (0..n).map(|v| {
            if anchor_weights[v] > 0.0 {
                Role::Anchor
            } else if !has_face[v] {
                Role::Loose
            } else if row_scale[v] > 0.0 {
                Role::Free
            } else {
                Role::Follower
            }
        });
        let roles: Vec<Role> = try_collect(roles, "the vertex roles")?;
        let n_free = roles.iter().filter(|&&r| r == Role::Free).count();
        let n_follow = roles.iter().filter(|&&r| r == Role::Follower).count();
        if n_free + n_follow == 0 {
            return Err(Error::param(format!(
                "every vertex with faces is an anchor ({} anchors of {n} vertices): nothing is left to deform; \
                 remove some vertices from the anchor group",
                anchors.len()
            )));
        }
        check_components(&lap, &roles, &row_scale)?;
        // Edge neighbours: the followers' sources, the best-fit covariances, the anchor groups.
        let (nb_ptr, nb_idx) = neighbours(&Pattern::new(mesh, PairLayout::Edges)?)?;
        let (follow_order, follow_ptr, follow_src) = follower_order(&roles, &nb_ptr, &nb_idx)?;

        // Row weights.
        let wl2 = opts.laplacian_weight * opts.laplacian_weight;
        let row_w: Vec<f64> = match opts.weighting {
            RowWeighting::Stiffness => try_vec(n, wl2, "the row weights")?,
            RowWeighting::Area => {
                let active = || mass.iter().copied().filter(|&m| m > 0.0);
                let mean = active().sum::<f64>() / active().count().max(1) as f64;
                try_collect(mass.iter().map(|&m| if m > 0.0 { wl2 * mean / m } else { 0.0 }), "the row weights")?
            }
        };

        // Unknowns.
        let is_unknown = |r: Role| match opts.anchors {
            AnchorMode::Hard => r == Role::Free,
            AnchorMode::Soft { .. } => r == Role::Free || r == Role::Anchor,
        };
        let mut unknown_of = try_vec(n, NONE, "the unknowns")?;
        let mut unknowns = try_with_capacity(roles.iter().filter(|&&r| is_unknown(r)).count(), "the unknowns")?;
        for v in 0..n {
            if is_unknown(roles[v]) {
                unknown_of[v] = unknowns.len() as u32;
                unknowns.push(v as u32);
            }
        }
        let anchor_w: Vec<f64> = try_collect(anchors.iter().map(|&a| anchor_weights[a as usize]), "the anchor weights")?;
        let soft_w2: Vec<f64> = match opts.anchors {
            AnchorMode::Hard => Vec::new(),
            AnchorMode::Soft { strength } => try_collect(anchor_w.iter().map(|w| (strength * w).powi(2)), "the anchor weights")?,
        };

        // Rest data of the local step.
        let nb_w: Vec<Vec3> = (0..n)
            .into_par_iter()
            .flat_map_iter(|i| {
                let (nb_idx, positions) = (&nb_idx, positions);
                (nb_ptr[i] as usize..nb_ptr[i + 1] as usize).map(move |e| {
                    let e0 = sub(positions[nb_idx[e] as usize], positions[i]);
                    let l2 = norm2(e0);
                    if l2 > 0.0 {
                        scale(e0, 1.0 / l2)
                    } else {
                        [0.0; 3]
                    }
                })
            })
            .collect();
        let vf = mesh.vertex_faces()?;
        let rest_normals = unit_vertex_normals(mesh, &vf, positions)?;
        let (tangent_nb, rest_frames) = if opts.rotation == Rotation::TangentEdge {
            tangent_frames(positions, &rest_normals, &nb_ptr, &nb_idx)
        } else {
            (Vec::new(), Vec::new())
        };

        let mut b = Binding {
            opts,
            n,
            n_faces,
            n_corners: mesh.n_corners(),
            hash: mesh.connectivity_hash(),
            rest: try_to_vec(positions, "the rest positions")?,
            mesh: mesh.clone().into_owned()?,
            anchors,
            anchor_w,
            roles,
            unknown_of,
            unknowns,
            follow_order,
            follow_ptr,
            follow_src,
            lap,
            row_w,
            soft_w2,
            delta,
            nb_ptr,
            nb_idx,
            nb_w,
            vf,
            rest_normals,
            tangent_nb,
            rest_frames,
            factor: Factor::Pending,
            guidance: None,
            arap: None,
            info: BindInfo {
                method: Method::Qr,
                unknowns: 0,
                matrix_nnz: 0,
                factor_nnz: 0,
                check_error: f64::NAN,
                anchor_groups: 0,
                seconds: [0.0; 4],
            },
        };
        b.info.unknowns = b.unknowns.len();
        b.info.seconds[0] = clock.elapsed().as_secs_f64();
        if b.opts.energy == Energy::Arap {
            b.bind_arap(mesh)?;
        } else {
            b.factorise()?;
        }
        if (b.opts.rotation != Rotation::None || b.opts.energy == Energy::Arap) && b.opts.guidance {
            let clock = std::time::Instant::now();
            b.build_guidance()?;
            b.info.seconds[3] += clock.elapsed().as_secs_f64();
        }
        b.info.anchor_groups = b.guidance.as_ref().map_or(0, |g| g.n_groups);
        Ok(b)
    }

    /// [`Energy::Arap`]: the energy's rest data and the factor of its global step.
    fn bind_arap(&mut self, mesh: &Mesh) -> Result<()> {
        let clock = std::time::Instant::now();
        let soft: Vec<(u32, f64)> = try_collect(self.soft_w2.iter().zip(&self.anchors).map(|(&w2, &v)| (v, w2)), "the soft anchors")?;
        let a = Arap::new(mesh, &self.rest, &self.lap, &self.unknown_of, &self.unknowns, &soft, self.opts.laplacian_weight)?;
        self.info.method = Method::Cholesky;
        self.info.matrix_nnz = a.matrix_nnz;
        self.info.factor_nnz = a.factor_nnz;
        self.info.check_error = a.check_error;
        self.info.seconds[2] = clock.elapsed().as_secs_f64();
        self.arap = Some(a);
        Ok(())
    }
}

/// Off-diagonal neighbours per row of a pattern (CSR).
fn neighbours(p: &Pattern) -> Result<(Vec<u32>, Vec<u32>)> {
    let (rp, ci, d) = (p.row_ptr(), p.col_idx(), p.diag());
    let mut ptr = try_with_capacity(p.n() + 1, "the vertex neighbours")?;
    ptr.push(0u32);
    let mut idx = try_with_capacity(p.nnz() - p.n(), "the vertex neighbours")?;
    for v in 0..p.n() {
        for e in rp[v] as usize..rp[v + 1] as usize {
            if e != d[v] as usize {
                idx.push(ci[e]);
            }
        }
        ptr.push(idx.len() as u32);
    }
    Ok((ptr, idx))
}
