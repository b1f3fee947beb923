// SPDX-License-Identifier: GPL-3.0-or-later
//! The λ-family solve (`SmoothParams::family`, `algorithms/smooth/family.rs`): against the
//! ordinary exact solve on the real models (closed, open with a border λ, weighted, the sword
//! subdivided to ~90k), bit-identical results whatever the order of the calls and after the
//! cache is dropped or evicted, the exact fallback, and the options that must behave exactly
//! as on the ordinary path.

mod common;

use std::collections::HashMap;

use common::*;
use tqlbo::algorithms::smooth::{family, Progress, SmoothParams, Smoother, Solver};
use tqlbo::geometry::bbox_diagonal;
use tqlbo::{Kind, Mesh, Vec3};

fn no_progress() -> impl FnMut(Progress) -> bool {
    |_| true
}

/// Family vs the ordinary Cholesky solve over a λ sweep: the largest error / diagonal and how
/// many calls the reduced solve answered.
fn family_sweep(pos: &[Vec3], mesh: &Mesh, w: Option<&[f64]>, base: SmoothParams, lambdas: &[f64]) -> (f64, usize) {
    sweep(pos, mesh, w, base, lambdas, |p| SmoothParams { family: true, ..p }, "family")
}

/// λ of the thesis's 48-shape family (0 → −240) plus a few smoothing ones.
fn lambdas() -> Vec<f64> {
    let mut v: Vec<f64> = (1..=12).map(|i| -240.0 * f64::from(i) / 12.0 + 3.3).collect();
    v.extend([0.37, 2.9, 17.0, -1200.0]);
    v
}

#[test]
fn family_matches_the_exact_solve_on_the_real_models() {
    let base = SmoothParams { lambda_border: 0.0, use_volume_preserve: true, ..Default::default() };
    for (name, border) in
        [("sword_quad_dominant.obj", 0.0), ("camel.obj", 0.0), ("spot_quadrangulated.obj", 0.0), ("mixed_faring_hybrid_open.obj", 0.7)]
    {
        let (pos, mesh) = load_obj(&models_dir().join(name));
        let p = SmoothParams { lambda_border: border, ..base.clone() };
        let (err, reduced) = family_sweep(&pos, &mesh, None, p, &lambdas());
        eprintln!("{name}: max error / diagonal {err:.2e}, {reduced}/{} reduced", lambdas().len());
        assert!(err <= 1e-7, "{name}: {err:e}");
        assert!(reduced >= lambdas().len() * 3 / 4, "{name}: only {reduced} reduced solves");
    }
}

#[test]
fn family_matches_the_exact_solve_with_weights_a_border_and_masked_axes() {
    let (pos, mesh) = load_obj(&models_dir().join("mixed_faring_hybrid_open.obj"));
    // Smooth weights in [0, 1] with a pinned band (weight 0).
    let w: Vec<f64> = pos.iter().map(|p| (0.5 + 0.5 * (7.0 * p[0]).sin()).clamp(0.0, 1.0) * f64::from(u8::from(p[1] > -0.2))).collect();
    assert!(w.contains(&0.0));
    let base = SmoothParams { lambda_border: -0.4, axes: [true, false, true], ..Default::default() };
    let (err, reduced) = family_sweep(&pos, &mesh, Some(&w), base.clone(), &lambdas());
    assert!(err <= 1e-7, "{err:e}");
    assert!(reduced >= lambdas().len() * 3 / 4, "only {reduced} reduced solves");
    // Pinned vertices and the masked axis stay bit-identical.
    let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (x, _) = run(&mut s, &pos, Some(&w), &SmoothParams { lambda_factor: -60.0, family: true, use_volume_preserve: false, ..base });
    for i in 0..pos.len() {
        assert_eq!(x[i][1].to_bits(), pos[i][1].to_bits());
        if w[i] == 0.0 {
            assert_eq!(x[i], pos[i]);
        }
    }
}

#[test]
fn family_matches_the_exact_solve_on_the_sword_subdivided_to_90k() {
    let (pos, mesh) = load_obj(&models_dir().join("sword_quad_dominant.obj"));
    let (pos, mesh) = split(&pos, &mesh);
    assert!(pos.len() > 85_000, "{}", pos.len());
    let lams: Vec<f64> = [-5.0, -31.0, -97.5, -160.0, -240.0].to_vec();
    let (err, reduced) = family_sweep(&pos, &mesh, None, SmoothParams { lambda_border: 0.0, ..Default::default() }, &lams);
    eprintln!("sword 90k: max error / diagonal {err:.2e}, {reduced}/{} reduced", lams.len());
    assert!(err <= 1e-7, "{err:e}");
    assert_eq!(reduced, lams.len());
}

#[test]
fn family_results_do_not_depend_on_the_call_order_or_the_cache() {
    let (pos, mesh) = load_obj(&models_dir().join("camel.obj"));
    let p = |lam: f64| SmoothParams { lambda_factor: lam, family: true, lambda_border: 0.0, ..Default::default() };
    let mut a = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let first: Vec<_> = [-5.0, -240.0, -37.0].iter().map(|&l| bits(&run(&mut a, &pos, None, &p(l)).0)).collect();
    // Another Smoother, another order, with far-away λs in between that evict snapshots.
    let mut b = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let mut seen = HashMap::new();
    for l in [-37.0f64, 3e4, -0.01, -240.0, 1e-3, 900.0, -5.0] {
        seen.insert(l.to_bits(), bits(&run(&mut b, &pos, None, &p(l)).0));
        assert!(b.family_snapshots() <= family::MAX_SNAPSHOTS);
    }
    assert_eq!(seen[&(-5.0f64).to_bits()], first[0]);
    assert_eq!(seen[&(-240.0f64).to_bits()], first[1]);
    assert_eq!(seen[&(-37.0f64).to_bits()], first[2]);
    // After the cache is dropped, and after other inputs replaced the family.
    a.clear_family();
    assert_eq!(a.family_snapshots(), 0);
    assert_eq!(bits(&run(&mut a, &pos, None, &p(-37.0)).0), first[2]);
    let moved: Vec<Vec3> = pos.iter().map(|q| [q[0] * 1.01, q[1], q[2]]).collect();
    let other = run(&mut a, &moved, None, &p(-37.0)).0;
    assert_ne!(bits(&other), first[2]);
    assert_eq!(bits(&run(&mut a, &pos, None, &p(-240.0)).0), first[1]);
}

#[test]
fn a_failed_check_falls_back_to_the_exact_cholesky_solve() {
    let (pos, mesh) = load_obj(&models_dir().join("mixed_faring_hybrid_open.obj"));
    let p = SmoothParams { lambda_factor: -42.0, lambda_border: 0.3, ..Default::default() };
    let mut exact = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (y, _) = run(&mut exact, &pos, None, &SmoothParams { solver: Solver::Cholesky, ..p.clone() });
    let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (x, rep) = run(&mut s, &pos, None, &SmoothParams { family: true, ..p.clone() });
    assert_eq!(rep.solver, "family");
    assert_ne!(bits(&x), bits(&y));
    s.set_family_tolerance(0.0);
    let (x, rep) = run(&mut s, &pos, None, &SmoothParams { family: true, ..p.clone() });
    assert_eq!(rep.solver, "cholesky");
    assert_eq!(bits(&x), bits(&y));
    // More than one iteration: the ordinary path, bit for bit.
    let two = SmoothParams { iterations: 2, solver: Solver::Cholesky, ..p };
    let (x2, rep2) = run(&mut s, &pos, None, &SmoothParams { family: true, ..two.clone() });
    let (y2, _) = run(&mut exact, &pos, None, &two);
    assert_eq!((rep2.iterations, rep2.solver), (2, "cholesky"));
    assert_eq!(bits(&x2), bits(&y2));
}

#[test]
fn a_ladder_snapshot_is_the_ordinary_cholesky_solve() {
    // At λ = 2^(k/2) the window holds the exact solution itself; the reduced solve returns it
    // to rounding.
    let (pos, mesh) = load_obj(&models_dir().join("spot_quadrangulated.obj"));
    let p = SmoothParams { lambda_factor: -8.0, lambda_border: 0.0, use_volume_preserve: false, ..Default::default() };
    let mut s = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let (x, rep) = run(&mut s, &pos, None, &SmoothParams { family: true, ..p.clone() });
    let (y, _) = run(&mut s, &pos, None, &SmoothParams { solver: Solver::Cholesky, ..p });
    assert_eq!(rep.solver, "family");
    let err = max_dist(&x, &y) / bbox_diagonal(&pos);
    assert!(err < 1e-10, "{err:e}");
}

#[test]
fn prepared_snapshots_change_nothing_but_the_cost() {
    let (pos, mesh) = load_obj(&models_dir().join("spot_quadrangulated.obj"));
    let p = |lam: f64| SmoothParams { lambda_factor: lam, family: true, lambda_border: 0.0, ..Default::default() };
    let mut a = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let want = bits(&run(&mut a, &pos, None, &p(-70.0)).0);
    let mut b = Smoother::new(mesh.clone(), Kind::Tqlbo).unwrap();
    let kept = b.prepare_family(&pos, None, &p(0.0), &[-60.0, 0.0, -80.0], &mut no_progress()).unwrap();
    assert!(kept >= 9 && kept == b.family_snapshots());
    assert_eq!(bits(&run(&mut b, &pos, None, &p(-70.0)).0), want);
    assert_eq!(b.family_snapshots(), kept, "λ = −70 lies in the prepared windows");
    let e = b.prepare_family(&pos, None, &p(0.0), &[-1.0, f64::NAN], &mut no_progress()).unwrap_err();
    assert!(e.to_string().contains("lambdas[1]"), "{e}");
}
