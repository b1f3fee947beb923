// SPDX-License-Identifier: GPL-3.0-or-later
//! Bad input the core must refuse by name (or survive with finite output), never abort on and
//! never answer with NaN (issue 15): huge n-gons, deform scale factors out of range, coordinates
//! out of the supported range; and a property over random polygon soups.

mod common;

#[allow(unused_imports)]
use common::*;
use tqlbo::algorithms::brush::EnhanceBrush;
use tqlbo::algorithms::smooth::{smooth, SmoothParams, Smoother};
use tqlbo::operators::pattern::MAX_COMPLETE_CORNERS;
use tqlbo::{laplacian, Error, Kind, MassKind, Mesh, Vec3};

/// A fan of `n_tris` triangles around the origin followed by one planar `n`-gon (the disk
/// around it), so the big face is face `n_tris`, not face 0.
fn ngon_mesh(n: usize, n_tris: usize) -> (Vec<Vec3>, Mesh<'static>) {
    let mut pos: Vec<Vec3> = (0..n)
        .map(|i| {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            [t.cos(), t.sin(), 0.0]
        })
        .collect();
    let mut polys: Vec<Vec<u32>> = Vec::new();
    let base = pos.len() as u32;
    pos.push([0.0, 0.0, -0.5]);
    for k in 0..n_tris as u32 {
        pos.push([2.0 + k as f64, 0.0, 0.0]);
        pos.push([2.0 + k as f64, 1.0, 0.0]);
        polys.push(vec![base, base + 1 + 2 * k, base + 2 + 2 * k]);
    }
    polys.push((0..n as u32).collect());
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    (pos, mesh)
}

fn expect_mesh_error<T: std::fmt::Debug>(r: tqlbo::Result<T>, needles: &[&str], what: &str) {
    match r {
        Err(Error::InvalidMesh(m)) => {
            for n in needles {
                assert!(m.contains(n), "{what}: message {m:?} should contain {n:?}");
            }
        }
        other => panic!("{what}: expected InvalidMesh containing {needles:?}, got {other:?}"),
    }
}

#[test]
fn faces_above_the_corner_limit_are_refused_by_every_entry_point_and_the_limit_itself_works() {
    // At the limit: accepted, finite, rows summing to zero.
    let (pos, mesh) = ngon_mesh(MAX_COMPLETE_CORNERS, 2);
    let l = laplacian(&mesh, &pos, Kind::Tqlbo, MassKind::Ring).unwrap();
    assert!(l.values().iter().chain(l.mass()).all(|v| v.is_finite()));
    let area: f64 = l.mass().iter().sum();
    assert!(area > 3.0, "the disk's area is ~π plus two triangles: {area}");
    // One above, and the 12000-gon that aborted the process under a 3 GB address-space limit.
    for n in [MAX_COMPLETE_CORNERS + 1, 12000] {
        let (pos, mesh) = ngon_mesh(n, 2);
        let face = format!("face 2 has {n} corners");
        let limit = format!("at most {MAX_COMPLETE_CORNERS}");
        for kind in Kind::ALL {
            expect_mesh_error(laplacian(&mesh, &pos, kind, MassKind::Ring), &[&face, &limit], &format!("laplacian {kind:?} n={n}"));
        }
        let params = SmoothParams::default();
        expect_mesh_error(smooth(&mesh, &pos, None, Kind::Tqlbo, &params, &mut |_| true), &[&face], "smooth");
        expect_mesh_error(Smoother::new(mesh.clone(), Kind::Cotan).map(|_| ()), &[&face], "Smoother::new");
        expect_mesh_error(EnhanceBrush::new(&mesh, Kind::Tqlbo).map(|_| ()), &[&face], "EnhanceBrush::new");
        let w: Vec<f64> = (0..pos.len()).map(|v| if v < 10 { 1.0 } else { 0.0 }).collect();
        expect_mesh_error(
            tqlbo::algorithms::deform::Binding::new(&mesh, &pos, &w, Default::default()).map(|_| ()),
            &[&face],
            "deform::Binding::new",
        );
        let o = tqlbo::algorithms::skeleton::Options::default();
        expect_mesh_error(tqlbo::algorithms::skeleton::skeleton(&mesh, &pos, &o, &mut |_| true), &[&face], "skeleton");
        let o = tqlbo::algorithms::weights::Options::default();
        let bone = ([[0.0; 3]], [[0.0, 0.0, 1.0]]);
        expect_mesh_error(
            tqlbo::algorithms::weights::skin_weights(&mesh, &pos, &bone.0, &bone.1, &o, &mut |_| true).map(|_| ()),
            &[&face],
            "skin_weights",
        );
    }
}

mod deform_scale_factors {
    use super::*;
    use tqlbo::algorithms::deform::{AnchorMode, Binding, Options, SCALE_FACTOR_RANGE};

    fn setup() -> (Vec<Vec3>, Mesh<'static>, Vec<f64>) {
        let (pos, mesh) = cube_sphere(6, Split::RandomHalf(3));
        let w: Vec<f64> = pos.iter().map(|p| if p[2] > 0.7 || p[2] < -0.7 { 1.0 } else { 0.0 }).collect();
        (pos, mesh, w)
    }

    fn param_error(r: tqlbo::Result<Binding>, name: &str) {
        match r {
            Err(Error::InvalidParameter(m)) => assert!(m.contains(name), "{m:?} should name {name}"),
            Err(e) => panic!("{name}: expected InvalidParameter, got {e:?}"),
            Ok(_) => panic!("{name}: accepted"),
        }
    }

    #[test]
    fn out_of_range_magnitudes_are_refused_by_name() {
        let (pos, mesh, w) = setup();
        let (lo, hi) = SCALE_FACTOR_RANGE;
        for s in [1e160, hi * 1.01, lo * 0.99, 1e-300] {
            let o = Options { anchors: AnchorMode::Soft { strength: s }, ..Options::default() };
            param_error(Binding::new(&mesh, &pos, &w, o), "strength");
        }
        for (anchors, lw) in [(AnchorMode::Hard, 1e300), (AnchorMode::Soft { strength: 1.0 }, 1e300), (AnchorMode::Hard, 1e-300)] {
            param_error(Binding::new(&mesh, &pos, &w, Options { anchors, laplacian_weight: lw, ..Options::default() }), "laplacian_weight");
        }
        let mut big = w.clone();
        big[3] = 1e200;
        param_error(Binding::new(&mesh, &pos, &big, Options::default()), "anchor weight of vertex 3");
    }

    #[test]
    fn the_range_limits_give_finite_positions_or_a_solver_error() {
        let (pos, mesh, w) = setup();
        let (lo, hi) = SCALE_FACTOR_RANGE;
        let lift = |p: Vec3| [p[0], p[1], p[2] + if p[2] > 0.0 { 0.3 } else { 0.0 }];
        let mut weights = vec![w.clone()];
        weights.push(w.iter().map(|&x| x * hi).collect());
        for aw in &weights {
            for anchors in
                [AnchorMode::Hard, AnchorMode::Soft { strength: lo }, AnchorMode::Soft { strength: 1.0 }, AnchorMode::Soft { strength: hi }]
            {
                for lw in [lo, 1.0, hi] {
                    let o = Options { anchors, laplacian_weight: lw, ..Options::default() };
                    let what = format!("{anchors:?} laplacian_weight={lw:e} max weight {:e}", aw.iter().fold(0.0f64, |a, &b| a.max(b)));
                    match Binding::new(&mesh, &pos, aw, o) {
                        Ok(b) => {
                            let t: Vec<Vec3> = b.anchors().iter().map(|&a| lift(pos[a as usize])).collect();
                            match b.solve(&t, 2) {
                                Ok(x) => assert!(x.iter().flatten().all(|c| c.is_finite()), "{what}: non-finite pose"),
                                Err(Error::Solver(_)) => {}
                                Err(e) => panic!("{what}: unexpected {e:?}"),
                            }
                        }
                        Err(Error::Solver(_)) => {}
                        Err(e) => panic!("{what}: unexpected bind error {e:?}"),
                    }
                }
            }
        }
    }
}

mod coordinate_range {
    use super::*;
    use tqlbo::algorithms::brush::{BrushSolver, DabParams, Falloff};
    use tqlbo::algorithms::deform::{Binding, Options};
    use tqlbo::algorithms::skeleton;
    use tqlbo::mesh::{MAX_COORDINATE, MIN_EXTENT};

    /// A mixed tri/quad ellipsoid (3 : 1 : 1), off the origin so that scaling also moves it.
    fn shape() -> (Vec<Vec3>, Mesh<'static>) {
        let (pos, mesh) = cube_sphere(6, Split::RandomHalf(11));
        (pos.iter().map(|p| [3.0 * p[0] + 0.5, p[1] - 0.25, p[2] + 0.125]).collect(), mesh)
    }

    fn scaled(pos: &[Vec3], s: f64) -> Vec<Vec3> {
        pos.iter().map(|p| [p[0] * s, p[1] * s, p[2] * s]).collect()
    }

    /// Largest difference between `a` scaled back by `1/s` and `b`, relative to `b`'s size.
    fn rel_diff(a: &[Vec3], s: f64, b: &[Vec3]) -> f64 {
        let size = b.iter().flatten().fold(0.0f64, |m, c| m.max(c.abs()));
        a.iter().zip(b).flat_map(|(p, q)| (0..3).map(move |k| (p[k] / s - q[k]).abs())).fold(0.0, f64::max) / size
    }

    fn anchors(pos: &[Vec3]) -> Vec<f64> {
        let xmax = pos.iter().fold(f64::MIN, |m, p| m.max(p[0]));
        let xmin = pos.iter().fold(f64::MAX, |m, p| m.min(p[0]));
        pos.iter().map(|p| if p[0] > xmax - 0.15 * (xmax - xmin) || p[0] < xmin + 0.15 * (xmax - xmin) { 1.0 } else { 0.0 }).collect()
    }

    /// Each entry point on positions scaled by `s`, its outputs scaled back by `1/s`.
    fn run_all(pos: &[Vec3], mesh: &Mesh, s: f64) -> Vec<(&'static str, tqlbo::Result<Vec<Vec3>>)> {
        let p = scaled(pos, s);
        let mut out = Vec::new();
        let lap = laplacian(mesh, &p, Kind::Tqlbo, MassKind::Ring).map(|l| {
            // Stiffness is scale-free, the mass scales with s²: compare C and M / s² (as points).
            let mut v: Vec<Vec3> = l.values().iter().map(|&c| [c * s, 0.0, 0.0]).collect();
            v.extend(l.mass().iter().map(|&m| [m / s, 0.0, 0.0]));
            v
        });
        out.push(("laplacian", lap));
        let params = SmoothParams { lambda_factor: 2.0, iterations: 2, ..SmoothParams::default() };
        out.push(("smooth", smooth(mesh, &p, None, Kind::Tqlbo, &params, &mut |_| true).map(|(x, _)| x)));
        let w = anchors(pos);
        let deform = Binding::new(mesh, &p, &w, Options::default()).and_then(|b| {
            let t: Vec<Vec3> =
                b.anchors().iter().map(|&a| p[a as usize]).map(|q| if q[0] > 0.5 * s { [q[0], q[1] + 0.7 * s, q[2]] } else { q }).collect();
            b.solve(&t, 3)
        });
        out.push(("deform", deform));
        let brush = EnhanceBrush::new(mesh, Kind::Tqlbo).and_then(|mut b| {
            let dp = DabParams { radius: 1.2 * s, strength: -5.0, falloff: Falloff::Smooth, solver: BrushSolver::Cholesky };
            b.dab(&p, &[p[7]], &dp).map(|d| d.positions)
        });
        out.push(("brush", brush));
        let sk = skeleton::skeleton(mesh, &p, &skeleton::Options::default(), &mut |_| true).map(|k| {
            let mut v = k.nodes.clone();
            v.extend(k.contracted);
            v
        });
        out.push(("skeleton", sk));
        // Weights are scale-free: compare them as points of size s.
        let (heads, tails) = ([[-2.0 * s, 0.0, 0.0], [0.5 * s, 0.0, 0.0]], [[0.5 * s, 0.0, 0.0], [3.0 * s, 0.0, 0.0]]);
        let wt = tqlbo::algorithms::weights::skin_weights(mesh, &p, &heads, &tails, &Default::default(), &mut |_| true)
            .map(|w| w.values.iter().map(|&v| [v as f64 * s, 0.0, 0.0]).collect());
        out.push(("skin_weights", wt));
        out
    }

    #[test]
    fn coordinates_beyond_the_range_are_refused_never_nan_never_silently_wrong() {
        let (pos, mesh) = shape();
        for s in [1e80, 1e-80, 1e61, 1e-62] {
            for (name, r) in run_all(&pos, &mesh, s) {
                match r {
                    Err(Error::InvalidMesh(m)) => {
                        assert!(m.contains("range"), "{name} ×{s:e}: {m:?} should say the coordinates are out of range")
                    }
                    other => panic!("{name} ×{s:e}: expected a range error, got {:?}", other.map(|x| x.len())),
                }
            }
        }
        // The limits themselves are accepted by the check (one vertex at MAX_COORDINATE, a box of MIN_EXTENT).
        let mut p = pos.clone();
        p[0] = [MAX_COORDINATE, 0.0, 0.0];
        assert!(tqlbo::mesh::check_geometry(&mesh, &p).is_ok());
        let tiny = scaled(&pos, 1.01 * MIN_EXTENT / tqlbo::geometry::bbox_diagonal(&pos));
        assert!(tqlbo::mesh::check_geometry(&mesh, &tiny).is_ok());
        // A single point (diagonal 0) is a degenerate mesh, not a range error.
        let point = vec![[1e-70, 0.0, 0.0]; pos.len()];
        assert!(tqlbo::mesh::check_geometry(&mesh, &point).is_ok());
    }

    #[test]
    fn far_inside_the_range_results_scale_exactly() {
        let (pos, mesh) = shape();
        let reference: Vec<(&str, Vec<Vec3>)> = run_all(&pos, &mesh, 1.0).into_iter().map(|(n, r)| (n, r.unwrap())).collect();
        for s in [1e30, 1e-30] {
            for ((name, r), (_, want)) in run_all(&pos, &mesh, s).into_iter().zip(&reference) {
                let got = r.unwrap_or_else(|e| panic!("{name} ×{s:e}: {e}"));
                assert_eq!(got.len(), want.len(), "{name} ×{s:e}");
                assert!(got.iter().flatten().all(|c| c.is_finite()), "{name} ×{s:e}: non-finite output");
                let d = rel_diff(&got, s, want);
                assert!(d < 1e-9, "{name} ×{s:e}: differs from the unscaled result by {d:e} (relative)");
            }
        }
    }
}

mod accepted_input_gives_finite_output {
    use super::*;
    use proptest::prelude::*;

    /// Random polygon soups: faces of 3–8 distinct corners over few vertices (non-manifold fans,
    /// duplicated faces, loose vertices, degenerate faces), with coordinates from ordinary to
    /// beyond the supported range, collapsed axes and coincident points.
    fn soup() -> impl Strategy<Value = (Vec<Vec3>, Vec<Vec<u32>>)> {
        (3usize..30).prop_flat_map(|n| {
            let coord = prop_oneof![
                6 => -10.0f64..10.0,
                1 => Just(0.0),
                1 => Just(1.0),
                1 => -1e-40f64..1e-40,
                1 => -1e50f64..1e50,
                1 => -1e70f64..1e70,
                1 => -1e150f64..1e150,
            ];
            let pos = proptest::collection::vec([coord.clone(), coord.clone(), coord], n);
            let face = proptest::collection::vec(0..n as u32, 3..=n.min(8)).prop_map(|mut f| {
                f.sort_unstable();
                f.dedup();
                f
            });
            (pos, proptest::collection::vec(face.prop_filter("3 distinct corners", |f| f.len() >= 3), 0..25))
        })
    }

    fn params() -> impl Strategy<Value = SmoothParams> {
        (
            prop_oneof![Just(1.0f64), Just(-1.0), -50.0f64..50.0, Just(1e6), Just(-1e6)],
            prop_oneof![Just(0.0f64), -5.0f64..5.0],
            1usize..4,
            any::<bool>(),
            any::<bool>(),
        )
            .prop_map(|(lambda_factor, lambda_border, iterations, use_normalized, use_volume_preserve)| SmoothParams {
                lambda_factor,
                lambda_border,
                iterations,
                use_normalized,
                use_volume_preserve,
                ..SmoothParams::default()
            })
    }

    fn finite(p: &[Vec3]) -> bool {
        p.iter().flatten().all(|c| c.is_finite())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]
        #[test]
        fn smooth_and_the_laplacian_are_finite_or_refused((pos, faces) in soup(), p in params(), kind_i in 0usize..4) {
            let mesh = Mesh::from_polygons(pos.len(), &faces).unwrap();
            let kind = Kind::ALL[kind_i];
            match laplacian(&mesh, &pos, kind, MassKind::Ring) {
                Ok(l) => {
                    prop_assert!(l.values().iter().chain(l.mass()).all(|x| x.is_finite()), "{kind:?}: non-finite operator");
                    prop_assert!(l.normalized_values().unwrap().iter().all(|x| x.is_finite()));
                }
                Err(Error::InvalidMesh(m)) => prop_assert!(m.contains("range"), "unexpected refusal: {m}"),
                Err(e) => prop_assert!(false, "laplacian: unexpected error {e:?}"),
            }
            match smooth(&mesh, &pos, None, kind, &p, &mut |_| true) {
                Ok((x, _)) => prop_assert!(finite(&x), "{kind:?} {p:?}: smooth returned a non-finite position"),
                Err(Error::InvalidMesh(m)) => prop_assert!(m.contains("range") || m.contains("no faces"), "unexpected refusal: {m}"),
                Err(Error::InvalidParameter(_)) | Err(Error::Solver(_)) => {}
                Err(e) => prop_assert!(false, "smooth: unexpected error {e:?}"),
            }
            // Skinning weights: every vertex weighted (rows ≥ 0 summing to 1), or a range refusal.
            let (lo, hi) = tqlbo::geometry::bbox(&pos);
            let o = tqlbo::algorithms::weights::Options { kind, ..Default::default() };
            match tqlbo::algorithms::weights::skin_weights(&mesh, &pos, &[lo, hi], &[hi, lo], &o, &mut |_| true) {
                Ok(w) => {
                    for row in w.values.chunks(2) {
                        let s = row[0] as f64 + row[1] as f64;
                        prop_assert!(row.iter().all(|&v| v >= 0.0) && (s - 1.0).abs() <= 1e-6, "{kind:?}: weights {row:?}");
                    }
                }
                Err(Error::InvalidMesh(m)) => prop_assert!(m.contains("range") || m.contains("no vertices"), "unexpected refusal: {m}"),
                Err(Error::InvalidParameter(m)) => prop_assert!(m.contains("bone"), "unexpected refusal: {m}"),
                Err(e) => prop_assert!(false, "skin_weights: unexpected error {e:?}"),
            }
        }
    }
}
