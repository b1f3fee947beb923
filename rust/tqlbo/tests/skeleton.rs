// SPDX-License-Identifier: GPL-3.0-or-later
//! Skeleton extraction: the acceptance tests of the skeleton issue (T1–T8) on meshes generated
//! here — a parametric torus (triangles, quads, mixed), a marching-tetrahedra capsule and
//! stick figure, a capsule of 2.0 × 0.02 slivers, two fused tori — plus the real models,
//! bad input and cancellation. Quality is measured against the known axes.

mod common;

use common::*;
use tqlbo::algorithms::skeleton::{self, Options, Progress, Skeleton, Stop};
use tqlbo::{Error, Mesh, Vec3};

// ---------------------------------------------------------------------------------------------
// Shapes.

/// Parametric torus (`R`, `r`), `nu` segments around the axis and `nv` around the tube.
/// `split`: 0 quads, 1 triangles, 2 mixed (each quad split with probability ½).
fn torus(nu: usize, nv: usize, big_r: f64, r: f64, split: u8, seed: u64) -> (Vec<Vec3>, Mesh<'static>) {
    let mut pos = Vec::new();
    for i in 0..nu {
        let u = i as f64 / nu as f64 * std::f64::consts::TAU;
        for j in 0..nv {
            let v = j as f64 / nv as f64 * std::f64::consts::TAU;
            pos.push([(big_r + r * v.cos()) * u.cos(), (big_r + r * v.cos()) * u.sin(), r * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut rng = Rng::new(seed);
    let mut polys: Vec<Vec<u32>> = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            let tri = match split {
                0 => false,
                1 => true,
                _ => rng.uniform() < 0.5,
            };
            if tri {
                polys.push(vec![q[0], q[1], q[2]]);
                polys.push(vec![q[0], q[2], q[3]]);
            } else {
                polys.push(q.to_vec());
            }
        }
    }
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh)
}

/// Marching tetrahedra of `f < 0` on a grid of cell size `h` over the box `[lo, hi]`
/// (Kuhn subdivision, 6 tetrahedra per cube, consistent across cubes: watertight output).
/// Crossing points are kept 5% away from grid vertices, so no edge has zero length.
fn implicit(f: &dyn Fn(Vec3) -> f64, lo: Vec3, hi: Vec3, h: f64) -> (Vec<Vec3>, Mesh<'static>) {
    let dims: Vec<usize> = (0..3).map(|k| ((hi[k] - lo[k]) / h).ceil() as usize + 1).collect();
    let (nx, ny, nz) = (dims[0], dims[1], dims[2]);
    let gp = |i: usize, j: usize, k: usize| [lo[0] + i as f64 * h, lo[1] + j as f64 * h, lo[2] + k as f64 * h];
    let mut val = vec![0.0; nx * ny * nz];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let v = f(gp(i, j, k));
                val[(k * ny + j) * nx + i] = if v == 0.0 { 1e-12 } else { v };
            }
        }
    }
    let gid = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
    let mut edge_vert: std::collections::HashMap<(usize, usize), u32> = std::collections::HashMap::new();
    let mut pos: Vec<Vec3> = Vec::new();
    let mut tris: Vec<[u32; 3]> = Vec::new();
    const TETS: [[usize; 4]; 6] = [[0, 1, 3, 7], [0, 3, 2, 7], [0, 2, 6, 7], [0, 6, 4, 7], [0, 4, 5, 7], [0, 5, 1, 7]];
    let mut point = |a: usize, b: usize, pa: Vec3, pb: Vec3, fa: f64, fb: f64, pos: &mut Vec<Vec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *edge_vert.entry(key).or_insert_with(|| {
            let t = (fa / (fa - fb)).clamp(0.05, 0.95);
            pos.push([pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1]), pa[2] + t * (pb[2] - pa[2])]);
            (pos.len() - 1) as u32
        })
    };
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corner = |c: usize| (i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                for tet in TETS {
                    let ids: Vec<usize> = tet
                        .iter()
                        .map(|&c| {
                            let (a, b, d) = corner(c);
                            gid(a, b, d)
                        })
                        .collect();
                    let ps: Vec<Vec3> = tet
                        .iter()
                        .map(|&c| {
                            let (a, b, d) = corner(c);
                            gp(a, b, d)
                        })
                        .collect();
                    let fs: Vec<f64> = ids.iter().map(|&g| val[g]).collect();
                    let inside: Vec<usize> = (0..4).filter(|&q| fs[q] < 0.0).collect();
                    let outside: Vec<usize> = (0..4).filter(|&q| fs[q] >= 0.0).collect();
                    if inside.is_empty() || outside.is_empty() {
                        continue;
                    }
                    let mut e = |a: usize, b: usize, pos: &mut Vec<Vec3>| point(ids[a], ids[b], ps[a], ps[b], fs[a], fs[b], pos);
                    let dir = tqlbo::geometry::sub(ps[outside[0]], ps[inside[0]]);
                    let emit = |t: [u32; 3], pos: &Vec<Vec3>, tris: &mut Vec<[u32; 3]>| {
                        let n = tqlbo::geometry::cross(
                            tqlbo::geometry::sub(pos[t[1] as usize], pos[t[0] as usize]),
                            tqlbo::geometry::sub(pos[t[2] as usize], pos[t[0] as usize]),
                        );
                        if tqlbo::geometry::dot(n, dir) >= 0.0 {
                            tris.push(t);
                        } else {
                            tris.push([t[0], t[2], t[1]]);
                        }
                    };
                    match inside.len() {
                        1 | 3 => {
                            let (odd, others) = if inside.len() == 1 { (inside[0], outside.clone()) } else { (outside[0], inside.clone()) };
                            let t = [e(odd, others[0], &mut pos), e(odd, others[1], &mut pos), e(odd, others[2], &mut pos)];
                            emit(t, &pos, &mut tris);
                        }
                        _ => {
                            let (a, b) = (inside[0], inside[1]);
                            let (c, d) = (outside[0], outside[1]);
                            let (p0, p1, p2, p3) = (e(a, c, &mut pos), e(a, d, &mut pos), e(b, d, &mut pos), e(b, c, &mut pos));
                            emit([p0, p1, p2], &pos, &mut tris);
                            emit([p0, p2, p3], &pos, &mut tris);
                        }
                    }
                }
            }
        }
    }
    let mesh = Mesh::from_polygons(pos.len(), &tris).unwrap();
    (pos, mesh)
}

fn seg_dist(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let ab = tqlbo::geometry::sub(b, a);
    let t = (tqlbo::geometry::dot(tqlbo::geometry::sub(p, a), ab) / tqlbo::geometry::dot(ab, ab)).clamp(0.0, 1.0);
    tqlbo::geometry::norm(tqlbo::geometry::sub(p, [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]]))
}

const CAPSULE_R: f64 = 0.25;

/// Marching-tetrahedra capsule: axis z ∈ [−1, 1], radius 0.25.
fn capsule(h: f64) -> (Vec<Vec3>, Mesh<'static>) {
    let f = |p: Vec3| seg_dist(p, [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]) - CAPSULE_R;
    implicit(&f, [-0.4, -0.4, -1.4], [0.4, 0.4, 1.4], h)
}

/// The same capsule with a cylinder of 2.0 × 0.02 sliver triangles (each spans the whole
/// length) between two hemispherical caps.
fn sliver_capsule() -> (Vec<Vec3>, Mesh<'static>) {
    let m = 78; // 2π·0.25 / 78 ≈ 0.02
    let lat = 8; // rings per cap, excluding the pole
    let mut pos: Vec<Vec3> = Vec::new();
    // Rings from the top pole down: cap rings (k = 1..=lat, k = lat is the z = 1 equator),
    // then the bottom cap mirrored.
    let ring = |z0: f64, phi: f64, pos: &mut Vec<Vec3>| -> u32 {
        let base = pos.len() as u32;
        for i in 0..m {
            let a = i as f64 / m as f64 * std::f64::consts::TAU;
            pos.push([CAPSULE_R * phi.sin() * a.cos(), CAPSULE_R * phi.sin() * a.sin(), z0 + CAPSULE_R * phi.cos()]);
        }
        base
    };
    let mut polys: Vec<Vec<u32>> = Vec::new();
    pos.push([0.0, 0.0, 1.0 + CAPSULE_R]);
    let top = 0u32;
    let mut rings = Vec::new();
    for k in 1..=lat {
        rings.push(ring(1.0, k as f64 / lat as f64 * std::f64::consts::FRAC_PI_2, &mut pos));
    }
    for k in (1..=lat).rev() {
        rings.push(ring(-1.0, std::f64::consts::PI - k as f64 / lat as f64 * std::f64::consts::FRAC_PI_2, &mut pos));
    }
    pos.push([0.0, 0.0, -1.0 - CAPSULE_R]);
    let bottom = (pos.len() - 1) as u32;
    let at = |r: u32, i: usize| r + (i % m) as u32;
    for i in 0..m {
        polys.push(vec![top, at(rings[0], i), at(rings[0], i + 1)]);
    }
    for w in rings.windows(2) {
        for i in 0..m {
            let q = [at(w[0], i), at(w[1], i), at(w[1], i + 1), at(w[0], i + 1)];
            polys.push(vec![q[0], q[1], q[2]]);
            polys.push(vec![q[0], q[2], q[3]]);
        }
    }
    let last = *rings.last().unwrap();
    for i in 0..m {
        polys.push(vec![bottom, at(last, i + 1), at(last, i)]);
    }
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh)
}

/// UV capsule of quads with triangle fans at the poles (a mixed mesh).
fn uv_capsule(m: usize, lat: usize, body: usize) -> (Vec<Vec3>, Mesh<'static>) {
    let mut pos: Vec<Vec3> = vec![[0.0, 0.0, 1.0 + CAPSULE_R]];
    let mut zs: Vec<(f64, f64)> = Vec::new(); // (z, radius)
    for k in 1..=lat {
        let phi = k as f64 / lat as f64 * std::f64::consts::FRAC_PI_2;
        zs.push((1.0 + CAPSULE_R * phi.cos(), CAPSULE_R * phi.sin()));
    }
    for k in 1..body {
        zs.push((1.0 - 2.0 * k as f64 / body as f64, CAPSULE_R));
    }
    for k in (0..lat).rev() {
        let phi = k as f64 / lat as f64 * std::f64::consts::FRAC_PI_2;
        if k == 0 {
            break;
        }
        zs.push((-1.0 - CAPSULE_R * phi.cos(), CAPSULE_R * phi.sin()));
    }
    // zs currently ends before the bottom equator at z = −1; insert it in order.
    let eq = zs.iter().position(|&(z, _)| z < -1.0 + 1e-12).unwrap_or(zs.len());
    zs.insert(eq, (-1.0, CAPSULE_R));
    let mut rings = Vec::new();
    for &(z, r) in &zs {
        rings.push(pos.len() as u32);
        for i in 0..m {
            let a = i as f64 / m as f64 * std::f64::consts::TAU;
            pos.push([r * a.cos(), r * a.sin(), z]);
        }
    }
    pos.push([0.0, 0.0, -1.0 - CAPSULE_R]);
    let bottom = (pos.len() - 1) as u32;
    let at = |r: u32, i: usize| r + (i % m) as u32;
    let mut polys: Vec<Vec<u32>> = Vec::new();
    for i in 0..m {
        polys.push(vec![0, at(rings[0], i), at(rings[0], i + 1)]);
    }
    for w in rings.windows(2) {
        for i in 0..m {
            polys.push(vec![at(w[0], i), at(w[1], i), at(w[1], i + 1), at(w[0], i + 1)]);
        }
    }
    let last = *rings.last().unwrap();
    for i in 0..m {
        polys.push(vec![bottom, at(last, i + 1), at(last, i)]);
    }
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh)
}

const STICK_R: f64 = 0.12;
/// The stick figure's limbs: from the hub to each end.
const HUB: Vec3 = [0.0, 0.0, 0.0];
const LIMB_ENDS: [Vec3; 5] = [[0.0, 0.0, 1.0], [-0.9, 0.0, 0.35], [0.9, 0.0, 0.35], [-0.45, 0.0, -1.0], [0.45, 0.0, -1.0]];

fn stick_sdf(p: Vec3) -> f64 {
    LIMB_ENDS.iter().map(|&e| seg_dist(p, HUB, e) - STICK_R).fold(f64::INFINITY, f64::min)
}

fn stick_figure(h: f64) -> (Vec<Vec3>, Mesh<'static>) {
    implicit(&stick_sdf, [-1.15, -0.25, -1.25], [1.15, 0.25, 1.25], h)
}

fn torus_sdf(p: Vec3, c: Vec3) -> f64 {
    let q = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
    let rho = (q[0] * q[0] + q[1] * q[1]).sqrt() - 1.0;
    (rho * rho + q[2] * q[2]).sqrt() - 0.3
}

fn fused_tori(h: f64) -> (Vec<Vec3>, Mesh<'static>) {
    let f = |p: Vec3| torus_sdf(p, [-1.05, 0.0, 0.0]).min(torus_sdf(p, [1.05, 0.0, 0.0]));
    implicit(&f, [-2.45, -1.4, -0.4], [2.45, 1.4, 0.4], h)
}

// ---------------------------------------------------------------------------------------------
// Measures.

struct Topo {
    nodes: usize,
    edges: usize,
    leaves: usize,
    junctions: usize,
    components: usize,
    cycle_rank: usize,
}

fn topo(s: &Skeleton) -> Topo {
    let k = s.nodes.len();
    let mut deg = vec![0usize; k];
    for e in &s.edges {
        deg[e[0] as usize] += 1;
        deg[e[1] as usize] += 1;
    }
    let comps = graph_components(k, &s.edges);
    Topo {
        nodes: k,
        edges: s.edges.len(),
        leaves: deg.iter().filter(|&&d| d == 1).count(),
        junctions: deg.iter().filter(|&&d| d >= 3).count(),
        components: comps,
        cycle_rank: s.edges.len() + comps - k,
    }
}

fn graph_components(n: usize, edges: &[[u32; 2]]) -> usize {
    let mut p: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], x: usize) -> usize {
        let mut r = x;
        while p[r] != r {
            r = p[r];
        }
        p[x] = r;
        r
    }
    let mut c = n;
    for e in edges {
        let (a, b) = (find(&mut p, e[0] as usize), find(&mut p, e[1] as usize));
        if a != b {
            p[a] = b;
            c -= 1;
        }
    }
    c
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn run(pos: &[Vec3], mesh: &Mesh, o: &Options) -> Skeleton {
    let s = skeleton::skeleton(mesh, pos, o, &mut |_| true).unwrap();
    for p in s.nodes.iter().chain(&s.contracted) {
        assert!(p.iter().all(|x| x.is_finite()), "non-finite output {p:?}");
    }
    s
}

/// Deviation of every node from the core circle (R = 1 in the z = 0 plane), over r.
fn circle_deviation(s: &Skeleton, r: f64) -> (f64, f64) {
    let mut d: Vec<f64> = s.nodes.iter().map(|p| (((p[0] * p[0] + p[1] * p[1]).sqrt() - 1.0).powi(2) + p[2] * p[2]).sqrt() / r).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (median(&mut d), max)
}

/// Largest angular gap between consecutive nodes around the z axis (degrees).
fn largest_gap(s: &Skeleton) -> f64 {
    let mut a: Vec<f64> = s.nodes.iter().map(|p| p[1].atan2(p[0]).to_degrees()).collect();
    a.sort_by(f64::total_cmp);
    let mut g: f64 = 360.0 - (a[a.len() - 1] - a[0]);
    for w in a.windows(2) {
        g = g.max(w[1] - w[0]);
    }
    g
}

fn describe(name: &str, s: &Skeleton) {
    let t = topo(s);
    let c = &s.components[0];
    eprintln!(
        "{name}: {} nodes, {} edges, {} leaves, {} junctions, rank {}; {} iterations, stop {:?}, ratio {:.2e}, pruned {}",
        t.nodes, t.edges, t.leaves, t.junctions, t.cycle_rank, c.iterations, c.stop, c.ratio, c.pruned
    );
}

fn check_torus(name: &str, s: &Skeleton) -> (f64, f64) {
    describe(name, s);
    let t = topo(s);
    assert_eq!(t.components, 1, "{name}: one skeleton");
    assert_eq!(t.cycle_rank, 1, "{name}: one cycle");
    assert_eq!(t.leaves, 0, "{name}: no leaves");
    assert_eq!(t.junctions, 0, "{name}: no junctions");
    let gap = largest_gap(s);
    assert!(gap < 30.0, "{name}: nodes all around the circle (largest gap {gap:.1}°)");
    circle_deviation(s, 0.3)
}

// ---------------------------------------------------------------------------------------------
// T1: torus.

#[test]
fn t1_torus_10k_and_50k_one_cycle_on_the_core_circle() {
    for (nu, nv) in [(128, 40), (288, 88)] {
        let (pos, mesh) = torus(nu, nv, 1.0, 0.3, 1, 0);
        let s = run(&pos, &mesh, &Options::default());
        let name = format!("torus {} faces", mesh.n_faces());
        let (med, max) = check_torus(&name, &s);
        eprintln!("{name}: deviation median {:.2}% r, max {:.2}% r", 100.0 * med, 100.0 * max);
        assert!(med <= 0.03, "{name}: median deviation {:.2}% r > 3%", 100.0 * med);
        assert!(max <= 0.10, "{name}: max deviation {:.2}% r > 10%", 100.0 * max);
    }
}

#[test]
fn t1_marching_torus_one_cycle_on_the_core_circle() {
    let (pos, mesh) = implicit(&|p| torus_sdf(p, [0.0; 3]), [-1.4, -1.4, -0.4], [1.4, 1.4, 0.4], 0.045);
    let s = run(&pos, &mesh, &Options::default());
    let name = format!("marching torus {} faces", mesh.n_faces());
    let (med, max) = check_torus(&name, &s);
    eprintln!("{name}: deviation median {:.2}% r, max {:.2}% r", 100.0 * med, 100.0 * max);
    assert!(med <= 0.03 && max <= 0.10, "{name}: deviation median {:.2}%, max {:.2}% r", 100.0 * med, 100.0 * max);
}

// ---------------------------------------------------------------------------------------------
// T2: capsule.

fn check_capsule(name: &str, s: &Skeleton) -> (f64, f64) {
    describe(name, s);
    let t = topo(s);
    assert_eq!(t.components, 1, "{name}: one skeleton");
    assert_eq!(t.cycle_rank, 0, "{name}: no cycle");
    assert_eq!(t.junctions, 0, "{name}: no junction");
    assert_eq!(t.leaves, 2, "{name}: a single path");
    let k = s.nodes.len();
    let mut deg = vec![0usize; k];
    for e in &s.edges {
        deg[e[0] as usize] += 1;
        deg[e[1] as usize] += 1;
    }
    for (i, p) in s.nodes.iter().enumerate() {
        if deg[i] == 1 {
            assert!((0.9..=1.25).contains(&p[2].abs()), "{name}: end at z = {:.3} outside 0.9 ≤ |z| ≤ 1.25", p[2]);
        }
    }
    let mut d: Vec<f64> = s.nodes.iter().map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt() / CAPSULE_R).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (median(&mut d), max)
}

#[test]
fn t2_capsule_single_path_on_the_axis() {
    let (pos, mesh) = capsule(0.035);
    let s = run(&pos, &mesh, &Options::default());
    let name = format!("capsule {} faces", mesh.n_faces());
    let (med, max) = check_capsule(&name, &s);
    eprintln!("{name}: radial deviation median {:.2}% r, max {:.2}% r", 100.0 * med, 100.0 * max);
    assert!(med <= 0.03, "{name}: median radial deviation {:.2}% r", 100.0 * med);
    assert!(max <= 0.10, "{name}: max radial deviation {:.2}% r", 100.0 * max);
}

#[test]
fn t2b_sliver_capsule_is_finite_and_a_single_path() {
    let (pos, mesh) = sliver_capsule();
    let s = run(&pos, &mesh, &Options::default());
    assert!(s.contracted.iter().all(|p| p.iter().all(|x| x.is_finite())));
    let (med, max) = check_capsule("sliver capsule", &s);
    eprintln!("sliver capsule: radial deviation median {:.2}% r, max {:.2}% r", 100.0 * med, 100.0 * max);
}

// ---------------------------------------------------------------------------------------------
// T3: stick figure.

/// Fraction of each limb's axis within the limb radius of the skeleton, and the distance from
/// each limb end to the nearest leaf.
fn stick_quality(s: &Skeleton) -> (Vec<f64>, Vec<f64>) {
    let k = s.nodes.len();
    let mut deg = vec![0usize; k];
    for e in &s.edges {
        deg[e[0] as usize] += 1;
        deg[e[1] as usize] += 1;
    }
    let leaves: Vec<Vec3> = (0..k).filter(|&i| deg[i] == 1).map(|i| s.nodes[i]).collect();
    let mut cover = Vec::new();
    let mut end_dist = Vec::new();
    for &e in &LIMB_ENDS {
        let samples = 200;
        let covered = (0..=samples)
            .filter(|&q| {
                let t = q as f64 / samples as f64;
                let p = [HUB[0] + t * (e[0] - HUB[0]), HUB[1] + t * (e[1] - HUB[1]), HUB[2] + t * (e[2] - HUB[2])];
                s.edges.iter().any(|ed| seg_dist(p, s.nodes[ed[0] as usize], s.nodes[ed[1] as usize]) <= STICK_R)
            })
            .count();
        cover.push(covered as f64 / (samples + 1) as f64);
        end_dist.push(leaves.iter().map(|&l| tqlbo::geometry::norm(tqlbo::geometry::sub(l, e))).fold(f64::INFINITY, f64::min));
    }
    (cover, end_dist)
}

fn check_stick(name: &str, s: &Skeleton) {
    describe(name, s);
    let t = topo(s);
    assert_eq!(t.components, 1, "{name}: one skeleton");
    assert_eq!(t.cycle_rank, 0, "{name}: a tree");
    assert_eq!(t.leaves, 5, "{name}: 5 leaves");
    let (cover, ends) = stick_quality(s);
    eprintln!("{name}: cover {cover:.3?}, leaf-to-end {ends:.3?}");
    for (l, (&c, &d)) in cover.iter().zip(&ends).enumerate() {
        assert!(c >= 0.9, "{name}: limb {l} covered {:.0}% < 90%", 100.0 * c);
        assert!(d <= 0.1, "{name}: no leaf within 0.1 of limb {l}'s end (nearest {d:.3})");
    }
}

#[test]
fn t3_stick_figure_tree_with_five_leaves() {
    let (pos, mesh) = stick_figure(0.03);
    let s = run(&pos, &mesh, &Options::default());
    check_stick(&format!("stick figure {} faces", mesh.n_faces()), &s);
}

// ---------------------------------------------------------------------------------------------
// T4: rotations and scale.

fn rotate(p: Vec3, axis: Vec3, angle: f64) -> Vec3 {
    let n = tqlbo::geometry::norm(axis);
    let k = [axis[0] / n, axis[1] / n, axis[2] / n];
    let (c, s) = (angle.cos(), angle.sin());
    let kxp = tqlbo::geometry::cross(k, p);
    let kp = tqlbo::geometry::dot(k, p);
    [0, 1, 2].map(|i| p[i] * c + kxp[i] * s + k[i] * kp * (1.0 - c))
}

/// Symmetric Hausdorff distance between two node sets.
fn hausdorff(a: &[Vec3], b: &[Vec3]) -> f64 {
    let one = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .map(|p| b.iter().map(|q| tqlbo::geometry::norm(tqlbo::geometry::sub(*p, *q))).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max)
    };
    one(a, b).max(one(b, a))
}

#[test]
fn t4_rotations_and_scale_give_the_same_skeleton() {
    let (pos, mesh) = stick_figure(0.035);
    let o = Options::default();
    let base = run(&pos, &mesh, &o);
    let t0 = topo(&base);
    let cases: [(Vec3, f64, f64); 4] =
        [([1.0, 0.0, 0.0], 0.7, 1.0), ([0.3, 1.0, -0.2], 2.1, 1.0), ([1.0, 1.0, 1.0], -1.3, 1.0), ([0.0, 0.0, 1.0], 0.0, 10.0)];
    for (axis, angle, sc) in cases {
        let p2: Vec<Vec3> = pos.iter().map(|&p| rotate([p[0] * sc, p[1] * sc, p[2] * sc], axis, angle)).collect();
        let s = run(&p2, &mesh, &o);
        let t = topo(&s);
        assert_eq!(
            (t.leaves, t.junctions > 0, t.cycle_rank),
            (t0.leaves, t0.junctions > 0, t0.cycle_rank),
            "rotation {axis:?} {angle}, scale {sc}: topology changed"
        );
        let back: Vec<Vec3> = s
            .nodes
            .iter()
            .map(|&p| {
                let q = rotate(p, axis, -angle);
                [q[0] / sc, q[1] / sc, q[2] / sc]
            })
            .collect();
        let h = hausdorff(&back, &base.nodes);
        eprintln!(
            "rotation {axis:?} {angle}, scale {sc}: {} nodes vs {}, Hausdorff {:.4} = {:.1}% r",
            s.nodes.len(),
            base.nodes.len(),
            h,
            100.0 * h / STICK_R
        );
        assert!(h <= 0.1 * STICK_R, "node positions differ by {h:.4} > 10% r");
    }
}

// ---------------------------------------------------------------------------------------------
// T6: quads and mixed meshes; T8: fused tori.

#[test]
fn t6_quad_and_mixed_torus_match_the_triangulated_topology() {
    for (split, name) in [(0u8, "quad torus"), (2, "mixed torus")] {
        let (pos, mesh) = torus(128, 40, 1.0, 0.3, split, 7);
        let s = run(&pos, &mesh, &Options::default());
        let (med, max) = check_torus(name, &s);
        eprintln!("{name}: deviation median {:.2}% r, max {:.2}% r", 100.0 * med, 100.0 * max);
        assert!(med <= 0.03 && max <= 0.10);
    }
}

#[test]
fn t6_quad_capsule_matches_the_triangle_capsule() {
    let (pos, mesh) = uv_capsule(48, 8, 40);
    let s = run(&pos, &mesh, &Options::default());
    let (med, max) = check_capsule("uv capsule (quads + pole triangles)", &s);
    eprintln!("uv capsule: radial deviation median {:.2}% r, max {:.2}% r", 100.0 * med, 100.0 * max);
    assert!(med <= 0.03 && max <= 0.10);
}

#[test]
fn t8_fused_double_torus_has_cycle_rank_two() {
    let (pos, mesh) = fused_tori(0.05);
    let s = run(&pos, &mesh, &Options::default());
    describe(&format!("fused tori {} faces", mesh.n_faces()), &s);
    let t = topo(&s);
    assert_eq!(t.components, 1);
    assert_eq!(t.cycle_rank, 2, "genus 2 gives two independent cycles");
}

// ---------------------------------------------------------------------------------------------
// Components, open meshes, real models, bad input, cancellation.

#[test]
fn one_skeleton_per_component_and_loose_vertices_map_to_minus_one() {
    let (p1, m1) = torus(64, 20, 1.0, 0.3, 1, 0);
    let (p2, m2) = capsule(0.06);
    let mut pos = p1.clone();
    pos.push([9.0, 9.0, 9.0]); // loose
    let off = pos.len() as u32;
    pos.extend(p2.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    let mut polys: Vec<Vec<u32>> = m1.faces().map(|f| f.to_vec()).collect();
    polys.extend(m2.faces().map(|f| f.iter().map(|v| v + off).collect::<Vec<u32>>()));
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    let s = run(&pos, &mesh, &Options::default());
    assert_eq!(s.components.len(), 2);
    assert_eq!(s.vertex_node[p1.len()], -1);
    assert_eq!(s.contracted[p1.len()], [9.0, 9.0, 9.0]);
    assert!(s.vertex_node.iter().enumerate().all(|(v, &n)| v == p1.len() || n >= 0));
    assert_eq!((s.components[0].cycles, s.components[1].cycles), (1, 0));
    for (v, &n) in s.vertex_node.iter().enumerate() {
        if n >= 0 {
            let comp = if (v as u32) < off { 0 } else { 1 };
            assert_eq!(s.node_component[n as usize], comp);
        }
    }
}

#[test]
fn open_meshes_are_closed_virtually() {
    // The capsule without its top cap (an open tube with one hole).
    let (pos, mesh) = capsule(0.05);
    let polys: Vec<Vec<u32>> = mesh.faces().filter(|f| f.iter().all(|&v| pos[v as usize][2] < 1.0)).map(|f| f.to_vec()).collect();
    let open = Mesh::from_polygons(pos.len(), &polys).unwrap();
    let s = run(&pos, &open, &Options::default());
    assert_eq!(s.components.len(), 1);
    assert_eq!(s.components[0].holes_filled, 1);
    let t = topo(&s);
    assert_eq!((t.leaves, t.junctions, t.cycle_rank), (2, 0, 0), "the open tube is still a path");
    assert!(s.vertex_node.iter().enumerate().all(|(v, &n)| (n >= 0) == polys.iter().any(|f| f.contains(&(v as u32)))));
}

#[test]
fn real_models_camel_and_hand() {
    for name in ["camel.obj", "hand_lowres_open.obj", "cactus.obj", "spot_quadrangulated.obj"] {
        let (pos, mesh) = load_obj(&models_dir().join(name));
        let s = run(&pos, &mesh, &Options::default());
        describe(name, &s);
        let t = topo(&s);
        let c = &s.components[0];
        eprintln!("{name}: holes filled {}", c.holes_filled);
        assert_eq!(t.components, 1, "{name}");
        assert_eq!(t.cycle_rank, 0, "{name}: genus 0 gives a tree");
        match name {
            // 4 legs, head, tail.
            "camel.obj" => assert!(t.leaves >= 6, "camel: {} leaves", t.leaves),
            // 5 fingers and the wrist.
            "hand_lowres_open.obj" => {
                assert_eq!(c.holes_filled, 1);
                assert!(t.leaves >= 6, "hand: {} leaves", t.leaves);
            }
            _ => assert!(t.leaves >= 2, "{name}: {} leaves", t.leaves),
        }
    }
}

#[test]
fn bad_parameters_are_refused_by_name() {
    let (pos, mesh) = torus(16, 8, 1.0, 0.3, 1, 0);
    let bad = [
        Options { sl: f64::NAN, ..Options::default() },
        Options { sl: 0.5, ..Options::default() },
        Options { wl0: Some(-1.0), ..Options::default() },
        Options { wd: -1.0, ..Options::default() },
        Options { volume_ratio: 2.0, ..Options::default() },
        Options { shape_weight: 0.0, sampling_weight: 0.0, ..Options::default() },
        Options { wh_max: f64::INFINITY, ..Options::default() },
    ];
    for o in bad {
        match skeleton::skeleton(&mesh, &pos, &o, &mut |_| true) {
            Err(Error::InvalidParameter(m)) => assert!(!m.is_empty()),
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
    }
    let mut p = pos.clone();
    p[3][1] = f64::NAN;
    assert!(matches!(skeleton::skeleton(&mesh, &p, &Options::default(), &mut |_| true), Err(Error::InvalidMesh(_))));
    // Empty mesh: no components, no nodes.
    let empty = Mesh::from_polygons::<Vec<u32>>(0, &[]).unwrap();
    let s = skeleton::skeleton(&empty, &[], &Options::default(), &mut |_| true).unwrap();
    assert!(s.nodes.is_empty() && s.components.is_empty());
}

#[test]
fn progress_reports_and_cancels() {
    let (pos, mesh) = torus(64, 20, 1.0, 0.3, 1, 0);
    let mut seen: Vec<Progress> = Vec::new();
    let s = skeleton::skeleton(&mesh, &pos, &Options::default(), &mut |p| {
        seen.push(p);
        true
    })
    .unwrap();
    assert!(seen.len() >= s.components[0].iterations);
    assert!(seen.windows(2).all(|w| w[1].fraction >= w[0].fraction - 1e-12), "progress is monotone");
    assert_eq!(seen.last().unwrap().fraction, 1.0);
    let mut calls = 0;
    let r = skeleton::skeleton(&mesh, &pos, &Options::default(), &mut |_| {
        calls += 1;
        calls < 3
    });
    assert_eq!(r.unwrap_err(), Error::Cancelled);
    assert_eq!(calls, 3);
}

#[test]
fn stepping_gives_the_same_result_and_previews_contraction() {
    let (pos, mesh) = torus(64, 20, 1.0, 0.3, 1, 0);
    let o = Options::default();
    let whole = run(&pos, &mesh, &o);
    let mut c = skeleton::Contraction::new(&mesh, &pos, &o).unwrap();
    let mut vols = vec![skeleton::volume_and_area(&mesh, &c.positions().unwrap()).0];
    while !c.is_done() {
        c.step().unwrap();
        vols.push(skeleton::volume_and_area(&mesh, &c.positions().unwrap()).0);
    }
    assert!(vols.windows(2).all(|w| w[1] <= w[0] + 1e-12), "volume decreases: {vols:?}");
    let s = c.finish(&mut |_| true).unwrap();
    assert_eq!(s, whole);
    // Max iterations stops early and says so.
    let few = run(&pos, &mesh, &Options { max_iterations: 2, ..o });
    assert_eq!(few.components[0].stop, Stop::MaxIterations);
    assert_eq!(few.components[0].iterations, 2);
}

// ---------------------------------------------------------------------------------------------
// The plane constraint (thesis eq. 6-3).

#[test]
fn plane_constraint_reduces_the_raw_shrink_and_keeps_the_refined_result() {
    let (pos, mesh) = torus(128, 40, 1.0, 0.3, 1, 0);
    let raw = |wd: f64| run(&pos, &mesh, &Options { wd, refine: false, prune: false, ..Options::default() });
    let (plain, planes) = (raw(0.0), raw(2.0));
    let shrink = |s: &Skeleton| circle_deviation(s, 0.3).0;
    eprintln!(
        "raw contraction, median distance from the core circle: W_D = 0 {:.2}% r, W_D = 2 {:.2}% r",
        100.0 * shrink(&plain),
        100.0 * shrink(&planes)
    );
    assert!(shrink(&planes) < 0.7 * shrink(&plain), "W_D = 2 should shrink the raw curve less");
    let refined = run(&pos, &mesh, &Options { wd: 2.0, ..Options::default() });
    let (med, max) = check_torus("torus, W_D = 2", &refined);
    assert!(med <= 0.03 && max <= 0.10);
}
