// SPDX-License-Identifier: GPL-3.0-or-later
//! Laplacian deformation (thesis ch. 5): invariants that must hold exactly (translation, the
//! unchanged pose), the rigid-rotation fixed point of the rotation iterations, the cactus bend
//! of thesis Fig. 5-5 against linear interpolation, the two rotation estimators compared, the
//! QR fallback, soft anchors, degenerate and loose vertices, and every error message.

mod common;

use common::*;
use tqlbo::algorithms::deform::*;
use tqlbo::geometry::{add, bbox_diagonal, norm, sub};
use tqlbo::{laplacian, Error, Kind, MassKind, Mesh, Vec3};

/// Rotation about a pivot.
fn rotate_about(r: &M3, pivot: Vec3, p: Vec3) -> Vec3 {
    add(pivot, apply(r, sub(p, pivot)))
}

fn centroid(p: &[Vec3]) -> Vec3 {
    let mut c = [0.0; 3];
    for q in p {
        c = add(c, *q);
    }
    [c[0] / p.len() as f64, c[1] / p.len() as f64, c[2] / p.len() as f64]
}

fn targets(b: &Binding, f: impl Fn(Vec3) -> Vec3) -> Vec<Vec3> {
    b.anchors().iter().map(|&a| f(b.rest_positions()[a as usize])).collect()
}

fn model(name: &str) -> (Vec<Vec3>, Mesh<'static>) {
    load_obj(&models_dir().join(name))
}

/// The closed and open real models the invariants run on, with a long axis for anchor caps.
fn invariant_models() -> Vec<(&'static str, usize)> {
    vec![
        ("cactus.obj", 1),
        ("spot_quadrangulated.obj", 1),
        ("mixed_faring_hybrid_open.obj", 0),
        ("hand_lowres_open.obj", 1),
        ("penguin_control_mesh.obj", 1),
    ]
}

/// The Laplacian energy (this file's subject; the default energy is ARAP, tests/arap.rs).
fn laplacian_options() -> Options {
    Options { energy: Energy::Laplacian, ..Options::default() }
}

fn hard(rotation: Rotation) -> Options {
    Options { rotation, ..laplacian_options() }
}

fn soft(rotation: Rotation) -> Options {
    Options { rotation, anchors: AnchorMode::Soft { strength: 1.0 }, ..laplacian_options() }
}

#[test]
fn translating_all_anchors_translates_the_mesh_exactly() {
    let t = [0.37, -1.25, 2.5];
    for (name, axis) in invariant_models() {
        let (pos, mesh) = model(name);
        let diag = bbox_diagonal(&pos);
        let w = end_caps(&pos, axis, 0.1);
        for opts in [hard(Rotation::BestFit), soft(Rotation::BestFit), hard(Rotation::TangentEdge), soft(Rotation::TangentEdge)] {
            let b = Binding::new(&mesh, &pos, &w, opts).unwrap();
            let moved = b.solve(&targets(&b, |p| add(p, t)), 3).unwrap();
            let expect: Vec<Vec3> = pos.iter().map(|p| add(*p, t)).collect();
            let err = max_dist(&moved, &expect);
            assert!(err <= 1e-9 * diag, "{name} {opts:?}: translation off by {err:e} (diag {diag})");
        }
    }
}

#[test]
fn unmoved_anchors_leave_the_mesh_unchanged() {
    for (name, axis) in invariant_models() {
        let (pos, mesh) = model(name);
        let diag = bbox_diagonal(&pos);
        let w = end_caps(&pos, axis, 0.15);
        for opts in [hard(Rotation::BestFit), soft(Rotation::BestFit), hard(Rotation::TangentEdge), soft(Rotation::TangentEdge)] {
            let b = Binding::new(&mesh, &pos, &w, opts).unwrap();
            let same = b.solve(&targets(&b, |p| p), 4).unwrap();
            let err = max_dist(&same, &pos);
            assert!(err <= 1e-9 * diag, "{name} {opts:?}: rest pose moved by {err:e}");
        }
    }
}

/// Max distance to the rigidly rotated mesh (relative to the diagonal) after `iterations`.
fn rigid_rotation_error(
    name: &str,
    axis: usize,
    estimator: Rotation,
    accelerate: bool,
    guidance: bool,
    angle: f64,
    iterations: usize,
) -> f64 {
    let (pos, mesh) = model(name);
    let diag = bbox_diagonal(&pos);
    let w = end_caps(&pos, axis, 0.1);
    let c = centroid(&pos);
    let r = rotation([0.3, 0.2, 1.0], angle);
    let b = Binding::new(&mesh, &pos, &w, Options { accelerate, guidance, ..hard(estimator) }).unwrap();
    let x = b.solve(&targets(&b, |p| rotate_about(&r, c, p)), iterations).unwrap();
    let expect: Vec<Vec3> = pos.iter().map(|p| rotate_about(&r, c, *p)).collect();
    max_dist(&x, &expect) / diag
}

#[test]
fn rotating_all_anchors_rotates_the_mesh() {
    // With rotation guidance (default) the rigid fit of the anchor groups starts the
    // iterations at the answer: exact on every model and angle, also on the open meshes.
    for (name, axis) in invariant_models() {
        for angle in [0.5, 1.2, 2.5] {
            for est in [Rotation::BestFit, Rotation::TangentEdge] {
                let err = rigid_rotation_error(name, axis, est, true, true, angle, 2);
                assert!(err <= 1e-9, "{name} {est:?} {angle} rad: {err:e} of the diagonal");
            }
        }
    }
    // Without guidance the rotation iterations themselves must get there (closed models):
    // Anderson acceleration brings 16 iterations to ≤ 1e-3, plain iterations are far slower.
    for name in ["cactus.obj", "spot_quadrangulated.obj"] {
        for est in [Rotation::BestFit, Rotation::TangentEdge] {
            let plain = rigid_rotation_error(name, 1, est, false, false, 1.2, 16);
            let fast = rigid_rotation_error(name, 1, est, true, false, 1.2, 16);
            let first = rigid_rotation_error(name, 1, est, true, false, 1.2, 0);
            assert!(first > 0.1, "{name}: the unrotated first solve should be far off ({first:e})");
            assert!(fast <= 1e-3, "{name} {est:?}: {fast:e} of the diagonal after 16 accelerated iterations");
            assert!(fast < 0.1 * plain, "{name} {est:?}: acceleration {fast:e} vs plain {plain:e}");
        }
    }
}

/// Cactus of thesis Fig. 5-5: the right arm's upper part is turned 70° to the right about its
/// elbow; the trunk's ends and the left arm's tip stay. Returns (positions, mesh, weights,
/// moved-flags, pivot, rotation).
fn cactus_bend() -> (Vec<Vec3>, Mesh<'static>, Vec<f64>, Vec<bool>, Vec3, M3) {
    let (pos, mesh) = model("cactus.obj");
    let mut w = vec![0.0; pos.len()];
    let mut moved = vec![false; pos.len()];
    for (v, p) in pos.iter().enumerate() {
        let right_arm = p[0] > 0.24 && p[1] > 0.2;
        let fixed = p[1] < -0.5 || (p[1] > 0.35 && p[0].abs() < 0.12) || (p[0] < -0.24 && p[1] > 0.2);
        if right_arm || fixed {
            w[v] = 1.0;
        }
        moved[v] = right_arm;
    }
    let pivot = [0.27, 0.0, 0.0];
    let r = rotation([0.0, 0.0, 1.0], -70f64.to_radians());
    (pos, mesh, w, moved, pivot, r)
}

/// Mean relative change of the differential-coordinate magnitudes `|C(x) x|` (operator
/// re-assembled on the deformed mesh) over the free vertices.
fn delta_magnitude_error(mesh: &Mesh, rest: &[Vec3], x: &[Vec3], free: &[bool]) -> f64 {
    let mag = |p: &[Vec3]| {
        let l = laplacian(mesh, p, Kind::Tqlbo, MassKind::Ring).unwrap();
        let mut d = vec![[0.0; 3]; p.len()];
        l.mul_points(p, &mut d);
        d.iter().map(|v| norm(*v)).collect::<Vec<f64>>()
    };
    let (a, b) = (mag(rest), mag(x));
    let (mut num, mut den) = (0.0, 0.0);
    for v in 0..rest.len() {
        if free[v] {
            num += (b[v] - a[v]).abs();
            den += a[v];
        }
    }
    num / den
}

/// Linear interpolation of the arm's rigid motion: weight d_fixed / (d_fixed + d_moved) by
/// distance to the nearest fixed and moved anchor (the "basic interpolation" of Fig. 5-5 b).
fn linear_interpolation(pos: &[Vec3], w: &[f64], moved: &[bool], pivot: Vec3, r: &M3) -> Vec<Vec3> {
    let nearest = |p: Vec3, set: bool| {
        (0..pos.len()).filter(|&v| w[v] > 0.0 && moved[v] == set).map(|v| norm(sub(pos[v], p))).fold(f64::INFINITY, f64::min)
    };
    pos.iter()
        .enumerate()
        .map(|(v, &p)| {
            let t = if w[v] > 0.0 {
                if moved[v] {
                    1.0
                } else {
                    0.0
                }
            } else {
                let (df, dm) = (nearest(p, false), nearest(p, true));
                df / (df + dm)
            };
            add(p, tqlbo::geometry::scale(sub(rotate_about(r, pivot, p), p), t))
        })
        .collect()
}

/// Mean absolute change of the face-corner angles (radians) over faces touching a free vertex.
fn angle_distortion(mesh: &Mesh, rest: &[Vec3], x: &[Vec3], free: &[bool]) -> f64 {
    let angle = |p: &[Vec3], a: u32, b: u32, c: u32| {
        let (u, v) = (sub(p[a as usize], p[b as usize]), sub(p[c as usize], p[b as usize]));
        (tqlbo::geometry::dot(u, v) / (norm(u) * norm(v))).clamp(-1.0, 1.0).acos()
    };
    let (mut s, mut k) = (0.0, 0usize);
    for f in mesh.faces() {
        if !f.iter().any(|&v| free[v as usize]) {
            continue;
        }
        let n = f.len();
        for i in 0..n {
            let (a, b, c) = (f[(i + n - 1) % n], f[i], f[(i + 1) % n]);
            s += (angle(x, a, b, c) - angle(rest, a, b, c)).abs();
            k += 1;
        }
    }
    s / k as f64
}

fn bend_targets(b: &Binding, pos: &[Vec3], moved: &[bool], pivot: Vec3, r: &M3) -> Vec<Vec3> {
    b.anchors().iter().map(|&a| if moved[a as usize] { rotate_about(r, pivot, pos[a as usize]) } else { pos[a as usize] }).collect()
}

#[test]
fn cactus_bend_keeps_differential_coordinates_far_better_than_linear_interpolation() {
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    assert!(moved.iter().filter(|&&m| m).count() > 40 && free.iter().filter(|&&f| f).count() > 300);
    let lin = linear_interpolation(&pos, &w, &moved, pivot, &r);
    let b = Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap();
    let ours = b.solve(&bend_targets(&b, &pos, &moved, pivot, &r), 4).unwrap();
    let (d_lin, d_ours) = (delta_magnitude_error(&mesh, &pos, &lin, &free), delta_magnitude_error(&mesh, &pos, &ours, &free));
    let (a_lin, a_ours) = (angle_distortion(&mesh, &pos, &lin, &free), angle_distortion(&mesh, &pos, &ours, &free));
    println!("cactus 70°: |δ| change linear {d_lin:.4} ours {d_ours:.4}; corner angles linear {a_lin:.4} ours {a_ours:.4} rad");
    // Measured: 0.386 vs 0.056 and 0.203 vs 0.019 rad.
    assert!(d_ours < 0.25 * d_lin, "|δ| change: ours {d_ours} vs linear {d_lin}");
    assert!(a_ours < 0.25 * a_lin, "angles: ours {a_ours} vs linear {a_lin}");
    // The rotations matter: without them the bend keeps δ fixed in world space.
    let none = Binding::new(&mesh, &pos, &w, hard(Rotation::None)).unwrap();
    let d_none = delta_magnitude_error(&mesh, &pos, &none.solve(&bend_targets(&none, &pos, &moved, pivot, &r), 4).unwrap(), &free);
    assert!(d_ours < 0.7 * d_none, "rotated δ {d_ours} vs fixed δ {d_none}");
    // Hard anchors land exactly on their targets.
    for (&a, t) in b.anchors().iter().zip(&bend_targets(&b, &pos, &moved, pivot, &r)) {
        assert_eq!(ours[a as usize], *t);
    }
}

/// The numbers behind the default estimator (docs/deform.md): the two are within ~1 % on a
/// clean bend and on rigid rotations; the best fit is clearly better where one edge is a poor
/// witness of the ring's rotation — a noisy mesh and a strongly sheared in-plane bend.
#[test]
fn rotation_estimators_compared() {
    let row = |label: &str, te: f64, bf: f64| println!("{label:<44} tangent_edge {te:.4}  best_fit {bf:.4}");
    // Clean cactus bend, 8 iterations.
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    let bend = |pos: &[Vec3], est: Rotation, metric: &dyn Fn(&[Vec3]) -> f64| {
        let b = Binding::new(&mesh, pos, &w, hard(est)).unwrap();
        metric(&b.solve(&bend_targets(&b, pos, &moved, pivot, &r), 8).unwrap())
    };
    let d = |est| bend(&pos, est, &|x| delta_magnitude_error(&mesh, &pos, x, &free));
    let (te, bf) = (d(Rotation::TangentEdge), d(Rotation::BestFit));
    row("cactus bend 70°, |δ| change", te, bf);
    assert!((te - bf).abs() < 0.05 * te.max(bf), "clean bend: {te} vs {bf}");
    // Noisy cactus (every coordinate jittered by up to 2 % of the height).
    let mut rng = Rng::new(5);
    let noisy: Vec<Vec3> = pos
        .iter()
        .map(|p| [p[0] + 0.02 * rng.range(-1.0, 1.0), p[1] + 0.02 * rng.range(-1.0, 1.0), p[2] + 0.02 * rng.range(-1.0, 1.0)])
        .collect();
    let d = |est| bend(&noisy, est, &|x| delta_magnitude_error(&mesh, &noisy, x, &free));
    let (te, bf) = (d(Rotation::TangentEdge), d(Rotation::BestFit));
    row("noisy cactus bend 70°, |δ| change", te, bf);
    assert!(bf < te, "noisy bend: best fit {bf} vs tangent edge {te}");
    // Mixed polygon patch, far side turned 60° in its own plane.
    let (pos, mesh) = model("mixed_faring_hybrid_open.obj");
    let w: Vec<f64> = pos.iter().map(|p| if p[0] < 0.0 || p[0] > 3.0 { 1.0 } else { 0.0 }).collect();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    let r = rotation([0.0, 0.0, 1.0], 60f64.to_radians());
    let a = |est| {
        let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
        let t = targets(&b, |p| if p[0] > 3.0 { rotate_about(&r, [3.0, 1.5, 0.0], p) } else { p });
        angle_distortion(&mesh, &pos, &b.solve(&t, 8).unwrap(), &free)
    };
    let (te, bf) = (a(Rotation::TangentEdge), a(Rotation::BestFit));
    row("polygon patch in-plane bend 60°, angles (rad)", te, bf);
    assert!(bf < 0.95 * te, "in-plane bend: best fit {bf} vs tangent edge {te}");
    // Rigid rotation, no guidance, 8 and 16 accelerated iterations (relative to the diagonal).
    for it in [8, 16] {
        let te = rigid_rotation_error("cactus.obj", 1, Rotation::TangentEdge, true, false, 1.2, it);
        let bf = rigid_rotation_error("cactus.obj", 1, Rotation::BestFit, true, false, 1.2, it);
        row(&format!("cactus rigid 69°, no guidance, {it} iterations"), te, bf);
        assert!(bf < 2.0 * te && te < 2.0 * bf);
    }
}

#[test]
fn errors_are_clear_and_nothing_is_factored() {
    let (pos, mesh) = model("cactus.obj");
    let n = pos.len();
    let msg = |e: Error| e.to_string();
    let e = Binding::new(&mesh, &pos, &vec![0.0; n], laplacian_options()).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)) && msg(e.clone()).contains("no anchors"), "{e}");
    let e = Binding::new(&mesh, &pos, &vec![1.0; n], laplacian_options()).unwrap_err();
    assert!(msg(e.clone()).contains("every vertex") && msg(e.clone()).contains("620 anchors"), "{e}");
    let e = Binding::new(&mesh, &pos, &[1.0; 3], laplacian_options()).unwrap_err();
    assert!(msg(e.clone()).contains("3 anchor weights") && msg(e).contains("620 vertices"));
    let mut w = vec![0.0; n];
    w[0] = f64::NAN;
    assert!(msg(Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap_err()).contains("vertex 0"));
    w[0] = 1.0;
    let e = Binding::new(&mesh, &pos, &w, Options { anchors: AnchorMode::Soft { strength: -1.0 }, ..laplacian_options() }).unwrap_err();
    assert!(msg(e).contains("strength"));
    let e = Binding::new(&mesh, &pos, &w, Options { laplacian_weight: f64::INFINITY, ..laplacian_options() }).unwrap_err();
    assert!(msg(e).contains("laplacian_weight"));

    // Two components, anchors on one only.
    let (p1, m1) = model("spot_control_mesh.obj");
    let (p2, m2) = model("penguin_control_mesh.obj");
    let mut both = p1.clone();
    both.extend(p2.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    let off = p1.len() as u32;
    let mut polys: Vec<Vec<u32>> = m1.faces().map(|f| f.to_vec()).collect();
    polys.extend(m2.faces().map(|f| f.iter().map(|&v| v + off).collect::<Vec<u32>>()));
    let two = Mesh::from_polygons(both.len(), &polys).unwrap();
    let w: Vec<f64> = (0..both.len()).map(|v| if v < 10 { 1.0 } else { 0.0 }).collect();
    let e = Binding::new(&two, &both, &w, laplacian_options()).unwrap_err();
    let text = msg(e);
    assert!(text.contains("201 vertices") && text.contains(&format!("vertex {off}")) && text.contains("no anchor"), "{text}");
    // With an anchor on each part it binds.
    let w: Vec<f64> = (0..both.len()).map(|v| if v < 10 || v == off as usize { 1.0 } else { 0.0 }).collect();
    Binding::new(&two, &both, &w, laplacian_options()).unwrap();

    // Bad solve input.
    let w = end_caps(&pos, 1, 0.1);
    let b = Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap();
    let na = b.anchors().len();
    assert!(msg(b.solve(&vec![[0.0; 3]; na - 1], 1).unwrap_err()).contains(&format!("for {na} anchors")));
    let mut t = targets(&b, |p| p);
    t[3][1] = f64::NAN;
    assert!(msg(b.solve(&t, 1).unwrap_err()).contains("non-finite"));
    assert!(b.solve_from(&targets(&b, |p| p), 1, Some(&pos[..5])).is_err());
}

#[test]
fn topology_changes_are_detected_with_counts_and_hash() {
    let (pos, mesh) = model("cactus.obj");
    let b = Binding::new(&mesh, &pos, &end_caps(&pos, 1, 0.1), laplacian_options()).unwrap();
    b.check_topology(&mesh).unwrap();
    // Same counts, different faces: one triangle's corners rotated (Blender's vertex and edge
    // counts would not notice).
    let mut polys: Vec<Vec<u32>> = mesh.faces().map(|f| f.to_vec()).collect();
    polys[7].rotate_left(1);
    let same_counts = Mesh::from_polygons(pos.len(), &polys).unwrap();
    let e = b.check_topology(&same_counts).unwrap_err().to_string();
    assert!(e.contains("same counts (620 vertices, 1236 faces, 3708 corners)") && e.contains("hash"), "{e}");
    // A face removed and a vertex added.
    polys.pop();
    let fewer = Mesh::from_polygons(pos.len() + 1, &polys).unwrap();
    let e = b.check_topology(&fewer).unwrap_err().to_string();
    assert!(e.contains("vertices 620 → 621") && e.contains("faces 1236 → 1235") && e.contains("corners 3708 → 3705"), "{e}");
}

#[test]
fn qr_matches_cholesky_and_catches_ill_conditioned_systems() {
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let diag = bbox_diagonal(&pos);
    let ch = Binding::new(&mesh, &pos, &w, Options { solver: SolverChoice::Cholesky, ..laplacian_options() }).unwrap();
    let qr = Binding::new(&mesh, &pos, &w, Options { solver: SolverChoice::Qr, ..laplacian_options() }).unwrap();
    assert_eq!(ch.info().method, Method::Cholesky);
    assert_eq!(qr.info().method, Method::Qr);
    assert!(ch.info().check_error < 1e-9, "{:?}", ch.info());
    let t = bend_targets(&ch, &pos, &moved, pivot, &r);
    let (a, b) = (ch.solve(&t, 3).unwrap(), qr.solve(&t, 3).unwrap());
    assert!(max_dist(&a, &b) <= 1e-9 * diag, "QR and Cholesky differ by {:e}", max_dist(&a, &b));
    // Soft anchors of negligible strength: the normal equations lose all precision (the check
    // solve fails), so Auto falls back to QR, which still reproduces the rest pose.
    let weak = Binding::new(&mesh, &pos, &w, Options { anchors: AnchorMode::Soft { strength: 1e-9 }, ..laplacian_options() }).unwrap();
    assert_eq!(weak.info().method, Method::Qr, "{:?}", weak.info());
    assert!(weak.info().check_error > ACCURACY_LIMIT);
    let same = weak.solve(&targets(&weak, |p| p), 2).unwrap();
    assert!(max_dist(&same, &pos) <= 1e-9 * diag);
}

#[test]
fn soft_anchors_approach_hard_ones_as_they_stiffen() {
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let diag = bbox_diagonal(&pos);
    let hard_b = Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap();
    let t = bend_targets(&hard_b, &pos, &moved, pivot, &r);
    let x_hard = hard_b.solve(&t, 3).unwrap();
    let mut last = f64::INFINITY;
    for strength in [1.0, 10.0, 1000.0] {
        let b = Binding::new(&mesh, &pos, &w, Options { anchors: AnchorMode::Soft { strength }, ..laplacian_options() }).unwrap();
        let x = b.solve(&t, 3).unwrap();
        let miss = b.anchors().iter().zip(&t).map(|(&a, c)| norm(sub(x[a as usize], *c))).fold(0.0, f64::max) / diag;
        let gap = max_dist(&x, &x_hard) / diag;
        println!("soft strength {strength}: anchors miss by {miss:.2e}, differs from hard by {gap:.2e}");
        assert!(gap < last, "strength {strength}: {gap} not below {last}");
        last = gap;
        if strength == 1.0 {
            assert!(miss > 1e-4, "soft anchors should give way a little ({miss})");
        }
    }
    assert!(last < 1e-3, "stiff soft anchors still {last} away from hard ones");
}

#[test]
fn loose_and_degenerate_vertices() {
    let (mut pos, mesh) = model("cactus.obj");
    let n = pos.len() as u32;
    let mut polys: Vec<Vec<u32>> = mesh.faces().map(|f| f.to_vec()).collect();
    // A loose vertex, and a vertex whose only face is a zero-area sliver on an existing edge.
    pos.push([5.0, 5.0, 5.0]);
    let (a, b) = (polys[0][0], polys[0][1]);
    let mid = {
        let (p, q) = (pos[a as usize], pos[b as usize]);
        [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1]), 0.5 * (p[2] + q[2])]
    };
    pos.push(mid);
    polys.push(vec![a, b, n + 1]);
    let mesh = Mesh::from_polygons(pos.len(), &polys).unwrap();
    let w = end_caps(&pos[..n as usize], 1, 0.1).into_iter().chain([0.0, 0.0]).collect::<Vec<f64>>();
    let bnd = Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap();
    let t = targets(&bnd, |p| add(p, [0.0, 0.0, 0.1]));
    let shift: Vec<Vec3> = t.to_vec();
    let mut t2 = shift.clone();
    // Move only the upper cap to make the displacement non-uniform.
    for (i, &av) in bnd.anchors().iter().enumerate() {
        if pos[av as usize][1] < 0.0 {
            t2[i] = pos[av as usize];
        }
    }
    let x = bnd.solve(&t2, 2).unwrap();
    assert_eq!(x[n as usize], [5.0, 5.0, 5.0], "the loose vertex moved");
    let da = sub(x[a as usize], pos[a as usize]);
    let db = sub(x[b as usize], pos[b as usize]);
    let expect = add(pos[n as usize + 1], [0.5 * (da[0] + db[0]), 0.5 * (da[1] + db[1]), 0.5 * (da[2] + db[2])]);
    assert!(norm(sub(x[n as usize + 1], expect)) < 1e-12, "the sliver vertex does not follow its neighbours");
    assert!(x.iter().all(|p| p.iter().all(|c| c.is_finite())));
}

#[test]
fn warm_started_single_iterations_converge_like_many() {
    // An interactive session re-solves once per update, starting from the previous pose.
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let diag = bbox_diagonal(&pos);
    let b = Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap();
    let t = bend_targets(&b, &pos, &moved, pivot, &r);
    let reference = b.solve(&t, 40).unwrap();
    let mut x = b.solve(&t, 0).unwrap();
    let first = max_dist(&x, &reference) / diag;
    for _ in 0..12 {
        x = b.solve_from(&t, 0, Some(&x)).unwrap();
    }
    let last = max_dist(&x, &reference) / diag;
    println!("warm start: {first:.2e} after the first solve, {last:.2e} after 12 more single solves");
    assert!(last < 2e-3 && last < 0.1 * first, "{first} → {last}");
}

#[test]
fn every_operator_kind_and_row_weighting_binds_and_keeps_the_invariants() {
    let (pos, mesh) = model("mixed_faring_hybrid_open.obj");
    let diag = bbox_diagonal(&pos);
    let w = end_caps(&pos, 0, 0.15);
    for kind in Kind::ALL {
        for weighting in [RowWeighting::Stiffness, RowWeighting::Area] {
            let b = Binding::new(&mesh, &pos, &w, Options { kind, weighting, ..laplacian_options() }).unwrap();
            let same = b.solve(&targets(&b, |p| p), 2).unwrap();
            let moved = b.solve(&targets(&b, |p| add(p, [1.0, 2.0, 3.0])), 2).unwrap();
            let expect: Vec<Vec3> = pos.iter().map(|p| add(*p, [1.0, 2.0, 3.0])).collect();
            assert!(max_dist(&same, &pos) <= 1e-9 * diag, "{kind:?} {weighting:?}");
            assert!(max_dist(&moved, &expect) <= 1e-9 * diag, "{kind:?} {weighting:?}");
            // A real pose: the upper cap lifted; the result is finite and moves the middle.
            let x = b.solve(&targets(&b, |p| if p[0] > 2.0 { add(p, [0.0, 0.0, 1.0]) } else { p }), 2).unwrap();
            assert!(x.iter().all(|p| p.iter().all(|c| c.is_finite())));
            let mid = pos.iter().position(|p| (p[0] - 1.5).abs() < 0.1).unwrap();
            assert!(x[mid][2] - pos[mid][2] > 0.05, "{kind:?} {weighting:?}: the middle did not follow");
        }
    }
}

#[test]
fn binding_is_shared_across_threads() {
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let b = std::sync::Arc::new(Binding::new(&mesh, &pos, &w, laplacian_options()).unwrap());
    let t = bend_targets(&b, &pos, &moved, pivot, &r);
    let serial = b.solve(&t, 2).unwrap();
    let handles: Vec<_> = (0..3)
        .map(|_| {
            let (b, t) = (b.clone(), t.clone());
            std::thread::spawn(move || b.solve(&t, 2).unwrap())
        })
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), serial);
    }
}

/// The progress hook of `solve_with`: called before every solve with the right counts for both
/// energies, `false` cancels with `Error::Cancelled`, and the binding is unchanged afterwards
/// (the next solve is bit-identical to one made before the cancellation).
#[test]
fn solve_with_reports_every_solve_and_cancels() {
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    for (energy, iterations, solves) in [(Energy::Laplacian, 3, 4), (Energy::Arap, 5, 5), (Energy::Arap, 0, 1)] {
        let b = Binding::new(&mesh, &pos, &w, Options { energy, ..Options::default() }).unwrap();
        let t = bend_targets(&b, &pos, &moved, pivot, &r);
        let before = b.solve(&t, iterations).unwrap();
        let mut seen = Vec::new();
        let x = b.solve_with(&t, iterations, None, &mut |p| {
            seen.push((p.solve, p.solves));
            true
        });
        assert_eq!(x.unwrap(), before, "{energy:?}: the hook changes nothing");
        assert_eq!(seen, (0..solves).map(|k| (k, solves)).collect::<Vec<_>>(), "{energy:?}");
        for stop in 0..solves {
            let mut calls = 0;
            let out = b.solve_with(&t, iterations, None, &mut |p| {
                calls += 1;
                p.solve < stop
            });
            assert!(matches!(out, Err(Error::Cancelled)), "{energy:?}: cancelled before solve {stop}");
            assert_eq!(calls, stop + 1, "{energy:?}: no report after the cancel");
        }
        assert_eq!(b.solve(&t, iterations).unwrap(), before, "{energy:?}: usable after a cancel");
    }
}

/// Bind and pose timings on the subdivided sword exported by scripts/bench_deform.py
/// (`out/sword_l1.obj`); `cargo test --release --test deform -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_on_the_sword() {
    use std::time::Instant;
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../out/sword_l1.obj");
    if !path.exists() {
        println!("{} missing; run scripts/bench_deform.py first", path.display());
        return;
    }
    let (pos, mesh) = load_obj(&path);
    let w = end_caps(&pos, 1, 0.05);
    let hi = pos.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
    for est in [Rotation::TangentEdge, Rotation::BestFit] {
        let t = Instant::now();
        let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
        let tb = t.elapsed().as_secs_f64();
        let tg = targets(&b, |p| if p[1] > hi - 0.2 { [p[0] + 0.3, p[1], p[2]] } else { p });
        let mut best = [f64::INFINITY; 3];
        for _ in 0..5 {
            let t = Instant::now();
            let x0 = b.solve(&tg, 0).unwrap();
            best[0] = best[0].min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            let _ = b.solve(&tg, 1).unwrap();
            best[1] = best[1].min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            let _ = b.rotations(&x0).unwrap();
            best[2] = best[2].min(t.elapsed().as_secs_f64());
        }
        println!(
            "{est:?}: n={} bind {tb:.3}s {:?} solve(0 it) {:.1}ms solve(1 it) {:.1}ms rotations {:.1}ms",
            pos.len(),
            b.info(),
            best[0] * 1e3,
            best[1] * 1e3,
            best[2] * 1e3
        );
    }
}
