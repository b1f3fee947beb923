// SPDX-License-Identifier: GPL-3.0-or-later
//! Smoothing and Enhance/Inflate: the closed form on the sphere, volume behaviour, pinning and
//! axis masks, boundaries, solvers, cancellation and bad parameters. The comparison with
//! Blender's own LAPLACIANSMOOTH modifier lives in blender_tests/test_smooth.py.

mod common;

use common::*;
use tqlbo::algorithms::smooth::{signed_volume, smooth, Progress, SmoothParams, Smoother, Solver};
use tqlbo::geometry::{norm, sub};
use tqlbo::{Error, Kind, Mesh, Vec3};

fn no_progress() -> impl FnMut(Progress) -> bool {
    |_| true
}

#[test]
fn one_area_weighted_step_on_the_unit_sphere_has_radius_one_over_one_plus_two_t() {
    // (M − tC) X' = M X and C x ≈ −2 M x on the unit sphere ⇒ X' = X / (1 + 2t). The mean
    // radius matches to ~1e-6 at n = 64; single vertices near the cube's corners (where the
    // cells are most distorted) deviate by O(h²): ~1e-4 at n = 64, four times less at n = 128.
    for split in [Split::Quads, Split::Triangles, Split::RandomHalf(5)] {
        let mut worst = Vec::new();
        for n in [64, 128] {
            let (pos, mesh) = cube_sphere(n, split);
            let mut w: f64 = 0.0;
            for t in [0.05, 0.5, 2.0] {
                let params = SmoothParams { lambda_factor: t, use_normalized: false, use_volume_preserve: false, ..Default::default() };
                let (x, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &params, &mut no_progress()).unwrap();
                let expect = 1.0 / (1.0 + 2.0 * t);
                let r: Vec<f64> = x.iter().map(|p| norm(*p)).collect();
                let mean = r.iter().sum::<f64>() / r.len() as f64;
                assert!((mean - expect).abs() <= 2e-5, "{split:?} n={n} t={t}: mean radius {mean}, expected {expect}");
                w = w.max(r.iter().map(|q| (q - expect).abs() / expect).fold(0.0, f64::max));
            }
            worst.push(w);
        }
        assert!(worst[0] <= 3e-4, "{split:?}: worst vertex {:e} at n = 64", worst[0]);
        assert!(worst[1] <= 0.4 * worst[0], "{split:?}: no O(h²) convergence: {worst:?}");
    }
}

#[test]
fn negative_lambda_inflates_and_volume_preservation_restores_the_volume() {
    let (pos, mesh) = load_obj(&models_dir().join("camel.obj"));
    let c = centroid(&pos);
    let v0 = signed_volume(&mesh, &pos, c);
    let mut smoother = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let inflate = SmoothParams { lambda_factor: -30.0, use_volume_preserve: false, ..Default::default() };
    let (x, rep) = smoother.smooth(&pos, None, &inflate, &mut no_progress()).unwrap();
    let v1 = signed_volume(&mesh, &x, c);
    assert!(v1 > 1.05 * v0, "inflation should grow the volume: {v0} → {v1}");
    assert_eq!(rep.iterations, 1);
    let smooth_p = SmoothParams { lambda_factor: 5.0, use_volume_preserve: false, ..Default::default() };
    let (x, _) = smoother.smooth(&pos, None, &smooth_p, &mut no_progress()).unwrap();
    assert!(signed_volume(&mesh, &x, c) < 0.99 * v0, "smoothing should shrink");
    for lambda in [-30.0, -100.0, 5.0] {
        for iterations in [1, 3] {
            let p = SmoothParams { lambda_factor: lambda, iterations, use_volume_preserve: true, ..Default::default() };
            let (x, rep) = smoother.smooth(&pos, None, &p, &mut no_progress()).unwrap();
            let v = signed_volume(&mesh, &x, c);
            assert!(((v - v0) / v0).abs() <= 1e-9, "λ={lambda} it={iterations}: volume {v} vs {v0}");
            assert!((rep.volume_after - v).abs() <= 1e-12 * v.abs());
        }
    }
}

fn centroid(p: &[Vec3]) -> Vec3 {
    let mut s = [0.0; 3];
    for q in p {
        for k in 0..3 {
            s[k] += q[k];
        }
    }
    [s[0] / p.len() as f64, s[1] / p.len() as f64, s[2] / p.len() as f64]
}

#[test]
fn zero_weight_vertices_and_masked_axes_stay_bit_identical_even_with_volume_preservation() {
    let (pos, mesh) = load_obj(&models_dir().join("spot_quadrangulated.obj"));
    let n = pos.len();
    let weights: Vec<f64> = (0..n).map(|i| if pos[i][0] > 0.1 { 0.0 } else { 0.3 + 0.7 * (i % 7) as f64 / 6.0 }).collect();
    let pinned = weights.iter().filter(|&&w| w == 0.0).count();
    assert!(pinned > 100 && pinned < n - 100);
    let c = centroid(&pos);
    let v0 = signed_volume(&mesh, &pos, c);
    for axes in [[true, true, true], [true, false, true], [false, true, false]] {
        for vp in [false, true] {
            let p = SmoothParams { lambda_factor: 2.0, iterations: 2, use_volume_preserve: vp, axes, ..Default::default() };
            let (x, _) = smooth(&mesh, &pos, Some(&weights), Kind::Tqlbo, &p, &mut no_progress()).unwrap();
            let mut moved = 0;
            for i in 0..n {
                for k in 0..3 {
                    if weights[i] == 0.0 || !axes[k] {
                        assert_eq!(x[i][k].to_bits(), pos[i][k].to_bits(), "vertex {i} axis {k} moved");
                    } else if x[i][k] != pos[i][k] {
                        moved += 1;
                    }
                }
            }
            assert!(moved > 1000, "{axes:?}: only {moved} coordinates moved");
            if vp {
                let v = signed_volume(&mesh, &x, c);
                assert!(((v - v0) / v0).abs() <= 1e-9, "{axes:?}: volume {v} vs {v0} with pinned vertices");
            }
        }
    }
}

#[test]
fn loose_vertices_stay_put_and_faceless_meshes_are_refused() {
    let (mut pos, mesh) = load_obj(&models_dir().join("cactus.obj"));
    let polys: Vec<Vec<u32>> = mesh.faces().map(|f| f.to_vec()).collect();
    pos.push([100.0, -50.0, 3.0]);
    pos.push([-7.0, 1e6, 0.5]);
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    let p = SmoothParams { lambda_factor: 1.0, iterations: 2, ..Default::default() };
    let (x, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &p, &mut no_progress()).unwrap();
    let n = pos.len();
    assert_eq!(x[n - 1], pos[n - 1]);
    assert_eq!(x[n - 2], pos[n - 2]);
    let empty = Mesh::new(3, &[], &[0]).unwrap();
    let e = smooth(&empty, &[[0.0; 3]; 3], None, Kind::Tqlbo, &p, &mut no_progress()).unwrap_err();
    assert!(matches!(e, Error::InvalidMesh(ref m) if m.contains("no faces")), "{e}");
}

#[test]
fn bad_parameters_are_refused_with_a_clear_message() {
    let (pos, mesh) = cube_sphere(4, Split::Quads);
    for (p, needle) in [
        (SmoothParams { lambda_factor: 1e6, ..Default::default() }, "lambda_factor"),
        (SmoothParams { lambda_factor: -1e6, ..Default::default() }, "lambda_factor"),
        (SmoothParams { lambda_factor: f64::NAN, ..Default::default() }, "finite"),
        (SmoothParams { lambda_border: f64::INFINITY, ..Default::default() }, "lambda_border"),
        (SmoothParams { iterations: 1_000_000, ..Default::default() }, "iterations"),
    ] {
        let e = smooth(&mesh, &pos, None, Kind::Tqlbo, &p, &mut no_progress()).unwrap_err();
        assert!(matches!(e, Error::InvalidParameter(ref m) if m.contains(needle)), "{e}");
    }
    let e = smooth(&mesh, &pos, Some(&[1.0; 3]), Kind::Tqlbo, &SmoothParams::default(), &mut no_progress()).unwrap_err();
    assert!(e.to_string().contains("weights"), "{e}");
    let mut w = vec![1.0; pos.len()];
    w[5] = f64::NAN;
    let e = smooth(&mesh, &pos, Some(&w), Kind::Tqlbo, &SmoothParams::default(), &mut no_progress()).unwrap_err();
    assert!(e.to_string().contains("vertex 5"), "{e}");
}

#[test]
fn cholesky_and_conjugate_gradients_agree() {
    let (pos, mesh) = load_obj(&models_dir().join("sword_quad_dominant.obj"));
    let diag = tqlbo::geometry::bbox_diagonal(&pos);
    for lambda in [0.5, -20.0] {
        let base = SmoothParams { lambda_factor: lambda, iterations: 2, ..Default::default() };
        let (a, ra) =
            smooth(&mesh, &pos, None, Kind::Tqlbo, &SmoothParams { solver: Solver::Cholesky, ..base.clone() }, &mut no_progress()).unwrap();
        let (b, rb) =
            smooth(&mesh, &pos, None, Kind::Tqlbo, &SmoothParams { solver: Solver::ConjugateGradient, ..base.clone() }, &mut no_progress())
                .unwrap();
        assert_eq!(ra.solver, "cholesky");
        assert_eq!(rb.solver, "cg");
        assert!(rb.cg_iterations > 0);
        let d = a.iter().zip(&b).map(|(p, q)| norm(tqlbo::geometry::sub(*p, *q))).fold(0.0, f64::max);
        assert!(d <= 1e-7 * diag, "λ={lambda}: solvers differ by {d:e}");
    }
}

#[test]
fn auto_solver_uses_cg_for_mild_steps_even_where_rows_are_not_diagonally_dominant() {
    // The sword's obtuse corners give negative cotangent weights: for |λ| ≥ 10 many of its
    // rows are not diagonally dominant, the Gershgorin bound on CG's iterations says nothing,
    // and `Auto` used to fall back to Cholesky (15× slower than CG at 90k vertices). The
    // spectral estimate keeps CG for mild steps, and still factors for stiff ones.
    let (pos, mesh) = load_obj(&models_dir().join("sword_quad_dominant.obj"));
    let diag = tqlbo::geometry::bbox_diagonal(&pos);
    for (lambda, expect) in [(1.0, "cg"), (10.0, "cg"), (-20.0, "cg"), (1000.0, "cholesky")] {
        let params = SmoothParams { lambda_factor: lambda, ..Default::default() };
        let (a, ra) = smooth(&mesh, &pos, None, Kind::Tqlbo, &params, &mut no_progress()).unwrap();
        assert_eq!(ra.solver, expect, "λ = {lambda}");
        let chol = SmoothParams { solver: Solver::Cholesky, ..params.clone() };
        let (b, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &chol, &mut no_progress()).unwrap();
        let d = a.iter().zip(&b).map(|(p, q)| norm(sub(*p, *q))).fold(0.0, f64::max);
        assert!(d <= 1e-7 * diag, "λ = {lambda}: auto and Cholesky differ by {d:e}");
    }
}

#[test]
fn updating_the_operator_matters_only_after_the_first_iteration() {
    let (pos, mesh) = load_obj(&models_dir().join("hand_lowres_open.obj"));
    let p1 = SmoothParams { lambda_factor: 3.0, iterations: 1, ..Default::default() };
    let q1 = SmoothParams { update_operator: false, ..p1.clone() };
    let (a, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &p1, &mut no_progress()).unwrap();
    let (b, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &q1, &mut no_progress()).unwrap();
    assert_eq!(a, b);
    let p3 = SmoothParams { iterations: 3, ..p1 };
    let q3 = SmoothParams { iterations: 3, ..q1 };
    let (a, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &p3, &mut no_progress()).unwrap();
    let (b, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &q3, &mut no_progress()).unwrap();
    let d = a.iter().zip(&b).map(|(p, q)| norm(tqlbo::geometry::sub(*p, *q))).fold(0.0, f64::max);
    assert!(d > 1e-4 * tqlbo::geometry::bbox_diagonal(&pos), "re-built curvature should change the result ({d:e})");
}

#[test]
fn boundaries_move_as_curves_only_with_lambda_border() {
    let (pos, mesh) = load_obj(&models_dir().join("hand_lowres_open.obj"));
    let boundary = mesh.edge_table().unwrap().boundary_vertices(pos.len()).unwrap();
    assert_eq!(boundary.iter().filter(|&&b| b).count(), 16);
    let fixed = SmoothParams { lambda_factor: 1.0, lambda_border: 0.0, use_volume_preserve: false, ..Default::default() };
    let (x, _) = smooth(&mesh, &pos, None, Kind::Tqlbo, &fixed, &mut no_progress()).unwrap();
    for i in 0..pos.len() {
        if boundary[i] {
            assert_eq!(x[i], pos[i], "boundary vertex {i} moved with lambda_border = 0");
        }
    }
    let free = SmoothParams { lambda_border: 1.0, ..fixed };
    let (y, rep) = smooth(&mesh, &pos, None, Kind::Tqlbo, &free, &mut no_progress()).unwrap();
    assert_eq!(rep.boundary_vertices, 16);
    // A boundary vertex moves towards the inverse-length weighted mean of its two boundary
    // neighbours: its distance to their chord shrinks.
    let moved = (0..pos.len()).filter(|&i| boundary[i] && y[i] != pos[i]).count();
    assert_eq!(moved, 16);
    // Interior rows see the moved boundary: the results differ inside too.
    let inside = (0..pos.len()).filter(|&i| !boundary[i] && norm(tqlbo::geometry::sub(x[i], y[i])) > 0.0).count();
    assert!(inside > 0);
}

#[test]
fn a_progress_callback_can_cancel() {
    let (pos, mesh) = cube_sphere(8, Split::Quads);
    let p = SmoothParams { iterations: 5, ..Default::default() };
    let mut seen = Vec::new();
    let e = smooth(&mesh, &pos, None, Kind::Tqlbo, &p, &mut |pr: Progress| {
        seen.push(pr.iteration);
        pr.iteration < 2
    })
    .unwrap_err();
    assert_eq!(e, Error::Cancelled);
    assert_eq!(seen, vec![0, 1, 2]);
}

#[test]
fn degenerate_faces_do_not_break_smoothing() {
    // A cube-sphere with one collapsed quad and a duplicated vertex glued into the surface.
    let (mut pos, mesh) = cube_sphere(8, Split::RandomHalf(1));
    let f = mesh.face(10).to_vec();
    for &v in &f[1..] {
        pos[v as usize] = pos[f[0] as usize];
    }
    for kind in Kind::ALL {
        for normalized in [true, false] {
            let p = SmoothParams { lambda_factor: 1.0, iterations: 3, use_normalized: normalized, ..Default::default() };
            let (x, _) = smooth(&mesh, &pos, None, kind, &p, &mut no_progress()).unwrap();
            assert!(x.iter().all(|q| q.iter().all(|c| c.is_finite())), "{kind:?} normalized={normalized}");
        }
    }
}

#[test]
fn every_operator_kind_smooths_every_model() {
    for path in model_paths() {
        let (pos, mesh) = load_obj(&path);
        let diag = tqlbo::geometry::bbox_diagonal(&pos);
        for kind in Kind::ALL {
            let p = SmoothParams { lambda_factor: 1.0, lambda_border: 1.0, iterations: 2, ..Default::default() };
            let (x, rep) = smooth(&mesh, &pos, None, kind, &p, &mut no_progress()).unwrap();
            let d = x.iter().zip(&pos).map(|(a, b)| norm(tqlbo::geometry::sub(*a, *b))).fold(0.0, f64::max);
            assert!(d > 0.0 && d < diag, "{path:?} {kind:?}: max displacement {d}");
            assert!(rep.free_vertices > 0);
        }
    }
}

#[test]
fn kept_work_buffers_do_not_leak_between_calls() {
    // CG's vectors and the system's values are re-used across calls (`tqlbo::scratch`): a call
    // after one on a bigger, different mesh (buffers left holding its numbers) must give the
    // same result as the first call, on both solvers (to rounding: rayon's reductions may
    // associate differently from run to run).
    let noisy = |(mut p, m): (Vec<Vec3>, Mesh<'static>)| {
        p.iter_mut().enumerate().for_each(|(i, q)| q[0] += 0.01 * ((i * 7919 % 101) as f64 / 101.0 - 0.5));
        (p, m)
    };
    let (small, small_mesh) = noisy(cube_sphere(100, Split::Quads)); // > 20k rows: CG under Auto
    let (big, big_mesh) = noisy(cube_sphere(140, Split::RandomHalf(3)));
    for solver in [Solver::ConjugateGradient, Solver::Cholesky] {
        let params = SmoothParams { lambda_factor: 0.7, solver, ..Default::default() };
        let run = |pos: &[Vec3], mesh: &Mesh| smooth(mesh, pos, None, Kind::Tqlbo, &params, &mut no_progress()).unwrap().0;
        let first = run(&small, &small_mesh);
        let other = run(&big, &big_mesh);
        assert!(other.iter().all(|p| p.iter().all(|c| c.is_finite())));
        let again = run(&small, &small_mesh);
        let diff = first.iter().zip(&again).map(|(a, b)| norm(sub(*a, *b))).fold(0.0, f64::max);
        assert!(diff <= 1e-12, "{solver:?}: a re-used buffer changed the result by {diff:e}");
        let moved = first.iter().zip(&small).map(|(a, b)| norm(sub(*a, *b))).fold(0.0, f64::max);
        assert!(moved > 1e-3, "{solver:?}: nothing moved ({moved:e})");
    }
}

#[test]
fn a_kept_operator_gives_the_fresh_result_whatever_came_before() {
    // A Smoother keeps the operator assembled from the last call's positions (a TQ step's λ
    // slider changes only λ): a λ after any history of λs, positions and masses is bit for bit
    // the result of a fresh Smoother. CG and Cholesky, both masses.
    let (pos, mesh) = cube_sphere(100, Split::RandomHalf(5));
    let pos: Vec<Vec3> = pos.iter().enumerate().map(|(i, p)| [p[0] + 0.01 * ((i * 7919 % 101) as f64 / 101.0 - 0.5), p[1], p[2]]).collect();
    let other: Vec<Vec3> = pos.iter().map(|p| [p[0], p[1] * 1.1, p[2]]).collect();
    for solver in [Solver::ConjugateGradient, Solver::Cholesky] {
        for normalized in [true, false] {
            let at = |lam: f64| SmoothParams { lambda_factor: lam, use_normalized: normalized, solver, ..Default::default() };
            let fresh = |p: &[Vec3], lam: f64| smooth(&mesh, p, None, Kind::Tqlbo, &at(lam), &mut no_progress()).unwrap();
            let (want, report) = fresh(&pos, -5.0);
            let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
            let mut run = |p: &[Vec3], params: &SmoothParams| s.smooth(p, None, params, &mut no_progress()).unwrap().0;
            run(&pos, &at(-2.0));
            run(&pos, &SmoothParams { mass: tqlbo::MassKind::Barycentric, ..at(-8.0) });
            assert_eq!(run(&pos, &at(-5.0)), want, "{solver:?} normalized={normalized}: after other λs");
            run(&pos, &SmoothParams { use_normalized: !normalized, ..at(-3.0) }); // with and without the mass
            assert_eq!(run(&pos, &at(-5.0)), want, "{solver:?} normalized={normalized}: after the other normalization");
            run(&other, &at(-5.0));
            run(&pos, &SmoothParams { iterations: 2, ..at(3.0) });
            assert_eq!(run(&pos, &at(-5.0)), want, "{solver:?} normalized={normalized}: after other positions");
            assert_eq!(run(&pos, &at(-5.0)), want, "{solver:?} normalized={normalized}: again");
            assert_eq!(run(&other, &at(-5.0)), fresh(&other, -5.0).0, "{solver:?} normalized={normalized}: the other positions");
            assert_eq!(report.solver, if solver == Solver::Cholesky { "cholesky" } else { "cg" });
        }
    }
}

/// Phase timings of the smoothing operator's core (run with `--ignored --nocapture`; the mesh
/// is `$TQ_SMOOTH_MESH`, e.g. the sword after one or three levels of Blender's Catmull-Clark,
/// written as OBJ): wall time of the topology set-up (`Smoother::new`) and of one smooth with
/// `bench_smooth.py`'s parameters (λ = 1, border 0, one iteration, normalized, volume kept),
/// first and again on the kept topology, best of 5.
#[test]
#[ignore]
fn zz_phase_timings() {
    let Ok(path) = std::env::var("TQ_SMOOTH_MESH") else {
        return;
    };
    let (pos, mesh) = load_obj(std::path::Path::new(&path));
    let params = SmoothParams { lambda_factor: 1.0, lambda_border: 0.0, ..SmoothParams::default() };
    let (mut setup, mut first, mut again) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut solver = "";
    let mut phases = [f64::INFINITY; 5];
    for _ in 0..5 {
        let t = std::time::Instant::now();
        let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
        setup = setup.min(t.elapsed().as_secs_f64());
        let t = std::time::Instant::now();
        let (_, rep) = s.smooth(&pos, None, &params, &mut no_progress()).unwrap();
        first = first.min(t.elapsed().as_secs_f64());
        let t = std::time::Instant::now();
        let _ = s.smooth(&pos, None, &params, &mut no_progress()).unwrap();
        again = again.min(t.elapsed().as_secs_f64());
        for (b, p) in phases.iter_mut().zip(s.phase_seconds()) {
            *b = b.min(p);
        }
        solver = rep.solver;
    }
    println!("{} vertices: set-up {:.1} ms, smooth {:.1} ms, again {:.1} ms ({solver})", pos.len(), 1e3 * setup, 1e3 * first, 1e3 * again);
    let names = ["start", "assembly", "systems", "solve", "step"];
    let parts: Vec<String> = names.iter().zip(phases).map(|(n, p)| format!("{n} {:.1}", 1e3 * p)).collect();
    println!("again, by phase (ms, best of 5): {}", parts.join(", "));
}

#[test]
fn the_report_counts_non_manifold_edges_and_loose_vertices() {
    // Three quads on the edge 0–1 (a fin) and vertex 8 in no face; a closed cube has neither.
    let pos: Vec<Vec3> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, -1.0, 0.2],
        [1.0, -1.0, 0.2],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [5.0, 5.0, 5.0],
    ];
    let mesh = Mesh::from_polygons(9, &[[0u32, 1, 3, 2], [1, 0, 4, 5], [0, 1, 7, 6]]).unwrap();
    let params = SmoothParams { lambda_factor: 1.0, lambda_border: 0.5, ..SmoothParams::default() };
    let (_, rep) = smooth(&mesh, &pos, None, Kind::Tqlbo, &params, &mut no_progress()).unwrap();
    assert_eq!((rep.non_manifold_edges, rep.loose_vertices), (1, 1));
    let (cube, cmesh) = cube_sphere(3, Split::Quads);
    let (_, rep) = smooth(&cmesh, &cube, None, Kind::Tqlbo, &params, &mut no_progress()).unwrap();
    assert_eq!((rep.non_manifold_edges, rep.loose_vertices), (0, 0));
}

#[test]
fn results_are_bit_identical_for_every_thread_count() {
    // The sword (22k vertices) takes the parallel CG path; its sums (CG's dot products, the
    // volumes) are made per fixed chunk and added in order, so neither the thread count nor how
    // rayon happens to split the work changes a bit (a rayon `reduce` did, from run to run).
    let (pos, mesh) = load_obj(&models_dir().join("sword_quad_dominant.obj"));
    let params = SmoothParams { lambda_factor: 1.0, lambda_border: 0.0, ..Default::default() };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| smooth(&mesh, &pos, None, Kind::Tqlbo, &params, &mut no_progress()).unwrap())
    };
    let (a, ra) = run(1);
    assert_eq!(ra.solver, "cg");
    for threads in [2, 3, 7, 2] {
        let (b, rb) = run(threads);
        let same = a.iter().zip(&b).all(|(p, q)| (0..3).all(|k| p[k].to_bits() == q[k].to_bits()));
        assert!(same, "{threads} threads changed the result");
        assert_eq!(ra.volume_after.to_bits(), rb.volume_after.to_bits(), "{threads} threads");
        assert_eq!(ra.cg_iterations, rb.cg_iterations);
    }
}
