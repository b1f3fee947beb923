// SPDX-License-Identifier: GPL-3.0-or-later
//! Skinning weights (`tqlbo::algorithms::weights`): the invariants of the issue (≥ 0, rows sum
//! to 1, at most `max_influences` bones, smooth), the answers we know (one bone: all ones; a
//! tube with two bones: each end belongs to its bone, the joint is shared; two legs side by
//! side: the visibility test keeps each leg on its bone), robustness (islands, loose vertices,
//! zero-area faces, non-manifold edges, bones outside, scale 1e-3 … 1e3), determinism, progress,
//! cancellation and the errors.

mod common;

use common::*;
use tqlbo::algorithms::weights::{skin_weights, Options, Progress, Stage, Weights};
use tqlbo::{Error, Mesh, Vec3};

/// A closed tube along x from `x0` to `x0 + len`, radius `r`, `nu` segments around, `nv`
/// rings; quads on the side (triangles when `tris`), fans on the caps, all facing outward;
/// offset by `(0, y, 0)`.
fn tube(x0: f64, len: f64, r: f64, y: f64, nu: usize, nv: usize, tris: bool) -> (Vec<Vec3>, Vec<Vec<u32>>) {
    let mut pos = Vec::new();
    for j in 0..=nv {
        let x = x0 + len * j as f64 / nv as f64;
        for i in 0..nu {
            let a = i as f64 / nu as f64 * std::f64::consts::TAU;
            pos.push([x, y + r * a.cos(), r * a.sin()]);
        }
    }
    let id = |i: usize, j: usize| (j * nu + i % nu) as u32;
    let mut polys = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            if tris {
                polys.push(vec![q[0], q[1], q[2]]);
                polys.push(vec![q[0], q[2], q[3]]);
            } else {
                polys.push(q.to_vec());
            }
        }
    }
    let (c0, c1) = (pos.len() as u32, pos.len() as u32 + 1);
    pos.push([x0, y, 0.0]);
    pos.push([x0 + len, y, 0.0]);
    for i in 0..nu {
        polys.push(vec![c0, id(i + 1, 0), id(i, 0)]);
        polys.push(vec![c1, id(i, nv), id(i + 1, nv)]);
    }
    (pos, polys)
}

/// Appends `b` to `a`, renumbering its faces.
fn join(a: &mut (Vec<Vec3>, Vec<Vec<u32>>), b: (Vec<Vec3>, Vec<Vec<u32>>)) {
    let off = a.0.len() as u32;
    a.0.extend(b.0);
    a.1.extend(b.1.into_iter().map(|f| f.into_iter().map(|v| v + off).collect::<Vec<u32>>()));
}

fn mesh_of(s: &(Vec<Vec3>, Vec<Vec<u32>>)) -> Mesh<'static> {
    Mesh::from_polygons(s.0.len(), &s.1).unwrap()
}

fn weights(s: &(Vec<Vec3>, Vec<Vec<u32>>), heads: &[Vec3], tails: &[Vec3], o: &Options) -> Weights {
    skin_weights(&mesh_of(s), &s.0, heads, tails, o, &mut |_| true).unwrap()
}

/// The invariants: ≥ 0, finite, rows sum to 1 within 1e-6, ≤ k non-zeros.
fn check_rows(w: &Weights, k: usize) {
    assert_eq!(w.values.len(), w.n * w.bones);
    for (i, row) in w.values.chunks(w.bones).enumerate() {
        assert!(row.iter().all(|&v| v.is_finite() && v >= 0.0), "vertex {i}: {row:?}");
        let s: f64 = row.iter().map(|&v| v as f64).sum();
        assert!((s - 1.0).abs() <= 1e-6, "vertex {i} sums to {s}");
        assert!(row.iter().filter(|&&v| v > 0.0).count() <= k, "vertex {i}: {row:?}");
    }
}

fn at(w: &Weights, i: usize, b: usize) -> f64 {
    w.values[i * w.bones + b] as f64
}

/// The largest weight difference across an edge of the mesh, over every bone.
fn max_jump(w: &Weights, polys: &[Vec<u32>]) -> f64 {
    let mut m = 0.0f64;
    for f in polys {
        for c in 0..f.len() {
            let (a, b) = (f[c] as usize, f[(c + 1) % f.len()] as usize);
            for bone in 0..w.bones {
                m = m.max((at(w, a, bone) - at(w, b, bone)).abs());
            }
        }
    }
    m
}

/// Two bones along a tube of length 2, the joint at x = 1.
fn two_bones() -> ([Vec3; 2], [Vec3; 2]) {
    ([[0.05, 0.0, 0.0], [1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0], [1.95, 0.0, 0.0]])
}

#[test]
fn one_bone_weights_everything_one() {
    let s = tube(0.0, 2.0, 0.2, 0.0, 16, 20, false);
    let w = weights(&s, &[[0.1, 0.0, 0.0]], &[[1.9, 0.0, 0.0]], &Options::default());
    assert!(w.values.iter().all(|&v| v == 1.0));
    assert_eq!(w.unseen, 0);
}

#[test]
fn a_tube_with_two_bones_blends_smoothly_at_the_joint() {
    for tris in [false, true] {
        let s = tube(0.0, 2.0, 0.2, 0.0, 16, 40, tris);
        let (h, t) = two_bones();
        let w = weights(&s, &h, &t, &Options::default());
        check_rows(&w, 4);
        for (i, p) in s.0.iter().enumerate() {
            // Each end belongs to its bone (heat diffusion leaves a tail of under 2 % 0.7 from
            // the joint, 3.5 radii); the joint is shared; monotone in between.
            if p[0] < 0.3 {
                assert!(at(&w, i, 0) > 0.98, "tris {tris}: x = {} has {}", p[0], at(&w, i, 0));
            }
            if p[0] > 1.7 {
                assert!(at(&w, i, 1) > 0.98, "tris {tris}: x = {} has {}", p[0], at(&w, i, 1));
            }
            if (p[0] - 1.0).abs() < 1e-9 && i < 16 * 41 {
                // Symmetric rig: the joint's ring is shared equally.
                assert!((at(&w, i, 0) - 0.5).abs() < 1e-3, "tris {tris}: the joint has {}", at(&w, i, 0));
            }
        }
        let mut ring: Vec<(f64, f64)> = (0..41).map(|j| (s.0[j * 16][0], at(&w, j * 16, 0))).collect();
        ring.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert!(ring.windows(2).all(|p| p[1].1 <= p[0].1 + 1e-6), "bone 0's weight falls along the tube: {ring:?}");
        // Smooth: no jump between neighbours beyond what the resolution gives — halving the
        // edges (80 rings) halves the largest jump (a Lipschitz function, not a step).
        let jump = max_jump(&w, &s.1);
        let fine = tube(0.0, 2.0, 0.2, 0.0, 16, 80, tris);
        let jump_fine = max_jump(&weights(&fine, &h, &t, &Options::default()), &fine.1);
        assert!(jump < 0.25 && jump_fine < 0.6 * jump, "tris {tris}: jumps {jump} (40 rings), {jump_fine} (80 rings)");
    }
}

/// Seven short bones in a chain along a tube of radius 0.3: the cut to two bones per vertex
/// drops a third bone of real weight at the joints.
type Shape = (Vec<Vec3>, Vec<Vec<u32>>);

fn chain_tube() -> (Shape, Vec<Vec3>, Vec<Vec3>) {
    let s = tube(0.0, 2.0, 0.3, 0.0, 12, 60, false);
    let heads: Vec<Vec3> = (0..7).map(|b| [0.28 * b as f64, 0.0, 0.0]).collect();
    let tails: Vec<Vec3> = (0..7).map(|b| [0.28 * (b + 1) as f64, 0.0, 0.0]).collect();
    (s, heads, tails)
}

#[test]
fn smoothing_passes_and_the_near_cut_keep_the_invariants() {
    // Every combination keeps ≥ 0, rows summing to 1 and ≤ k bones, and each option changes
    // the weights (the binding's test checks the pass against the documented system). What
    // they do to a bent limb is measured by scripts/bench_weights.py (docs/skeleton.md): on
    // this even chain they change the weights' roughness and their distance to the uncut
    // weights by under 3 %, so no claim about those is made here.
    let (s, heads, tails) = chain_tube();
    let mut seen: Vec<Vec<f32>> = Vec::new();
    for passes in [0, 1, 2] {
        for near_cut in [0.0, 0.1] {
            let w = weights(&s, &heads, &tails, &Options { max_influences: 2, smooth_passes: passes, near_cut, ..Options::default() });
            check_rows(&w, 2);
            assert!(seen.iter().all(|v| v != &w.values), "passes {passes}, near_cut {near_cut} changed nothing");
            seen.push(w.values);
        }
    }
}

#[test]
fn quads_and_their_triangulation_agree() {
    let (h, t) = two_bones();
    let q = weights(&tube(0.0, 2.0, 0.2, 0.0, 16, 40, false), &h, &t, &Options::default());
    let tr = weights(&tube(0.0, 2.0, 0.2, 0.0, 16, 40, true), &h, &t, &Options::default());
    let d = q.values.iter().zip(&tr.values).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(d < 0.05, "quads and triangles differ by {d}");
}

#[test]
fn at_most_max_influences_bones_per_vertex() {
    // Five short bones along the tube: without the cap a vertex would see all of them.
    let s = tube(0.0, 2.0, 0.3, 0.0, 12, 30, false);
    let heads: Vec<Vec3> = (0..5).map(|b| [0.4 * b as f64, 0.0, 0.0]).collect();
    let tails: Vec<Vec3> = (0..5).map(|b| [0.4 * (b + 1) as f64, 0.0, 0.0]).collect();
    for k in [1, 2, 4] {
        let w = weights(&s, &heads, &tails, &Options { max_influences: k, prune: 0.0, ..Default::default() });
        check_rows(&w, k);
        if k > 1 {
            assert!(w.values.chunks(5).any(|r| r.iter().filter(|&&v| v > 0.0).count() == k), "k = {k} is reached somewhere");
        }
    }
}

#[test]
fn visibility_keeps_each_leg_on_its_own_bone() {
    // Two legs 0.1 apart (radius 0.2, axes 0.5 apart); the bone of the right leg is nearer to
    // the left leg's inner side than the left leg's own bone is? No: equal; shift the right bone
    // toward the gap so that it is nearer, as a careless rig would have it.
    let mut s = tube(0.0, 2.0, 0.2, 0.0, 16, 20, false);
    join(&mut s, tube(0.0, 2.0, 0.2, 0.5, 16, 20, false));
    let heads = [[0.1, -0.05, 0.0], [0.1, 0.33, 0.0]];
    let tails = [[1.9, -0.05, 0.0], [1.9, 0.33, 0.0]];
    let n_left = s.0.len() / 2;
    let on = weights(&s, &heads, &tails, &Options::default());
    check_rows(&on, 4);
    let worst = (0..n_left).map(|i| at(&on, i, 0)).fold(1.0, f64::min);
    assert!(worst > 0.99, "the left leg takes the right bone: {worst}");
    assert_eq!(on.unseen, 0);
    // Without the test, the inner side of the left leg is taken by the right bone.
    let off = weights(&s, &heads, &tails, &Options { visibility: false, ..Default::default() });
    let worst_off = (0..n_left).map(|i| at(&off, i, 0)).fold(1.0, f64::min);
    assert!(worst_off < 0.9, "the shape does not test anything: {worst_off}");
}

#[test]
fn the_segment_test_keeps_a_torso_off_the_flipper_beside_it() {
    // A torso (radius 0.5) whose own bone covers only its first 0.3, and a flipper (radius 0.1)
    // 0.1 beside it with a bone along its whole length. From the torso's upper side, far from
    // its bone, the flipper's bone is nearer and behind the torso's tangent plane: the local
    // test lets it through, and the torso takes it. The segment to it leaves the torso and
    // enters the flipper: with the segment test the torso keeps its own bone.
    let mut s = tube(0.0, 2.0, 0.5, 0.0, 24, 40, false);
    let torso = s.0.len();
    join(&mut s, tube(0.0, 2.0, 0.1, 0.7, 12, 40, false));
    let heads = [[0.05, 0.0, 0.0], [0.05, 0.7, 0.0]];
    let tails = [[0.3, 0.0, 0.0], [1.95, 0.7, 0.0]];
    let flipper_on_torso = |o: &Options| {
        let w = weights(&s, &heads, &tails, o);
        check_rows(&w, 2);
        let side: Vec<usize> = (0..torso).filter(|&i| s.0[i][0] > 1.0 && s.0[i][1] > 0.1 && s.0[i][1] < 0.3).collect();
        assert!(side.len() > 20);
        side.iter().map(|&i| at(&w, i, 1)).sum::<f64>() / side.len() as f64
    };
    let local = flipper_on_torso(&Options::default());
    let segment = flipper_on_torso(&Options { segment_test: true, ..Options::default() });
    assert!(local > 0.5, "the local test alone lets the flipper's bone take the torso's side: {local}");
    assert!(segment < 0.05, "with the segment test the torso keeps its bone: {segment}");
}

#[test]
fn scale_does_not_change_the_weights() {
    let s = tube(0.0, 2.0, 0.2, 0.0, 16, 40, false);
    let (h, t) = two_bones();
    let w = weights(&s, &h, &t, &Options::default());
    for f in [1e-3, 1e3] {
        let sc = |v: &[Vec3]| v.iter().map(|p| [p[0] * f + 7.0 * f, p[1] * f, p[2] * f]).collect::<Vec<Vec3>>();
        let s2 = (sc(&s.0), s.1.clone());
        let w2 = weights(&s2, &sc(&h), &sc(&t), &Options::default());
        let d = w.values.iter().zip(&w2.values).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(d < 1e-5, "scale {f}: the weights moved by {d}");
    }
}

#[test]
fn every_vertex_is_weighted_on_bad_meshes() {
    let (h, t) = two_bones();
    let mut s = tube(0.0, 2.0, 0.2, 0.0, 16, 40, false);
    // An island far from every bone, in front of the body (no bone sees it).
    join(&mut s, tube(0.0, 0.3, 0.05, 3.0, 8, 4, true));
    // Loose vertices: one near each bone's far end.
    let loose = s.0.len();
    s.0.push([0.2, 0.0, 1.0]);
    s.0.push([1.8, 0.0, 1.0]);
    // Zero-area faces: a sliver fan of three coincident vertices, and a collinear triangle.
    let z = s.0.len() as u32;
    s.0.extend([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [1.1, 2.0, 0.0], [1.2, 2.0, 0.0]]);
    s.1.push(vec![z, z + 1, z + 2]);
    s.1.push(vec![z + 2, z + 3, z + 4]);
    // A non-manifold edge: three triangles on one edge.
    let e = s.0.len() as u32;
    s.0.extend([[0.0, -2.0, 0.0], [0.5, -2.0, 0.0], [0.2, -2.5, 0.0], [0.2, -1.5, 0.0], [0.2, -2.0, 0.5]]);
    s.1.extend([vec![e, e + 1, e + 2], vec![e + 1, e, e + 3], vec![e, e + 1, e + 4]]);
    let w = weights(&s, &h, &t, &Options::default());
    check_rows(&w, 4);
    assert_eq!(at(&w, loose, 0), 1.0);
    assert_eq!(at(&w, loose + 1, 1), 1.0);
    assert!(w.unseen > 0, "the island in front is seen by no bone");
    // A bone partly outside the mesh (its tail sticks out of the tube's end).
    let w = weights(&s, &[h[0], h[1]], &[t[0], [3.5, 0.0, 0.0]], &Options::default());
    check_rows(&w, 4);
}

#[test]
fn the_result_is_deterministic() {
    let (h, t) = two_bones();
    let s = tube(0.0, 2.0, 0.2, 0.0, 24, 60, false);
    let a = weights(&s, &h, &t, &Options::default());
    for _ in 0..3 {
        assert_eq!(a, weights(&s, &h, &t, &Options::default()));
    }
}

#[test]
fn progress_counts_the_bones_and_cancel_stops() {
    let s = tube(0.0, 2.0, 0.3, 0.0, 12, 30, false);
    let heads: Vec<Vec3> = (0..7).map(|b| [0.28 * b as f64, 0.0, 0.0]).collect();
    let tails: Vec<Vec3> = (0..7).map(|b| [0.28 * (b + 1) as f64, 0.0, 0.0]).collect();
    let mut seen: Vec<Progress> = Vec::new();
    skin_weights(&mesh_of(&s), &s.0, &heads, &tails, &Options::default(), &mut |p| {
        seen.push(p);
        true
    })
    .unwrap();
    let solves: Vec<(usize, usize, usize)> = seen.iter().filter(|p| p.stage == Stage::Solve).map(|p| (p.done, p.total, p.bones)).collect();
    assert_eq!(solves, vec![(1, 6, 3), (2, 6, 6), (3, 6, 7), (4, 6, 3), (5, 6, 6), (6, 6, 7)], "three bones per solve, two passes");
    let mut solves = Vec::new();
    let o = Options { smooth_passes: 0, ..Options::default() };
    skin_weights(&mesh_of(&s), &s.0, &heads, &tails, &o, &mut |p| {
        if p.stage == Stage::Solve {
            solves.push((p.done, p.total, p.bones));
        }
        true
    })
    .unwrap();
    assert_eq!(solves, vec![(1, 3, 3), (2, 3, 6), (3, 3, 7)], "without the smoothing pass");
    assert!(seen.windows(2).all(|p| p[1].fraction >= p[0].fraction));
    assert_eq!(seen.last().unwrap().fraction, 1.0);
    let mut calls = 0;
    let r = skin_weights(&mesh_of(&s), &s.0, &heads, &tails, &Options::default(), &mut |_| {
        calls += 1;
        calls < 2
    });
    assert_eq!(r, Err(Error::Cancelled));
}

#[test]
fn errors_name_what_has_no_answer() {
    let s = tube(0.0, 2.0, 0.2, 0.0, 8, 4, false);
    let m = mesh_of(&s);
    let o = Options::default();
    let e = skin_weights(&m, &s.0, &[], &[], &o, &mut |_| true).unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter(msg) if msg.contains("no bones")), "{e}");
    let e = skin_weights(&m, &s.0, &[[0.0; 3]], &[], &o, &mut |_| true).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)));
    let e = skin_weights(&m, &s.0, &[[f64::NAN, 0.0, 0.0]], &[[1.0; 3]], &o, &mut |_| true).unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter(msg) if msg.contains("bone 0")), "{e}");
    let empty = Mesh::from_polygons::<Vec<u32>>(0, &[]).unwrap();
    let e = skin_weights(&empty, &[], &[[0.0; 3]], &[[1.0; 3]], &o, &mut |_| true).unwrap_err();
    assert!(matches!(&e, Error::InvalidMesh(msg) if msg.contains("no vertices")), "{e}");
    let mut inf = s.0.clone();
    inf[3][1] = f64::INFINITY;
    assert!(matches!(skin_weights(&m, &inf, &[[0.0; 3]], &[[1.0; 3]], &o, &mut |_| true), Err(Error::InvalidMesh(_))));
    for bad in
        [Options { max_influences: 0, ..o }, Options { heat: f64::NAN, ..o }, Options { heat: 0.0, ..o }, Options { prune: 0.9, ..o }]
    {
        assert!(matches!(skin_weights(&m, &s.0, &[[0.0; 3]], &[[1.0; 3]], &bad, &mut |_| true), Err(Error::InvalidParameter(_))));
    }
}

#[test]
fn real_models_get_valid_weights() {
    // A bone along the longest axis of each shared model's bounding box, split in three.
    for path in model_paths() {
        let (pos, mesh) = load_obj(&path);
        let (lo, hi) = tqlbo::geometry::bbox(&pos);
        let ax = (0..3).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap();
        let mid: Vec3 = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]));
        let pt = |t: f64| -> Vec3 {
            let mut p = mid;
            p[ax] = lo[ax] + t * (hi[ax] - lo[ax]);
            p
        };
        let heads = [pt(0.1), pt(0.4), pt(0.7)];
        let tails = [pt(0.4), pt(0.7), pt(0.9)];
        let w = skin_weights(&mesh, &pos, &heads, &tails, &Options::default(), &mut |_| true).unwrap();
        check_rows(&w, 4);
    }
}
