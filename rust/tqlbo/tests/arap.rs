// SPDX-License-Identifier: GPL-3.0-or-later
//! The ARAP energy of `deform::Binding` (`Energy::Arap`): plain local/global iterations against
//! an independent transcription of the spokes-and-rims algorithm (per-triangle loops, faer's
//! Cholesky through `solve::Cholesky`), the energy never increasing, quads against their
//! triangulation, rigid motions exact with the defaults (guidance, acceleration) on triangle,
//! quad and polygon meshes, cold solves independent of history, soft anchors, and errors.
//! libigl itself is the peer in `tqlbo-py/tests/test_arap.py`.

mod common;

use std::sync::Arc;

use common::*;
use tqlbo::algorithms::deform::*;
use tqlbo::geometry::{add, bbox_diagonal, norm, scale, sub, TriangleCotan};
use tqlbo::solve::{Cholesky, CholeskyOptions, SymMatrix, SymPattern};
use tqlbo::{Kind, Mesh, Vec3};

fn longest_axis(pos: &[Vec3]) -> usize {
    let lo = (0..3).map(|k| pos.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min)).collect::<Vec<_>>();
    let hi = (0..3).map(|k| pos.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max)).collect::<Vec<_>>();
    (0..3).max_by(|&a, &b| (hi[a] - lo[a]).partial_cmp(&(hi[b] - lo[b])).unwrap()).unwrap()
}

/// A bend: anchors at both ends of the longest axis, the far end turned by `deg` about an axis
/// across it (through the far cap's centre) and pushed sideways by 5 % of the diagonal.
fn bend(pos: &[Vec3], w: &[f64], deg: f64) -> Vec<Vec3> {
    let ax = longest_axis(pos);
    let mid = {
        let lo = pos.iter().map(|p| p[ax]).fold(f64::INFINITY, f64::min);
        let hi = pos.iter().map(|p| p[ax]).fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + hi)
    };
    let anchors: Vec<usize> = (0..pos.len()).filter(|&v| w[v] > 0.0).collect();
    let far: Vec<usize> = anchors.iter().copied().filter(|&v| pos[v][ax] > mid).collect();
    let mut piv = [0.0; 3];
    for &v in &far {
        piv = add(piv, pos[v]);
    }
    piv = scale(piv, 1.0 / far.len() as f64);
    let mut across = [0.0; 3];
    across[(ax + 2) % 3] = 1.0;
    let r = rotation(across, deg.to_radians());
    let mut side = [0.0; 3];
    side[(ax + 1) % 3] = 0.05 * bbox_diagonal(pos);
    anchors.iter().map(|&v| if pos[v][ax] > mid { add(add(piv, apply(&r, sub(pos[v], piv))), side) } else { pos[v] }).collect()
}

fn arap_opts() -> Options {
    Options { energy: Energy::Arap, ..Options::default() }
}

fn laplacian_opts() -> Options {
    Options { energy: Energy::Laplacian, ..Options::default() }
}

fn plain() -> Options {
    Options { accelerate: false, guidance: false, ..arap_opts() }
}

/// The weighted fan triangles of a polygon mesh: (a, b, c, weight).
fn fans(mesh: &Mesh) -> Vec<([usize; 3], f64)> {
    let mut out = Vec::new();
    for f in mesh.faces() {
        let n = f.len();
        let f: Vec<usize> = f.iter().map(|&v| v as usize).collect();
        if n == 3 {
            out.push(([f[0], f[1], f[2]], 1.0));
            continue;
        }
        // Every corner's fan, weight 1/n (for a quad: each triangulation twice, weight ¼).
        for r in 0..n {
            for k in 1..n - 1 {
                out.push(([f[r], f[(r + k) % n], f[(r + k + 1) % n]], 1.0 / n as f64));
            }
        }
    }
    out
}

/// Independent transcription of libigl's `arap_solve` (spokes and rims, hard anchors, initial
/// guess = rest, `k` iterations), generalised to the fan triangles.
fn reference(pos: &[Vec3], mesh: &Mesh, anchors: &[u32], targets: &[Vec3], k: usize) -> Vec<Vec3> {
    let n = pos.len();
    let tris = fans(mesh);
    let cots: Vec<[f64; 3]> = tris
        .iter()
        .map(|(t, w)| {
            let c = TriangleCotan::new(pos[t[0]], pos[t[1]], pos[t[2]]);
            [0.5 * w * c.cot[0], 0.5 * w * c.cot[1], 0.5 * w * c.cot[2]]
        })
        .collect();
    let mut is_anchor = vec![false; n];
    for &a in anchors {
        is_anchor[a as usize] = true;
    }
    let free: Vec<usize> = (0..n).filter(|&v| !is_anchor[v]).collect();
    let mut index = vec![usize::MAX; n];
    for (i, &v) in free.iter().enumerate() {
        index[v] = i;
    }
    // L (positive) on the free vertices, and the free × anchor block.
    let mut pairs = Vec::new();
    for (t, _) in &tris {
        for a in 0..3 {
            for b in 0..3 {
                if a < b && !is_anchor[t[a]] && !is_anchor[t[b]] {
                    pairs.push((index[t[a]] as u32, index[t[b]] as u32));
                }
            }
        }
    }
    let (pat, _) = SymPattern::from_pairs(free.len(), &pairs).unwrap();
    let mut l = SymMatrix::zeros(Arc::new(pat)).unwrap();
    let mut lfa: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for ((t, _), c) in tris.iter().zip(&cots) {
        for kk in 0..3 {
            let (u, v) = (t[(kk + 1) % 3], t[(kk + 2) % 3]);
            let w = c[kk];
            for (p, q) in [(u, v), (v, u)] {
                if !is_anchor[p] {
                    let pi = index[p];
                    l.add_diag(pi, w);
                    if is_anchor[q] {
                        lfa[p].push((q, -w));
                    } else {
                        let e = l.pattern.find(pi, index[q]).unwrap();
                        l.values[e] -= w;
                    }
                }
            }
        }
    }
    let ch = Cholesky::new(&l, CholeskyOptions::default()).unwrap();
    let mut x = pos.to_vec();
    for (&a, t) in anchors.iter().zip(targets) {
        x[a as usize] = *t;
    }
    for _ in 0..k {
        // Local: per-vertex covariance over every edge of every incident triangle.
        let mut s = vec![[[0.0; 3]; 3]; n];
        for ((t, _), c) in tris.iter().zip(&cots) {
            for kk in 0..3 {
                let (u, v) = (t[(kk + 1) % 3], t[(kk + 2) % 3]);
                let e = sub(x[u], x[v]);
                let e0 = sub(pos[u], pos[v]);
                for &corner in t {
                    for i in 0..3 {
                        for j in 0..3 {
                            s[corner][i][j] += c[kk] * e[i] * e0[j];
                        }
                    }
                }
            }
        }
        let r: Vec<M3> = s.iter().map(best_rotation).collect();
        // Global: b = Σ w (R_a + R_b + R_c)/3 (x⁰_u − x⁰_v) to u, minus to v.
        let mut b = vec![[0.0; 3]; n];
        for ((t, _), c) in tris.iter().zip(&cots) {
            let mut m = [[0.0; 3]; 3];
            for &corner in t {
                for i in 0..3 {
                    for j in 0..3 {
                        m[i][j] += r[corner][i][j] / 3.0;
                    }
                }
            }
            for kk in 0..3 {
                let (u, v) = (t[(kk + 1) % 3], t[(kk + 2) % 3]);
                let d = scale(apply(&m, sub(pos[u], pos[v])), c[kk]);
                b[u] = add(b[u], d);
                b[v] = sub(b[v], d);
            }
        }
        let mut rhs: Vec<Vec3> = free.iter().map(|&v| b[v]).collect();
        for (i, &v) in free.iter().enumerate() {
            for &(q, w) in &lfa[v] {
                rhs[i] = sub(rhs[i], scale(x[q], w));
            }
        }
        ch.solve_points(&mut rhs).unwrap();
        for (i, &v) in free.iter().enumerate() {
            x[v] = rhs[i];
        }
    }
    x
}

/// The spokes-and-rims energy of `x` with the rotations of the local step at `x`.
fn energy(pos: &[Vec3], mesh: &Mesh, b: &Binding, x: &[Vec3]) -> f64 {
    let r = b.rotations(x).unwrap();
    let mut e = 0.0;
    for (t, w) in fans(mesh) {
        let c = TriangleCotan::new(pos[t[0]], pos[t[1]], pos[t[2]]);
        for kk in 0..3 {
            let (u, v) = (t[(kk + 1) % 3], t[(kk + 2) % 3]);
            let wt = 0.5 * w * c.cot[kk];
            for &corner in &t {
                let d = sub(sub(x[u], x[v]), apply(&r[corner], sub(pos[u], pos[v])));
                e += wt * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            }
        }
    }
    e
}

#[test]
fn plain_iterations_equal_the_reference_on_triangle_models() {
    for name in ["cactus.obj", "hand_lowres_open.obj", "camel.obj"] {
        let (pos, mesh) = load_obj(&models_dir().join(name));
        let w = end_caps(&pos, longest_axis(&pos), 0.1);
        let targets = bend(&pos, &w, 40.0);
        let b = Binding::new(&mesh, &pos, &w, plain()).unwrap();
        let diag = bbox_diagonal(&pos);
        for k in [1, 4, 20] {
            let ours = b.solve(&targets, k).unwrap();
            let reference = reference(&pos, &mesh, b.anchors(), &targets, k);
            let err = max_dist(&ours, &reference) / diag;
            let moved = max_dist(&ours, &pos) / diag;
            println!("{name} k={k}: ours vs reference {err:.2e} of the diagonal (moved {moved:.3})");
            assert!(err < 1e-9, "{name} k={k}: {err:e}");
            assert!(moved > 0.04);
        }
    }
}

#[test]
fn plain_iterations_never_increase_the_energy() {
    let (pos, mesh) = load_obj(&models_dir().join("cactus.obj"));
    let w = end_caps(&pos, longest_axis(&pos), 0.1);
    let targets = bend(&pos, &w, 70.0);
    let b = Binding::new(&mesh, &pos, &w, plain()).unwrap();
    let mut last = f64::INFINITY;
    for k in 1..=12 {
        let e = energy(&pos, &mesh, &b, &b.solve(&targets, k).unwrap());
        assert!(e <= last * (1.0 + 1e-12), "energy rose at k={k}: {last} → {e}");
        last = e;
    }
    // Acceleration and guidance reach a lower energy than 12 plain steps within 12 steps.
    let fast = Binding::new(&mesh, &pos, &w, arap_opts()).unwrap();
    let e = energy(&pos, &mesh, &fast, &fast.solve(&targets, 12).unwrap());
    println!("cactus 70°: energy after 12 plain steps {last:.4e}, accelerated + guided {e:.4e}");
    assert!(e < last);
}

#[test]
fn quads_and_polygons_match_the_fan_reference() {
    for (name, pos, mesh) in [
        ("cube-sphere quads", cube_sphere(6, Split::Quads).0, cube_sphere(6, Split::Quads).1),
        ("cube-sphere mixed", cube_sphere(6, Split::RandomHalf(3)).0, cube_sphere(6, Split::RandomHalf(3)).1),
    ]
    .into_iter()
    .chain(["spot_control_mesh.obj", "mixed_faring_hybrid_open.obj"].into_iter().map(|m| {
        let (p, me) = load_obj(&models_dir().join(m));
        (m, p, me)
    })) {
        let w = end_caps(&pos, longest_axis(&pos), 0.15);
        let targets = bend(&pos, &w, 50.0);
        let b = Binding::new(&mesh, &pos, &w, plain()).unwrap();
        let diag = bbox_diagonal(&pos);
        for k in [1, 5] {
            let err = max_dist(&b.solve(&targets, k).unwrap(), &reference(&pos, &mesh, b.anchors(), &targets, k)) / diag;
            println!("{name} k={k}: ours vs fan reference {err:.2e}");
            assert!(err < 1e-9, "{name} k={k}: {err:e}");
        }
    }
}

/// A flat `3n × n` grid of quads over `[0, 3] × [0, 1]`, or the same with every quad split along
/// its diagonal.
fn plate(n: usize, triangles: bool) -> (Vec<Vec3>, Mesh<'static>) {
    let (nx, ny) = (3 * n, n);
    let pos: Vec<Vec3> = (0..=ny).flat_map(|j| (0..=nx).map(move |i| [3.0 * i as f64 / nx as f64, j as f64 / ny as f64, 0.0])).collect();
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut polys: Vec<Vec<u32>> = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            if triangles {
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

#[test]
fn a_quad_mesh_and_its_triangulation_deform_alike() {
    // The same vertices, the quads split along one diagonal. The TQLBO energy of a quad is the
    // mean of its two triangulations', so the two results differ by the discretisation: the
    // difference must be small and shrink under refinement. A plate bent in its plane by 60°.
    let mut rel = Vec::new();
    for n in [6, 12] {
        let (pq, mq) = plate(n, false);
        let (pt, mt) = plate(n, true);
        let w = end_caps(&pq, 0, 0.1);
        let targets = bend(&pq, &w, 60.0);
        let xq = Binding::new(&mq, &pq, &w, arap_opts()).unwrap().solve(&targets, 100).unwrap();
        let xt = Binding::new(&mt, &pt, &w, arap_opts()).unwrap().solve(&targets, 100).unwrap();
        let (moved, diff, diag) = (max_dist(&xq, &pq), max_dist(&xq, &xt), bbox_diagonal(&pq));
        println!(
            "plate {}×{n}: quads vs triangles {:.3e} of the diagonal, {:.2} % of the largest displacement",
            3 * n,
            diff / diag,
            100.0 * diff / moved
        );
        assert!(diff > 0.0 && diff < 0.05 * moved, "{diff} vs displacement {moved}");
        rel.push(diff / moved);
    }
    assert!(rel[1] < 0.7 * rel[0], "no convergence under refinement: {rel:?}");
}

#[test]
fn rigid_motions_are_exact_with_the_defaults() {
    let meshes: Vec<(&str, Vec<Vec3>, Mesh)> =
        ["cactus.obj", "hand_lowres_open.obj", "spot_quadrangulated.obj", "mixed_faring_hybrid_open.obj"]
            .into_iter()
            .map(|m| {
                let (p, me) = load_obj(&models_dir().join(m));
                (m, p, me)
            })
            .collect();
    let r = rotation([0.3, 1.0, -0.5], 1.2);
    for (name, pos, mesh) in &meshes {
        let w = end_caps(pos, longest_axis(pos), 0.1);
        let b = Binding::new(mesh, pos, &w, arap_opts()).unwrap();
        let diag = bbox_diagonal(pos);
        let shift = [0.3 * diag, -0.2 * diag, 0.7 * diag];
        let anchors = b.anchors();
        let t: Vec<Vec3> = anchors.iter().map(|&a| add(pos[a as usize], shift)).collect();
        let exact: Vec<Vec3> = pos.iter().map(|p| add(*p, shift)).collect();
        let et = max_dist(&b.solve(&t, 2).unwrap(), &exact) / diag;
        let t: Vec<Vec3> = anchors.iter().map(|&a| add(apply(&r, pos[a as usize]), shift)).collect();
        let exact: Vec<Vec3> = pos.iter().map(|p| add(apply(&r, *p), shift)).collect();
        let er = max_dist(&b.solve(&t, 2).unwrap(), &exact) / diag;
        let er0 = max_dist(&b.solve(&t, 0).unwrap(), &exact) / diag;
        println!("{name}: translation {et:.1e}, rotation {er:.1e} (one solve {er0:.1e}) of the diagonal");
        assert!(et <= 1e-9, "{name} translation {et:e}");
        assert!(er <= 1e-6 && er0 <= 1e-6, "{name} rotation {er:e} / {er0:e}");
    }
}

#[test]
fn cold_solves_do_not_depend_on_history() {
    let (pos, mesh) = load_obj(&models_dir().join("cactus.obj"));
    let w = end_caps(&pos, longest_axis(&pos), 0.1);
    for opts in [arap_opts(), laplacian_opts()] {
        let b = Binding::new(&mesh, &pos, &w, opts).unwrap();
        let t1 = bend(&pos, &w, 70.0);
        let t2 = bend(&pos, &w, -30.0);
        let first = b.solve(&t1, 6).unwrap();
        let other = b.solve(&t2, 3).unwrap();
        let _warm = b.solve_from(&t1, 1, Some(&other)).unwrap();
        let again = b.solve(&t1, 6).unwrap();
        assert!(first == again, "{:?}: a cold solve changed after other solves", opts.energy);
        // A warm start is a different computation (and must differ, or the test proves nothing).
        let warm = b.solve_from(&t1, 6, Some(&other)).unwrap();
        assert!(warm != first);
    }
}

#[test]
fn arap_keeps_edges_more_rigid_than_the_laplacian_energy() {
    let (pos, mesh) = load_obj(&models_dir().join("cactus.obj"));
    let w = end_caps(&pos, longest_axis(&pos), 0.1);
    let targets = bend(&pos, &w, 70.0);
    let strain = |x: &[Vec3]| {
        let mut s: Vec<f64> = Vec::new();
        for f in mesh.faces() {
            for k in 0..f.len() {
                let (a, b) = (f[k] as usize, f[(k + 1) % f.len()] as usize);
                s.push((norm(sub(x[a], x[b])) / norm(sub(pos[a], pos[b])) - 1.0).abs());
            }
        }
        s.sort_by(|a, b| a.partial_cmp(b).unwrap());
        s[(0.99 * (s.len() - 1) as f64) as usize]
    };
    let arap = Binding::new(&mesh, &pos, &w, arap_opts()).unwrap().solve(&targets, 20).unwrap();
    let lap = Binding::new(&mesh, &pos, &w, laplacian_opts()).unwrap().solve(&targets, 20).unwrap();
    let (sa, sl) = (strain(&arap), strain(&lap));
    println!("cactus 70° p99 edge strain: arap {sa:.4}, laplacian {sl:.4}");
    assert!(sa < sl);
}

#[test]
fn soft_anchors_approach_their_targets() {
    let (pos, mesh) = load_obj(&models_dir().join("cactus.obj"));
    let w = end_caps(&pos, longest_axis(&pos), 0.1);
    let targets = bend(&pos, &w, 40.0);
    let diag = bbox_diagonal(&pos);
    let mut last = f64::INFINITY;
    for s in [1.0, 10.0, 1000.0] {
        let b = Binding::new(&mesh, &pos, &w, Options { anchors: AnchorMode::Soft { strength: s }, ..arap_opts() }).unwrap();
        let x = b.solve(&targets, 8).unwrap();
        let miss = b.anchors().iter().zip(&targets).map(|(&a, t)| norm(sub(x[a as usize], *t))).fold(0.0, f64::max) / diag;
        println!("soft ARAP strength {s}: anchors miss by {miss:.2e} of the diagonal");
        assert!(miss < last);
        last = miss;
    }
    assert!(last < 1e-3);
}

#[test]
fn arap_uses_its_own_weights_whatever_the_laplacian_option() {
    let (pos, mesh) = cube_sphere(4, Split::Quads);
    let w = end_caps(&pos, 1, 0.2);
    let b = Binding::new(&mesh, &pos, &w, Options { kind: Kind::Uniform, ..arap_opts() }).unwrap();
    assert_eq!(b.options().kind, Kind::Tqlbo);
    let t = bend(&pos, &w, 30.0);
    let plain_tqlbo = Binding::new(&mesh, &pos, &w, arap_opts()).unwrap();
    assert!(b.solve(&t, 3).unwrap() == plain_tqlbo.solve(&t, 3).unwrap());
    assert_eq!(Options::default().energy, Energy::Arap);
    assert_eq!(Energy::parse("arap").unwrap(), Energy::Arap);
    assert!(Energy::parse("rigid").unwrap_err().to_string().contains("expected \"arap\" or \"laplacian\""));
}

/// Phase timings (run with `--ignored --nocapture`; the mesh is `$TQ_ARAP_MESH`, default
/// /tmp/arap/sword_loop1.obj — e.g. a Loop subdivision made with libigl): process CPU seconds
/// (all threads; /proc/self/stat), less disturbed by a loaded machine than wall time, and the
/// wall time of each phase of an iteration (`Binding::arap_phase_seconds`).
#[test]
#[ignore]
fn zz_phase_timings() {
    let cpu = || {
        let s = std::fs::read_to_string("/proc/self/stat").unwrap();
        let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
        (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
    };
    let path = std::env::var("TQ_ARAP_MESH").unwrap_or_else(|_| "/tmp/arap/sword_loop1.obj".into());
    let (pos, mesh) = load_obj(std::path::Path::new(&path));
    let w = end_caps(&pos, longest_axis(&pos), 0.08);
    let c = cpu();
    let b = Binding::new(&mesh, &pos, &w, plain()).unwrap();
    println!("{} vertices: bind {:.2} s CPU {:?}", pos.len(), cpu() - c, b.info().seconds);
    let targets = bend(&pos, &w, 40.0);
    let x = b.solve(&targets, 1).unwrap();
    let c = cpu();
    for _ in 0..20 {
        let _ = b.rotations(&x).unwrap();
    }
    let local = (cpu() - c) / 20.0;
    let c = cpu();
    let _ = b.solve(&targets, 21).unwrap();
    let _ = b.solve(&targets, 21).unwrap();
    let it = (cpu() - c) / 42.0;
    println!("CPU per local step {:.1} ms, per iteration {:.1} ms", 1e3 * local, 1e3 * it);
    let mut best = [f64::INFINITY; 5];
    for _ in 0..5 {
        let s = b.arap_phase_seconds(&targets, 11).unwrap();
        for k in 0..5 {
            best[k] = best[k].min(s[k] / 11.0);
        }
    }
    let names = ["positions", "covariances", "polar", "right-hand side", "solve"];
    let parts: Vec<String> = names.iter().zip(best).map(|(n, s)| format!("{n} {:.2}", 1e3 * s)).collect();
    println!("wall ms per iteration (best of 5): {} = {:.2}", parts.join(", "), 1e3 * best.iter().sum::<f64>());
}

#[test]
fn warm_starts_keep_translations_exact() {
    // A warm start takes the rotations of the given pose: translating every anchor from a pose
    // translates that pose exactly (the add-on's live drag, one solve per update).
    let (pos, mesh) = load_obj(&models_dir().join("cactus.obj"));
    let w = end_caps(&pos, longest_axis(&pos), 0.1);
    let b = Binding::new(&mesh, &pos, &w, arap_opts()).unwrap();
    let diag = bbox_diagonal(&pos);
    let shift = [0.0, 0.0, 0.25 * diag];
    let t: Vec<Vec3> = b.anchors().iter().map(|&a| add(pos[a as usize], shift)).collect();
    let exact: Vec<Vec3> = pos.iter().map(|p| add(*p, shift)).collect();
    let x = b.solve_from(&t, 0, Some(&pos)).unwrap();
    let err = max_dist(&x, &exact) / diag;
    println!("warm-started translation: {err:.1e} of the diagonal");
    assert!(err <= 1e-9, "{err:e}");
}

/// The dependency between the Deform binding and its ARAP energy runs one way, `deform → arap`
/// (issue 23: `arap.rs` used to import `Mat3`, `POLAR_CHUNK` and `ACCURACY_LIMIT` from `deform`,
/// which imported `Arap` and `Energy` from `arap`). Checked on the source: no code line of
/// `arap.rs` may name the `deform` module (doc comments may, to point the reader there).
#[test]
fn arap_does_not_import_the_deform_module() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/src/algorithms/arap.rs");
    let src = std::fs::read_to_string(path).unwrap();
    let offending: Vec<(usize, &str)> = src
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .filter(|(_, l)| l.contains("deform"))
        .map(|(i, l)| (i + 1, l))
        .collect();
    assert!(src.contains("pub(crate) struct Arap"), "{path} is not the ARAP module any more");
    assert!(offending.is_empty(), "arap.rs names the deform module: {offending:?}");
    // The other direction is the intended one: the binding holds an `Arap`.
    let deform = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/src/algorithms/deform/mod.rs")).unwrap();
    assert!(deform.contains("use super::arap::Arap;"));
}
