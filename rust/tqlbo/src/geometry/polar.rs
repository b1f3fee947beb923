// SPDX-License-Identifier: GPL-3.0-or-later
//! The best rotation of a 3×3 matrix: the rotation factor of its polar decomposition, with the
//! determinant fixed to +1 (Kabsch's algorithm). The local step of as-rigid-as-possible
//! (Sorkine & Alexa 2007) and of the deformation's best-fit rotations, and the rigid fit of a
//! group of anchors.
//!
//! Two routes to the same answer:
//! * scaled Newton iteration `X ← ½(γX + γ⁻¹X⁻ᵀ)` (Higham), quadratic, a few 3×3 cofactor
//!   matrices — several times cheaper than an eigen-decomposition; batched eight matrices at a
//!   time in SIMD lanes ([`best_rotations_in_place`], compiled per instruction set through
//!   [`crate::util::dispatch`]);
//! * the eigen-decomposition of `SᵀS` ([`super::sym3_eigen`]) with the frames completed by
//!   cross products, for what Newton declines: reflections (`det S ≤ 0`), rank-2 covariances
//!   (planar one-rings), slow convergence.

use super::mat3::{add_outer, mat_vec, normalize, outer, Mat3, IDENTITY};
use super::{cross, dot, scale, sub, sym3_eigen};

/// The proper rotation `R` maximising `tr(Rᵀ S)` (the rotation part of the polar
/// decomposition of `S`, with the determinant fixed to +1 as in Kabsch's algorithm). `S` maps
/// rest to deformed (`S = Σ e eᵀ₀`), so `R e₀ ≈ e`. Identity when `S` has rank below 2.
pub fn best_rotation(s: &Mat3) -> Mat3 {
    polar_newton(s).unwrap_or_else(|| best_rotation_svd(s))
}

/// The orthogonal polar factor of `S` by Newton's iteration `X ← ½(γX + γ⁻¹X⁻ᵀ)` with
/// Higham's Frobenius scaling `γ`; quadratic convergence, typically 4–6 steps of a 3×3
/// cofactor matrix, several times cheaper than a 3×3 eigen-decomposition. `None` when
/// `det S ≤ 0` (the polar factor would be a reflection) or the iteration stalls; the caller then
/// uses the SVD route with the determinant fixed.
fn polar_newton(s: &Mat3) -> Option<Mat3> {
    let fro = |m: &Mat3| m.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    let scale0 = fro(s);
    if !(scale0 > 0.0 && scale0.is_finite()) {
        return None;
    }
    let mut x = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            x[r][c] = s[r][c] / scale0;
        }
    }
    for it in 0..20 {
        // Cofactor matrix: cof(X) = det(X) X⁻ᵀ.
        let cof = [cross(x[1], x[2]), cross(x[2], x[0]), cross(x[0], x[1])];
        let det = dot(x[0], cof[0]);
        if !(det > 1e-30) {
            return None;
        }
        let inv_det = 1.0 / det;
        let g = if it < 4 { (fro(&cof) * inv_det.abs() / fro(&x)).sqrt() } else { 1.0 };
        let (a, b) = (0.5 * g, 0.5 * inv_det / g);
        let mut next = [[0.0; 3]; 3];
        let mut diff = 0.0;
        for r in 0..3 {
            for c in 0..3 {
                next[r][c] = a * x[r][c] + b * cof[r][c];
                diff += (next[r][c] - x[r][c]).powi(2);
            }
        }
        x = next;
        if diff < 1e-16 {
            return Some(x);
        }
    }
    None
}

/// Matrices per parallel task when a caller splits a field of matrices over rayon for
/// [`best_rotations_in_place`]: the local steps of Laplacian Deform and of its ARAP energy, and
/// the anchor-group guidance, all use this one size.
pub(crate) const POLAR_CHUNK: usize = 512;

/// Replaces every matrix of `part` by its best rotation ([`best_rotation`]; all-zero → identity),
/// eight at a time in SIMD lanes (see the module documentation).
pub fn best_rotations_in_place(part: &mut [Mat3]) {
    struct Polar<'a>(&'a mut [Mat3]);
    impl crate::util::Kernel for Polar<'_> {
        type Output = ();
        #[inline(always)]
        fn run(self) {
            polar_in_place_generic(self.0)
        }
    }
    crate::util::dispatch(Polar(part))
}

/// Lanes of the vectorised polar decomposition.
const PL: usize = 8;

#[inline(always)]
fn polar_in_place_generic(part: &mut [Mat3]) {
    // Every per-lane quantity is an array over the eight lanes, and every loop runs over the
    // lanes innermost (element-major, lane-minor), so that each statement is a few SIMD
    // instructions: no per-lane reductions inside, no branches (selects instead).
    for group in part.chunks_mut(PL) {
        let n = group.len();
        // Element-major, lane-minor: x[e][l] is element e (row-major) of matrix l.
        let mut x = [[0.0f64; PL]; 9];
        for (l, m) in group.iter().enumerate() {
            for e in 0..9 {
                x[e][l] = m[e / 3][e % 3];
            }
        }
        for l in n..PL {
            for e in 0..9 {
                x[e][l] = if e % 4 == 0 { 1.0 } else { 0.0 };
            }
        }
        let mut ok = [true; PL];
        let mut fx = [0.0f64; PL];
        for e in 0..9 {
            for l in 0..PL {
                fx[l] += x[e][l] * x[e][l];
            }
        }
        let mut inv_fro = [0.0f64; PL];
        for l in 0..PL {
            let fro = fx[l].sqrt();
            // `fro < ∞` rather than `is_finite()`: the same for a non-negative norm (NaN fails
            // both comparisons), and it keeps the loop one SIMD select.
            let good = fro > 0.0 && fro < f64::INFINITY;
            ok[l] = good;
            inv_fro[l] = if good { 1.0 / fro } else { 1.0 };
        }
        // X₀ = S / ‖S‖_F (the polar factor does not depend on the scale).
        let mut fx = [0.0f64; PL];
        for e in 0..9 {
            for l in 0..PL {
                x[e][l] *= inv_fro[l];
                fx[l] += x[e][l] * x[e][l];
            }
        }
        // Scaled Newton X ← ½(γX + γ⁻¹X⁻ᵀ), X⁻ᵀ = cof(X) / det X, Higham's Frobenius scaling
        // γ = (‖X⁻¹‖_F / ‖X‖_F)^½ = (‖cof X‖²_F / (‖X‖²_F det²))^¼ for the first steps; a fixed
        // number of steps at most for every lane.
        for it in 0..POLAR_STEPS {
            let mut c = [[0.0f64; PL]; 9];
            for l in 0..PL {
                c[0][l] = x[4][l] * x[8][l] - x[5][l] * x[7][l];
                c[1][l] = x[5][l] * x[6][l] - x[3][l] * x[8][l];
                c[2][l] = x[3][l] * x[7][l] - x[4][l] * x[6][l];
                c[3][l] = x[7][l] * x[2][l] - x[8][l] * x[1][l];
                c[4][l] = x[8][l] * x[0][l] - x[6][l] * x[2][l];
                c[5][l] = x[6][l] * x[1][l] - x[7][l] * x[0][l];
                c[6][l] = x[1][l] * x[5][l] - x[2][l] * x[4][l];
                c[7][l] = x[2][l] * x[3][l] - x[0][l] * x[5][l];
                c[8][l] = x[0][l] * x[4][l] - x[1][l] * x[3][l];
            }
            let mut det = [0.0f64; PL];
            for l in 0..PL {
                det[l] = x[0][l] * c[0][l] + x[1][l] * c[1][l] + x[2][l] * c[2][l];
                let good = det[l] > 1e-30;
                ok[l] &= good;
                det[l] = if good { det[l] } else { 1.0 };
            }
            let (mut a, mut b) = ([0.5f64; PL], [0.0f64; PL]);
            if it < 4 {
                let mut fc = [0.0f64; PL];
                for e in 0..9 {
                    for l in 0..PL {
                        fc[l] += c[e][l] * c[e][l];
                    }
                }
                for l in 0..PL {
                    let g = (fc[l] / (fx[l] * det[l] * det[l])).sqrt().sqrt();
                    a[l] = 0.5 * g;
                    b[l] = 0.5 / (g * det[l]);
                }
            } else {
                for l in 0..PL {
                    b[l] = 0.5 / det[l];
                }
            }
            let mut change = [0.0f64; PL];
            let mut next_fx = [0.0f64; PL];
            for e in 0..9 {
                for l in 0..PL {
                    let next = a[l] * x[e][l] + b[l] * c[e][l];
                    change[l] += (next - x[e][l]) * (next - x[e][l]);
                    next_fx[l] += next * next;
                    x[e][l] = next;
                }
            }
            fx = next_fx;
            // Quadratic convergence: a step that changed every lane by < 1e-8 (the iterate it
            // started from was that far from the polar factor) left them at ~½(1e-8)²·κ, i.e.
            // orthogonal to rounding for the covariances of a one-ring (κ ≲ 1e2; checked below
            // anyway, and by `vectorised_polar_is_exact_to_rounding`). The scalar route
            // stops at the same change. Near-rigid one-rings — the usual case — get there in
            // 3–4 of the POLAR_STEPS; waiting for a change of 1e-12 cost one more step per
            // group of eight (issue 23, see docs/performance.md, *ARAP*).
            if change.iter().all(|&d| d < 1e-16) {
                break;
            }
        }
        // Converged means orthogonal to rounding: max |XᵀX − I| (rows of X) per lane.
        let mut err = [0.0f64; PL];
        for i in 0..3 {
            for j in i..3 {
                for l in 0..PL {
                    let d = x[3 * i][l] * x[3 * j][l] + x[3 * i + 1][l] * x[3 * j + 1][l] + x[3 * i + 2][l] * x[3 * j + 2][l]
                        - if i == j { 1.0 } else { 0.0 };
                    err[l] = err[l].max(d.abs());
                }
            }
        }
        for (l, m) in group.iter_mut().enumerate() {
            let r: Mat3 = std::array::from_fn(|i| std::array::from_fn(|j| x[3 * i + j][l]));
            // Otherwise (reflection, rank < 3, or slow convergence) the careful scalar route.
            *m = if ok[l] && err[l] < 1e-10 && r.iter().flatten().all(|v| v.is_finite()) {
                r
            } else if m.iter().flatten().all(|&v| v == 0.0) {
                IDENTITY
            } else {
                best_rotation(m)
            };
        }
    }
}

/// Newton steps at most of the vectorised polar decomposition (quadratic convergence: enough
/// for condition numbers up to ~1e4; lanes that are not orthogonal afterwards are redone).
const POLAR_STEPS: usize = 8;

/// [`best_rotation`] through the eigen-decomposition of `SᵀS` (handles rank 2 and reflections).
fn best_rotation_svd(s: &Mat3) -> Mat3 {
    // SᵀS = V Σ² Vᵀ; uₖ = S vₖ / σₖ for the two largest; the third axes are cross products, so
    // both frames are right-handed and R = U Vᵀ is a rotation.
    let mut sts = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            sts[i][j] = s[0][i] * s[0][j] + s[1][i] * s[1][j] + s[2][i] * s[2][j];
        }
    }
    let (vals, vecs) = sym3_eigen(sts);
    if !(vals[2] > 0.0) || !(vals[1] > 1e-20 * vals[2]) {
        return IDENTITY;
    }
    let va = [vecs[0][2], vecs[1][2], vecs[2][2]];
    let vb0 = [vecs[0][1], vecs[1][1], vecs[2][1]];
    let vb = normalize(sub(vb0, scale(va, dot(vb0, va))));
    let vc = cross(va, vb);
    let ua = normalize(mat_vec(s, va));
    let ub0 = mat_vec(s, vb);
    let ub = normalize(sub(ub0, scale(ua, dot(ub0, ua))));
    let uc = cross(ua, ub);
    let mut r = outer(ua, va);
    add_outer(&mut r, ub, vb);
    add_outer(&mut r, uc, vc);
    if r.iter().flatten().all(|x| x.is_finite()) {
        r
    } else {
        IDENTITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec3;

    fn rot(axis: Vec3, angle: f64) -> Mat3 {
        let a = normalize(axis);
        let (s, c) = angle.sin_cos();
        let k = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]];
        let mut r = IDENTITY;
        for i in 0..3 {
            for j in 0..3 {
                let kk: f64 = (0..3).map(|m| k[i][m] * k[m][j]).sum();
                r[i][j] += s * k[i][j] + (1.0 - c) * kk;
            }
        }
        r
    }

    #[test]
    fn newton_polar_matches_the_svd_route() {
        let mut seed = 7u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let r = rot([rnd(), rnd(), rnd()], 3.0 * rnd());
            // A rotation times a random SPD stretch.
            let a = [[rnd(), rnd(), rnd()], [rnd(), rnd(), rnd()], [rnd(), rnd(), rnd()]];
            let mut p = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    p[i][j] = (0..3).map(|k| a[k][i] * a[k][j]).sum::<f64>() + if i == j { 0.3 } else { 0.0 };
                }
            }
            let mut s = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    s[i][j] = (0..3).map(|k| r[i][k] * p[k][j]).sum();
                }
            }
            let newton = polar_newton(&s).expect("det > 0");
            let svd = best_rotation_svd(&s);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((newton[i][j] - r[i][j]).abs() < 1e-9, "{newton:?} vs {r:?}");
                    assert!((svd[i][j] - r[i][j]).abs() < 1e-9, "{svd:?} vs {r:?}");
                }
            }
        }
        // A reflection: Newton declines, the SVD route returns a proper rotation.
        let refl = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        assert!(polar_newton(&refl).is_none());
    }

    #[test]
    fn vectorised_polar_matches_the_scalar_one() {
        let mut seed = 11u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        // Random matrices (some with negative determinant), a planar (rank 2) one, a zero one,
        // an ill-conditioned one; 37 of them so the last lane group is partial.
        let mut mats: Vec<Mat3> = (0..34).map(|_| std::array::from_fn(|_| std::array::from_fn(|_| rnd()))).collect();
        mats.push([[1.0, 0.2, 0.0], [0.1, 1.0, 0.0], [0.0, 0.0, 0.0]]);
        mats.push([[0.0; 3]; 3]);
        mats.push([[1.0, 0.0, 0.0], [0.0, 1e-5, 0.0], [0.0, 0.0, 1.0]]);
        let mut got = mats.clone();
        best_rotations_in_place(&mut got);
        for (m, r) in mats.iter().zip(&got) {
            let expect = if m.iter().flatten().all(|&v| v == 0.0) { IDENTITY } else { best_rotation(m) };
            for i in 0..3 {
                for j in 0..3 {
                    assert!((r[i][j] - expect[i][j]).abs() < 1e-8, "{m:?}: {r:?} vs {expect:?}");
                }
            }
            let det = dot(r[0], cross(r[1], r[2]));
            assert!((det - 1.0).abs() < 1e-9);
        }
    }

    /// The vectorised route is the polar factor to rounding for the covariances the local
    /// steps see (a rotation times a stretch of condition number up to 100): every entry within
    /// 1e-14 of the rotation the matrix was made from. Fails if the early exit of the Newton
    /// steps stops before the iterate is orthogonal to rounding (a change threshold of 1e-6
    /// gives 3.5e-13 here).
    #[test]
    fn vectorised_polar_is_exact_to_rounding() {
        let mut seed = 5u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let (mut mats, mut rots) = (Vec::new(), Vec::new());
        for k in 0..2000 {
            let r = rot([rnd(), rnd(), rnd()], 3.0 * rnd());
            // A stretch U diag(σ) Uᵀ with σ in [1, κ], κ from 1 (rigid) to 100.
            let u = rot([rnd(), rnd(), rnd()], 3.0 * rnd());
            let kappa = 1.0 + 99.0 * (k as f64 / 1999.0).powi(2);
            let sig = [1.0, 1.0 + (kappa - 1.0) * 0.5 * (1.0 + rnd()), kappa];
            let mut s = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    // (R U diag(σ) Uᵀ)ᵢⱼ
                    s[i][j] = (0..3).map(|a| (0..3).map(|m| r[i][m] * u[m][a]).sum::<f64>() * sig[a] * u[j][a]).sum();
                }
            }
            mats.push(s);
            rots.push(r);
        }
        best_rotations_in_place(&mut mats);
        let worst = mats
            .iter()
            .zip(&rots)
            .map(|(m, r)| (0..9).map(|e| (m[e / 3][e % 3] - r[e / 3][e % 3]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        assert!(worst <= 1e-14, "the vectorised polar factor is {worst:e} off the rotation");
    }

    /// The cost of the batched route on covariances like a smooth surface's one-rings (a
    /// rotation times a stretch whose smallest singular value is 1 … 1e-3 of the largest): run
    /// with `--ignored --nocapture`, under `valgrind --tool=callgrind` for instruction counts
    /// (independent of the machine's load).
    #[test]
    #[ignore]
    fn zz_polar_cost() {
        let mut seed = 9u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let n = 48_000;
        let mut mats: Vec<Mat3> = (0..n)
            .map(|k| {
                let r = rot([rnd(), rnd(), rnd()], 3.0 * rnd());
                let u = rot([rnd(), rnd(), rnd()], 3.0 * rnd());
                let small = 10f64.powf(-3.0 * (k % 97) as f64 / 96.0);
                let sig = [1.0, 0.5 + 0.5 * rnd().abs(), small];
                std::array::from_fn(|i| {
                    std::array::from_fn(|j| (0..3).map(|a| (0..3).map(|m| r[i][m] * u[m][a]).sum::<f64>() * sig[a] * u[j][a]).sum())
                })
            })
            .collect();
        let t = std::time::Instant::now();
        best_rotations_in_place(&mut mats);
        println!("{n} polar factors: {:.2} ms", 1e3 * t.elapsed().as_secs_f64());
    }

    #[test]
    fn best_rotation_recovers_rotations_even_from_planar_rings() {
        let r = rot([0.3, -1.0, 0.5], 2.4);
        // Planar edge set (rank 2 covariance) and a full one.
        for edges in [vec![[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [-1.0, -1.0, 0.0]], vec![[1.0, 0.2, 0.1], [0.0, 1.0, 0.3], [0.2, 0.1, 1.0]]] {
            let mut s = [[0.0; 3]; 3];
            for e in &edges {
                add_outer(&mut s, mat_vec(&r, *e), *e);
            }
            let got = best_rotation(&s);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((got[i][j] - r[i][j]).abs() < 1e-12, "{got:?} vs {r:?}");
                }
            }
        }
        // A reflection-only covariance still yields a proper rotation.
        let s = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -0.5]];
        let got = best_rotation(&s);
        let det = dot(got[0], cross(got[1], got[2]));
        assert!((det - 1.0).abs() < 1e-12);
    }
}
