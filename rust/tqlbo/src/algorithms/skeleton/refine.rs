// SPDX-License-Identifier: GPL-3.0-or-later
//! Embedding refinement and pruning.
//!
//! Contraction pulls a tube to a curve that is close to, but not on, its axis (a torus's core
//! circle ends up inside its true radius, a bent limb towards the inside of the bend). Every
//! node is therefore moved back to the centre of the original mesh region it stands for:
//!
//! * a node with two or more neighbours goes to the mean of the centroids of the **cuts**
//!   between its region and each neighbour's — the curves on the original surface where the
//!   regions meet, which are cross-sections of the tube. A cut's centroid is its line
//!   integral (segments through the midpoints of the mesh edges it crosses, weighted by their
//!   length), so it lies on the axis for a circular cross-section however the surface is
//!   sampled. (The area centroid of a region does not: on a torus the outer half of a band has
//!   more area than the inner half and the centroid drifts outwards by r²/2R.)
//! * a leaf (or an isolated node) goes to the area centroid of its region, which is the middle
//!   of the cap it stands for.
//!
//! Pruning: a leaf branch (leaf up to the first junction) shorter than the local radius at its
//! junction — the mean distance from the junction's region to the junction — is a twig:
//! its nodes' regions are merged into the junction. A junction keeps at least two branches.

use std::collections::HashMap;

use super::surgery::Graph;
use crate::error::Result;
use crate::geometry::{add, norm, scale, sub, Vec3};
use crate::util::{try_collect, try_vec, try_with_capacity};

/// What [`embed`] returns: (nodes, edges, node of each vertex, twigs pruned).
pub(crate) type Embedded = (Vec<Vec3>, Vec<[u32; 2]>, Vec<u32>, usize);

/// Refines and prunes the surgery graph; returns (nodes, edges, node of each vertex, twigs pruned).
pub(crate) fn embed(orig: &[Vec3], tris: &[[u32; 3]], g: Graph, refine: bool, prune: bool) -> Result<Embedded> {
    let Graph { mut node_of, mut nodes, mut edges } = g;
    if refine {
        nodes = centres(orig, tris, &node_of, &edges, &nodes)?;
    }
    let mut pruned = 0;
    for _pass in 0..16 {
        let mut changed = false;
        for step in 0..2 {
            let (map, survivor, count) = match step {
                0 if refine => absorb_caps(orig, &node_of, &nodes, &edges)?,
                1 if prune => twigs(orig, &node_of, &nodes, &edges)?,
                _ => continue,
            };
            if count == 0 {
                continue;
            }
            changed = true;
            if step == 1 {
                pruned += count;
            }
            merge(&map, &survivor, &mut node_of, &mut nodes, &mut edges)?;
            if refine {
                nodes = centres(orig, tris, &node_of, &edges, &nodes)?;
            }
        }
        if !changed {
            break;
        }
    }
    Ok((nodes, edges, node_of, pruned))
}

/// Applies a merge map (old node → new node; `survivor[old]` keeps its position).
fn merge(map: &[u32], survivor: &[bool], node_of: &mut [u32], nodes: &mut Vec<Vec3>, edges: &mut Vec<[u32; 2]>) -> Result<()> {
    let k = survivor.iter().filter(|&&s| s).count();
    let mut kept = try_vec(k, [0.0; 3], "the merged nodes")?;
    for (old, &m) in map.iter().enumerate() {
        if survivor[old] {
            kept[m as usize] = nodes[old];
        }
    }
    for v in node_of.iter_mut() {
        *v = map[*v as usize];
    }
    let mut ne: Vec<[u32; 2]> = try_with_capacity(edges.len(), "the merged edges")?;
    ne.extend(edges.iter().filter_map(|e| {
        let (a, b) = (map[e[0] as usize], map[e[1] as usize]);
        (a != b).then_some([a.min(b), a.max(b)])
    }));
    ne.sort_unstable();
    ne.dedup();
    *edges = ne;
    *nodes = kept;
    Ok(())
}

/// Compacts a merge target map (`target[r]` = the node `r` merges into, itself if it stays).
fn compact(target: &[u32]) -> Result<(Vec<u32>, Vec<bool>)> {
    let k = target.len();
    let survivor: Vec<bool> = try_collect((0..k).map(|r| target[r] as usize == r), "the surviving nodes")?;
    let mut new_id = try_vec(k, u32::MAX, "the merged node ids")?;
    let mut next = 0u32;
    for r in 0..k {
        if survivor[r] {
            new_id[r] = next;
            next += 1;
        }
    }
    Ok((try_collect((0..k).map(|r| new_id[target[r] as usize]), "the node merge map")?, survivor))
}

/// Leaf caps: a round end contracts to a small blob that surgery cuts into a curled chain of
/// patch-like regions. Walking in from each leaf, the chain's nodes are merged into the deepest
/// node `m` (of degree 2) whose ball of radius 1.1·ρ_m (its region's mean distance) still
/// holds every vertex of the nodes beyond it.
fn absorb_caps(orig: &[Vec3], node_of: &[u32], nodes: &[Vec3], edges: &[[u32; 2]]) -> Result<(Vec<u32>, Vec<bool>, usize)> {
    let k = nodes.len();
    let mut adj: Vec<Vec<u32>> = try_vec(k, Vec::new(), "the node neighbours")?;
    for e in edges {
        adj[e[0] as usize].push(e[1]);
        adj[e[1] as usize].push(e[0]);
    }
    let mut members: Vec<Vec<u32>> = try_vec(k, Vec::new(), "the node members")?;
    for (v, &r) in node_of.iter().enumerate() {
        members[r as usize].push(v as u32);
    }
    let rho: Vec<f64> = try_collect(
        (0..k).map(|r| {
            let m = &members[r];
            if m.is_empty() {
                0.0
            } else {
                m.iter().map(|&v| norm(sub(orig[v as usize], nodes[r]))).sum::<f64>() / m.len() as f64
            }
        }),
        "the node radii",
    )?;
    let mut target: Vec<u32> = try_collect(0..k as u32, "the node merge targets")?;
    let mut count = 0;
    let mut taken = try_vec(k, false, "the merged nodes")?;
    for leaf in 0..k {
        if adj[leaf].len() != 1 || taken[leaf] {
            continue;
        }
        let mut path = vec![leaf as u32];
        let mut prev = leaf as u32;
        let mut cur = adj[leaf][0];
        let mut best: Option<usize> = None;
        while adj[cur as usize].len() == 2 && !taken[cur as usize] {
            let c = cur as usize;
            let ball = 1.1 * rho[c];
            let inside = path.iter().all(|&p| members[p as usize].iter().all(|&v| norm(sub(orig[v as usize], nodes[c])) <= ball));
            if !inside {
                break;
            }
            best = Some(path.len());
            path.push(cur);
            let nx = if adj[c][0] == prev { adj[c][1] } else { adj[c][0] };
            prev = cur;
            cur = nx;
            if path.len() >= k {
                break;
            }
        }
        if let Some(m) = best {
            let into = path[m];
            for &p in &path[..m] {
                target[p as usize] = into;
                taken[p as usize] = true;
            }
            taken[into as usize] = true;
            count += m;
        }
    }
    if count == 0 {
        return Ok((target, try_vec(k, true, "the surviving nodes")?, 0));
    }
    let (map, survivor) = compact(&target)?;
    Ok((map, survivor, count))
}

/// Node positions at the centres of their regions (see the module docs).
fn centres(orig: &[Vec3], tris: &[[u32; 3]], node_of: &[u32], edges: &[[u32; 2]], fallback: &[Vec3]) -> Result<Vec<Vec3>> {
    let k = fallback.len();
    let mut va = try_vec(orig.len(), 0.0, "the vertex areas")?;
    for t in tris {
        let a = 0.5
            * norm(crate::geometry::cross(sub(orig[t[1] as usize], orig[t[0] as usize]), sub(orig[t[2] as usize], orig[t[0] as usize])));
        for &v in t {
            va[v as usize] += a / 3.0;
        }
    }
    let mut rsum = try_vec(k, [0.0; 3], "the region sums")?;
    let mut rw = try_vec(k, 0.0, "the region weights")?;
    let mut rcount = try_vec(k, 0usize, "the region counts")?;
    let mut rmean = try_vec(k, [0.0; 3], "the region means")?;
    for (v, &r) in node_of.iter().enumerate() {
        let r = r as usize;
        rsum[r] = add(rsum[r], scale(orig[v], va[v]));
        rw[r] += va[v];
        rcount[r] += 1;
        rmean[r] = add(rmean[r], orig[v]);
    }
    let region: Vec<Vec3> = try_collect(
        (0..k).map(|r| {
            if rw[r] > 0.0 {
                scale(rsum[r], 1.0 / rw[r])
            } else if rcount[r] > 0 {
                scale(rmean[r], 1.0 / rcount[r] as f64)
            } else {
                fallback[r]
            }
        }),
        "the region centroids",
    )?;
    let key = |a: u32, b: u32| -> u64 { ((a.min(b) as u64) << 32) | a.max(b) as u64 };
    // Cut segments: (cut key, midpoint, length).
    let cut_tris = tris
        .iter()
        .filter(|t| !(node_of[t[0] as usize] == node_of[t[1] as usize] && node_of[t[1] as usize] == node_of[t[2] as usize]))
        .count();
    let mut segs: Vec<(u64, Vec3, f64)> = try_with_capacity(3 * cut_tris, "the cut segments")?;
    let mut add_seg = |a: u32, b: u32, p: Vec3, q: Vec3| {
        segs.push((key(a, b), scale(add(p, q), 0.5), norm(sub(p, q))));
    };
    let mid = |a: u32, b: u32| scale(add(orig[a as usize], orig[b as usize]), 0.5);
    for t in tris {
        let r = [node_of[t[0] as usize], node_of[t[1] as usize], node_of[t[2] as usize]];
        if r[0] == r[1] && r[1] == r[2] {
            continue;
        }
        if r[0] != r[1] && r[1] != r[2] && r[0] != r[2] {
            let g = scale(add(add(orig[t[0] as usize], orig[t[1] as usize]), orig[t[2] as usize]), 1.0 / 3.0);
            for c in 0..3 {
                let (x, y) = (t[c], t[(c + 1) % 3]);
                add_seg(r[c], r[(c + 1) % 3], mid(x, y), g);
            }
            continue;
        }
        // Two regions: the odd corner o, the other two u, w.
        let o = if r[1] == r[2] {
            0
        } else if r[0] == r[2] {
            1
        } else {
            2
        };
        let (u, w) = ((o + 1) % 3, (o + 2) % 3);
        add_seg(r[o], r[u], mid(t[o], t[u]), mid(t[o], t[w]));
    }
    // Cut centroids and radii (length-weighted mean distance of the cut curve to its centroid).
    let mut cuts: HashMap<u64, (Vec3, f64, f64)> = HashMap::new();
    for &(kk, m, l) in &segs {
        let e = cuts.entry(kk).or_insert(([0.0; 3], 0.0, 0.0));
        e.0 = add(e.0, scale(m, l));
        e.1 += l;
    }
    for e in cuts.values_mut() {
        if e.1 > 0.0 {
            e.0 = scale(e.0, 1.0 / e.1);
        }
    }
    for &(kk, m, l) in &segs {
        let e = cuts.get_mut(&kk).unwrap();
        e.2 += l * norm(sub(m, e.0));
    }
    let mut acc = try_vec(k, ([0.0; 3], 0usize), "the cut sums")?;
    let mut leaf_cut: Vec<Option<(Vec3, f64)>> = try_vec(k, None, "the leaf cuts")?;
    for e in edges {
        if let Some(&(c, w, rs)) = cuts.get(&key(e[0], e[1])) {
            if w > 0.0 {
                for &n in e {
                    let a = &mut acc[n as usize];
                    a.0 = add(a.0, c);
                    a.1 += 1;
                    leaf_cut[n as usize] = Some((c, rs / w));
                }
            }
        }
    }
    // Leaves: the centre of the sphere that fits the cap — from the cut centroid c towards
    // the region, the cap's height minus the cut's radius (never short of the region centroid).
    let mut cap_height = try_vec(k, f64::NEG_INFINITY, "the cap heights")?;
    let mut dirs = try_vec(k, [0.0; 3], "the cap directions")?;
    for r in 0..k {
        if acc[r].1 == 1 {
            if let Some((c, _)) = leaf_cut[r] {
                let d = sub(region[r], c);
                let l = norm(d);
                if l > 0.0 {
                    dirs[r] = scale(d, 1.0 / l);
                }
            }
        }
    }
    for (v, &r) in node_of.iter().enumerate() {
        let r = r as usize;
        if acc[r].1 == 1 {
            if let Some((c, _)) = leaf_cut[r] {
                cap_height[r] = cap_height[r].max(crate::geometry::dot(sub(orig[v], c), dirs[r]));
            }
        }
    }
    try_collect(
        (0..k).map(|r| match acc[r].1 {
            0 => region[r],
            1 => match leaf_cut[r] {
                Some((c, rho)) if dirs[r] != [0.0; 3] => {
                    let g = crate::geometry::dot(sub(region[r], c), dirs[r]);
                    add(c, scale(dirs[r], (cap_height[r] - rho).max(g)))
                }
                _ => region[r],
            },
            n => scale(acc[r].0, 1.0 / n as f64),
        }),
        "the node centres",
    )
}

/// Finds twigs; returns the merge map (old node → new node), which old nodes survive, and how
/// many twigs were merged.
fn twigs(orig: &[Vec3], node_of: &[u32], nodes: &[Vec3], edges: &[[u32; 2]]) -> Result<(Vec<u32>, Vec<bool>, usize)> {
    let k = nodes.len();
    let mut adj: Vec<Vec<u32>> = try_vec(k, Vec::new(), "the node neighbours")?;
    for e in edges {
        adj[e[0] as usize].push(e[1]);
        adj[e[1] as usize].push(e[0]);
    }
    let mut rad = try_vec(k, 0.0, "the node radii")?;
    let mut cnt = try_vec(k, 0usize, "the node member counts")?;
    for (v, &r) in node_of.iter().enumerate() {
        rad[r as usize] += norm(sub(orig[v], nodes[r as usize]));
        cnt[r as usize] += 1;
    }
    for r in 0..k {
        if cnt[r] > 0 {
            rad[r] /= cnt[r] as f64;
        }
    }
    // Candidate twigs per junction: (length, nodes of the branch without the junction).
    let mut per_junction: HashMap<u32, Vec<(f64, Vec<u32>)>> = HashMap::new();
    for leaf in 0..k {
        if adj[leaf].len() != 1 {
            continue;
        }
        let mut path = vec![leaf as u32];
        let mut prev = leaf as u32;
        let mut cur = adj[leaf][0];
        let mut len = norm(sub(nodes[leaf], nodes[cur as usize]));
        while adj[cur as usize].len() == 2 {
            path.push(cur);
            let nx = if adj[cur as usize][0] == prev { adj[cur as usize][1] } else { adj[cur as usize][0] };
            len += norm(sub(nodes[cur as usize], nodes[nx as usize]));
            prev = cur;
            cur = nx;
            if path.len() > k {
                break;
            }
        }
        if adj[cur as usize].len() >= 3 && len < rad[cur as usize] {
            per_junction.entry(cur).or_default().push((len, path));
        }
    }
    let mut map: Vec<u32> = try_collect(0..k as u32, "the node merge map")?;
    let mut merged = try_vec(k, false, "the merged nodes")?;
    let mut count = 0;
    let mut junctions: Vec<u32> = per_junction.keys().copied().collect();
    junctions.sort_unstable();
    for j in junctions {
        let mut list = per_junction.remove(&j).unwrap();
        list.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep = adj[j as usize].len().saturating_sub(2);
        for (_, path) in list.into_iter().take(keep) {
            for &p in &path {
                merged[p as usize] = true;
                map[p as usize] = j;
            }
            count += 1;
        }
    }
    if count == 0 {
        return Ok((map, try_vec(k, true, "the surviving nodes")?, 0));
    }
    let target: Vec<u32> = try_collect((0..k).map(|r| if merged[r] { map[r] } else { r as u32 }), "the node merge targets")?;
    let (out, survivor) = compact(&target)?;
    Ok((out, survivor, count))
}

/// Connected components of a graph on `n` nodes.
pub(crate) fn count_components(n: usize, edges: &[[u32; 2]]) -> crate::error::Result<usize> {
    let mut sets = crate::mesh::DisjointSets::new(n)?;
    Ok(n - edges.iter().filter(|e| sets.union(e[0], e[1])).count())
}
