// SPDX-License-Identifier: GPL-3.0-or-later
//! Skeleton extraction by Laplacian contraction (thesis ch. 6; Au, Tai, Chu, Cohen-Or, Lee,
//! "Skeleton extraction by mesh contraction", SIGGRAPH 2008), for triangle, quad and mixed
//! polygon meshes.
//!
//! The pipeline, per connected component:
//!
//! 1. **Contraction** ([`contract`]): iterate the least-squares system of thesis eq. 6-1,
//!    `[W_L L; W_H] X(t+1) = [0; W_H X(t)]`, with the chosen operator recomputed from the
//!    current positions each iteration, `W_L ← S_L·W_L` and `W_H,i = W_H,0·√(A_i(0)/A_i(t))`
//!    (one-ring areas), until the enclosed volume falls below `volume_ratio` of the original
//!    or `max_iterations` is reached. Optionally the plane constraint of thesis §6.2, eq. 6-3.
//! 2. **Connectivity surgery** ([`surgery`]): half-edge collapses of the contracted mesh in the
//!    order of Au's cost `w_a·shape + w_b·sampling` until no face is left; what remains is a
//!    graph (cycles kept), and every mesh vertex knows the node it was merged into.
//! 3. **Embedding refinement** ([`refine`]): every node moves to the centre of the original
//!    mesh region it stands for — the centroid of the boundary curves between its region and
//!    its neighbours' (a cross-section of the tube), or of the region itself at a leaf — and
//!    twigs shorter than the local radius are pruned into their junction.
//!
//! # Design decisions
//!
//! * **Which `L`.** The stiffness `C` (cotangent weights without area normalisation), as in
//!   Au's paper and code — not the area-normalised eq. 3-6 of the thesis. Area normalisation
//!   makes `W_L` carry units of area and lets the small faces of a contracting region pull
//!   with enormous weights; `C` is dimensionless, so the only length in the system is the one
//!   in `X`. For quads and n-gons `C` is the chosen operator's (TQLBO by default).
//! * **Scale independence.** Every component is translated to its centroid and scaled to unit
//!   surface area before contraction (and back afterwards). `W_L`, `W_H`, `W_D` are then pure
//!   numbers and the result does not depend on the model's units or position — exactly, not
//!   approximately. The default `W_L,0 = 10⁻³/Ā` (`Ā` the mean face area in these units, i.e.
//!   `10⁻³·F` for `F` faces) keeps the first iteration's contraction rate, and so the number of
//!   iterations, independent of the resolution; it equals Au's own code's `1/(10·√Ā)` at
//!   F ≈ 10⁴. Skeletor's `10⁻³·√Ā` (in the mesh's own units) is neither scale-free nor fast: on
//!   a unit-area mesh it wastes ~15 iterations before anything moves. See docs/skeleton.md.
//! * **Degenerate faces.** The operators give 0 instead of a NaN cotangent; a row whose weight
//!   sum exceeds [`Options::row_cap`] times its initial value is rescaled to that bound; a row
//!   with a non-positive or non-finite weight sum is replaced by the umbrella row with its
//!   initial magnitude.
//! * **Solve.** Normal equations `W_L² LᵀL + diag(W_H²)` (three right-hand sides, one matrix)
//!   on the 2-ring pattern, which never changes: the symbolic Cholesky analysis is done once
//!   and only the numeric factorisation is redone per iteration, followed by one step of
//!   iterative refinement. With `W_D > 0` the plane constraint couples the coordinates of a
//!   vertex through a 3×3 block `W_D²(I − n nᵀ)`: the `3n × 3n` SPD system is solved by
//!   conjugate gradients preconditioned with the `n × n` factor of
//!   `W_L² LᵀL + diag(W_H² + W_D²)` (same pattern, same symbolic analysis).
//! * **Open meshes are handled**: each boundary loop is closed virtually by a fan around an
//!   extra vertex at the loop's centroid, which takes part in contraction and surgery and is
//!   dropped from the output. The report counts the holes filled.
//! * **Components.** Each connected component (vertices joined by faces) gets its own
//!   contraction, stopping test and skeleton; loose vertices map to node −1.

mod contract;
mod refine;
mod surgery;

use crate::error::{Error, Result};
use crate::geometry::{add, norm, scale, sub, Vec3};
use crate::mesh::{check_geometry, Mesh};
use crate::operators::Kind;
use crate::util::{out_of_memory, try_collect, try_to_vec, try_with_capacity};

pub use contract::volume_and_area;

/// Why the contraction of a component stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// The volume (or area, for a flat component) ratio reached `volume_ratio`.
    VolumeRatio,
    /// `max_iterations` were done first.
    MaxIterations,
    /// The ratio increased; the last positions before the increase are kept.
    Stalled,
}

impl Stop {
    /// `"volume_ratio"`, `"max_iterations"` or `"stalled"`.
    pub fn name(self) -> &'static str {
        match self {
            Stop::VolumeRatio => "volume_ratio",
            Stop::MaxIterations => "max_iterations",
            Stop::Stalled => "stalled",
        }
    }
}

/// Parameters of [`skeleton`]. All weights are pure numbers (the component is normalised to
/// unit area first).
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Operator recomputed each iteration (default [`Kind::Tqlbo`]).
    pub kind: Kind,
    /// Initial contraction weight `W_L,0`; `None`: `10⁻³·F` for `F` faces (`10⁻³/Ā` at unit area).
    pub wl0: Option<f64>,
    /// Growth of `W_L` per iteration, `S_L` (default 2).
    pub sl: f64,
    /// Initial attraction weight `W_H,0` (default 1).
    pub wh0: f64,
    /// Cap of `W_L` (default 2048, Au's code).
    pub wl_max: f64,
    /// Cap of `W_H` (default 10000, Au's code).
    pub wh_max: f64,
    /// Plane-constraint weight `W_D` of eq. 6-3, relative to `W_H,i` (default 0: off).
    pub wd: f64,
    /// Stop when volume(t) / volume(0) ≤ this (default 1e-5).
    pub volume_ratio: f64,
    /// Stop after this many iterations (default 30).
    pub max_iterations: usize,
    /// A Laplacian row whose weight sum grows beyond `row_cap` × its initial sum is rescaled
    /// to that bound (default 1e3).
    pub row_cap: f64,
    /// Surgery: weight of the shape cost `w_a` (default 0.1).
    pub shape_weight: f64,
    /// Surgery: weight of the sampling cost `w_b` (default 1.0).
    pub sampling_weight: f64,
    /// Move nodes to the centres of their mesh regions (default true).
    pub refine: bool,
    /// Prune leaf branches shorter than the local radius into their junction (default true).
    pub prune: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            kind: Kind::Tqlbo,
            wl0: None,
            sl: 2.0,
            wh0: 1.0,
            wl_max: 2048.0,
            wh_max: 10000.0,
            wd: 0.0,
            volume_ratio: 1e-5,
            max_iterations: 30,
            row_cap: 1e3,
            shape_weight: 0.1,
            sampling_weight: 1.0,
            refine: true,
            prune: true,
        }
    }
}

impl Options {
    /// Checks every parameter, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64| -> Result<()> {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(format!("{name} must be a positive finite number, got {v}")));
            }
            at_most(name, v)
        };
        if let Some(w) = self.wl0 {
            pos("wl0", w)?;
        }
        pos("sl", self.sl)?;
        if self.sl < 1.0 {
            return Err(Error::param(format!("sl must be at least 1 (W_L grows by sl each iteration), got {}", self.sl)));
        }
        pos("wh0", self.wh0)?;
        pos("wl_max", self.wl_max)?;
        pos("wh_max", self.wh_max)?;
        pos("row_cap", self.row_cap)?;
        if !(self.wd.is_finite() && self.wd >= 0.0) {
            return Err(Error::param(format!("wd must be a finite number ≥ 0, got {}", self.wd)));
        }
        at_most("wd", self.wd)?;
        if !(self.volume_ratio.is_finite() && self.volume_ratio >= 0.0 && self.volume_ratio < 1.0) {
            return Err(Error::param(format!("volume_ratio must be in [0, 1), got {}", self.volume_ratio)));
        }
        if self.max_iterations > 1000 {
            return Err(Error::param(format!("max_iterations must be at most 1000, got {}", self.max_iterations)));
        }
        for (name, v) in [("shape_weight", self.shape_weight), ("sampling_weight", self.sampling_weight)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(format!("{name} must be a finite number ≥ 0, got {v}")));
            }
            at_most(name, v)?;
        }
        if self.shape_weight + self.sampling_weight <= 0.0 {
            return Err(Error::param("shape_weight and sampling_weight cannot both be 0"));
        }
        Ok(())
    }
}

/// The largest weight or factor accepted ([`Options::validate`]). The weights are squared in
/// the normal equations of the contraction (and `sl` is raised to the iteration count, capped by
/// `wl_max`): at 1e300 they overflowed to infinity and the solve failed with a NaN residual
/// (issue 15). 1e12 is eight orders of magnitude above every default, and its square stays far
/// inside `f64`.
pub const MAX_WEIGHT: f64 = 1e12;

fn at_most(name: &str, v: f64) -> Result<()> {
    if v > MAX_WEIGHT {
        return Err(Error::param(format!("{name} must be at most {MAX_WEIGHT:e}, got {v:e}")));
    }
    Ok(())
}

/// Which stage a [`Progress`] report comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    Contraction,
    Surgery,
    Refinement,
}

/// Reported between steps; the callback returns `false` to cancel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub stage: Stage,
    /// Contraction iterations done (the largest over the components still running).
    pub iteration: usize,
    pub max_iterations: usize,
    /// Largest current volume ratio over the components.
    pub ratio: f64,
    /// A rough overall fraction done, 0..1.
    pub fraction: f64,
}

/// What happened to one connected component.
#[derive(Debug, Clone, PartialEq)]
pub struct ComponentReport {
    /// Vertices and faces of the component (virtual hole fillers excluded).
    pub vertices: usize,
    pub faces: usize,
    /// Boundary loops closed virtually.
    pub holes_filled: usize,
    pub iterations: usize,
    pub stop: Stop,
    /// Final volume ratio (area ratio if `measured_area`).
    pub ratio: f64,
    /// The component encloses no volume (flat or open and degenerate): the area ratio was used.
    pub measured_area: bool,
    pub nodes: usize,
    pub edges: usize,
    /// Independent cycles of the component's skeleton (`E − V + 1`).
    pub cycles: usize,
    /// Twigs pruned.
    pub pruned: usize,
}

/// A curve skeleton: a graph embedded in R³, with the mesh region of every node.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// `K` node positions.
    pub nodes: Vec<Vec3>,
    /// `E` edges between nodes (`a < b`).
    pub edges: Vec<[u32; 2]>,
    /// `N` entries: the node each mesh vertex belongs to (−1 for loose vertices).
    pub vertex_node: Vec<i32>,
    /// `K` entries: the component of each node.
    pub node_component: Vec<u32>,
    /// `N` contracted positions (loose vertices unchanged), for a preview.
    pub contracted: Vec<Vec3>,
    /// One report per component, in order of their smallest vertex.
    pub components: Vec<ComponentReport>,
}

/// Extracts one skeleton per connected component of `mesh` at `positions`.
///
/// `progress` is called between iterations and stages; returning `false` cancels with
/// [`Error::Cancelled`]. Inputs are never modified.
pub fn skeleton(mesh: &Mesh, positions: &[Vec3], options: &Options, progress: &mut dyn FnMut(Progress) -> bool) -> Result<Skeleton> {
    let mut c = Contraction::new(mesh, positions, options)?;
    while !c.is_done() {
        c.step()?;
        if !progress(c.progress()) {
            return Err(Error::Cancelled);
        }
    }
    c.finish(progress)
}

/// A contraction in progress, one iteration at a time (for previews and cancellable UIs);
/// [`Contraction::finish`] runs surgery and refinement on the current state.
pub struct Contraction {
    options: Options,
    n_vertices: usize,
    original: Vec<Vec3>,
    comps: Vec<Component>,
}

struct Component {
    /// Global ids of the real vertices; local ids ≥ `verts.len()` are hole fillers.
    verts: Vec<u32>,
    n_faces: usize,
    holes: usize,
    /// Local, hole-filled polygons.
    mesh: Mesh<'static>,
    center: Vec3,
    scale: f64,
    /// Normalised original positions (hole fillers included).
    orig: Vec<Vec3>,
    con: contract::Contractor,
}

impl Contraction {
    /// Validates the input, splits components, closes holes and sets up the solvers.
    pub fn new(mesh: &Mesh, positions: &[Vec3], options: &Options) -> Result<Contraction> {
        options.validate()?;
        check_geometry(mesh, positions)?;
        // Before the split into components, so that the error names the face as the caller numbers it.
        crate::operators::pattern::check_face_sizes(mesh.face_offsets())?;
        let mut comps = Vec::new();
        for (verts, faces) in split_components(mesh)? {
            comps.push(Component::new(mesh, positions, verts, faces, options)?);
        }
        let original = crate::util::try_to_vec(positions, "a copy of the positions")?;
        Ok(Contraction { options: options.clone(), n_vertices: mesh.n_vertices(), original, comps })
    }

    /// `true` when every component has stopped.
    pub fn is_done(&self) -> bool {
        self.comps.iter().all(|c| c.con.stop.is_some())
    }

    /// One contraction iteration of every component still running.
    pub fn step(&mut self) -> Result<()> {
        for c in self.comps.iter_mut().filter(|c| c.con.stop.is_none()) {
            c.con.step()?;
        }
        Ok(())
    }

    /// Iterations done (the most of any component).
    pub fn iteration(&self) -> usize {
        self.comps.iter().map(|c| c.con.iteration).max().unwrap_or(0)
    }

    /// Current progress report.
    pub fn progress(&self) -> Progress {
        let max_it = self.options.max_iterations.max(1);
        let ratio = self.comps.iter().map(|c| c.con.ratio).fold(0.0, f64::max);
        // Progress by iterations, or by how far the ratio is on a log scale, whichever is further.
        let target = self.options.volume_ratio.max(1e-300);
        let by_ratio = if ratio > 0.0 { (ratio.ln() / target.ln()).clamp(0.0, 1.0) } else { 1.0 };
        let by_it = self.iteration() as f64 / max_it as f64;
        let f = if self.is_done() { 1.0 } else { by_ratio.max(by_it).min(1.0) };
        Progress {
            stage: Stage::Contraction,
            iteration: self.iteration(),
            max_iterations: self.options.max_iterations,
            ratio,
            fraction: 0.85 * f,
        }
    }

    /// Current contracted positions of every mesh vertex (loose vertices unchanged).
    pub fn positions(&self) -> Result<Vec<Vec3>> {
        let mut out = try_to_vec(&self.original, "the contracted positions")?;
        for c in &self.comps {
            for (k, &g) in c.verts.iter().enumerate() {
                out[g as usize] = c.to_world(c.con.pos[k]);
            }
        }
        Ok(out)
    }

    /// Surgery and refinement on the current contraction.
    pub fn finish(self, progress: &mut dyn FnMut(Progress) -> bool) -> Result<Skeleton> {
        let contracted = self.positions()?;
        let base = self.progress();
        let opts = &self.options;
        let mut sk = Skeleton {
            nodes: Vec::new(),
            edges: Vec::new(),
            vertex_node: crate::util::try_vec(self.n_vertices, -1, "the vertex → node map")?,
            node_component: Vec::new(),
            contracted,
            components: Vec::new(),
        };
        let nc = self.comps.len().max(1);
        for (ci, c) in self.comps.iter().enumerate() {
            let report = |stage, k: f64| Progress { stage, fraction: 0.85 + 0.15 * (ci as f64 + k) / nc as f64, ..base };
            if !progress(report(Stage::Surgery, 0.0)) {
                return Err(Error::Cancelled);
            }
            let tris = triangulate(&c.mesh, &c.orig)?;
            let g = surgery::collapse(c.orig.len(), &tris, &c.con.pos, opts.shape_weight, opts.sampling_weight)?;
            if !progress(report(Stage::Refinement, 0.5)) {
                return Err(Error::Cancelled);
            }
            let (nodes, edges, node_of, pruned) = refine::embed(&c.orig, &tris, g, opts.refine, opts.prune)?;
            let offset = sk.nodes.len() as u32;
            let (nv, ne) = (nodes.len(), edges.len());
            let graph_components = refine::count_components(nv, &edges)?;
            sk.nodes.try_reserve(nv).map_err(|_| out_of_memory((sk.nodes.len() + nv) * 24, "the skeleton's nodes"))?;
            sk.edges.try_reserve(ne).map_err(|_| out_of_memory((sk.edges.len() + ne) * 8, "the skeleton's edges"))?;
            sk.node_component
                .try_reserve(nv)
                .map_err(|_| out_of_memory((sk.node_component.len() + nv) * 4, "the skeleton's node components"))?;
            sk.nodes.extend(nodes.iter().map(|&p| c.to_world(p)));
            sk.edges.extend(edges.iter().map(|e| [e[0] + offset, e[1] + offset]));
            sk.node_component.extend(std::iter::repeat(ci as u32).take(nv));
            for (k, &g) in c.verts.iter().enumerate() {
                sk.vertex_node[g as usize] = (node_of[k] + offset) as i32;
            }
            sk.components.push(ComponentReport {
                vertices: c.verts.len(),
                faces: c.n_faces,
                holes_filled: c.holes,
                iterations: c.con.iteration,
                stop: c.con.stop.unwrap_or(Stop::MaxIterations),
                ratio: c.con.ratio,
                measured_area: !c.con.use_volume,
                nodes: nv,
                edges: ne,
                cycles: (ne + graph_components).saturating_sub(nv),
                pruned,
            });
        }
        if !progress(Progress { stage: Stage::Refinement, fraction: 1.0, ..base }) {
            return Err(Error::Cancelled);
        }
        Ok(sk)
    }
}

impl Component {
    fn new(mesh: &Mesh, positions: &[Vec3], verts: Vec<u32>, faces: Vec<u32>, options: &Options) -> Result<Component> {
        let mut local = crate::util::try_vec(mesh.n_vertices(), u32::MAX, "a component's vertex map")?;
        for (k, &g) in verts.iter().enumerate() {
            local[g as usize] = k as u32;
        }
        let mut polys: Vec<Vec<u32>> =
            try_collect(faces.iter().map(|&f| mesh.face(f as usize).iter().map(|&v| local[v as usize]).collect()), "a component's faces")?;
        let mut pos: Vec<Vec3> = crate::util::try_collect(verts.iter().map(|&g| positions[g as usize]), "a component's positions")?;
        let n_faces = polys.len();
        // Close boundary loops with a fan around a virtual centroid vertex.
        let loops = boundary_loops(&polys);
        let holes = loops.len();
        pos.try_reserve(holes).map_err(|_| out_of_memory((pos.len() + holes) * 24, "a component's positions"))?;
        let fill: usize = loops.iter().map(Vec::len).sum();
        polys.try_reserve(fill).map_err(|_| out_of_memory((polys.len() + fill) * 24, "a component's faces"))?;
        for lp in loops {
            let c = scale(lp.iter().fold([0.0; 3], |s, &v| add(s, pos[v as usize])), 1.0 / lp.len() as f64);
            pos.push(c);
            let cv = (pos.len() - 1) as u32;
            for k in 0..lp.len() {
                polys.push(vec![lp[k], lp[(k + 1) % lp.len()], cv]);
            }
        }
        let m = Mesh::from_polygons(pos.len(), &polys)?;
        // Normalise: centroid at the origin, unit surface area.
        let center = scale(pos.iter().fold([0.0; 3], |s, &p| add(s, p)), 1.0 / pos.len() as f64);
        let (_, area) = volume_and_area(&m, &pos);
        let s = if area > 0.0 && area.is_finite() { area.sqrt() } else { 1.0 };
        let orig: Vec<Vec3> = try_collect(pos.iter().map(|&p| scale(sub(p, center), 1.0 / s)), "a component's normalised positions")?;
        let con = contract::Contractor::new(m.clone(), try_to_vec(&orig, "the contraction's positions")?, n_faces, options)?;
        Ok(Component { verts, n_faces, holes, mesh: m, center, scale: s, orig, con })
    }

    fn to_world(&self, p: Vec3) -> Vec3 {
        add(scale(p, self.scale), self.center)
    }
}

/// Connected components of the face graph: (vertices sorted, faces) per component, in order
/// of their smallest vertex. Loose vertices belong to none.
fn split_components(mesh: &Mesh) -> Result<Vec<(Vec<u32>, Vec<u32>)>> {
    let n = mesh.n_vertices();
    let mut sets = crate::mesh::DisjointSets::new(n)?;
    let mut used = crate::util::try_vec(n, false, "the connected components")?;
    for f in mesh.faces() {
        for &v in f {
            used[v as usize] = true;
            sets.union(f[0], v);
        }
    }
    let mut comp_of = crate::util::try_vec(n, u32::MAX, "the connected components")?;
    let mut out: Vec<(Vec<u32>, Vec<u32>)> = Vec::new();
    for v in 0..n as u32 {
        if !used[v as usize] {
            continue;
        }
        let r = sets.find(v) as usize;
        if comp_of[r] == u32::MAX {
            comp_of[r] = out.len() as u32;
            out.push((Vec::new(), Vec::new()));
        }
        out[comp_of[r] as usize].0.push(v);
    }
    for (f, face) in mesh.faces().enumerate() {
        let r = sets.find(face[0]) as usize;
        out[comp_of[r] as usize].1.push(f as u32);
    }
    Ok(out)
}

/// Boundary loops of a polygon soup (edges used by exactly one face), each as the vertex
/// sequence in the order of the fill faces (opposite to the faces that own the edges).
fn boundary_loops(polys: &[Vec<u32>]) -> Vec<Vec<u32>> {
    use std::collections::HashMap;
    let mut count: HashMap<(u32, u32), u32> = HashMap::new();
    for p in polys {
        for k in 0..p.len() {
            let (a, b) = (p[k], p[(k + 1) % p.len()]);
            *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    // Fill half-edges b→a for every boundary half-edge a→b.
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut n_half = 0usize;
    for p in polys {
        for k in 0..p.len() {
            let (a, b) = (p[k], p[(k + 1) % p.len()]);
            if count[&(a.min(b), a.max(b))] == 1 {
                next.entry(b).or_default().push(a);
                n_half += 1;
            }
        }
    }
    let mut loops = Vec::new();
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut used = 0usize;
    for s in starts {
        while let Some(first) = next.get_mut(&s).and_then(|v| v.pop()) {
            let mut lp = vec![s];
            let mut cur = first;
            used += 1;
            while cur != s {
                lp.push(cur);
                match next.get_mut(&cur).and_then(|v| v.pop()) {
                    Some(nx) => {
                        used += 1;
                        cur = nx;
                    }
                    None => break, // non-manifold boundary: close what we have
                }
                if used > n_half {
                    break;
                }
            }
            if lp.len() >= 3 {
                loops.push(lp);
            }
        }
    }
    loops
}

/// Fan triangulation of every polygon from the corner that gives the shortest diagonals
/// (quads: the shorter diagonal), at the original positions.
fn triangulate(mesh: &Mesh, pos: &[Vec3]) -> Result<Vec<[u32; 3]>> {
    let mut tris = try_with_capacity(mesh.n_corners(), "the surgery's triangles")?;
    for f in mesh.faces() {
        let n = f.len();
        let mut best = 0usize;
        if n > 3 {
            let mut best_len = f64::INFINITY;
            for r in 0..n {
                let l: f64 = (2..n - 1).map(|k| norm(sub(pos[f[(r + k) % n] as usize], pos[f[r] as usize]))).sum();
                if l < best_len {
                    best_len = l;
                    best = r;
                }
            }
        }
        for k in 1..n - 1 {
            tris.push([f[best], f[(best + k) % n], f[(best + k + 1) % n]]);
        }
    }
    Ok(tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_face_is_one_component_whatever_its_corner_order() {
        // Corners in decreasing order: the union–find this replaced linked 5 → 3, then 5 → 1
        // (5 no longer a root), and left vertex 3 a component of its own.
        let mesh = Mesh::from_polygons(6, &[[5u32, 3, 1]]).unwrap();
        let parts = split_components(&mesh).unwrap();
        assert_eq!(parts.len(), 1);
        assert_eq!(parts[0].0, vec![1, 3, 5]);
        let two = Mesh::from_polygons(6, &[[5u32, 3, 1], [4, 2, 0]]).unwrap();
        assert_eq!(split_components(&two).unwrap().len(), 2);
        assert_eq!(refine::count_components(6, &[[5, 3], [3, 1], [4, 0]]).unwrap(), 3);
    }
}
