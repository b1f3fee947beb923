// SPDX-License-Identifier: GPL-3.0-or-later
//! Volume preservation (thesis §4.2): the signed volume of the cones from a centroid over every
//! face, and the rescaling of the moved vertices that brings it back to its initial value —
//! uniform `(V0/V1)^⅓` when every vertex moved on every axis, otherwise the exact root of the
//! cubic the volume is in the scale factor.

use rayon::prelude::*;

use crate::geometry::{sub, Vec3};
use crate::mesh::Mesh;

/// Mean of the vertices that belong to faces.
pub(super) fn face_centroid(x: &[Vec3], has_face: &[bool]) -> Vec3 {
    let mut s = [0.0; 3];
    let mut n = 0usize;
    for (p, &h) in x.iter().zip(has_face) {
        if h {
            s = crate::geometry::add(s, *p);
            n += 1;
        }
    }
    if n == 0 {
        s
    } else {
        crate::geometry::scale(s, 1.0 / n as f64)
    }
}

/// Signed volume of the cones from `c` over every face (fan-triangulated). Summed per fixed
/// block of faces, the blocks in order: the same bits whatever the thread count or the split.
pub fn signed_volume(mesh: &Mesh, x: &[Vec3], c: Vec3) -> f64 {
    const FACES: usize = 4096;
    let fo = mesh.face_offsets();
    let nf = mesh.n_faces();
    let parts: Vec<f64> = (0..nf.div_ceil(FACES))
        .into_par_iter()
        .map(|b| (b * FACES..((b + 1) * FACES).min(nf)).map(|f| cone_volume(mesh, fo, x, c, f)).sum())
        .collect();
    parts.iter().sum()
}

/// Signed volume of the cone from `c` over face `f` (fan-triangulated).
#[inline]
fn cone_volume(mesh: &Mesh, fo: &[u32], x: &[Vec3], c: Vec3, f: usize) -> f64 {
    let face = &mesh.corner_verts()[fo[f] as usize..fo[f + 1] as usize];
    let a = sub(x[face[0] as usize], c);
    let mut v = 0.0;
    for k in 1..face.len() - 1 {
        let p = sub(x[face[k] as usize], c);
        let q = sub(x[face[k + 1] as usize], c);
        v += crate::geometry::dot(a, crate::geometry::cross(p, q));
    }
    v / 6.0
}

/// Scales the `moved` vertices about `c` on the enabled axes so the signed volume returns to
/// `v0`. The volume as a function of the scale factor β is a cubic; it is sampled at four
/// points and solved by safeguarded Newton from the uniform-scale guess `(v0/v1)^⅓`.
pub(super) fn preserve_volume(
    mesh: &Mesh,
    x: &mut [Vec3],
    moved: &[bool],
    has_face: &[bool],
    axes: [bool; 3],
    c: Vec3,
    v0: f64,
) -> crate::error::Result<()> {
    let scaled = |beta: f64, x: &[Vec3]| -> crate::error::Result<Vec<Vec3>> {
        let it = x.par_iter().zip(moved.par_iter()).with_min_len(4096).map(|(p, &m)| {
            if !m {
                return *p;
            }
            let mut q = *p;
            for k in 0..3 {
                if axes[k] {
                    q[k] = c[k] + beta * (p[k] - c[k]);
                }
            }
            q
        });
        crate::util::try_par_collect(it, "the volume-preserving scale")
    };
    let v1 = signed_volume(mesh, x, c);
    if !(v0.abs() > 0.0) || !(v1.abs() > 0.0) || v0.signum() != v1.signum() {
        return Ok(());
    }
    let all_free = moved.iter().zip(has_face).all(|(&m, &h)| m || !h) && axes == [true; 3];
    let guess = (v0 / v1).cbrt();
    let beta = if all_free {
        guess
    } else {
        // Cubic through four samples (Lagrange), then Newton.
        let nodes = [0.0, 1.0, 2.0, -1.0];
        let mut vals = [0.0; 4];
        for (v, &t) in vals.iter_mut().zip(&nodes) {
            *v = signed_volume(mesh, &scaled(t, x)?, c);
        }
        let poly = |t: f64| -> (f64, f64) {
            let mut f = 0.0;
            let mut df = 0.0;
            for i in 0..4 {
                let mut li = 1.0;
                let mut dli = 0.0;
                for j in 0..4 {
                    if j != i {
                        let den = nodes[i] - nodes[j];
                        dli = dli * (t - nodes[j]) / den + li / den;
                        li *= (t - nodes[j]) / den;
                    }
                }
                f += vals[i] * li;
                df += vals[i] * dli;
            }
            (f - v0, df)
        };
        let mut t = guess;
        for _ in 0..50 {
            let (f, df) = poly(t);
            if df == 0.0 || !df.is_finite() {
                break;
            }
            let nt = t - f / df;
            if !nt.is_finite() || nt <= 0.0 {
                t *= 0.5;
                continue;
            }
            if (nt - t).abs() <= 1e-15 * t.abs() {
                t = nt;
                break;
            }
            t = nt;
        }
        t
    };
    if beta.is_finite() && beta > 0.0 {
        // In place (the same arithmetic as `scaled`): no fresh `#V` buffer and copy per step.
        x.par_iter_mut().zip(moved.par_iter()).with_min_len(4096).filter(|(_, &m)| m).for_each(|(p, _)| {
            for k in 0..3 {
                if axes[k] {
                    p[k] = c[k] + beta * (p[k] - c[k]);
                }
            }
        });
    }
    Ok(())
}
