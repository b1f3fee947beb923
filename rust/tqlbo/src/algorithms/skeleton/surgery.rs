// SPDX-License-Identifier: GPL-3.0-or-later
//! Connectivity surgery (Au et al. 2008 §4.1): half-edge collapses of the contracted mesh,
//! cheapest first, until no face is left.
//!
//! The cost of collapsing `i` into `j` (`j` keeps its position) is
//! `w_a·(F_i(v_j) + F_j(v_j)) + w_b·|v_i − v_j|·Σ_{k∈N(i)} |v_i − v_k|`:
//!
//! * the **shape cost** `F_i(p) = pᵀ Q_i p` sums the squared distances from `p` to the lines of
//!   the edges at `i` (`Q_i = Σ K_ijᵀ K_ij`, `K_ij p = a × p − a × v_i` for the unit edge
//!   direction `a`); quadrics add up on collapse, so a node remembers the edges it absorbed;
//! * the **sampling cost** penalises long edges in regions of long edges, spreading nodes
//!   evenly along the curve.
//!
//! Only edges that still bound a face are collapsed; edges without faces are skeleton edges,
//! so a tube that contracted around a cycle keeps the cycle. Both cost terms scale with the
//! square of length, so the order of collapses does not depend on the model's scale.
//!
//! Implementation: a binary heap of undirected edges keyed by the cheaper direction, with
//! per-vertex version stamps for lazy invalidation; a collapse re-queues the edges around the
//! surviving vertex and the former neighbours of the removed one.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::Result;
use crate::geometry::{norm, sub, Vec3};
use crate::util::{out_of_memory, try_collect, try_to_vec, try_vec, try_with_capacity};

/// The graph left by the collapses.
pub(crate) struct Graph {
    /// Node of every vertex of the contracted mesh.
    pub node_of: Vec<u32>,
    /// Node positions (on the contracted mesh).
    pub nodes: Vec<Vec3>,
    /// Edges `a < b`, sorted.
    pub edges: Vec<[u32; 2]>,
}

#[derive(PartialEq)]
struct Entry {
    cost: f64,
    from: u32,
    to: u32,
    ver_from: u32,
    ver_to: u32,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on cost; ties broken by vertex ids for determinism.
        o.cost.total_cmp(&self.cost).then_with(|| o.from.cmp(&self.from)).then_with(|| o.to.cmp(&self.to))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Symmetric 4×4 quadric, upper triangle: 00 01 02 03 11 12 13 22 23 33.
type Quadric = [f64; 10];

fn edge_quadric(vi: Vec3, vj: Vec3) -> Quadric {
    let d = sub(vj, vi);
    let l = norm(d);
    if !(l > 0.0 && l.is_finite()) {
        return [0.0; 10];
    }
    let a = [d[0] / l, d[1] / l, d[2] / l];
    let av = a[0] * vi[0] + a[1] * vi[1] + a[2] * vi[2];
    // |p − v|² − (a·(p − v))² = pᵀ(I − aaᵀ)p + 2 pᵀ(a(a·v) − v) + |v|² − (a·v)².
    let b = [a[0] * av - vi[0], a[1] * av - vi[1], a[2] * av - vi[2]];
    let c = vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2] - av * av;
    [1.0 - a[0] * a[0], -a[0] * a[1], -a[0] * a[2], b[0], 1.0 - a[1] * a[1], -a[1] * a[2], b[1], 1.0 - a[2] * a[2], b[2], c]
}

#[inline]
fn eval(q: &Quadric, p: Vec3) -> f64 {
    let [x, y, z] = p;
    q[0] * x * x
        + q[4] * y * y
        + q[7] * z * z
        + 2.0 * (q[1] * x * y + q[2] * x * z + q[5] * y * z)
        + 2.0 * (q[3] * x + q[6] * y + q[8] * z)
        + q[9]
}

/// Collapses edges of the triangle complex `tris` over `n` vertices at positions `pos` until
/// no triangle is left.
pub(crate) fn collapse(n: usize, tris: &[[u32; 3]], pos: &[Vec3], wa: f64, wb: f64) -> Result<Graph> {
    let mut adj: Vec<Vec<u32>> = try_vec(n, Vec::new(), "the surgery's vertex neighbours")?;
    let mut vf: Vec<Vec<u32>> = try_vec(n, Vec::new(), "the surgery's vertex → triangle map")?;
    let mut tri: Vec<[u32; 3]> = try_to_vec(tris, "the surgery's triangles")?;
    let mut alive = try_vec(tris.len(), true, "the surgery's live triangles")?;
    for (t, f) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            adj[a as usize].push(b);
            adj[b as usize].push(a);
            vf[f[k] as usize].push(t as u32);
        }
    }
    for a in adj.iter_mut() {
        a.sort_unstable();
        a.dedup();
    }
    let mut q: Vec<Quadric> = try_collect(
        (0..n).map(|i| {
            let mut s = [0.0; 10];
            for &j in &adj[i] {
                let e = edge_quadric(pos[i], pos[j as usize]);
                for k in 0..10 {
                    s[k] += e[k];
                }
            }
            s
        }),
        "the surgery's quadrics",
    )?;
    let len_sum = |adj: &[Vec<u32>], i: usize| -> f64 { adj[i].iter().map(|&k| norm(sub(pos[i], pos[k as usize]))).sum() };
    let mut lsum: Vec<f64> = try_collect((0..n).map(|i| len_sum(&adj, i)), "the surgery's edge-length sums")?;
    let mut ver = try_vec(n, 0u32, "the surgery's vertex versions")?;
    let mut parent: Vec<u32> = try_collect(0..n as u32, "the surgery's collapse forest")?;

    let cost = |q: &[Quadric], lsum: &[f64], i: usize, j: usize| -> f64 {
        let pj = pos[j];
        wa * (eval(&q[i], pj) + eval(&q[j], pj)).max(0.0) + wb * norm(sub(pos[i], pj)) * lsum[i]
    };
    let entry = |q: &[Quadric], lsum: &[f64], ver: &[u32], u: usize, w: usize| -> Entry {
        let (cu, cw) = (cost(q, lsum, u, w), cost(q, lsum, w, u));
        let (from, to, c) = if cu <= cw { (u, w, cu) } else { (w, u, cw) };
        Entry { cost: c, from: from as u32, to: to as u32, ver_from: ver[from], ver_to: ver[to] }
    };
    let mut heap = BinaryHeap::new();
    heap.try_reserve_exact(3 * n).map_err(|_| out_of_memory(3 * n * std::mem::size_of::<Entry>(), "the surgery's edge queue"))?;
    for u in 0..n {
        for &w in &adj[u] {
            if (w as usize) > u {
                heap.push(entry(&q, &lsum, &ver, u, w as usize));
            }
        }
    }
    // Does the edge still bound a live face? (Scan the shorter face list.)
    let has_face = |tri: &[[u32; 3]], alive: &[bool], vf: &[Vec<u32>], u: usize, w: usize| -> bool {
        let (a, b) = if vf[u].len() <= vf[w].len() { (u, w as u32) } else { (w, u as u32) };
        vf[a].iter().any(|&t| alive[t as usize] && tri[t as usize].contains(&b))
    };
    while let Some(e) = heap.pop() {
        let (i, j) = (e.from as usize, e.to as usize);
        if parent[i] != i as u32 || parent[j] != j as u32 {
            continue; // an endpoint was merged: the edge lives on under its new name
        }
        if ver[i] != e.ver_from || ver[j] != e.ver_to {
            // Lazy update: the cost changed since this entry was queued; re-queue it at its
            // current cost if the edge still exists.
            if adj[i].binary_search(&(j as u32)).is_ok() {
                heap.push(entry(&q, &lsum, &ver, i, j));
            }
            continue;
        }
        if !has_face(&tri, &alive, &vf, i, j) {
            continue;
        }
        // Collapse i → j.
        parent[i] = j as u32;
        let faces_i = std::mem::take(&mut vf[i]);
        for &t in &faces_i {
            let tu = t as usize;
            if !alive[tu] {
                continue;
            }
            if tri[tu].contains(&(j as u32)) {
                alive[tu] = false;
            } else {
                for c in tri[tu].iter_mut() {
                    if *c == i as u32 {
                        *c = j as u32;
                    }
                }
                vf[j].push(t);
            }
        }
        // Drop dead faces from j's list now and then (amortised linear).
        if vf[j].len() > 32 && vf[j].len().is_power_of_two() {
            vf[j].retain(|&t| alive[t as usize]);
        }
        let nbrs = std::mem::take(&mut adj[i]);
        for &k in &nbrs {
            let ku = k as usize;
            if ku == j {
                continue;
            }
            let ak = &mut adj[ku];
            if let Ok(p) = ak.binary_search(&(i as u32)) {
                ak.remove(p);
            }
            if let Err(p) = ak.binary_search(&(j as u32)) {
                ak.insert(p, j as u32);
                let aj = &mut adj[j];
                if let Err(p2) = aj.binary_search(&k) {
                    aj.insert(p2, k);
                }
            }
        }
        if let Ok(p) = adj[j].binary_search(&(i as u32)) {
            adj[j].remove(p);
        }
        let qi = q[i];
        for k in 0..10 {
            q[j][k] += qi[k];
        }
        // Costs that changed: everything at j (its quadric) and at i's former neighbours
        // (their edge lengths). Bump versions; stale entries are re-costed when popped.
        lsum[j] = len_sum(&adj, j);
        ver[j] = ver[j].wrapping_add(1);
        for &k in &nbrs {
            let ku = k as usize;
            if ku != j {
                lsum[ku] = len_sum(&adj, ku);
                ver[ku] = ver[ku].wrapping_add(1);
            }
        }
        // The edges (k, j) that replace (k, i) need an entry under their new name.
        for &k in &nbrs {
            if k as usize != j {
                heap.push(entry(&q, &lsum, &ver, k as usize, j));
            }
        }
        // Keep a stale entry for every other edge of a bumped vertex: they already have one.
    }

    // Roots are the nodes.
    let mut id = try_vec(n, u32::MAX, "the surgery's node ids")?;
    let roots = (0..n).filter(|&v| parent[v] == v as u32).count();
    let mut nodes = try_with_capacity(roots, "the skeleton's nodes")?;
    for v in 0..n {
        if parent[v] == v as u32 {
            id[v] = nodes.len() as u32;
            nodes.push(pos[v]);
        }
    }
    let mut node_of = try_vec(n, 0u32, "the vertex → node map")?;
    for v in 0..n {
        let mut r = v;
        while parent[r] != r as u32 {
            r = parent[r] as usize;
        }
        // Path compression keeps this linear overall.
        let mut y = v;
        while parent[y] != r as u32 && y != r {
            let nx = parent[y] as usize;
            parent[y] = r as u32;
            y = nx;
        }
        node_of[v] = id[r];
    }
    let mut edges: Vec<[u32; 2]> = Vec::new();
    for v in 0..n {
        if parent[v] == v as u32 {
            edges.try_reserve(adj[v].len()).map_err(|_| out_of_memory((edges.len() + adj[v].len()) * 8, "the skeleton's edges"))?;
            for &w in &adj[v] {
                if (w as usize) > v {
                    edges.push([id[v], id[w as usize]]);
                }
            }
        }
    }
    for e in edges.iter_mut() {
        if e[0] > e[1] {
            e.swap(0, 1);
        }
    }
    edges.sort_unstable();
    edges.dedup();
    Ok(Graph { node_of, nodes, edges })
}
