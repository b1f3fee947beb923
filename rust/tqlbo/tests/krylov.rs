// SPDX-License-Identifier: GPL-3.0-or-later
//! The Krylov λ-family (`SmoothParams::krylov`, `algorithms/smooth/krylov.rs`): against the
//! ordinary exact solve on the real models (closed, open with a border λ, weighted with pinned
//! vertices and a masked axis, area-weighted, the sword subdivided to ~90k), bit-identical
//! results whatever the order of the λs and after the basis is dropped, the CG fallback (bit
//! for bit the ordinary CG), and the options that must behave exactly as on the ordinary path.

mod common;

use std::collections::HashMap;

use common::*;
use tqlbo::algorithms::smooth::{Progress, SmoothParams, Smoother, Solver};
use tqlbo::geometry::bbox_diagonal;
use tqlbo::{Kind, Mesh, Vec3};

/// Krylov vs the ordinary Cholesky solve over a λ sweep: the largest error / diagonal and how
/// many calls the Krylov basis answered (the others fell back to CG).
fn krylov_sweep(pos: &[Vec3], mesh: &Mesh, w: Option<&[f64]>, base: SmoothParams, lambdas: &[f64]) -> (f64, usize) {
    sweep(pos, mesh, w, base, lambdas, |p| SmoothParams { krylov: true, ..p }, "krylov")
}

/// A slider's λs, in the order a drag visits them (out, back, out further), and a smoothing one.
fn lambdas() -> Vec<f64> {
    vec![-3.0, -7.5, -31.0, -12.0, -0.4, -60.0, 2.9, 17.0, -240.0]
}

#[test]
fn krylov_matches_the_exact_solve_on_the_real_models() {
    for (name, border, normalized) in
        [("camel.obj", 0.0, true), ("spot_quadrangulated.obj", 0.0, true), ("mixed_faring_hybrid_open.obj", 0.7, true)]
    {
        let (pos, mesh) = load_obj(&models_dir().join(name));
        let p = SmoothParams { lambda_border: border, use_normalized: normalized, ..Default::default() };
        let (err, answered) = krylov_sweep(&pos, &mesh, None, p, &lambdas());
        eprintln!("{name} (normalized {normalized}): max error / diagonal {err:.2e}, {answered}/{} by the basis", lambdas().len());
        // The ordinary CG's accuracy: position error ≲ 1e-8 of the diagonal (float32 rounding
        // of the basis included).
        assert!(err <= 5e-8, "{name}: {err:e}");
        assert_eq!(answered, lambdas().len(), "{name}");
    }
}

#[test]
fn krylov_matches_the_exact_solve_with_weights_a_border_and_masked_axes() {
    let (pos, mesh) = load_obj(&models_dir().join("mixed_faring_hybrid_open.obj"));
    let w: Vec<f64> = pos.iter().map(|p| (0.5 + 0.5 * (7.0 * p[0]).sin()).clamp(0.0, 1.0) * f64::from(u8::from(p[1] > -0.2))).collect();
    assert!(w.contains(&0.0));
    let base = SmoothParams { lambda_border: -0.4, axes: [true, false, true], ..Default::default() };
    let (err, answered) = krylov_sweep(&pos, &mesh, Some(&w), base.clone(), &lambdas());
    assert!(err <= 5e-8, "{err:e}");
    assert_eq!(answered, lambdas().len());
    let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (x, _) = run(&mut s, &pos, Some(&w), &SmoothParams { lambda_factor: -60.0, krylov: true, use_volume_preserve: false, ..base });
    for i in 0..pos.len() {
        assert_eq!(x[i][1].to_bits(), pos[i][1].to_bits());
        if w[i] == 0.0 {
            assert_eq!(x[i], pos[i]);
        }
    }
}

#[test]
fn krylov_matches_the_exact_solve_on_the_sword_subdivided_to_90k() {
    let (pos, mesh) = load_obj(&models_dir().join("sword_quad_dominant.obj"));
    let (pos, mesh) = split(&pos, &mesh);
    assert!(pos.len() > 85_000, "{}", pos.len());
    let lams = [-5.0, -31.0, -97.5, -20.0];
    let (err, answered) = krylov_sweep(&pos, &mesh, None, SmoothParams { lambda_border: 0.0, ..Default::default() }, &lams);
    eprintln!("sword 90k: max error / diagonal {err:.2e}, {answered}/{} by the basis", lams.len());
    assert!(err <= 5e-8, "{err:e}");
    assert_eq!(answered, lams.len());
}

#[test]
fn krylov_results_do_not_depend_on_the_call_order_or_the_kept_basis() {
    let (pos, mesh) = load_obj(&models_dir().join("camel.obj"));
    let p = |lam: f64| SmoothParams { lambda_factor: lam, krylov: true, lambda_border: 0.0, ..Default::default() };
    let mut a = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let first: Vec<_> = [-5.0, -240.0, -37.0].iter().map(|&l| bits(&run(&mut a, &pos, None, &p(l)).0)).collect();
    let steps = a.krylov_steps();
    assert!(steps > 0);
    // Another Smoother, another order: −240 first makes more steps than −5 and −37 need.
    let mut b = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let mut seen = HashMap::new();
    for l in [-240.0f64, -37.0, 0.5, -5.0] {
        seen.insert(l.to_bits(), bits(&run(&mut b, &pos, None, &p(l)).0));
    }
    assert_eq!(b.krylov_steps(), steps, "the basis is as long as the largest |λ| needs");
    assert_eq!(seen[&(-5.0f64).to_bits()], first[0]);
    assert_eq!(seen[&(-240.0f64).to_bits()], first[1]);
    assert_eq!(seen[&(-37.0f64).to_bits()], first[2]);
    // After the basis is dropped, and after other inputs replaced it.
    a.clear_family();
    assert_eq!(a.krylov_steps(), 0);
    assert_eq!(bits(&run(&mut a, &pos, None, &p(-37.0)).0), first[2]);
    assert!(a.krylov_steps() < steps, "λ = −37 needs fewer steps than −240");
    let moved: Vec<Vec3> = pos.iter().map(|q| [q[0] * 1.01, q[1], q[2]]).collect();
    let other = run(&mut a, &moved, None, &p(-37.0)).0;
    assert_ne!(bits(&other), first[2]);
    assert_eq!(bits(&run(&mut a, &pos, None, &p(-240.0)).0), first[1]);
    // And for every thread count.
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut c = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
        assert_eq!(pool.install(|| bits(&run(&mut c, &pos, None, &p(-37.0)).0)), first[2], "{threads} threads");
    }
}

#[test]
fn without_memory_for_the_basis_the_result_is_the_ordinary_cg_bit_for_bit() {
    let (pos, mesh) = load_obj(&models_dir().join("mixed_faring_hybrid_open.obj"));
    let p = SmoothParams { lambda_factor: -42.0, lambda_border: 0.3, ..Default::default() };
    let mut ordinary = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (y, rep_y) = run(&mut ordinary, &pos, None, &SmoothParams { solver: Solver::ConjugateGradient, ..p.clone() });
    assert_eq!(rep_y.solver, "cg");
    let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (x, rep) = run(&mut s, &pos, None, &SmoothParams { krylov: true, ..p.clone() });
    assert_eq!(rep.solver, "krylov");
    assert!(rep.cg_iterations > 0 && rep.cg_iterations == s.krylov_steps());
    assert_ne!(bits(&x), bits(&y));
    let err = max_dist(&x, &y) / bbox_diagonal(&pos);
    assert!(err <= 5e-8, "{err:e}");
    // And without memory for the basis: the ordinary CG.
    s.set_krylov_budget(0);
    s.clear_family();
    let (x, rep) = run(&mut s, &pos, None, &SmoothParams { krylov: true, ..p.clone() });
    assert_eq!(rep.solver, "cg");
    assert_eq!(bits(&x), bits(&y));
    // More than one iteration: the ordinary path, bit for bit.
    let two = SmoothParams { iterations: 2, solver: Solver::Cholesky, ..p.clone() };
    let (x2, rep2) = run(&mut s, &pos, None, &SmoothParams { krylov: true, ..two.clone() });
    let (y2, _) = run(&mut ordinary, &pos, None, &two);
    assert_eq!((rep2.iterations, rep2.solver), (2, "cholesky"));
    assert_eq!(bits(&x2), bits(&y2));
    // The area-weighted operator: the ordinary path, bit for bit.
    let area = SmoothParams { use_normalized: false, solver: Solver::ConjugateGradient, ..p.clone() };
    let (x3, rep3) = run(&mut s, &pos, None, &SmoothParams { krylov: true, ..area.clone() });
    let (y3, _) = run(&mut ordinary, &pos, None, &area);
    assert_eq!(rep3.solver, "cg");
    assert_eq!(bits(&x3), bits(&y3));
    // Not with the ladder family.
    let e = s.smooth(&pos, None, &SmoothParams { krylov: true, family: true, ..p }, &mut |_: Progress| true).unwrap_err();
    assert!(e.to_string().contains("choose one"), "{e}");
}
