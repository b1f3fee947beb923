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
