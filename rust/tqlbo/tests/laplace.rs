// SPDX-License-Identifier: GPL-3.0-or-later
//! Invariants of the operators (pmp `laplace_test.cpp`, libigl `cotmatrix.cpp` tests):
//! symmetry, zero row sums, negative semi-definiteness, one zero eigenvalue per closed
//! component, linear precision on planar mixed meshes, independence of the starting corner,
//! scale behaviour, finite entries on degenerate input, and every real model.
//! Comparisons against libigl and the spectral convergence study live in the Python binding
//! tests (rust/tqlbo-py/tests), where libigl and scipy are available.

mod common;

use common::*;
use faer::Mat;
use tqlbo::operators::PairLayout;
use tqlbo::{laplacian, Assembler, Kind, Laplacian, MassKind, Mesh, Vec3};

const MASSES: [MassKind; 3] = [MassKind::Ring, MassKind::Barycentric, MassKind::Voronoi];

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Symmetry defect, row-sum defect (both relative to the largest entry) and finiteness.
fn invariants(l: &Laplacian) -> (f64, f64, bool) {
    let p = l.pattern();
    let v = l.values();
    let scale = max_abs(v).max(f64::MIN_POSITIVE);
    let mut sym: f64 = 0.0;
    let mut rows: f64 = 0.0;
    for r in 0..l.n() {
        let mut s = 0.0;
        for e in p.row_ptr()[r] as usize..p.row_ptr()[r + 1] as usize {
            let c = p.col_idx()[e] as usize;
            s += v[e];
            let (cs, ce) = (p.row_ptr()[c] as usize, p.row_ptr()[c + 1] as usize);
            let k = p.col_idx()[cs..ce].binary_search(&(r as u32)).expect("pattern is symmetric");
            sym = sym.max((v[e] - v[cs + k]).abs());
        }
        rows = rows.max(s.abs());
    }
    let finite = v.iter().chain(l.mass()).all(|x| x.is_finite());
    (sym / scale, rows / scale, finite)
}

fn eigenvalues(l: &Laplacian) -> Vec<f64> {
    let d = dense(l);
    let n = l.n();
    let m = Mat::<f64>::from_fn(n, n, |i, j| d[i][j]);
    let mut ev: Vec<f64> = m.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
    ev.sort_by(f64::total_cmp);
    ev
}

#[test]
fn every_real_model_assembles_finite_symmetric_with_zero_row_sums() {
    let paths = model_paths();
    assert!(paths.len() >= 8, "expected the eight shared models, found {}", paths.len());
    for path in paths {
        let (pos, mesh) = load_obj(&path);
        let surface: f64 = mesh
            .faces()
            .map(|f| {
                let x: Vec<Vec3> = f.iter().map(|&v| pos[v as usize]).collect();
                tqlbo::geometry::norm(tqlbo::geometry::polygon_vector_area(&x))
            })
            .sum();
        for kind in Kind::ALL {
            for mass in MASSES {
                let l = laplacian(&mesh, &pos, kind, mass).unwrap();
                let (sym, rows, finite) = invariants(&l);
                let name = path.file_name().unwrap().to_string_lossy();
                assert!(finite, "{name} {kind:?} {mass:?}: non-finite entry");
                assert!(sym <= 1e-14, "{name} {kind:?}: asymmetric by {sym:e}");
                assert!(rows <= 1e-12, "{name} {kind:?}: row sums off by {rows:e}");
                assert!(l.mass().iter().all(|&m| m >= 0.0), "{name} {kind:?} {mass:?}: negative mass");
                let total: f64 = l.mass().iter().sum();
                if mass == MassKind::Barycentric {
                    assert!((total - surface).abs() <= 1e-12 * surface, "{name}: barycentric mass {total} vs area {surface}");
                }
                // Other masses measure the operator's triangulation(s); close to the polygon area.
                assert!((total - surface).abs() <= 0.05 * surface, "{name} {kind:?} {mass:?}: mass {total} vs area {surface}");
                // Off-diagonal entries only between vertices sharing a face; uniform weights are 1.
                if kind == Kind::Uniform {
                    let p = l.pattern();
                    for r in 0..l.n() {
                        for e in p.row_ptr()[r] as usize..p.row_ptr()[r + 1] as usize {
                            if e != p.diag()[r] as usize {
                                assert_eq!(l.values()[e], 1.0);
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn negative_semidefinite_with_one_zero_eigenvalue_per_closed_component() {
    let dir = models_dir();
    let (p1, m1) = load_obj(&dir.join("spot_control_mesh.obj"));
    let (p2, m2) = load_obj(&dir.join("penguin_control_mesh.obj"));
    let (p3, m3) = load_obj(&dir.join("cactus.obj"));
    // Two closed components in one mesh: the spot and the penguin side by side.
    let mut pos = p1.clone();
    pos.extend(p2.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    let off = p1.len() as u32;
    let mut polys: Vec<Vec<u32>> = m1.faces().map(|f| f.to_vec()).collect();
    polys.extend(m2.faces().map(|f| f.iter().map(|&v| v + off).collect::<Vec<u32>>()));
    let both = Mesh::from_polygons(pos.len(), &polys).unwrap();
    let (grid_pos, grid, _) = planar_mixed_grid(9, 7);
    for (name, pos, mesh, closed_components) in [
        ("spot", &p1, &m1, 1usize),
        ("cactus", &p3, &m3, 1),
        ("spot+penguin", &pos, &both, 2),
        // An open disc: still one constant null vector (C has zero row sums everywhere).
        ("planar grid", &grid_pos, &grid, 1),
    ] {
        assert_eq!(components(mesh), closed_components);
        for kind in Kind::ALL {
            let l = laplacian(mesh, pos, kind, MassKind::Ring).unwrap();
            let ev = eigenvalues(&l);
            let top = ev.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(ev.last().unwrap() <= &(1e-12 * top), "{name} {kind:?}: positive eigenvalue {:e}", ev.last().unwrap());
            let zeros = ev.iter().filter(|x| x.abs() <= 1e-10 * top).count();
            assert_eq!(zeros, closed_components, "{name} {kind:?}: {zeros} zero eigenvalues, top {ev:?}", ev = &ev[ev.len() - 4..]);
        }
    }
}

#[test]
fn linear_precision_on_planar_mixed_meshes() {
    for seed in [1u64, 2, 3] {
        let (pos, mesh, interior) = planar_mixed_grid(14, seed);
        let counts = mesh.face_counts();
        assert!(counts.triangles > 20 && counts.quads > 20 && counts.ngons > 20, "{counts:?}");
        for kind in [Kind::Tqlbo, Kind::Polygon, Kind::Cotan] {
            let l = laplacian(&mesh, &pos, kind, MassKind::Ring).unwrap();
            let mut y = vec![[0.0; 3]; pos.len()];
            l.mul_points(&pos, &mut y);
            let diag = l.diagonal();
            let mut worst: f64 = 0.0;
            for v in 0..pos.len() {
                if interior[v] {
                    // |C x|_i relative to |C_ii| · |x_i| (the size of the terms that cancel).
                    let scale = diag[v].abs() * pos[v][0].abs().max(pos[v][1].abs()).max(1.0);
                    worst = worst.max(y[v][0].abs().max(y[v][1].abs()) / scale);
                }
            }
            assert!(worst <= 1e-12, "seed {seed} {kind:?}: |Cx| = {worst:e} at an interior vertex");
        }
        // The uniform Laplacian is not linearly precise on a jittered mesh: the test can fail.
        let l = laplacian(&mesh, &pos, Kind::Uniform, MassKind::Ring).unwrap();
        let mut y = vec![[0.0; 3]; pos.len()];
        l.mul_points(&pos, &mut y);
        let worst = (0..pos.len()).filter(|&v| interior[v]).map(|v| y[v][0].abs()).fold(0.0, f64::max);
        assert!(worst > 1e-3, "uniform unexpectedly linear precise ({worst:e})");
    }
}

/// Blender's Laplacian Smooth weighting (a corner triangle at every polygon corner) is *not*
/// linearly precise on a mixed mesh; TQLBO's averaging is (test above). This reproduces the
/// corner-triangle sum to document the difference and keep it from creeping in.
#[test]
fn corner_triangle_weighting_breaks_linear_precision_on_mixed_meshes() {
    let (pos, mesh, interior) = planar_mixed_grid(14, 1);
    let n = pos.len();
    let mut y = vec![[0.0f64; 3]; n];
    for f in mesh.faces() {
        let k = f.len();
        for c in 0..k {
            let (a, b, cc) = (f[(c + k - 1) % k] as usize, f[c] as usize, f[(c + 1) % k] as usize);
            let t = tqlbo::geometry::TriangleCotan::new(pos[a], pos[b], pos[cc]);
            for (i, j, w) in [(b, cc, t.cot[0]), (a, cc, t.cot[1]), (a, b, t.cot[2])] {
                for d in 0..2 {
                    y[i][d] += 0.5 * w * (pos[j][d] - pos[i][d]);
                    y[j][d] += 0.5 * w * (pos[i][d] - pos[j][d]);
                }
            }
        }
    }
    let l = laplacian(&mesh, &pos, Kind::Tqlbo, MassKind::Ring).unwrap();
    let diag = l.diagonal();
    let worst = (0..n).filter(|&v| interior[v]).map(|v| y[v][0].abs().max(y[v][1].abs()) / diag[v].abs()).fold(0.0, f64::max);
    assert!(worst > 1e-3, "corner-triangle weighting unexpectedly linear precise: {worst:e}");
}

#[test]
fn tqlbo_does_not_depend_on_the_starting_corner_but_the_fan_cotan_does() {
    let (pos, mesh) = load_obj(&models_dir().join("spot_control_mesh.obj"));
    let rotated: Vec<Vec<u32>> = mesh
        .faces()
        .enumerate()
        .map(|(i, f)| {
            let mut g = f.to_vec();
            g.rotate_left(1 + i % (f.len() - 1));
            g
        })
        .collect();
    let mesh2 = Mesh::from_polygons(pos.len(), &rotated).unwrap();
    // Largest entry difference, relative to the largest entry.
    let diff = |kind: Kind| {
        let a = dense(&laplacian(&mesh, &pos, kind, MassKind::Ring).unwrap());
        let b = dense(&laplacian(&mesh2, &pos, kind, MassKind::Ring).unwrap());
        let (mut d, mut top): (f64, f64) = (0.0, 0.0);
        for i in 0..a.len() {
            for j in 0..a.len() {
                d = d.max((a[i][j] - b[i][j]).abs());
                top = top.max(a[i][j].abs());
            }
        }
        d / top
    };
    assert!(diff(Kind::Tqlbo) <= 1e-14);
    // The virtual vertex's weights of nearly planar polygons are ill-conditioned by nature
    // (they hinge on heights of ~1e-6 of the polygon's size); they still agree to 1e-10.
    assert!(diff(Kind::Polygon) <= 1e-10);
    assert!(diff(Kind::Cotan) > 1e-3, "the fan triangulation should depend on the first corner");
}

#[test]
fn quad_is_the_average_of_its_two_triangulations() {
    let pos: Vec<Vec3> = vec![[0.0, 0.0, 0.0], [1.2, 0.1, 0.05], [1.0, 0.9, -0.1], [-0.1, 1.1, 0.02]];
    let quad = Mesh::from_polygons(4, &[[0u32, 1, 2, 3]]).unwrap();
    let tri_a = Mesh::from_polygons(4, &[[0u32, 1, 2], [0, 2, 3]]).unwrap();
    let tri_b = Mesh::from_polygons(4, &[[0u32, 1, 3], [1, 2, 3]]).unwrap();
    let q = dense(&laplacian(&quad, &pos, Kind::Tqlbo, MassKind::Ring).unwrap());
    let a = dense(&laplacian(&tri_a, &pos, Kind::Cotan, MassKind::Ring).unwrap());
    let b = dense(&laplacian(&tri_b, &pos, Kind::Cotan, MassKind::Ring).unwrap());
    for i in 0..4 {
        for j in 0..4 {
            assert!((q[i][j] - 0.5 * (a[i][j] + b[i][j])).abs() < 1e-15, "({i},{j})");
        }
    }
    // Diagonal vertices are neighbours.
    assert!(q[0][2] != 0.0 && q[1][3] != 0.0);
    // Ring mass: the average of the two triangulations' thirds.
    let mq = laplacian(&quad, &pos, Kind::Tqlbo, MassKind::Ring).unwrap();
    let ma = laplacian(&tri_a, &pos, Kind::Cotan, MassKind::Ring).unwrap();
    let mb = laplacian(&tri_b, &pos, Kind::Cotan, MassKind::Ring).unwrap();
    for v in 0..4 {
        assert!((mq.mass()[v] - 0.5 * (ma.mass()[v] + mb.mass()[v])).abs() < 1e-15);
    }
}

#[test]
fn stiffness_is_scale_invariant_and_mass_scales_quadratically() {
    let (pos, mesh) = load_obj(&models_dir().join("mixed_faring_hybrid_open.obj"));
    for kind in Kind::ALL {
        let l = laplacian(&mesh, &pos, kind, MassKind::Voronoi).unwrap();
        for s in [1e-8, 1e8] {
            let scaled: Vec<Vec3> = pos.iter().map(|p| [p[0] * s, p[1] * s, p[2] * s]).collect();
            let ls = laplacian(&mesh, &scaled, kind, MassKind::Voronoi).unwrap();
            let dv = l.values().iter().zip(ls.values()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(dv <= 1e-9 * max_abs(l.values()), "{kind:?} scale {s}: {dv:e}");
            let dm = l.mass().iter().zip(ls.mass()).map(|(a, b)| (a * s * s - b).abs()).fold(0.0, f64::max);
            assert!(dm <= 1e-9 * max_abs(l.mass()) * s * s, "{kind:?} mass scale {s}");
        }
    }
}

#[test]
fn degenerate_elements_give_finite_entries() {
    // A quad strip with: a collapsed edge (coincident vertices 1 and 2), a zero-area quad
    // (four collinear corners), a collinear triangle, duplicate vertices, a loose vertex,
    // and a needle triangle.
    let pos: Vec<Vec3> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0], // = 1
        [2.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 1.0, 0.0],
        [3.0, 0.0, 0.0],
        [4.0, 0.0, 0.0],
        [5.0, 0.0, 0.0],
        [6.0, 0.0, 0.0],
        [7.0, 1e-300, 0.0],
        [9.0, 9.0, 9.0], // loose
        [0.0, 1.0, 0.0], // duplicate of 4, used below
        [1.0, 1.0, 1e-17],
    ];
    let faces: Vec<Vec<u32>> = vec![
        vec![0, 1, 5, 4],
        vec![1, 2, 5], // zero-area (1 == 2)
        vec![2, 3, 6, 5],
        vec![3, 7, 8, 9],     // zero-area quad, collinear corners
        vec![9, 10, 11],      // collinear triangle (up to 1e-300)
        vec![0, 4, 13],       // duplicate vertices, zero area
        vec![4, 5, 14],       // needle (1e-17 off the line)
        vec![7, 8, 9, 10, 3], // zero-area pentagon
    ];
    let mesh = Mesh::from_polygons(pos.len(), &faces).unwrap();
    for kind in Kind::ALL {
        for mass in MASSES {
            let l = laplacian(&mesh, &pos, kind, mass).unwrap();
            let (_, rows, finite) = invariants(&l);
            assert!(finite, "{kind:?} {mass:?}");
            assert!(rows <= 1e-12);
            assert!(l.normalized_values().unwrap().iter().all(|x| x.is_finite()));
            // The loose vertex has an empty row and no mass.
            assert_eq!(l.mass()[12], 0.0);
            assert_eq!(l.diagonal()[12], 0.0);
        }
    }
}

#[test]
fn invalid_input_is_an_error_naming_the_culprit() {
    let e = Mesh::new(3, &[0, 1, 3], &[0, 3]).unwrap_err().to_string();
    assert!(e.contains("face 0") && e.contains("vertex 3"), "{e}");
    let e = Mesh::new(4, &[0, 1, 2, 0, 1], &[0, 3, 5]).unwrap_err().to_string();
    assert!(e.contains("face 1") && e.contains("2 corners"), "{e}");
    let e = Mesh::new(4, &[0, 1, 1], &[0, 3]).unwrap_err().to_string();
    assert!(e.contains("face 0") && e.contains("vertex 1"), "{e}");
    let e = Mesh::new(4, &[0, 1, 2], &[1, 3]).unwrap_err().to_string();
    assert!(e.contains("start at 0"), "{e}");
    let e = Mesh::new(4, &[0, 1, 2], &[0, 4]).unwrap_err().to_string();
    assert!(e.contains("corners"), "{e}");
    let e = Mesh::new(4, &[0, 1, -2], &[0, 3]).unwrap_err().to_string();
    assert!(e.contains("-2"), "{e}");
    let mesh = Mesh::new(3, &[0, 1, 2], &[0, 3]).unwrap();
    let e = laplacian(&mesh, &[[0.0; 3], [1.0, f64::NAN, 0.0], [0.0, 1.0, 0.0]], Kind::Tqlbo, MassKind::Ring).unwrap_err().to_string();
    assert!(e.contains("vertex 1") && e.contains("non-finite"), "{e}");
    let e = laplacian(&mesh, &[[0.0; 3]; 2], Kind::Tqlbo, MassKind::Ring).unwrap_err().to_string();
    assert!(e.contains("2 positions"), "{e}");
    assert!(Kind::parse("cot").is_err() && MassKind::parse("area").is_err());
}

#[test]
fn empty_mesh_gives_an_empty_operator() {
    let mesh = Mesh::new(0, &[], &[0]).unwrap();
    let l = laplacian(&mesh, &[], Kind::Tqlbo, MassKind::Ring).unwrap();
    assert_eq!(l.n(), 0);
    assert!(l.values().is_empty());
    // Vertices but no faces: empty rows.
    let mesh = Mesh::new(2, &[], &[0]).unwrap();
    let l = laplacian(&mesh, &[[0.0; 3], [1.0; 3]], Kind::Polygon, MassKind::Voronoi).unwrap();
    assert_eq!(l.values(), &[0.0, 0.0]);
}

#[test]
fn an_assembler_reuses_its_pattern() {
    let (pos, mesh) = load_obj(&models_dir().join("spot_control_mesh.obj"));
    for kind in Kind::ALL {
        let asm = Assembler::new(&mesh, kind).unwrap();
        let moved: Vec<Vec3> = pos.iter().map(|p| [p[0] * 1.1 + p[1] * 0.2, p[1], p[2] - 0.3 * p[0]]).collect();
        let a = asm.assemble(&mesh, &moved, MassKind::Voronoi).unwrap();
        let b = laplacian(&mesh, &moved, kind, MassKind::Voronoi).unwrap();
        assert_eq!(a.values(), b.values());
        assert_eq!(a.mass(), b.mass());
        assert!(std::sync::Arc::ptr_eq(a.pattern(), asm.pattern()));
        let other = Mesh::from_polygons(pos.len(), &[[0u32, 1, 2]]).unwrap();
        assert!(asm.assemble(&other, &pos, MassKind::Ring).is_err());
    }
}

#[test]
fn pair_layouts_count_what_they_enumerate() {
    for layout in [PairLayout::Edges, PairLayout::Fan, PairLayout::Complete] {
        for n in 3..12 {
            let mut pairs = Vec::new();
            layout.for_each(n, |a, b| pairs.push((a, b)));
            assert_eq!(pairs.len(), layout.count(n), "{layout:?} n={n}");
            assert!(pairs.iter().all(|&(a, b)| a < b && b < n));
            let mut s = pairs.clone();
            s.sort();
            s.dedup();
            assert_eq!(s.len(), pairs.len(), "{layout:?} n={n}: duplicate pair");
            for (k, &(a, b)) in pairs.iter().enumerate() {
                assert_eq!(layout.index(n, a, b), k, "{layout:?} n={n} ({a},{b})");
            }
            // partners(a) lists exactly the corners paired with a.
            for a in 0..n {
                let mut got = Vec::new();
                layout.partners(n, a, |b| got.push(b));
                got.sort();
                let mut want: Vec<usize> = pairs
                    .iter()
                    .filter_map(|&(x, y)| {
                        if x == a {
                            Some(y)
                        } else if y == a {
                            Some(x)
                        } else {
                            None
                        }
                    })
                    .collect();
                want.sort();
                assert_eq!(got, want, "{layout:?} n={n} a={a}");
            }
        }
    }
}

#[test]
fn normalized_rows_sum_to_zero_with_unit_diagonal() {
    let (pos, mesh) = load_obj(&models_dir().join("mixed_faring_hybrid_open.obj"));
    for kind in Kind::ALL {
        let l = laplacian(&mesh, &pos, kind, MassKind::Ring).unwrap();
        let nv = l.normalized_values().unwrap();
        let p = l.pattern();
        for r in 0..l.n() {
            let range = p.row_ptr()[r] as usize..p.row_ptr()[r + 1] as usize;
            let s: f64 = nv[range].iter().sum();
            assert!(s.abs() < 1e-12);
            assert!((nv[p.diag()[r] as usize] + 1.0).abs() < 1e-15);
        }
    }
}

mod soups {
    use super::*;
    use proptest::prelude::*;

    fn soup() -> impl Strategy<Value = (Vec<Vec3>, Vec<Vec<u32>>)> {
        (3usize..40).prop_flat_map(|n| {
            let coord = prop_oneof![
                4 => -10.0f64..10.0,
                1 => Just(0.0),
                1 => -1e-12f64..1e-12,
                1 => -1e12f64..1e12,
            ];
            let pos = proptest::collection::vec([coord.clone(), coord.clone(), coord], n);
            let face = proptest::collection::btree_set(0..n as u32, 3..=n.min(8)).prop_shuffle_vec();
            (pos, proptest::collection::vec(face, 0..30))
        })
    }

    trait ShuffleSet {
        fn prop_shuffle_vec(self) -> BoxedStrategy<Vec<u32>>;
    }
    impl<S: Strategy<Value = std::collections::BTreeSet<u32>> + 'static> ShuffleSet for S {
        fn prop_shuffle_vec(self) -> BoxedStrategy<Vec<u32>> {
            self.prop_map(|s| s.into_iter().collect::<Vec<u32>>()).prop_shuffle().boxed()
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]
        #[test]
        fn random_polygon_soups_never_panic_and_stay_finite((pos, faces) in soup()) {
            let mesh = Mesh::from_polygons(pos.len(), &faces).unwrap();
            for kind in Kind::ALL {
                for mass in MASSES {
                    let l = laplacian(&mesh, &pos, kind, mass).unwrap();
                    prop_assert!(l.values().iter().all(|x| x.is_finite()));
                    prop_assert!(l.mass().iter().all(|x| x.is_finite()));
                    prop_assert!(l.normalized_values().unwrap().iter().all(|x| x.is_finite()));
                }
            }
        }

        #[test]
        fn arbitrary_index_arrays_are_rejected_or_accepted_without_panic(
            n in 0usize..10,
            cv in proptest::collection::vec(-3i32..12, 0..30),
            fo in proptest::collection::vec(-2i32..32, 0..12),
        ) {
            if let Ok(mesh) = Mesh::new(n, &cv, &fo) {
                let pos = vec![[0.5, 0.25, 1.0]; n];
                let _ = laplacian(&mesh, &pos, Kind::Tqlbo, MassKind::Voronoi).unwrap();
            }
        }
    }
}

#[test]
fn the_pattern_knows_each_edges_face_count() {
    for path in model_paths() {
        let (pos, mesh) = load_obj(&path);
        let table = mesh.edge_table().unwrap();
        for kind in Kind::ALL {
            let l = laplacian(&mesh, &pos, kind, MassKind::Ring).unwrap();
            let p = l.pattern();
            let mut from_pattern: Vec<([u32; 2], u32)> = Vec::new();
            for r in 0..p.n() {
                for e in p.row_ptr()[r] as usize..p.row_ptr()[r + 1] as usize {
                    let c = p.col_idx()[e];
                    if (r as u32) < c && p.edge_faces()[e] > 0 {
                        from_pattern.push(([r as u32, c], p.edge_faces()[e] as u32));
                    }
                }
            }
            let from_table: Vec<([u32; 2], u32)> = table.edges.iter().cloned().zip(table.face_count.iter().cloned()).collect();
            assert_eq!(from_pattern, from_table, "{path:?} {kind:?}");
            let open: Vec<[u32; 2]> = from_table.iter().filter(|(_, c)| *c != 2).map(|(e, _)| *e).collect();
            assert_eq!(p.open_edges(), open);
        }
    }
}

/// `open_edges` skips the blocks of rows without an open edge: a closed mesh of several blocks
/// with two holes, one near its first rows and one near its last, gives exactly the holes' rims
/// (the edge table's edges with a face count other than 2), in order.
#[test]
fn open_edges_finds_holes_in_any_block() {
    let (_, closed) = cube_sphere(40, Split::Quads);
    assert!(closed.n_vertices() > 3 * 2048);
    let nf = closed.n_faces();
    let polys: Vec<Vec<u32>> = closed.faces().enumerate().filter(|(f, _)| *f != 3 && *f != nf - 5).map(|(_, p)| p.to_vec()).collect();
    let mesh = Mesh::from_polygons(closed.n_vertices(), &polys).unwrap();
    let pattern = tqlbo::operators::Pattern::new(&mesh, Kind::Tqlbo.layout()).unwrap();
    let table = mesh.edge_table().unwrap();
    let open: Vec<[u32; 2]> = table.edges.iter().zip(&table.face_count).filter(|(_, &c)| c != 2).map(|(e, _)| *e).collect();
    assert_eq!(open.len(), 8);
    assert!(open[0][0] < 2048 && open[7][0] >= 4096, "the holes are not in the first and a later block: {open:?}");
    assert_eq!(pattern.open_edges(), open);
    let closed_pattern = tqlbo::operators::Pattern::new(&closed, Kind::Tqlbo.layout()).unwrap();
    assert!(closed_pattern.open_edges().is_empty());
}
