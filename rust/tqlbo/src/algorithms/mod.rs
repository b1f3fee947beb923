// SPDX-License-Identifier: GPL-3.0-or-later
//! The tools built on the operators. One module per tool; each takes a [`crate::Mesh`] and
//! positions and returns new positions (or a skeleton), never touching its inputs.
//!
//! * [`smooth`] — implicit Laplacian smoothing and Enhance/Inflate (thesis ch. 3–4);
//! * [`deform`] — Laplacian deformation with a kept factorisation (thesis ch. 5), and its
//!   as-rigid-as-possible energy in [`arap`];
//! * [`skeleton`] — skeleton extraction by Laplacian contraction (thesis ch. 6, Au et al. 2008);
//! * [`brush`] — the Enhance sculpt brush: the Laplacian of the brush sphere (thesis §3.5);
//! * [`weights`] — automatic skinning weights for an armature (heat diffusion on the operator).

pub mod arap;
pub mod brush;
pub mod deform;
pub mod skeleton;
pub mod smooth;
pub mod weights;
