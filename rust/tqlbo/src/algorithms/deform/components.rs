// SPDX-License-Identifier: GPL-3.0-or-later
//! Which vertices can be solved for, and what happens to the others.
//!
//! * Every connected part of the operator's graph with a free vertex needs an anchor, or its
//!   position is undetermined (the normal matrix would be singular): checked before anything is
//!   factored, with the size of the part and a vertex to look at.
//! * A vertex all of whose faces are degenerate has an empty Laplacian row: it is not an unknown
//!   but a *follower*, moved by the mean displacement of its already placed edge neighbours, in
//!   breadth-first order from the solved vertices.

use std::collections::VecDeque;

use super::{Role, NONE};
use crate::error::{Error, Result};
use crate::solve::SymMatrix;
use crate::util::{try_collect, try_vec, try_with_capacity};

/// Every part of the operator's graph that contains a free vertex must contain an anchor.
pub(super) fn check_components(c: &SymMatrix, roles: &[Role], row_scale: &[f64]) -> Result<()> {
    let n = c.n();
    let (rp, ci, values) = (&c.pattern.col_ptr, &c.pattern.row_idx, &c.values);
    let mut comp = try_vec(n, NONE, "the connected parts")?;
    let mut queue = VecDeque::new();
    let mut bad_parts = 0usize;
    let mut bad_vertices = 0usize;
    let mut example = None;
    let mut n_comp = 0u32;
    for s in 0..n {
        if comp[s] != NONE || !matches!(roles[s], Role::Free | Role::Anchor) {
            continue;
        }
        comp[s] = n_comp;
        queue.push_back(s);
        let (mut size, mut has_anchor, mut has_free) = (0usize, false, false);
        while let Some(v) = queue.pop_front() {
            size += 1;
            has_anchor |= roles[v] == Role::Anchor;
            has_free |= roles[v] == Role::Free;
            for e in rp[v] as usize..rp[v + 1] as usize {
                let w = ci[e] as usize;
                if w == v || comp[w] != NONE || !matches!(roles[w], Role::Free | Role::Anchor) {
                    continue;
                }
                // Couplings at rounding level (e.g. the diagonals of a perfect square) do not count.
                if values[e].abs() > 1e-12 * row_scale[v].max(row_scale[w]) {
                    comp[w] = n_comp;
                    queue.push_back(w);
                }
            }
        }
        if has_free && !has_anchor {
            bad_parts += 1;
            bad_vertices += size;
            example.get_or_insert((s, size));
        }
        n_comp += 1;
    }
    if let Some((v, size)) = example {
        let parts = if bad_parts == 1 {
            format!("a connected part of {size} vertices (the one containing vertex {v}) has no anchor")
        } else {
            format!("{bad_parts} connected parts ({bad_vertices} vertices; one contains vertex {v}) have no anchor")
        };
        return Err(Error::param(format!(
            "{parts}: every connected part needs at least one anchor vertex, otherwise its position is undetermined"
        )));
    }
    Ok(())
}

/// Breadth-first placement order of the followers (zero-row vertices with faces): each averages
/// the displacement of its already placed edge neighbours.
pub(super) fn follower_order(roles: &[Role], ptr: &[u32], idx: &[u32]) -> Result<(Vec<u32>, Vec<u32>, Vec<u32>)> {
    let n = roles.len();
    let mut pending: Vec<usize> = try_with_capacity(roles.iter().filter(|&&r| r == Role::Follower).count(), "the followers")?;
    pending.extend((0..n).filter(|&v| roles[v] == Role::Follower));
    if pending.is_empty() {
        return Ok((Vec::new(), vec![0], Vec::new()));
    }
    let mut placed: Vec<bool> = try_collect(roles.iter().map(|&r| matches!(r, Role::Anchor | Role::Free)), "the placed vertices")?;
    let mut order = try_with_capacity(pending.len(), "the follower order")?;
    let mut fptr = try_with_capacity(pending.len() + 1, "the follower order")?;
    fptr.push(0u32);
    let mut src = Vec::new();
    let mut frontier: Vec<usize> = pending;
    loop {
        let mut next = Vec::new();
        let mut layer = Vec::new();
        for &v in &frontier {
            let nb: Vec<u32> = idx[ptr[v] as usize..ptr[v + 1] as usize].iter().copied().filter(|&w| placed[w as usize]).collect();
            if nb.is_empty() {
                next.push(v);
            } else {
                layer.push((v, nb));
            }
        }
        if layer.is_empty() {
            if let Some(&v) = next.first() {
                return Err(Error::param(format!(
                    "{} vertices (e.g. vertex {v}) touch only degenerate (zero-area) faces and are not connected to any anchor",
                    next.len()
                )));
            }
            break;
        }
        for (v, nb) in layer {
            placed[v] = true;
            order.push(v as u32);
            src.extend(nb);
            fptr.push(src.len() as u32);
        }
        if next.is_empty() {
            break;
        }
        frontier = next;
    }
    Ok((order, fptr, src))
}
