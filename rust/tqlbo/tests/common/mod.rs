// SPDX-License-Identifier: GPL-3.0-or-later
//! Shapes and models shared by the integration tests: generated meshes with known answers and
//! the real models of ../shared/models.
#![allow(dead_code)]

use std::path::PathBuf;

use tqlbo::algorithms::smooth::{Progress, SmoothParams, SmoothReport, Smoother, Solver};
use tqlbo::geometry::{norm, sub};
use tqlbo::{Mesh, Vec3};

/// A tiny deterministic PRNG (xorshift64*), so tests need no extra dependency.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// How the cube-sphere's quads are split.
#[derive(Clone, Copy, Debug)]
pub enum Split {
    Quads,
    Triangles,
    /// Each quad is split with probability ½ (seeded): a mixed mesh.
    RandomHalf(u64),
}

/// The cube-sphere: `n × n` quads per cube face, projected to the unit sphere.
pub fn cube_sphere(n: usize, split: Split) -> (Vec<Vec3>, Mesh<'static>) {
    let mut pos: Vec<Vec3> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut polys: Vec<Vec<u32>> = Vec::new();
    let mut rng = Rng::new(match split {
        Split::RandomHalf(s) => s,
        _ => 0,
    });
    let mut vid = |p: [i64; 3], pos: &mut Vec<Vec3>| -> u32 {
        *index.entry(p).or_insert_with(|| {
            let v = [p[0] as f64 / n as f64 * 2.0 - 1.0, p[1] as f64 / n as f64 * 2.0 - 1.0, p[2] as f64 / n as f64 * 2.0 - 1.0];
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            pos.push([v[0] / r, v[1] / r, v[2] / r]);
            (pos.len() - 1) as u32
        })
    };
    let n_i = n as i64;
    // Each cube face: a fixed axis at 0 or n, two running axes, outward orientation.
    for axis in 0..3 {
        for &side in &[0i64, n_i] {
            let (u_ax, v_ax) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..n_i {
                for j in 0..n_i {
                    let mk = |a: i64, b: i64| {
                        let mut p = [0i64; 3];
                        p[axis] = side;
                        p[u_ax] = a;
                        p[v_ax] = b;
                        p
                    };
                    let mut q = [
                        vid(mk(i, j), &mut pos),
                        vid(mk(i + 1, j), &mut pos),
                        vid(mk(i + 1, j + 1), &mut pos),
                        vid(mk(i, j + 1), &mut pos),
                    ];
                    if side == 0 {
                        q.reverse();
                    }
                    let tri = match split {
                        Split::Quads => false,
                        Split::Triangles => true,
                        Split::RandomHalf(_) => rng.uniform() < 0.5,
                    };
                    if tri {
                        polys.push(vec![q[0], q[1], q[2]]);
                        polys.push(vec![q[0], q[2], q[3]]);
                    } else {
                        polys.push(q.to_vec());
                    }
                }
            }
        }
    }
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh)
}

/// A planar (z = 0) jittered grid of triangles, quads and convex pentagons, `n × n` cells.
/// Returns positions, mesh, and which vertices are interior.
pub fn planar_mixed_grid(n: usize, seed: u64) -> (Vec<Vec3>, Mesh<'static>, Vec<bool>) {
    let mut rng = Rng::new(seed);
    let w = n + 1;
    let mut pos: Vec<Vec3> = Vec::new();
    let mut interior = Vec::new();
    for j in 0..w {
        for i in 0..w {
            let inner = i > 0 && j > 0 && i < n && j < n;
            let (dx, dy) = if inner { (rng.range(-0.12, 0.12), rng.range(-0.12, 0.12)) } else { (0.0, 0.0) };
            pos.push([i as f64 + dx, j as f64 + dy, 0.0]);
            interior.push(inner);
        }
    }
    let at = |i: usize, j: usize| (j * w + i) as u32;
    let mut polys: Vec<Vec<u32>> = Vec::new();
    let mut i_cell = 0;
    for j in 0..n {
        let mut i = 0;
        while i < n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            match (i_cell + j) % 3 {
                0 if i + 1 < n => {
                    // Pentagon (a, b, m, c, d) with m pushed into the right-hand cell, whose
                    // remaining part is a fan of triangles around m.
                    let (b2, c2) = (at(i + 2, j), at(i + 2, j + 1));
                    let pb = pos[b as usize];
                    let pc = pos[c as usize];
                    let m = [0.5 * (pb[0] + pc[0]) + 0.3, 0.5 * (pb[1] + pc[1]), 0.0];
                    pos.push(m);
                    interior.push(true);
                    let mi = (pos.len() - 1) as u32;
                    polys.push(vec![a, b, mi, c, d]);
                    polys.push(vec![b, b2, mi]);
                    polys.push(vec![b2, c2, mi]);
                    polys.push(vec![c2, c, mi]);
                    i += 2;
                }
                1 => {
                    polys.push(vec![a, b, c]);
                    polys.push(vec![a, c, d]);
                    i += 1;
                }
                _ => {
                    polys.push(vec![a, b, c, d]);
                    i += 1;
                }
            }
            i_cell += 1;
        }
    }
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh, interior)
}

/// Directory of the shared real models.
pub fn models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models")
}

/// The `.obj` files of ../shared/models, sorted.
pub fn model_paths() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(models_dir())
        .expect("../shared/models must exist next to the repository")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "obj"))
        .collect();
    v.sort();
    v
}

/// Minimal OBJ reader: `v` and `f` lines (polygons kept, `v/vt/vn` accepted, negative indices).
pub fn load_obj(path: &std::path::Path) -> (Vec<Vec3>, Mesh<'static>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut pos = Vec::new();
    let mut polys: Vec<Vec<u32>> = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|t| t.parse().unwrap()).collect();
                pos.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let f = it
                    .map(|t| {
                        let k: i64 = t.split('/').next().unwrap().parse().unwrap();
                        if k > 0 {
                            (k - 1) as u32
                        } else {
                            (pos.len() as i64 + k) as u32
                        }
                    })
                    .collect();
                polys.push(f);
            }
            _ => {}
        }
    }
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh)
}

/// Dense copy of a Laplacian's stiffness (small meshes only).
pub fn dense(l: &tqlbo::Laplacian) -> Vec<Vec<f64>> {
    let n = l.n();
    let p = l.pattern();
    let mut m = vec![vec![0.0; n]; n];
    for r in 0..n {
        for e in p.row_ptr()[r] as usize..p.row_ptr()[r + 1] as usize {
            m[r][p.col_idx()[e] as usize] = l.values()[e];
        }
    }
    m
}

/// Number of connected components of the face graph (vertices joined by faces), ignoring
/// loose vertices.
pub fn components(mesh: &Mesh) -> usize {
    let n = mesh.n_vertices();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while p[r] != r {
            r = p[r];
        }
        let mut y = x;
        while p[y] != r {
            let nx = p[y];
            p[y] = r;
            y = nx;
        }
        r
    }
    let mut used = vec![false; n];
    for f in mesh.faces() {
        for &v in f {
            used[v as usize] = true;
            let (a, b) = (find(&mut parent, f[0] as usize), find(&mut parent, v as usize));
            parent[a] = b;
        }
    }
    let mut roots = std::collections::HashSet::new();
    for v in 0..n {
        if used[v] {
            roots.insert(find(&mut parent, v));
        }
    }
    roots.len()
}

// --- Deformation helpers (tests/deform.rs, tests/arap.rs) ---------------------------------------

pub type M3 = [[f64; 3]; 3];

/// The rotation by `angle` (radians) about `axis` (any length), Rodrigues' formula.
pub fn rotation(axis: Vec3, angle: f64) -> M3 {
    let l = norm(axis);
    let a = [axis[0] / l, axis[1] / l, axis[2] / l];
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [c + a[0] * a[0] * t, a[0] * a[1] * t - a[2] * s, a[0] * a[2] * t + a[1] * s],
        [a[1] * a[0] * t + a[2] * s, c + a[1] * a[1] * t, a[1] * a[2] * t - a[0] * s],
        [a[2] * a[0] * t - a[1] * s, a[2] * a[1] * t + a[0] * s, c + a[2] * a[2] * t],
    ]
}

/// `r p`.
pub fn apply(r: &M3, p: Vec3) -> Vec3 {
    [
        r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
        r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
        r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
    ]
}

/// Largest distance between corresponding points.
pub fn max_dist(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter().zip(b).map(|(p, q)| norm(sub(*p, *q))).fold(0.0, f64::max)
}

/// Weights 1 for vertices whose coordinate `axis` is in the lowest or highest `frac` of the
/// bounding box (two anchor caps).
pub fn end_caps(pos: &[Vec3], axis: usize, frac: f64) -> Vec<f64> {
    let lo = pos.iter().map(|p| p[axis]).fold(f64::INFINITY, f64::min);
    let hi = pos.iter().map(|p| p[axis]).fold(f64::NEG_INFINITY, f64::max);
    let len = hi - lo;
    pos.iter().map(|p| if p[axis] < lo + frac * len || p[axis] > hi - frac * len { 1.0 } else { 0.0 }).collect()
}

/// One linear split: a face point per face, a midpoint per edge, each n-gon into n quads
/// (Catmull-Clark's topology with linear positions): the sword's 22k vertices become ~90k.
pub fn split(pos: &[Vec3], mesh: &Mesh) -> (Vec<Vec3>, Mesh<'static>) {
    let mut out = pos.to_vec();
    let mut edge: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    let mut polys = Vec::new();
    for f in 0..mesh.n_faces() {
        let face = mesh.face(f).to_vec();
        let c = face.iter().fold([0.0; 3], |s, &v| std::array::from_fn(|k| s[k] + pos[v as usize][k] / face.len() as f64));
        let fc = out.len() as u32;
        out.push(c);
        let mut mid = |a: u32, b: u32, out: &mut Vec<Vec3>| {
            *edge.entry((a.min(b), a.max(b))).or_insert_with(|| {
                out.push(std::array::from_fn(|k| 0.5 * (pos[a as usize][k] + pos[b as usize][k])));
                out.len() as u32 - 1
            })
        };
        let n = face.len();
        for i in 0..n {
            let (prev, v, next) = (face[(i + n - 1) % n], face[i], face[(i + 1) % n]);
            let m0 = mid(prev, v, &mut out);
            let m1 = mid(v, next, &mut out);
            polys.push(vec![v, m1, fc, m0]);
        }
    }
    let m = Mesh::from_polygons(out.len(), &polys).unwrap();
    (out, m)
}

// --- the λ-family paths of `Smoother` (tests/family.rs, tests/krylov.rs) ---

/// One `Smoother::smooth` call without progress reports.
pub fn run(s: &mut Smoother, pos: &[Vec3], w: Option<&[f64]>, p: &SmoothParams) -> (Vec<Vec3>, SmoothReport) {
    s.smooth(pos, w, p, &mut |_: Progress| true).unwrap()
}

/// The bits of a point field (for bit-for-bit comparisons).
pub fn bits(x: &[Vec3]) -> Vec<[u64; 3]> {
    x.iter().map(|p| p.map(f64::to_bits)).collect()
}

/// A λ-family path (`path` turns the parameters into its call: `family` or `krylov`) against
/// the ordinary Cholesky solve over a λ sweep: the largest error / diagonal and how many calls
/// that path's own solve answered (report solver `answered`; the others fell back).
pub fn sweep(
    pos: &[Vec3],
    mesh: &Mesh,
    w: Option<&[f64]>,
    base: SmoothParams,
    lambdas: &[f64],
    path: fn(SmoothParams) -> SmoothParams,
    answered: &str,
) -> (f64, usize) {
    let diag = tqlbo::geometry::bbox_diagonal(pos);
    let mut fam = Smoother::new(mesh.clone(), tqlbo::Kind::Tqlbo).unwrap();
    let mut exact = Smoother::new(mesh.clone(), tqlbo::Kind::Tqlbo).unwrap();
    let (mut worst, mut count) = (0.0f64, 0);
    for &lam in lambdas {
        let p = SmoothParams { lambda_factor: lam, ..base.clone() };
        let (x, rep) = run(&mut fam, pos, w, &path(p.clone()));
        let (y, rep_e) = run(&mut exact, pos, w, &SmoothParams { solver: Solver::Cholesky, ..p });
        worst = worst.max(max_dist(&x, &y) / diag);
        count += usize::from(rep.solver == answered);
        assert_eq!((rep.free_vertices, rep.boundary_vertices), (rep_e.free_vertices, rep_e.boundary_vertices));
        assert!((rep.volume_after - rep_e.volume_after).abs() <= 1e-6 * rep_e.volume_after.abs().max(1e-30), "{lam}");
    }
    (worst, count)
}
