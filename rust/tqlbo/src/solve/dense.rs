// SPDX-License-Identifier: GPL-3.0-or-later
//! Small dense symmetric positive definite systems (a handful of unknowns: Anderson's
//! least-squares coefficients), by a plain Cholesky on nested `Vec`s; and small semi-definite
//! Gram systems of nearly dependent bases (the smoothing λ-family's reduced basis), by a
//! Jacobi-scaled Cholesky that drops the unknowns whose pivot vanishes.

/// Solves a small dense SPD system by Cholesky (`None` if not positive definite).
pub fn spd_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for j in 0..n {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if !(d > 0.0) {
            return None;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..n {
            let mut v = a[i][j];
            for k in 0..j {
                v -= a[i][k] * a[j][k];
            }
            a[i][j] = v / d;
        }
    }
    for i in 0..n {
        for k in 0..i {
            b[i] -= a[i][k] * b[k];
        }
        b[i] /= a[i][i];
    }
    for i in (0..n).rev() {
        for k in i + 1..n {
            b[i] -= a[k][i] * b[k];
        }
        b[i] /= a[i][i];
    }
    Some(b)
}

/// Solves `A X = B` for a small symmetric positive semi-definite `A` (`p × p`, row-major) and
/// three right-hand sides (`b`, one row per unknown, overwritten by `X`). `A` is scaled to unit
/// diagonal and factored by Cholesky in the order of its unknowns; an unknown whose diagonal
/// is not positive, or whose pivot (in the scaled matrix: the squared sine of the angle between
/// its column and the span of the earlier ones) is below `drop`, is left out (its `X` row is
/// 0): the solution in the span of the columns kept. Returns the number of unknowns kept, or
/// `None` when an entry is not finite. Deterministic: a fixed order of operations.
pub fn semidefinite_solve(a: &[f64], p: usize, b: &mut [[f64; 3]], drop: f64) -> Option<usize> {
    if a.len() != p * p || b.len() != p || a.iter().any(|v| !v.is_finite()) || b.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let s: Vec<f64> = (0..p).map(|i| a[i * p + i]).map(|d| if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 }).collect();
    // Lower factor of the kept unknowns, row-major p × p (rows of dropped unknowns unused).
    let mut l = vec![0.0; p * p];
    let mut kept = vec![false; p];
    for j in 0..p {
        if s[j] == 0.0 {
            continue;
        }
        let mut d = a[j * p + j] * s[j] * s[j];
        for k in (0..j).filter(|&k| kept[k]) {
            d -= l[j * p + k] * l[j * p + k];
        }
        if !(d > drop) {
            continue;
        }
        let d = d.sqrt();
        l[j * p + j] = d;
        kept[j] = true;
        for i in j + 1..p {
            if s[i] == 0.0 {
                continue;
            }
            let mut v = a[i * p + j] * s[i] * s[j];
            for k in (0..j).filter(|&k| kept[k]) {
                v -= l[i * p + k] * l[j * p + k];
            }
            l[i * p + j] = v / d;
        }
    }
    let mut y: Vec<[f64; 3]> = (0..p).map(|i| b[i].map(|v| v * s[i])).collect();
    for i in (0..p).filter(|&i| kept[i]) {
        for k in (0..i).filter(|&k| kept[k]) {
            for c in 0..3 {
                y[i][c] -= l[i * p + k] * y[k][c];
            }
        }
        for c in 0..3 {
            y[i][c] /= l[i * p + i];
        }
    }
    for i in (0..p).rev().filter(|&i| kept[i]) {
        for k in (i + 1..p).filter(|&k| kept[k]) {
            for c in 0..3 {
                y[i][c] -= l[k * p + i] * y[k][c];
            }
        }
        for c in 0..3 {
            y[i][c] /= l[i * p + i];
        }
    }
    for i in 0..p {
        b[i] = if kept[i] { y[i].map(|v| v * s[i]) } else { [0.0; 3] };
    }
    Some(kept.iter().filter(|&&k| k).count())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn semidefinite_solve_keeps_the_span_of_independent_columns() {
        // Gram matrix of columns c0, c1, c2 = c0 + c1 (dependent), c3 = 0.
        let cols = [[1.0, 0.0, 2.0], [0.5, 1.0, 0.0], [1.5, 1.0, 2.0], [0.0, 0.0, 0.0]];
        let p = 4;
        let a: Vec<f64> = (0..p * p).map(|e| (0..3).map(|r| cols[e / p][r] * cols[e % p][r]).sum()).collect();
        // Right-hand side of the target t = 2 c0 − c1 (in the span).
        let t = [1.5, -1.0, 4.0];
        let mut b: Vec<[f64; 3]> = (0..p).map(|i| [(0..3).map(|r| cols[i][r] * t[r]).sum(), 0.0, 0.0]).collect();
        assert_eq!(semidefinite_solve(&a, p, &mut b, 1e-14), Some(2));
        assert_eq!((b[2], b[3]), ([0.0; 3], [0.0; 3]));
        assert!((b[0][0] - 2.0).abs() < 1e-12 && (b[1][0] + 1.0).abs() < 1e-12, "{b:?}");
        assert_eq!(semidefinite_solve(&[f64::NAN], 1, &mut [[1.0; 3]], 1e-14), None);
    }

    #[test]
    fn solves_an_spd_system_and_rejects_an_indefinite_one() {
        let a = vec![vec![4.0, 1.0, 0.5], vec![1.0, 3.0, 0.2], vec![0.5, 0.2, 2.0]];
        let x = [1.0, -2.0, 0.5];
        let b: Vec<f64> = (0..3).map(|i| (0..3).map(|j| a[i][j] * x[j]).sum()).collect();
        let got = spd_solve(a, b).unwrap();
        for i in 0..3 {
            assert!((got[i] - x[i]).abs() < 1e-14);
        }
        assert!(spd_solve(vec![vec![1.0, 2.0], vec![2.0, 1.0]], vec![1.0, 1.0]).is_none());
    }
}
