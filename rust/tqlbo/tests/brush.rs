// SPDX-License-Identifier: GPL-3.0-or-later
//! The Enhance brush (thesis §3.5): a dab equals the thesis step (eq. 3-8) with the whole-mesh
//! operator restricted to the sphere; only vertices inside the sphere move; rim vertices stay
//! exactly fixed and the displacement fades to zero; inflation adds volume, smoothing removes
//! curvature; symmetric dabs mirror; planar regions are left alone (linear precision); n-gons,
//! boundaries, non-manifold fans, loose and degenerate parts do not fail; bad input errors.

#![allow(clippy::needless_range_loop)] // CSR loops read clearer with explicit ranges

mod common;

use common::*;
use faer::linalg::solvers::Solve;
use faer::Mat;
use tqlbo::algorithms::brush::{BrushSolver, DabParams, EnhanceBrush, Falloff};
use tqlbo::geometry::{cross, dot, norm, sub};
use tqlbo::{laplacian, Kind, MassKind, Mesh, Vec3};

fn params(radius: f64, strength: f64) -> DabParams {
    DabParams { radius, strength, falloff: Falloff::Smooth, solver: BrushSolver::Cholesky }
}

fn apply(pos: &[Vec3], dab: &tqlbo::algorithms::brush::Dab) -> Vec<Vec3> {
    let mut out = pos.to_vec();
    for (&i, p) in dab.indices.iter().zip(&dab.positions) {
        out[i as usize] = *p;
    }
    out
}

fn volume(pos: &[Vec3], mesh: &Mesh) -> f64 {
    mesh.faces()
        .map(|f| (1..f.len() - 1).map(|k| dot(pos[f[0] as usize], cross(pos[f[k] as usize], pos[f[k + 1] as usize])) / 6.0).sum::<f64>())
        .sum()
}

fn model(name: &str) -> (Vec<Vec3>, Mesh<'static>) {
    load_obj(&models_dir().join(name))
}

fn diag_len(pos: &[Vec3]) -> f64 {
    tqlbo::geometry::bbox_diagonal(pos)
}

/// The thesis step written out literally (non-symmetric form, dense LU): for free rows,
/// `x_i − |λ| W_i Σ_j (C_ij / D_i) x_j ... = v_i`, with the whole-mesh operator.
fn reference(pos: &[Vec3], mesh: &Mesh, kind: Kind, centers: &[Vec3], p: &DabParams) -> (Vec<u32>, Vec<Vec3>) {
    reference_fixed(pos, mesh, kind, centers, p, &[])
}

/// [`reference`] with the vertices of `fixed` taken as constraints (never free).
fn reference_fixed(pos: &[Vec3], mesh: &Mesh, kind: Kind, centers: &[Vec3], p: &DabParams, fixed: &[bool]) -> (Vec<u32>, Vec<Vec3>) {
    let lap = laplacian(mesh, pos, kind, MassKind::Ring).unwrap();
    let pat = lap.pattern();
    let vals = lap.values();
    let free: Vec<(u32, f64)> = (0..pos.len())
        .filter_map(|i| {
            let d = centers.iter().map(|c| norm(sub(pos[i], *c))).fold(f64::INFINITY, f64::min);
            let w = p.falloff.eval(d / p.radius);
            (d < p.radius && w > 0.0 && !fixed.get(i).copied().unwrap_or(false)).then_some((i as u32, w))
        })
        .collect();
    let k = free.len();
    let mut local = vec![usize::MAX; pos.len()];
    for (l, &(v, _)) in free.iter().enumerate() {
        local[v as usize] = l;
    }
    let lam = p.strength.abs();
    let mut a = Mat::<f64>::zeros(k, k);
    let mut b = Mat::<f64>::zeros(k, 3);
    for (l, &(v, w)) in free.iter().enumerate() {
        let v = v as usize;
        let dd = -vals[pat.diag()[v] as usize];
        a[(l, l)] = 1.0;
        for c in 0..3 {
            b[(l, c)] = pos[v][c];
        }
        // L = D⁻¹C has diagonal −1: A = I − |λ| W L → diagonal 1 + |λ| W.
        a[(l, l)] += lam * w;
        for e in pat.row_ptr()[v] as usize..pat.row_ptr()[v + 1] as usize {
            let j = pat.col_idx()[e] as usize;
            if j == v {
                continue;
            }
            let lij = vals[e] / dd;
            if local[j] != usize::MAX {
                a[(l, local[j])] -= lam * w * lij;
            } else {
                for c in 0..3 {
                    b[(l, c)] += lam * w * lij * pos[j][c];
                }
            }
        }
    }
    let x = a.partial_piv_lu().solve(&b);
    let s = p.strength.signum();
    let out = free
        .iter()
        .enumerate()
        .map(|(l, &(v, _))| {
            let pv = pos[v as usize];
            std::array::from_fn(|c| pv[c] + s * (x[(l, c)] - pv[c]))
        })
        .collect();
    (free.iter().map(|f| f.0).collect(), out)
}

fn max_diff(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| norm(sub(*x, *y))).fold(0.0, f64::max)
}

#[test]
fn dab_equals_the_thesis_step_with_the_whole_mesh_operator() {
    // Triangles (camel), quads (spot), tri/quad/n-gon with a boundary (mixed faring).
    for (name, vid) in [("camel.obj", 1234usize), ("spot_quadrangulated.obj", 700), ("mixed_faring_hybrid_open.obj", 900)] {
        let (pos, mesh) = model(name);
        let r = 0.08 * diag_len(&pos);
        for kind in [Kind::Tqlbo, Kind::Cotan, Kind::Uniform] {
            for (strength, falloff) in [(-10.0, Falloff::Smooth), (25.0, Falloff::Sphere), (-3.0, Falloff::Constant)] {
                let p = DabParams { radius: r, strength, falloff, solver: BrushSolver::Cholesky };
                let mut brush = EnhanceBrush::new(&mesh, kind).unwrap();
                let c = [pos[vid]];
                let dab = brush.dab(&pos, &c, &p).unwrap();
                let (ri, rp) = reference(&pos, &mesh, kind, &c, &p);
                assert_eq!(dab.indices, ri, "{name} {kind:?}: free set");
                assert!(dab.indices.len() > 50, "{name}: the dab should cover a region");
                let moved = max_diff(&dab.positions, &ri.iter().map(|&i| pos[i as usize]).collect::<Vec<_>>());
                let err = max_diff(&dab.positions, &rp);
                assert!(moved > 1e-4 * r, "{name} {kind:?} λ={strength}: nothing moved ({moved:e})");
                assert!(err < 1e-9 * r, "{name} {kind:?} λ={strength}: differs from the reference by {err:e} (moved {moved:e})");
            }
        }
    }
}

#[test]
fn only_vertices_inside_move_rim_fixed_displacement_fades() {
    let (pos, mesh) = model("camel.obj");
    let r = 0.12 * diag_len(&pos);
    let c = pos[4321];
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    for falloff in [Falloff::Smooth, Falloff::Sphere, Falloff::Linear, Falloff::Sharp, Falloff::Root] {
        let dab = brush.dab(&pos, &[c], &DabParams { radius: r, strength: -30.0, falloff, solver: BrushSolver::Auto }).unwrap();
        let new = apply(&pos, &dab);
        let mut max_disp: f64 = 0.0;
        let mut rim_disp: f64 = 0.0;
        for i in 0..pos.len() {
            let d = norm(sub(pos[i], c));
            let disp = norm(sub(new[i], pos[i]));
            if d >= r {
                assert_eq!(new[i], pos[i], "vertex {i} outside the sphere moved");
            }
            max_disp = max_disp.max(disp);
            if d > 0.97 * r {
                rim_disp = rim_disp.max(disp);
            }
        }
        assert!(dab.indices.iter().all(|&i| norm(sub(pos[i as usize], c)) < r));
        assert!(max_disp > 1e-3 * r, "{falloff:?}: the dab did nothing");
        // Within 3 % of the rim the weight is ≤ f(0.97): the displacement must be small there.
        let bound = match falloff {
            Falloff::Smooth | Falloff::Sharp => 0.02,
            Falloff::Linear => 0.1,
            Falloff::Sphere | Falloff::Root => 0.35,
            Falloff::Constant => 1.0,
        };
        assert!(rim_disp <= bound * max_disp, "{falloff:?}: rim displacement {rim_disp:e} vs max {max_disp:e}");
    }
}

#[test]
fn inflation_adds_volume_smoothing_removes_curvature() {
    // Noisy sphere: smoothing removes the noise (normalized Laplacian norm drops) and volume;
    // enhancing adds volume.
    let (mut pos, mesh) = cube_sphere(24, Split::RandomHalf(7));
    let mut rng = Rng::new(3);
    for p in pos.iter_mut() {
        let s = 1.0 + rng.range(-0.01, 0.01);
        *p = [p[0] * s, p[1] * s, p[2] * s];
    }
    let c = [0.0, 0.0, 1.0];
    let r = 0.6;
    let lap_norm = |x: &[Vec3]| -> f64 {
        let l = laplacian(&mesh, x, Kind::Tqlbo, MassKind::Ring).unwrap();
        let nv = l.normalized_values().unwrap();
        let p = l.pattern();
        let mut s = 0.0;
        for i in 0..x.len() {
            if norm(sub(x[i], c)) < 0.5 * r {
                let mut y = [0.0; 3];
                for e in p.row_ptr()[i] as usize..p.row_ptr()[i + 1] as usize {
                    let j = p.col_idx()[e] as usize;
                    for k in 0..3 {
                        y[k] += nv[e] * x[j][k];
                    }
                }
                s += dot(y, y);
            }
        }
        s.sqrt()
    };
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let v0 = volume(&pos, &mesh);
    let k0 = lap_norm(&pos);
    let smooth = apply(&pos, &brush.dab(&pos, &[c], &params(r, 5.0)).unwrap());
    let enhance = apply(&pos, &brush.dab(&pos, &[c], &params(r, -5.0)).unwrap());
    let (vs, ve) = (volume(&smooth, &mesh), volume(&enhance, &mesh));
    let (ks, ke) = (lap_norm(&smooth), lap_norm(&enhance));
    assert!(vs < v0 && ve > v0, "volume: smooth {vs}, original {v0}, enhance {ve}");
    assert!(ks < 0.5 * k0, "smoothing should remove most of the noise curvature: {k0} -> {ks}");
    assert!(ke > k0, "enhancing should amplify curvature: {k0} -> {ke}");

    // On a real model: inflating the camel's hump adds volume, smoothing removes it.
    let (pos, mesh) = model("camel.obj");
    let top = (0..pos.len()).max_by(|&a, &b| pos[a][1].partial_cmp(&pos[b][1]).unwrap()).unwrap();
    let r = 0.1 * diag_len(&pos);
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let v0 = volume(&pos, &mesh);
    let ve = volume(&apply(&pos, &brush.dab(&pos, &[pos[top]], &params(r, -50.0)).unwrap()), &mesh);
    let vs = volume(&apply(&pos, &brush.dab(&pos, &[pos[top]], &params(r, 50.0)).unwrap()), &mesh);
    assert!(ve.abs() > v0.abs() && vs.abs() < v0.abs(), "camel volume: {vs} < {v0} < {ve}");
}

#[test]
fn planar_regions_are_left_alone() {
    // Linear precision: on a planar mixed tri/quad/pentagon grid the normalized TQLBO of the
    // positions is zero, so enhancing (unlike moving along normals) changes nothing.
    let (pos, mesh, _) = planar_mixed_grid(30, 5);
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let dab = brush.dab(&pos, &[[15.0, 15.0, 0.0]], &params(9.0, -40.0)).unwrap();
    assert!(dab.indices.len() > 200);
    let orig: Vec<Vec3> = dab.indices.iter().map(|&i| pos[i as usize]).collect();
    let err = max_diff(&orig, &dab.positions);
    assert!(err < 1e-9, "a flat region moved by {err:e}");
}

/// Mirror partner in x of each vertex (exact, by coordinates).
fn mirror_partners(pos: &[Vec3]) -> Vec<usize> {
    let key = |p: Vec3| (p[0].to_bits(), p[1].to_bits(), p[2].to_bits());
    let map: std::collections::HashMap<_, usize> = pos.iter().enumerate().map(|(i, p)| (key(*p), i)).collect();
    pos.iter().map(|p| *map.get(&key([-p[0] + 0.0, p[1], p[2]])).expect("mesh is mirror-symmetric")).collect()
}

#[test]
fn symmetric_dab_mirrors() {
    // n = 16: the cube-sphere's coordinates are exactly mirror-symmetric in x; so is its
    // connectivity with quads (a fixed diagonal split would not be).
    let (pos, mesh) = cube_sphere(16, Split::Quads);
    let partner = mirror_partners(&pos);
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    // Centre near the mirror plane: the two spheres overlap.
    let c = [0.15, 0.3, 0.94];
    let cm = [-0.15, 0.3, 0.94];
    for solver in [BrushSolver::Cholesky, BrushSolver::Pcg] {
        let p = DabParams { radius: 0.5, strength: -20.0, falloff: Falloff::Smooth, solver };
        let new = apply(&pos, &brush.dab(&pos, &[c, cm], &p).unwrap());
        let mut err: f64 = 0.0;
        let mut moved: f64 = 0.0;
        for i in 0..pos.len() {
            let q = new[partner[i]];
            err = err.max(norm(sub(new[i], [-q[0], q[1], q[2]])));
            moved = moved.max(norm(sub(new[i], pos[i])));
        }
        assert!(moved > 1e-3);
        assert!(err < 1e-12, "{solver:?}: mirror defect {err:e} (moved {moved:e})");
    }
    // Two sequential dabs are not symmetric where the spheres overlap (why the core takes
    // several centres at once).
    let p = params(0.5, -20.0);
    let once = apply(&pos, &brush.dab(&pos, &[c], &p).unwrap());
    let twice = apply(&once, &brush.dab(&once, &[cm], &p).unwrap());
    let mut err: f64 = 0.0;
    for i in 0..pos.len() {
        let q = twice[partner[i]];
        err = err.max(norm(sub(twice[i], [-q[0], q[1], q[2]])));
    }
    assert!(err > 1e-6, "sequential dabs happened to be symmetric ({err:e})");
}

#[test]
fn translation_and_scale_invariant() {
    let (pos, mesh) = model("spot_quadrangulated.obj");
    let r = 0.15 * diag_len(&pos);
    let c = pos[100];
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let base = brush.dab(&pos, &[c], &params(r, -15.0)).unwrap();
    let (s, t) = (37.5, [3.0, -100.0, 12.0]);
    let tf = |p: Vec3| [s * p[0] + t[0], s * p[1] + t[1], s * p[2] + t[2]];
    let pos2: Vec<Vec3> = pos.iter().map(|&p| tf(p)).collect();
    let moved = brush.dab(&pos2, &[tf(c)], &params(s * r, -15.0)).unwrap();
    assert_eq!(base.indices, moved.indices);
    let expect: Vec<Vec3> = base.positions.iter().map(|&p| tf(p)).collect();
    let err = max_diff(&expect, &moved.positions);
    assert!(err < 1e-9 * s * r, "not similarity invariant: {err:e}");
}

#[test]
fn cholesky_and_pcg_agree_and_symbolic_is_reused() {
    let (pos, mesh) = model("sword_quad_dominant.obj");
    let r = 0.05 * diag_len(&pos);
    let c = pos[5000];
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let mut p = params(r, -25.0);
    let a = brush.dab(&pos, &[c], &p).unwrap();
    assert!(!a.stats.reused_symbolic);
    let b = brush.dab(&pos, &[c], &p).unwrap();
    assert!(b.stats.reused_symbolic, "same free set: the analysis should be reused");
    assert_eq!(a.positions, b.positions, "reused analysis must give the same result");
    p.solver = BrushSolver::Pcg;
    let q = brush.dab(&pos, &[c], &p).unwrap();
    assert!(q.stats.used_pcg && q.stats.iterations > 0);
    let err = max_diff(&a.positions, &q.positions);
    assert!(err < 1e-6 * r, "PCG differs from Cholesky by {err:e}");
}

#[test]
fn nothing_hit_or_zero_strength_does_nothing() {
    let (pos, mesh) = model("camel.obj");
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let far = brush.dab(&pos, &[[1e6, 1e6, 1e6]], &params(0.1, -10.0)).unwrap();
    assert!(far.indices.is_empty() && far.positions.is_empty());
    let zero = brush.dab(&pos, &[pos[0]], &params(0.1, 0.0)).unwrap();
    assert!(zero.indices.is_empty());
    let none = brush.dab(&pos, &[], &params(0.1, -1.0)).unwrap();
    assert!(none.indices.is_empty());
}

#[test]
fn ngons_boundaries_nonmanifold_loose_and_degenerate_parts() {
    // Every real model, a large dab at three places (boundaries included on the open ones).
    for path in model_paths() {
        let (pos, mesh) = load_obj(&path);
        let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
        let r = 0.2 * diag_len(&pos);
        for &v in &[0usize, pos.len() / 2, pos.len() - 1] {
            for s in [-50.0, 50.0] {
                let dab = brush.dab(&pos, &[pos[v]], &params(r, s)).unwrap();
                assert!(!dab.indices.is_empty(), "{path:?}");
                assert!(dab.positions.iter().all(|p| p.iter().all(|x| x.is_finite())));
            }
        }
    }
    // A non-manifold fin (three quads on one edge), a pentagon, a loose vertex, a zero-area
    // triangle, a duplicate vertex and a separate small part, all inside one dab.
    let pos: Vec<Vec3> = vec![
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
        [1.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [-1.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        [0.0, 1.0, 1.0],
        [0.5, -0.5, 0.5], // 8: loose
        [2.0, 0.0, 0.0],  // 9
        [3.0, 0.0, 0.0],  // 10 (degenerate triangle 2, 9, 10 is collinear)
        [2.0, 0.0, 0.0],  // 11: duplicate of 9
        [0.2, 0.2, 0.2],  // 12..14: a separate triangle
        [0.3, 0.2, 0.2],
        [0.2, 0.3, 0.25],
        [1.5, 0.5, 0.5], // 15 pentagon corner
    ];
    let polys: Vec<Vec<u32>> = vec![
        vec![0, 2, 3, 1],
        vec![0, 1, 5, 4],
        vec![0, 6, 7, 1],
        vec![2, 9, 10],
        vec![2, 11, 15, 3],
        vec![12, 13, 14],
        vec![3, 15, 9, 10, 7],
    ];
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    for kind in [Kind::Tqlbo, Kind::Cotan, Kind::Uniform] {
        let mut brush = EnhanceBrush::new(&mesh, kind).unwrap();
        for s in [-100.0, 100.0] {
            for solver in [BrushSolver::Cholesky, BrushSolver::Pcg] {
                let p = DabParams { radius: 10.0, strength: s, falloff: Falloff::Constant, solver };
                let dab = brush.dab(&pos, &[[0.0, 0.0, 0.5]], &p).unwrap();
                assert_eq!(dab.indices.len(), pos.len());
                assert!(dab.positions.iter().all(|p| p.iter().all(|x| x.is_finite())));
                // The loose vertex has no faces: it cannot move.
                assert_eq!(dab.positions[8], pos[8], "{kind:?}: the loose vertex moved");
            }
        }
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let (mut pos, mesh) = model("cactus.obj");
    let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
    let c = [pos[10]];
    for (r, s) in [(0.0, -1.0), (-1.0, -1.0), (f64::NAN, -1.0), (f64::INFINITY, -1.0), (1.0, f64::NAN), (1.0, 1e9)] {
        let e = brush.dab(&pos, &c, &params(r, s)).unwrap_err();
        assert!(matches!(e, tqlbo::Error::InvalidParameter(_)), "{e}");
    }
    assert!(brush.dab(&pos, &[[f64::NAN, 0.0, 0.0]], &params(1.0, -1.0)).is_err());
    assert!(brush.dab(&pos[1..], &c, &params(1.0, -1.0)).is_err());
    assert!(EnhanceBrush::new(&mesh, Kind::Polygon).is_err());
    // A NaN far from the dab does not matter; one inside (or next to) it is named.
    let far = (0..pos.len()).max_by(|&a, &b| norm(sub(pos[a], c[0])).partial_cmp(&norm(sub(pos[b], c[0]))).unwrap()).unwrap();
    let r = 0.15 * diag_len(&pos);
    pos[far] = [f64::NAN; 3];
    assert!(brush.dab(&pos, &c, &params(r, -5.0)).is_ok());
    pos[10] = [f64::NAN, 0.0, 0.0];
    // vertex 10 itself drops out (NaN distance), but its neighbours' faces use it.
    let e = brush.dab(&pos, &[c[0]], &params(r, -5.0)).unwrap_err();
    assert!(e.to_string().contains("vertex 10"), "{e}");
    // The brush still works afterwards (scratch reset after the error).
    pos[10] = load_obj(&models_dir().join("cactus.obj")).0[10];
    assert!(brush.dab(&pos, &c, &params(r, -5.0)).unwrap().indices.len() > 3);
}

#[test]
fn falloffs_are_one_at_the_centre_zero_at_the_rim_and_monotone() {
    for f in Falloff::ALL {
        assert_eq!(f.eval(0.0), 1.0);
        assert_eq!(f.eval(1.0), 0.0);
        assert_eq!(f.eval(f64::NAN), 0.0);
        let mut prev = 1.0;
        for k in 1..100 {
            let w = f.eval(k as f64 / 100.0);
            assert!(w <= prev && w > 0.0, "{f:?}");
            prev = w;
        }
        assert_eq!(Falloff::parse(f.name()).unwrap(), f);
    }
    assert!(Falloff::parse("nope").is_err());
}

#[test]
fn stroke_dabs_equal_plain_dabs_bit_for_bit() {
    let (camel, camel_mesh) = model("camel.obj");
    let (flat, flat_mesh, _) = planar_mixed_grid(40, 9); // one bounding-box axis has zero extent
    let (sword, sword_mesh) = model("sword_quad_dominant.obj");
    for (pos, mesh) in [(camel, camel_mesh), (flat, flat_mesh), (sword, sword_mesh)] {
        let d = diag_len(&pos);
        let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
        assert!(brush.stroke_dab(&[pos[0]], &params(0.1 * d, -5.0)).is_err(), "no stroke yet");
        brush.begin_stroke(&pos).unwrap();
        let mut rng = Rng::new(11);
        for t in 0..25 {
            let v = (rng.uniform() * pos.len() as f64) as usize;
            let r = d * [0.005, 0.03, 0.1, 0.4, 2.0][t % 5];
            let off = [rng.range(-0.05, 0.05) * d, rng.range(-0.05, 0.05) * d, rng.range(-0.05, 0.05) * d];
            let c = [pos[v][0] + off[0], pos[v][1] + off[1], pos[v][2] + off[2]];
            let centers: Vec<Vec3> = if t % 3 == 0 { vec![c, [-c[0], c[1], c[2]]] } else { vec![c] };
            let p = DabParams { radius: r, strength: -12.0, falloff: Falloff::ALL[t % 6], solver: BrushSolver::Auto };
            let a = brush.dab(&pos, &centers, &p).unwrap();
            let b = brush.stroke_dab(&centers, &p).unwrap();
            assert_eq!(a.indices, b.indices, "trial {t}: free sets differ");
            assert_eq!(a.positions, b.positions, "trial {t}");
        }
        // Far outside the grid: nothing.
        assert!(brush.stroke_dab(&[[1e9, -1e9, 3e9]], &params(0.1 * d, -5.0)).unwrap().indices.is_empty());
        brush.end_stroke();
        assert!(!brush.in_stroke());
        assert!(brush.begin_stroke(&pos[1..]).is_err());
    }
}

#[test]
fn fixed_vertices_stay_and_act_as_constraints() {
    // A fixed-vertex set (hidden / fully masked vertices in the add-on): fixed vertices are not
    // unknowns — bit-identical, not listed — and the rest equals the thesis step with them as
    // constraints (the dense reference with those vertices taken out of the free set).
    for (name, vid) in [("camel.obj", 1234usize), ("spot_quadrangulated.obj", 700), ("mixed_faring_hybrid_open.obj", 900)] {
        let (pos, mesh) = model(name);
        let r = 0.08 * diag_len(&pos);
        let c = [pos[vid]];
        // Fix a band through the sphere (every vertex with x inside a slab around the centre)
        // plus a scattered tenth of the others.
        let mut rng = Rng::new(5);
        let fixed: Vec<bool> = pos.iter().map(|q| (q[0] - c[0][0]).abs() < 0.15 * r || rng.uniform() < 0.1).collect();
        for kind in [Kind::Tqlbo, Kind::Cotan, Kind::Uniform] {
            for solver in [BrushSolver::Cholesky, BrushSolver::Pcg] {
                let p = DabParams { radius: r, strength: -10.0, falloff: Falloff::Smooth, solver };
                let mut brush = EnhanceBrush::new(&mesh, kind).unwrap();
                let plain = brush.dab(&pos, &c, &p).unwrap();
                let dab = brush.dab_with_fixed(&pos, &c, &p, &fixed).unwrap();
                let n_fixed_inside = plain.indices.iter().filter(|&&i| fixed[i as usize]).count();
                assert!(n_fixed_inside > 10, "{name}: the test should fix vertices inside the sphere");
                assert_eq!(dab.indices.len() + n_fixed_inside, plain.indices.len(), "{name} {kind:?}: free set");
                assert!(dab.indices.iter().all(|&i| !fixed[i as usize]), "{name}: a fixed vertex is listed");
                let after = apply(&pos, &dab);
                for i in 0..pos.len() {
                    if fixed[i] {
                        assert_eq!(after[i].map(f64::to_bits), pos[i].map(f64::to_bits), "{name}: fixed vertex {i} moved");
                    }
                }
                let (ri, rp) = reference_fixed(&pos, &mesh, kind, &c, &p, &fixed);
                assert_eq!(dab.indices, ri, "{name} {kind:?}: free set differs from the reference");
                let err = max_diff(&dab.positions, &rp);
                let tol = if solver == BrushSolver::Cholesky { 1e-9 } else { 1e-6 };
                assert!(err < tol * r, "{name} {kind:?} {solver:?}: differs from the constrained reference by {err:e}");
                // And it is not the unconstrained dab restricted: the constraint changes the neighbours.
                let unconstrained: Vec<Vec3> = dab.indices.iter().map(|&i| apply(&pos, &plain)[i as usize]).collect();
                assert!(max_diff(&dab.positions, &unconstrained) > 1e-4 * r, "{name} {kind:?}: the fixed set changed nothing");
                // The stroke path gives the same, bit for bit.
                brush.begin_stroke(&pos).unwrap();
                let s = brush.stroke_dab_with_fixed(&c, &p, &fixed).unwrap();
                brush.end_stroke();
                assert_eq!(s.indices, dab.indices);
                assert_eq!(s.positions, dab.positions);
            }
        }
        // Everything fixed: nothing moves; a wrong length is an error, not a panic.
        let mut brush = EnhanceBrush::new(&mesh, Kind::Tqlbo).unwrap();
        let p = params(r, -10.0);
        assert!(brush.dab_with_fixed(&pos, &c, &p, &vec![true; pos.len()]).unwrap().indices.is_empty());
        assert!(brush.dab_with_fixed(&pos, &c, &p, &[true, false]).is_err());
        brush.begin_stroke(&pos).unwrap();
        assert!(brush.stroke_dab_with_fixed(&c, &p, &vec![false; pos.len() + 1]).is_err());
    }
}
