// SPDX-License-Identifier: GPL-3.0-or-later
//! The core's four tools on one real model, printed to full precision, so that runs on two
//! platforms can be compared number for number (`scripts/platforms/compare_runs.py`).
//!
//! ```text
//! cargo run --release -p tqlbo --example platform_check -- MODEL.obj OUT.txt
//! ```
//!
//! `scripts/test --platforms` builds it for Linux and for `x86_64-pc-windows-gnu`, runs the
//! Windows build under Wine, and requires every number to agree within 1e-9 of the model's
//! bounding-box diagonal. What it runs, and why each part is there:
//!
//! * the TQLBO operator (stiffness and mass) applied to the positions: the parallel assembly on
//!   rayon's thread pool (two threads, so the pool really splits the work);
//! * one implicit smoothing of 2 iterations (the sparse Cholesky, its supernodal sweeps — the
//!   kernels behind `util::dispatch`, the one SIMD dispatch — and the refined solve);
//! * a Laplacian Deform pose (ARAP, hard anchors at both ends, one end turned 40°): the polar
//!   decompositions (the other dispatched kernel) and Anderson acceleration;
//! * a skeleton (contraction, surgery, refinement);
//! * a panic caught with `catch_unwind`: the path the Python binding takes to turn a Rust panic
//!   into `tqlbo.InternalError` instead of aborting Blender (the crate is built with
//!   `panic = "unwind"`).
//!
//! The output is plain text: `key value` lines for the facts of the platform (which are printed,
//! not compared), then `name i x y z` lines of `{:e}` floats (Rust prints the shortest string
//! that reads back to the same `f64`).

use std::fmt::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};

use tqlbo::algorithms::deform::{Binding, Options as DeformOptions};
use tqlbo::algorithms::skeleton::{self, Options as SkeletonOptions};
use tqlbo::algorithms::smooth::{self, SmoothParams};
use tqlbo::{laplacian, Kind, MassKind, Mesh, Vec3};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: platform_check MODEL.obj OUT.txt");
        std::process::exit(2);
    }
    match run(&args[1]) {
        Ok(text) => {
            if let Err(e) = std::fs::write(&args[2], text) {
                eprintln!("platform_check: cannot write {}: {e}", args[2]);
                std::process::exit(1);
            }
        }
        Err(e) => {
            eprintln!("platform_check: {e}");
            std::process::exit(1);
        }
    }
}

fn run(model: &str) -> Result<String, String> {
    rayon::ThreadPoolBuilder::new().num_threads(2).build_global().map_err(|e| e.to_string())?;
    let (pos, polys) = read_obj(model)?;
    let mesh = Mesh::from_polygons(pos.len(), &polys).map_err(|e| e.to_string())?;
    let mut out = String::new();
    let _ = writeln!(out, "platform {}-{}", std::env::consts::OS, std::env::consts::ARCH);
    let _ = writeln!(out, "threads {}", rayon::current_num_threads());
    let _ = writeln!(out, "simd {}", tqlbo::util::simd_level());
    let _ = writeln!(out, "vertices {}", pos.len());
    let _ = writeln!(out, "diagonal {:e}", diagonal(&pos));

    // The panic-to-error path: a panic unwinds to catch_unwind, and the program goes on.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let n = pos.len();
    let caught = catch_unwind(AssertUnwindSafe(|| -> usize { panic!("deliberate panic at {n} vertices") }));
    std::panic::set_hook(hook);
    let message = match caught {
        Ok(_) => return Err("the deliberate panic was not raised".into()),
        Err(payload) => {
            payload.downcast_ref::<String>().cloned().or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
        }
    };
    if message != format!("deliberate panic at {n} vertices") {
        return Err(format!("the caught panic carries {message:?}"));
    }
    let _ = writeln!(out, "panic caught");

    // The operator: L·P (stiffness times positions) and the lumped mass.
    let lap = laplacian(&mesh, &pos, Kind::Tqlbo, MassKind::Barycentric).map_err(|e| e.to_string())?;
    let mut lp = vec![[0.0; 3]; pos.len()];
    lap.mul_points(&pos, &mut lp);
    points(&mut out, "operator", &lp);
    let mass: Vec<Vec3> = lap.mass().iter().map(|&m| [m, 0.0, 0.0]).collect();
    points(&mut out, "mass", &mass);

    // A smoothing.
    let params = SmoothParams { lambda_factor: 1.0, iterations: 2, ..SmoothParams::default() };
    let (smoothed, _) = smooth::smooth(&mesh, &pos, None, Kind::Tqlbo, &params, &mut |_| true).map_err(|e| e.to_string())?;
    points(&mut out, "smooth", &smoothed);

    // A deform pose: the lowest and highest 10 % along y anchored, the top turned 40° about z.
    let (lo, hi) = extent(&pos, 1);
    let weights: Vec<f64> =
        pos.iter().map(|p| if p[1] < lo + 0.1 * (hi - lo) || p[1] > hi - 0.1 * (hi - lo) { 1.0 } else { 0.0 }).collect();
    let bind = Binding::new(&mesh, &pos, &weights, DeformOptions::default()).map_err(|e| e.to_string())?;
    let (c, s) = (40f64.to_radians().cos(), 40f64.to_radians().sin());
    let targets: Vec<Vec3> = bind
        .anchors()
        .iter()
        .map(|&a| {
            let p = pos[a as usize];
            if p[1] > hi - 0.1 * (hi - lo) {
                [c * p[0] - s * (p[1] - hi), s * p[0] + c * (p[1] - hi) + hi, p[2]]
            } else {
                p
            }
        })
        .collect();
    let posed = bind.solve(&targets, 4).map_err(|e| e.to_string())?;
    points(&mut out, "deform", &posed);

    // A skeleton.
    let sk = skeleton::skeleton(&mesh, &pos, &SkeletonOptions::default(), &mut |_| true).map_err(|e| e.to_string())?;
    let _ = writeln!(out, "skeleton_edges {}", sk.edges.len());
    points(&mut out, "skeleton", &sk.nodes);
    Ok(out)
}

fn points(out: &mut String, name: &str, p: &[Vec3]) {
    for (i, q) in p.iter().enumerate() {
        let _ = writeln!(out, "{name} {i} {:e} {:e} {:e}", q[0], q[1], q[2]);
    }
}

fn extent(pos: &[Vec3], axis: usize) -> (f64, f64) {
    pos.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[axis]), hi.max(p[axis])))
}

fn diagonal(pos: &[Vec3]) -> f64 {
    (0..3).map(|a| extent(pos, a)).map(|(lo, hi)| (hi - lo) * (hi - lo)).sum::<f64>().sqrt()
}

/// `v` and `f` lines of an OBJ file (polygons kept; `v/vt/vn` and negative indices accepted).
fn read_obj(path: &str) -> Result<(Vec<Vec3>, Vec<Vec<u32>>), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let (mut pos, mut polys) = (Vec::new(), Vec::new());
    for (no, line) in text.lines().enumerate() {
        let bad = || format!("{path}:{}: cannot read {line:?}", no + 1);
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|t| t.parse().map_err(|_| bad())).collect::<Result<_, _>>()?;
                if c.len() != 3 {
                    return Err(bad());
                }
                pos.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let face = it
                    .map(|t| {
                        let k: i64 = t.split('/').next().unwrap_or("").parse().map_err(|_| bad())?;
                        let k = if k > 0 { k - 1 } else { pos.len() as i64 + k };
                        u32::try_from(k).map_err(|_| bad())
                    })
                    .collect::<Result<Vec<u32>, String>>()?;
                polys.push(face);
            }
            _ => {}
        }
    }
    Ok((pos, polys))
}
