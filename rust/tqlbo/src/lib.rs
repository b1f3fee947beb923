// SPDX-License-Identifier: GPL-3.0-or-later
//! # tqlbo — Laplacian mesh processing for triangle, quad and polygon meshes
//!
//! The core of TQ Laplacian: pure Rust, no Python. It implements the adapted Laplace–Beltrami
//! operator for hybrid quad/triangle meshes of A. Pinzón's thesis ("An Adapted Laplacian
//! Operator for Hybrid Quad/Triangle Meshes"; TQLBO, SIBGRAPI 2013), its n-gon extension and
//! the standard alternatives, and the algorithms built on them.
//!
//! Data flows one way: flat arrays in Blender's layout ([`mesh::Mesh`]: `corner_verts`,
//! `face_offsets`; positions as `[f64; 3]`) → operators ([`operators`]) → algorithms → new
//! positions. Nothing here panics on bad input: every public function validates and returns
//! [`Error`].
//!
//! Modules, in the order data flows through them (each depends only on those above it):
//! * [`util`] — fallible allocation of buffers sized by the input (public: the binding uses it);
//!   crate-internal: disjoint slice parts for parallel workers, the one SIMD dispatch;
//! * [`geometry`] — small fixed-size geometry (cotangents, masses, 3×3 eigen, 3×3 matrices, the
//!   best-fit rotation and its batched SIMD polar decomposition);
//! * [`mesh`] — validated connectivity and what follows from it alone (edge table, vertex →
//!   face map, locality order, disjoint sets) and the vertex normals;
//! * [`scratch`] — large work buffers kept between calls (page faults cost a third of a solve);
//! * [`solve`] — the linear-algebra layer, independent of the operators: symmetric sparse
//!   matrices, the one sparse Cholesky (kept symbolic analysis, tree-parallel supernodal solves),
//!   Jacobi-PCG, normal equations, sparse QR, Anderson acceleration, spectral estimates;
//! * [`operators`] — the Laplacians: stiffness `C` (symmetric, NSD) and lumped mass `M`, and the
//!   one per-face kernel;
//! * [`algorithms`] — smoothing/enhance, deformation, skeleton extraction, the sculpt brush: the
//!   tools' logic only, on the layers above.

pub mod algorithms;
pub mod error;
pub mod geometry;
pub mod mesh;
pub mod operators;
pub mod scratch;
pub mod solve;
pub mod util;

pub use error::{Error, Result};
pub use geometry::Vec3;
pub use mesh::Mesh;
pub use operators::{laplacian, Assembler, Kind, Laplacian, MassKind};
