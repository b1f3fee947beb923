// SPDX-License-Identifier: GPL-3.0-or-later
//! Finding the vertices inside the brush spheres: the test both ways share (so a scan and the
//! stroke grid give identical sets and weights) and the stroke's column grid, which answers a
//! sphere query in time proportional to the sphere.

use super::Falloff;
use crate::error::Result;
use crate::geometry::{dot, sub, Vec3};
use crate::util::{out_of_memory, try_collect, try_to_vec, try_vec, try_with_capacity};

/// The free-vertex test shared by the scan and the stroke grid (so both give identical sets):
/// `Some((i, W_i))` when vertex `i` is strictly inside a sphere and its weight is positive.
pub(super) fn sphere_test(centers: &[Vec3], radius: f64, falloff: Falloff) -> impl Fn(usize, &Vec3) -> Option<(u32, f64)> + Sync + '_ {
    let r2 = radius * radius;
    let inv_r = 1.0 / radius;
    move |i, p| {
        let mut best = f64::INFINITY;
        for c in centers {
            let d = sub(*p, *c);
            best = best.min(dot(d, d));
        }
        // NaN positions are rejected too, and then stay fixed.
        if best.is_nan() || best >= r2 {
            return None;
        }
        let w = falloff.eval(best.sqrt() * inv_r);
        (w > 0.0).then_some((i as u32, w))
    }
}

/// A column grid over fixed positions: vertices bucketed by their cell in the plane of the two
/// widest bounding-box axes, each column sorted by the third coordinate. A sphere query visits
/// the columns under the sphere's square and, in each, the slice of the sphere's height.
#[derive(Debug)]
pub(super) struct StrokeIndex {
    /// The two grid axes and the sorted axis.
    axes: [usize; 3],
    origin: [f64; 2],
    inv_cell: f64,
    dims: [usize; 2],
    col_start: Vec<u32>,
    ids: Vec<u32>,
    height: Vec<f64>,
}

/// Vertices per occupied column the grid aims at.
const PER_COLUMN: f64 = 16.0;
/// Largest grid side.
const MAX_COLUMNS: usize = 4096;

impl StrokeIndex {
    pub(super) fn new(positions: &[Vec3]) -> Result<StrokeIndex> {
        let n = positions.len();
        let (lo, hi) = crate::geometry::bbox(positions);
        let ext: Vec<f64> = (0..3).map(|k| (hi[k] - lo[k]).max(0.0)).collect();
        let mut axes = [0usize, 1, 2];
        axes.sort_by(|&a, &b| ext[b].partial_cmp(&ext[a]).unwrap_or(std::cmp::Ordering::Equal));
        let (ea, eb) = (ext[axes[0]], ext[axes[1]]);
        // A surface's vertices spread over roughly the projected area: aim at PER_COLUMN per cell.
        let area = (ea * eb).max(ea * ea * 1e-6).max(f64::MIN_POSITIVE);
        let mut cell = (area * PER_COLUMN / n.max(1) as f64).sqrt();
        if !(cell > 0.0 && cell.is_finite()) {
            cell = 1.0;
        }
        cell = cell.max(ea / MAX_COLUMNS as f64).max(eb / MAX_COLUMNS as f64);
        let inv_cell = 1.0 / cell;
        let dims = [((ea * inv_cell) as usize + 1).min(MAX_COLUMNS), ((eb * inv_cell) as usize + 1).min(MAX_COLUMNS)];
        let origin = [lo[axes[0]], lo[axes[1]]];
        let column = |p: &Vec3| -> usize {
            let a = (((p[axes[0]] - origin[0]) * inv_cell) as usize).min(dims[0] - 1);
            let b = (((p[axes[1]] - origin[1]) * inv_cell) as usize).min(dims[1] - 1);
            a * dims[1] + b
        };
        let mut col_start = try_vec(dims[0] * dims[1] + 1, 0u32, "the stroke grid's columns")?;
        for p in positions {
            col_start[column(p) + 1] += 1;
        }
        for c in 0..dims[0] * dims[1] {
            col_start[c + 1] += col_start[c];
        }
        let mut fill = try_to_vec(&col_start, "the stroke grid's fill pointers")?;
        let mut ids = try_vec(n, 0u32, "the stroke grid's vertex ids")?;
        for (i, p) in positions.iter().enumerate() {
            let c = column(p);
            ids[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        let h = axes[2];
        for c in 0..dims[0] * dims[1] {
            let col = &mut ids[col_start[c] as usize..col_start[c + 1] as usize];
            col.sort_unstable_by(|&x, &y| positions[x as usize][h].total_cmp(&positions[y as usize][h]));
        }
        let height = try_collect(ids.iter().map(|&i| positions[i as usize][h]), "the stroke grid's heights")?;
        Ok(StrokeIndex { axes, origin, inv_cell, dims, col_start, ids, height })
    }

    /// The same set (and weights) as [`EnhanceBrush::free_vertices`] on the indexed positions.
    pub(super) fn free_vertices(&self, positions: &[Vec3], centers: &[Vec3], radius: f64, falloff: Falloff) -> Result<Vec<(u32, f64)>> {
        let test = sphere_test(centers, radius, falloff);
        let [a, b, h] = self.axes;
        let cell_of = |x: f64, k: usize| -> usize {
            let t = (x - self.origin[k]) * self.inv_cell;
            if t <= 0.0 {
                0
            } else {
                (t as usize).min(self.dims[k] - 1)
            }
        };
        let mut cand: Vec<u32> = Vec::new();
        for c in centers {
            let (a0, a1) = (cell_of(c[a] - radius, 0), cell_of(c[a] + radius, 0));
            let (b0, b1) = (cell_of(c[b] - radius, 1), cell_of(c[b] + radius, 1));
            let (z0, z1) = (c[h] - radius, c[h] + radius);
            for ia in a0..=a1 {
                for ib in b0..=b1 {
                    let col = ia * self.dims[1] + ib;
                    let (s, e) = (self.col_start[col] as usize, self.col_start[col + 1] as usize);
                    let hs = &self.height[s..e];
                    let first = hs.partition_point(|&z| z < z0);
                    let last = hs.partition_point(|&z| z <= z1);
                    let ids = &self.ids[s + first..s + last];
                    cand.try_reserve(ids.len()).map_err(|_| out_of_memory((cand.len() + ids.len()) * 4, "the dab's candidate vertices"))?;
                    cand.extend_from_slice(ids);
                }
            }
        }
        if centers.len() > 1 {
            cand.sort_unstable();
            cand.dedup();
        } else {
            cand.sort_unstable();
        }
        let mut free = try_with_capacity(cand.len(), "the dab's free vertices")?;
        free.extend(cand.into_iter().filter_map(|i| test(i as usize, &positions[i as usize])));
        Ok(free)
    }
}
