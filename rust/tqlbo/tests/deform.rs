//! Laplacian deformation (thesis ch. 5): invariants that must hold exactly (translation, the
//! unchanged pose), the rigid-rotation fixed point of the rotation iterations, the cactus bend
//! of thesis Fig. 5-5 against linear interpolation, the two rotation estimators compared, the
//! QR fallback, soft anchors, degenerate and loose vertices, and every error message.

mod common;

use common::*;
use tqlbo::algorithms::deform::*;
use tqlbo::geometry::{add, bbox_diagonal, norm, sub};
use tqlbo::{laplacian, Error, Kind, MassKind, Mesh, Vec3};

type M3 = [[f64; 3]; 3];

fn rotation(axis: Vec3, angle: f64) -> M3 {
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

fn apply(r: &M3, p: Vec3) -> Vec3 {
    [
        r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
        r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
        r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
    ]
}

/// Rotation about a pivot.
fn rotate_about(r: &M3, pivot: Vec3, p: Vec3) -> Vec3 {
    add(pivot, apply(r, sub(p, pivot)))
}

fn max_dist(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter().zip(b).map(|(p, q)| norm(sub(*p, *q))).fold(0.0, f64::max)
}

fn centroid(p: &[Vec3]) -> Vec3 {
    let mut c = [0.0; 3];
    for q in p {
        c = add(c, *q);
    }
    [c[0] / p.len() as f64, c[1] / p.len() as f64, c[2] / p.len() as f64]
}

/// Weights 1 for vertices whose coordinate `axis` is in the lowest or highest `frac` of the
/// bounding box (two anchor caps).
fn end_caps(pos: &[Vec3], axis: usize, frac: f64) -> Vec<f64> {
    let lo = pos.iter().map(|p| p[axis]).fold(f64::INFINITY, f64::min);
    let hi = pos.iter().map(|p| p[axis]).fold(f64::NEG_INFINITY, f64::max);
    let len = hi - lo;
    pos.iter().map(|p| if p[axis] < lo + frac * len || p[axis] > hi - frac * len { 1.0 } else { 0.0 }).collect()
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

fn hard(rotation: Rotation) -> Options {
    Options { rotation, ..Options::default() }
}

fn soft(rotation: Rotation) -> Options {
    Options { rotation, anchors: AnchorMode::Soft { strength: 1.0 }, ..Options::default() }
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
fn rigid_rotation_error(name: &str, axis: usize, estimator: Rotation, accelerate: bool, guidance: bool, angle: f64, iterations: usize) -> f64 {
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
fn explore_rigid_rotation() {
    for (name, axis) in invariant_models() {
        for rot in [Rotation::BestFit, Rotation::TangentEdge] {
            for angle in [0.5f64, 1.2, 2.0] {
              for (acc, gd) in [(false, false), (true, false), (true, true)] {
                let errs: Vec<String> = [0usize, 1, 2, 4, 8, 16].iter().map(|&it| format!("{:.1e}", rigid_rotation_error(name, axis, rot, acc, gd, angle, it))).collect();
                println!("{name} {rot:?} acc {acc} guide {gd} angle {angle}: {}", errs.join(" "));
              }
            }
        }
    }
}

#[test]
fn explore_fixed_point() {
    for (name, axis) in [("penguin_control_mesh.obj", 1), ("hand_lowres_open.obj", 1), ("mixed_faring_hybrid_open.obj", 0)] {
        let (pos, mesh) = model(name);
        let diag = bbox_diagonal(&pos);
        let w = end_caps(&pos, axis, 0.1);
        let c = centroid(&pos);
        let r = rotation([0.3, 0.2, 1.0], 0.5);
        let expect: Vec<Vec3> = pos.iter().map(|p| rotate_about(&r, c, *p)).collect();
        for est in [Rotation::BestFit, Rotation::TangentEdge] {
            let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
            let t = targets(&b, |p| rotate_about(&r, c, p));
            let from_exact = b.solve_from(&t, 0, Some(&expect)).unwrap();
            let e0 = max_dist(&from_exact, &expect) / diag;
            let x64 = b.solve(&t, 64).unwrap();
            let e64 = max_dist(&x64, &expect) / diag;
            let x64b = b.solve_from(&t, 64, Some(&x64)).unwrap();
            let e64b = max_dist(&x64b, &expect) / diag;
            let n_anchor = w.iter().filter(|&&x| x > 0.0).count();
            println!("{name} {est:?} anchors {n_anchor}/{}: from exact {e0:.1e}, 64 it {e64:.1e}, 128 it {e64b:.1e}", pos.len());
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
                if moved[v] { 1.0 } else { 0.0 }
            } else {
                let (df, dm) = (nearest(p, false), nearest(p, true));
                df / (df + dm)
            };
            add(p, tqlbo::geometry::scale(sub(rotate_about(r, pivot, p), p), t))
        })
        .collect()
}

#[test]
fn explore_cactus() {
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    println!("anchors {} moved {}", w.iter().filter(|&&x| x > 0.0).count(), moved.iter().filter(|&&m| m).count());
    let lin = linear_interpolation(&pos, &w, &moved, pivot, &r);
    println!("linear: {:.4}", delta_magnitude_error(&mesh, &pos, &lin, &free));
    for est in [Rotation::None, Rotation::TangentEdge, Rotation::BestFit] {
        for gd in [false, true] {
            let b = Binding::new(&mesh, &pos, &w, Options { guidance: gd, ..hard(est) }).unwrap();
            let t = targets(&b, |p| p);
            let t: Vec<Vec3> = b.anchors().iter().zip(&t).map(|(&a, &p)| if moved[a as usize] { rotate_about(&r, pivot, p) } else { p }).collect();
            let errs: Vec<String> = [0usize, 1, 2, 4, 8, 16, 32].iter().map(|&it| format!("{:.4}", delta_magnitude_error(&mesh, &pos, &b.solve(&t, it).unwrap(), &free))).collect();
            println!("{est:?} guide {gd}: {}", errs.join(" "));
        }
    }
}

#[test]
fn explore_estimators() {
    // A: rigid rotation without guidance.
    for (name, axis) in [("cactus.obj", 1usize), ("spot_quadrangulated.obj", 1), ("hand_lowres_open.obj", 1), ("camel.obj", 0)] {
        let (pos, mesh) = model(name);
        let diag = bbox_diagonal(&pos);
        let w = end_caps(&pos, axis, 0.1);
        let c = centroid(&pos);
        let r = rotation([0.3, 0.2, 1.0], 1.2);
        let expect: Vec<Vec3> = pos.iter().map(|p| rotate_about(&r, c, *p)).collect();
        let mut line = format!("rigid {name}:");
        for est in [Rotation::TangentEdge, Rotation::BestFit] {
            let b = Binding::new(&mesh, &pos, &w, Options { guidance: false, ..hard(est) }).unwrap();
            let t = targets(&b, |p| rotate_about(&r, c, p));
            for it in [1usize, 4, 8, 16] {
                line += &format!(" {est:?}@{it} {:.1e}", max_dist(&b.solve(&t, it).unwrap(), &expect) / diag);
            }
        }
        println!("{line}");
    }
    // C: noisy cactus bend.
    let (pos0, mesh, w, moved, pivot, r) = cactus_bend();
    let mut rng = Rng::new(5);
    for noise in [0.0, 0.01, 0.02] {
        let pos: Vec<Vec3> = pos0.iter().map(|p| [p[0] + noise * rng.range(-1.0, 1.0), p[1] + noise * rng.range(-1.0, 1.0), p[2] + noise * rng.range(-1.0, 1.0)]).collect();
        let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
        let mut line = format!("bend noise {noise}:");
        for est in [Rotation::TangentEdge, Rotation::BestFit] {
            for gd in [false, true] {
                let b = Binding::new(&mesh, &pos, &w, Options { guidance: gd, ..hard(est) }).unwrap();
                let t: Vec<Vec3> = b.anchors().iter().map(|&a| if moved[a as usize] { rotate_about(&r, pivot, pos[a as usize]) } else { pos[a as usize] }).collect();
                for it in [1usize, 8] {
                    line += &format!(" {est:?}/g{}@{it} {:.4}", gd as u8, delta_magnitude_error(&mesh, &pos, &b.solve(&t, it).unwrap(), &free));
                }
            }
        }
        println!("{line}");
    }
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

#[test]
fn explore_estimators2() {
    // Mixed polygon patch: its far side turned 60° about the patch normal (in-plane bend), near side fixed.
    let (pos, mesh) = model("mixed_faring_hybrid_open.obj");
    let w: Vec<f64> = pos.iter().map(|p| if p[0] < 0.0 || p[0] > 3.0 { 1.0 } else { 0.0 }).collect();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    let r = rotation([0.0, 0.0, 1.0], 60f64.to_radians());
    let pivot = [3.0, 1.5, 0.0];
    let mut line = String::from("patch in-plane 60:");
    for est in [Rotation::None, Rotation::TangentEdge, Rotation::BestFit] {
        let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
        let t: Vec<Vec3> = b.anchors().iter().map(|&a| { let p = pos[a as usize]; if p[0] > 3.0 { rotate_about(&r, pivot, p) } else { p } }).collect();
        for it in [1usize, 8] {
            let x = b.solve(&t, it).unwrap();
            line += &format!(" {est:?}@{it} d{:.4}/a{:.4}", delta_magnitude_error(&mesh, &pos, &x, &free), angle_distortion(&mesh, &pos, &x, &free));
        }
    }
    println!("{line}");
    let (pos, mesh, w, moved, pivot, r) = cactus_bend();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    let mut line = String::from("cactus bend:");
    let lin = linear_interpolation(&pos, &w, &moved, pivot, &r);
    line += &format!(" linear d{:.4}/a{:.4}", delta_magnitude_error(&mesh, &pos, &lin, &free), angle_distortion(&mesh, &pos, &lin, &free));
    for est in [Rotation::None, Rotation::TangentEdge, Rotation::BestFit] {
        let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
        let t: Vec<Vec3> = b.anchors().iter().map(|&a| if moved[a as usize] { rotate_about(&r, pivot, pos[a as usize]) } else { pos[a as usize] }).collect();
        for it in [1usize, 8] {
            let x = b.solve(&t, it).unwrap();
            line += &format!(" {est:?}@{it} d{:.4}/a{:.4}", delta_magnitude_error(&mesh, &pos, &x, &free), angle_distortion(&mesh, &pos, &x, &free));
        }
    }
    println!("{line}");
    // Hand: fingers (top 30%) turned 50° about the x axis at the palm.
    let (pos, mesh) = model("hand_lowres_open.obj");
    let w: Vec<f64> = pos.iter().map(|p| if p[1] < 0.15 || p[1] > 0.75 { 1.0 } else { 0.0 }).collect();
    let free: Vec<bool> = w.iter().map(|&x| x == 0.0).collect();
    let r = rotation([1.0, 0.0, 0.0], 50f64.to_radians());
    let pivot = [0.0, 0.55, 0.05];
    let mut line = String::from("hand fold:");
    for est in [Rotation::None, Rotation::TangentEdge, Rotation::BestFit] {
        let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
        let t: Vec<Vec3> = b.anchors().iter().map(|&a| { let p = pos[a as usize]; if p[1] > 0.75 { rotate_about(&r, pivot, p) } else { p } }).collect();
        for it in [1usize, 8] {
            let x = b.solve(&t, it).unwrap();
            line += &format!(" {est:?}@{it} d{:.4}/a{:.4}", delta_magnitude_error(&mesh, &pos, &x, &free), angle_distortion(&mesh, &pos, &x, &free));
        }
    }
    println!("{line}");
}

#[test]
#[ignore]
fn timing_experiment() {
    use std::time::Instant;
    for name in ["sword_l1"] {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../out/{name}.obj"));
        if !path.exists() { continue; }
        let (pos, mesh) = load_obj(&path);
        let w = end_caps(&pos, 1, 0.05);
        let w = { let lo = pos.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min); let _ = lo; w };
        for est in [Rotation::TangentEdge, Rotation::BestFit] {
            let t = Instant::now();
            let b = Binding::new(&mesh, &pos, &w, hard(est)).unwrap();
            let tb = t.elapsed().as_secs_f64();
            let hi = pos.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
            let tg: Vec<Vec3> = b.anchors().iter().map(|&a| { let p = pos[a as usize]; if p[1] > hi - 0.2 { [p[0] + 0.3, p[1], p[2]] } else { p } }).collect();
            let mut best = [f64::INFINITY; 3];
            for _ in 0..5 {
                let t = Instant::now(); let x0 = b.solve(&tg, 0).unwrap(); best[0] = best[0].min(t.elapsed().as_secs_f64());
                let t = Instant::now(); let _ = b.solve(&tg, 1).unwrap(); best[1] = best[1].min(t.elapsed().as_secs_f64());
                let t = Instant::now(); let _ = b.rotations(&x0); best[2] = best[2].min(t.elapsed().as_secs_f64());
            }
            println!("{name} {est:?}: n={} bind {tb:.3}s {:?} solve0 {:.1}ms solve1 {:.1}ms rot {:.1}ms", pos.len(), b.info(), best[0]*1e3, best[1]*1e3, best[2]*1e3);
        }
    }
}
