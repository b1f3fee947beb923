// SPDX-License-Identifier: GPL-3.0-or-later
//! Polygon-mesh connectivity in Blender's own layout, validated once.
//!
//! A mesh is `#V` vertices and `#F` faces given as two flat index arrays, exactly what
//! `Mesh.polygons` / `Mesh.loops` hand out through `foreach_get`:
//!
//! * `corner_verts` — `#C` vertex indices, the corners of all faces one after the other;
//! * `face_offsets` — `#F + 1` offsets into `corner_verts`, starting at 0 and ending at `#C`;
//!   face `f` is `corner_verts[face_offsets[f]..face_offsets[f + 1]]`.
//!
//! Positions are kept apart from connectivity (geometry-central's split of mesh and geometry):
//! an iterative algorithm re-uses one [`Mesh`] for many position arrays.
//!
//! What is an error and what is merely unusual:
//! * errors ([`Error::InvalidMesh`]): an index out of range, a face with fewer than 3 corners,
//!   a vertex repeated within one face, offsets that do not start at 0 / decrease / do not end
//!   at `#C`, a non-finite coordinate;
//! * supported: non-manifold edges, loose (unreferenced) vertices, several connected
//!   components, boundaries, zero-area faces, coincident vertices.

use std::borrow::Cow;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::{add, cross, norm, scale, sub, Vec3};
use crate::util::{try_collect, try_par_collect, try_vec, try_with_capacity};

/// Validated face connectivity. Borrowed from the caller's arrays where their layout allows it.
#[derive(Debug, Clone)]
pub struct Mesh<'a> {
    n_vertices: usize,
    corner_verts: Cow<'a, [u32]>,
    face_offsets: Cow<'a, [u32]>,
}

/// Faces are validated in parallel blocks of this many.
const VALIDATE_BLOCK: usize = 4096;

impl<'a> Mesh<'a> {
    /// Validates Blender-layout connectivity for a mesh of `n_vertices` vertices.
    ///
    /// The `i32` slices are re-interpreted as `u32` without a copy once every entry is known
    /// to be non-negative.
    pub fn new(n_vertices: usize, corner_verts: &'a [i32], face_offsets: &'a [i32]) -> Result<Self> {
        if n_vertices > u32::MAX as usize / 2 {
            return Err(Error::mesh(format!("{n_vertices} vertices is more than this build supports")));
        }
        check_offsets(face_offsets, corner_verts.len())?;
        if let Some(c) = first_position(corner_verts, |&v| v < 0 || v as usize >= n_vertices) {
            let face = face_of_corner(face_offsets, c);
            return Err(Error::mesh(format!(
                "face {face} uses vertex {} but the mesh has {n_vertices} vertices (corner {c})",
                corner_verts[c]
            )));
        }
        let mesh = Mesh {
            n_vertices,
            corner_verts: Cow::Borrowed(bytemuck::cast_slice(corner_verts)),
            face_offsets: Cow::Borrowed(bytemuck::cast_slice(face_offsets)),
        };
        mesh.check_repeated_vertices()?;
        Ok(mesh)
    }

    /// Builds a mesh from owned `u32` arrays (generated meshes, tests).
    pub fn from_vecs(n_vertices: usize, corner_verts: Vec<u32>, face_offsets: Vec<u32>) -> Result<Mesh<'static>> {
        let cv: Vec<i32> = corner_verts.iter().map(|&v| v.min(i32::MAX as u32) as i32).collect();
        let fo: Vec<i32> = face_offsets.iter().map(|&v| v.min(i32::MAX as u32) as i32).collect();
        Mesh::new(n_vertices, &cv, &fo)?;
        Ok(Mesh { n_vertices, corner_verts: Cow::Owned(corner_verts), face_offsets: Cow::Owned(face_offsets) })
    }

    /// Builds a mesh from a list of polygons (tests and small tools).
    pub fn from_polygons<P: AsRef<[u32]>>(n_vertices: usize, polygons: &[P]) -> Result<Mesh<'static>> {
        let mut cv = Vec::new();
        let mut fo = vec![0u32];
        for p in polygons {
            cv.extend_from_slice(p.as_ref());
            fo.push(cv.len() as u32);
        }
        Mesh::from_vecs(n_vertices, cv, fo)
    }

    /// A copy that owns its arrays, for objects that outlive the caller's buffers.
    pub fn into_owned(self) -> Result<Mesh<'static>> {
        let own = |a: Cow<'a, [u32]>, what| match a {
            Cow::Owned(v) => Ok(v),
            Cow::Borrowed(s) => crate::util::try_to_vec(s, what),
        };
        Ok(Mesh {
            n_vertices: self.n_vertices,
            corner_verts: Cow::Owned(own(self.corner_verts, "a copy of corner_verts")?),
            face_offsets: Cow::Owned(own(self.face_offsets, "a copy of face_offsets")?),
        })
    }

    /// `#V`.
    #[inline]
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }
    /// `#F`.
    #[inline]
    pub fn n_faces(&self) -> usize {
        self.face_offsets.len() - 1
    }
    /// `#C`, the number of face corners.
    #[inline]
    pub fn n_corners(&self) -> usize {
        self.corner_verts.len()
    }
    /// The vertex indices of face `f`, in order.
    #[inline]
    pub fn face(&self, f: usize) -> &[u32] {
        &self.corner_verts[self.face_offsets[f] as usize..self.face_offsets[f + 1] as usize]
    }
    /// `#C` corner vertex indices.
    #[inline]
    pub fn corner_verts(&self) -> &[u32] {
        &self.corner_verts
    }
    /// `#F + 1` offsets.
    #[inline]
    pub fn face_offsets(&self) -> &[u32] {
        &self.face_offsets
    }
    /// Iterates the faces in order.
    pub fn faces(&self) -> impl Iterator<Item = &[u32]> + '_ {
        self.face_offsets.windows(2).map(move |w| &self.corner_verts[w[0] as usize..w[1] as usize])
    }

    /// How many faces have 3, 4 and more corners.
    pub fn face_counts(&self) -> FaceCounts {
        let mut c = FaceCounts::default();
        for w in self.face_offsets.windows(2) {
            match w[1] - w[0] {
                3 => c.triangles += 1,
                4 => c.quads += 1,
                _ => c.ngons += 1,
            }
        }
        c
    }

    /// A cheap fingerprint of the connectivity (FNV-1a over counts, offsets and corners).
    /// Two meshes with the same vertex, face and corner counts but different faces get
    /// different values with overwhelming probability; used to detect stale bindings.
    pub fn connectivity_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: u64| {
            for b in x.to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(self.n_vertices as u64);
        eat(self.n_faces() as u64);
        eat(self.n_corners() as u64);
        for &o in self.face_offsets.iter() {
            eat(o as u64);
        }
        for &v in self.corner_verts.iter() {
            eat(v as u64);
        }
        h
    }

    fn check_repeated_vertices(&self) -> Result<()> {
        let nf = self.n_faces();
        let scan = |range: std::ops::Range<usize>| {
            let mut scratch: Vec<u32> = Vec::new();
            range.into_iter().find_map(|f| repeated_vertex(self.face(f), &mut scratch).map(|v| (f, v)))
        };
        let any = (0..nf.div_ceil(VALIDATE_BLOCK))
            .into_par_iter()
            .any(|b| scan(b * VALIDATE_BLOCK..((b + 1) * VALIDATE_BLOCK).min(nf)).is_some());
        match if any { scan(0..nf) } else { None } {
            Some((f, v)) => Err(Error::mesh(format!("face {f} uses vertex {v} more than once"))),
            None => Ok(()),
        }
    }
}

/// The undirected edges of a mesh's faces with the number of faces using each.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EdgeTable {
    /// `(a, b)` with `a < b`, sorted.
    pub edges: Vec<[u32; 2]>,
    /// Faces per edge: 1 on a boundary, 2 inside a manifold, ≥ 3 on a non-manifold fan.
    pub face_count: Vec<u32>,
}

impl EdgeTable {
    /// Whether each vertex touches an edge that is not shared by exactly two faces
    /// (a boundary or a non-manifold edge).
    pub fn boundary_vertices(&self, n_vertices: usize) -> Result<Vec<bool>> {
        let mut b = try_vec(n_vertices, false, "the boundary flags")?;
        for (e, &c) in self.edges.iter().zip(&self.face_count) {
            if c != 2 {
                b[e[0] as usize] = true;
                b[e[1] as usize] = true;
            }
        }
        Ok(b)
    }
}

impl<'a> Mesh<'a> {
    /// All face edges with their face counts (sorted; built by a parallel sort of the
    /// corner pairs, O(#C log #C)).
    pub fn edge_table(&self) -> Result<EdgeTable> {
        let mut keys: Vec<u64> = try_with_capacity(self.n_corners(), "the edge keys")?;
        for f in self.faces() {
            let n = f.len();
            for i in 0..n {
                let (a, b) = (f[i], f[(i + 1) % n]);
                let (a, b) = if a < b { (a, b) } else { (b, a) };
                keys.push(((a as u64) << 32) | b as u64);
            }
        }
        keys.par_sort_unstable();
        // At most one edge per corner.
        let mut t = EdgeTable {
            edges: try_with_capacity(keys.len(), "the edge table")?,
            face_count: try_with_capacity(keys.len(), "the edge table")?,
        };
        for k in keys {
            let e = [(k >> 32) as u32, k as u32];
            if t.edges.last() == Some(&e) {
                *t.face_count.last_mut().unwrap() += 1;
            } else {
                t.edges.push(e);
                t.face_count.push(1);
            }
        }
        Ok(t)
    }
}

/// A renumbering of a mesh's vertices and faces (see [`Mesh::locality_order`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reordering {
    /// `old_of_new[i]` is the original index of new vertex `i`.
    pub vertex_old_of_new: Vec<u32>,
    /// `new_of_old[v]` is the new index of original vertex `v`.
    pub vertex_new_of_old: Vec<u32>,
    /// `face_old_of_new[f]` is the original index of new face `f`.
    pub face_old_of_new: Vec<u32>,
}

impl Reordering {
    /// Per-vertex data in the new order.
    pub fn to_new<T: Copy + Send + Sync>(&self, old: &[T]) -> Result<Vec<T>> {
        try_par_collect(self.vertex_old_of_new.par_iter().map(|&o| old[o as usize]), "the reordered vertex data")
    }
    /// Per-vertex data back in the original order.
    pub fn to_old<T: Copy + Send + Sync>(&self, new: &[T]) -> Result<Vec<T>> {
        try_par_collect(self.vertex_new_of_old.par_iter().map(|&n| new[n as usize]), "the reordered vertex data")
    }
}

impl<'a> Mesh<'a> {
    /// Vertex → corner map: `(ptr, corners)` with the corners of vertex `v` at
    /// `corners[ptr[v]..ptr[v + 1]]`, in increasing order (a counting sort of `corner_verts`).
    pub fn vertex_corners(&self) -> Result<(Vec<u32>, Vec<u32>)> {
        let n = self.n_vertices;
        let cv = self.corner_verts();
        let mut ptr = try_vec(n + 1, 0u32, "the vertex → corner map")?;
        for &v in cv {
            ptr[v as usize + 1] += 1;
        }
        for v in 0..n {
            ptr[v + 1] += ptr[v];
        }
        let mut fill = crate::util::try_to_vec(&ptr[..n], "the vertex → corner map")?;
        let mut out = crate::util::try_zeroed(cv.len(), "the vertex → corner map")?;
        for (c, &v) in cv.iter().enumerate() {
            out[fill[v as usize] as usize] = c as u32;
            fill[v as usize] += 1;
        }
        Ok((ptr, out))
    }

    /// Vertex → face incidence: the faces around each vertex, ascending (the faces of
    /// [`Mesh::vertex_corners`]' corners).
    pub fn vertex_faces(&self) -> Result<VertexFaces> {
        let (ptr, corners) = self.vertex_corners()?;
        let c2f = self.corner_faces()?;
        Ok(VertexFaces { ptr, faces: try_collect(corners.iter().map(|&c| c2f[c as usize]), "the vertex → face map")? })
    }

    /// Corner → face map (`#C`).
    pub fn corner_faces(&self) -> Result<Vec<u32>> {
        let fo = self.face_offsets();
        let mut c2f = crate::util::try_zeroed::<u32>(self.n_corners(), "the corner → face map")?;
        c2f.par_chunks_mut(VALIDATE_BLOCK).enumerate().for_each(|(b, part)| {
            let c0 = b * VALIDATE_BLOCK;
            let mut f = fo.partition_point(|&o| o as usize <= c0) - 1;
            for (k, out) in part.iter_mut().enumerate() {
                while fo[f + 1] as usize <= c0 + k {
                    f += 1;
                }
                *out = f as u32;
            }
        });
        Ok(c2f)
    }

    /// A vertex and face order with memory locality: breadth-first over the faces, component
    /// by component (loose vertices last). Meshes straight out of Blender's subdivision number
    /// neighbouring vertices far apart (a face's corners are ~500k indices apart at 1.4M
    /// vertices), which makes every per-face and per-row pass wait on memory; in this order
    /// neighbours are close and assembly, pattern construction and mat-vecs run ~2× faster.
    /// Depends on connectivity only.
    pub fn locality_order(&self) -> Result<Reordering> {
        const WHAT: &str = "the vertex reordering";
        let n = self.n_vertices;
        let nf = self.n_faces();
        let vf = self.vertex_faces()?;
        let mut seen = try_vec(n, false, WHAT)?;
        let mut face_done = try_vec(nf, false, WHAT)?;
        let mut order: Vec<u32> = try_with_capacity(n, WHAT)?;
        let mut faces: Vec<u32> = try_with_capacity(nf, WHAT)?;
        let mut head = 0usize;
        for seed in 0..n {
            if seen[seed] || vf.of(seed).is_empty() {
                continue;
            }
            seen[seed] = true;
            order.push(seed as u32);
            while head < order.len() {
                let v = order[head] as usize;
                head += 1;
                for &f in vf.of(v) {
                    if face_done[f as usize] {
                        continue;
                    }
                    face_done[f as usize] = true;
                    faces.push(f);
                    for &w in self.face(f as usize) {
                        if !seen[w as usize] {
                            seen[w as usize] = true;
                            order.push(w);
                        }
                    }
                }
            }
        }
        order.extend((0..n as u32).filter(|&v| !seen[v as usize]));
        let mut new_of_old = try_vec(n, 0u32, WHAT)?;
        for (i, &o) in order.iter().enumerate() {
            new_of_old[o as usize] = i as u32;
        }
        Ok(Reordering { vertex_old_of_new: order, vertex_new_of_old: new_of_old, face_old_of_new: faces })
    }

    /// The same mesh renumbered by `r` (faces in the new order, each keeping its corner order).
    pub fn reordered(&self, r: &Reordering) -> Result<Mesh<'static>> {
        let mut cv = try_with_capacity(self.n_corners(), "the reordered faces")?;
        let mut fo = try_with_capacity(self.n_faces() + 1, "the reordered faces")?;
        fo.push(0u32);
        for &f in &r.face_old_of_new {
            cv.extend(self.face(f as usize).iter().map(|&v| r.vertex_new_of_old[v as usize]));
            fo.push(cv.len() as u32);
        }
        Ok(Mesh { n_vertices: self.n_vertices, corner_verts: Cow::Owned(cv), face_offsets: Cow::Owned(fo) })
    }
}

/// Vertex → face incidence (CSR, see [`Mesh::vertex_faces`]): `#V + 1` offsets and `#C`
/// face indices, each vertex's faces ascending (a vertex appears once per face).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct VertexFaces {
    ptr: Vec<u32>,
    faces: Vec<u32>,
}

impl VertexFaces {
    /// The faces around vertex `v`, ascending.
    #[inline]
    pub fn of(&self, v: usize) -> &[u32] {
        &self.faces[self.ptr[v] as usize..self.ptr[v + 1] as usize]
    }
    /// `#V`.
    pub fn n_vertices(&self) -> usize {
        self.ptr.len() - 1
    }
}

/// Area-weighted vertex normals (`#V`, not normalised): per vertex the sum of its faces'
/// vector areas ([`crate::geometry::polygon_vector_area`], the fan from the first corner),
/// summed in ascending face order. Faces in parallel blocks, then vertices.
pub fn vertex_normals(mesh: &Mesh, faces: &VertexFaces, x: &[Vec3]) -> Result<Vec<Vec3>> {
    const PER_TASK: usize = 1024;
    let (cv, fo) = (mesh.corner_verts(), mesh.face_offsets());
    let face_area = (0..mesh.n_faces()).into_par_iter().with_min_len(PER_TASK).map(|f| {
        let face = &cv[fo[f] as usize..fo[f + 1] as usize];
        let o = x[face[0] as usize];
        let mut s = [0.0; 3];
        for k in 1..face.len() - 1 {
            s = add(s, cross(sub(x[face[k] as usize], o), sub(x[face[k + 1] as usize], o)));
        }
        scale(s, 0.5)
    });
    let face_area: Vec<Vec3> = try_par_collect(face_area, "the face normals")?;
    let normals = (0..x.len())
        .into_par_iter()
        .with_min_len(PER_TASK)
        .map(|v| faces.of(v).iter().fold([0.0; 3], |s, &f| add(s, face_area[f as usize])));
    try_par_collect(normals, "the vertex normals")
}

/// Unit vertex normals: [`vertex_normals`] normalised, zero where the sum vanishes.
pub fn unit_vertex_normals(mesh: &Mesh, faces: &VertexFaces, x: &[Vec3]) -> Result<Vec<Vec3>> {
    let mut n = vertex_normals(mesh, faces, x)?;
    n.par_iter_mut().with_min_len(1024).for_each(|s| {
        let l = norm(*s);
        *s = if l > 0.0 { scale(*s, 1.0 / l) } else { [0.0; 3] };
    });
    Ok(n)
}

/// Face-type census of a mesh.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaceCounts {
    pub triangles: usize,
    pub quads: usize,
    pub ngons: usize,
}

fn check_offsets(face_offsets: &[i32], n_corners: usize) -> Result<()> {
    let Some((&first, _)) = face_offsets.split_first() else {
        return Err(Error::mesh("face_offsets is empty: it needs one entry per face plus a final one (at least [0])"));
    };
    if first != 0 {
        return Err(Error::mesh(format!("face_offsets must start at 0, it starts at {first}")));
    }
    let last = *face_offsets.last().unwrap();
    if last < 0 || last as usize != n_corners {
        return Err(Error::mesh(format!("face_offsets ends at {last} but there are {n_corners} corners in corner_verts")));
    }
    let short = |w: &[i32]| (w[1] as i64) - (w[0] as i64) < 3;
    if face_offsets.par_windows(2).any(short) {
        let f = face_offsets.windows(2).position(short).unwrap();
        let n = face_offsets[f + 1] as i64 - face_offsets[f] as i64;
        return Err(if n < 0 {
            Error::mesh(format!("face_offsets decreases at face {f} ({} then {})", face_offsets[f], face_offsets[f + 1]))
        } else {
            Error::mesh(format!("face {f} has {n} corners (a face needs at least 3)"))
        });
    }
    Ok(())
}

/// The first index where `bad` holds. A parallel `any` first (rayon's `position_first` is
/// ~10× slower on millions of items), then a sequential search only when something is wrong.
fn first_position<T: Sync>(items: &[T], bad: impl Fn(&T) -> bool + Sync) -> Option<usize> {
    if items.par_iter().any(&bad) {
        items.iter().position(bad)
    } else {
        None
    }
}

/// The face a corner belongs to (for error messages), by binary search in valid offsets.
fn face_of_corner(face_offsets: &[i32], corner: usize) -> usize {
    face_offsets.partition_point(|&o| o as usize <= corner).saturating_sub(1)
}

fn repeated_vertex(face: &[u32], scratch: &mut Vec<u32>) -> Option<u32> {
    if face.len() <= 16 {
        for (i, &a) in face.iter().enumerate() {
            if face[i + 1..].contains(&a) {
                return Some(a);
            }
        }
        None
    } else {
        scratch.clear();
        scratch.extend_from_slice(face);
        scratch.sort_unstable();
        scratch.windows(2).find(|w| w[0] == w[1]).map(|w| w[0])
    }
}

/// The largest coordinate magnitude accepted (see [`check_positions`]).
///
/// Every algorithm squares lengths (areas, cotangents' cross products, normal equations) and
/// some cube them (enclosed volumes) or square areas (the polygon Laplacian's covariance): at
/// 1e60 those stay below 1e240, far from `f64::MAX` ≈ 1.8e308. Beyond ~1e77 the masses became
/// infinite and the stiffness zero (issue 15: `smooth` returned its input unchanged, `skeleton`
/// gave NaN nodes). Real scenes sit twenty orders of magnitude inside this range.
pub const MAX_COORDINATE: f64 = 1e60;

/// The smallest non-zero bounding-box diagonal accepted (see [`check_geometry`]): at 1e-60
/// squared areas stay above 1e-240, far from the subnormal range (< 2.2e-308) where products
/// lose precision silently (at ×1e-80 the stiffness came out 1.6 % wrong). A diagonal of
/// exactly 0 (every vertex at one point, or a single vertex) is a degenerate mesh, not a range
/// problem, and goes on to the algorithms' own handling of degenerate elements.
pub const MIN_EXTENT: f64 = 1e-60;

/// Fails on the first vertex with a NaN or infinite coordinate, or one whose magnitude exceeds
/// [`MAX_COORDINATE`].
///
/// Rather than normalising internally (a per-call rescale and scale-back in every algorithm,
/// with their own absolute quantities — radii, volumes, tolerances — to convert), coordinates
/// outside the range are refused like NaN: cheap, one place, and every algorithm inside the range
/// is computed in well-scaled floating point (the tests check ×1e±30 against the unscaled answer).
pub fn check_positions(positions: &[Vec3]) -> Result<()> {
    let bad = |p: &Vec3| !(p[0].abs() <= MAX_COORDINATE && p[1].abs() <= MAX_COORDINATE && p[2].abs() <= MAX_COORDINATE);
    match first_position(positions, bad) {
        Some(v) => {
            let p = positions[v];
            if p.iter().all(|c| c.is_finite()) {
                Err(Error::mesh(format!(
                    "vertex {v} has a coordinate out of the supported range ({:e}, {:e}, {:e}): coordinates must be at most \
                     {MAX_COORDINATE:e} in magnitude; scale the mesh down",
                    p[0], p[1], p[2]
                )))
            } else {
                Err(Error::mesh(format!("vertex {v} has a non-finite coordinate ({}, {}, {})", p[0], p[1], p[2])))
            }
        }
        None => Ok(()),
    }
}

/// Checks that `positions` belongs to `mesh`, is finite and within [`MAX_COORDINATE`], and
/// that its bounding box, if not a single point, has a diagonal of at least [`MIN_EXTENT`].
pub fn check_geometry(mesh: &Mesh, positions: &[Vec3]) -> Result<()> {
    if positions.len() != mesh.n_vertices() {
        return Err(Error::mesh(format!("{} positions given for a mesh of {} vertices", positions.len(), mesh.n_vertices())));
    }
    check_positions(positions)?;
    check_extent(positions)
}

/// Fails when the bounding box of `positions` is not a single point but its diagonal is below
/// [`MIN_EXTENT`] (the second half of [`check_geometry`], for callers without a [`Mesh`]).
pub fn check_extent(positions: &[Vec3]) -> Result<()> {
    let d = par_bbox_diagonal(positions);
    if d > 0.0 && d < MIN_EXTENT {
        return Err(Error::mesh(format!(
            "the mesh is too small for the supported range: its bounding box diagonal is {d:e}, the minimum is {MIN_EXTENT:e}; \
             scale the mesh up"
        )));
    }
    Ok(())
}

/// [`crate::geometry::bbox_diagonal`] in parallel (it runs on every call, brush dabs included).
fn par_bbox_diagonal(positions: &[Vec3]) -> f64 {
    if positions.is_empty() {
        return 0.0;
    }
    let (lo, hi) = positions.par_chunks(VALIDATE_BLOCK).map(crate::geometry::bbox).reduce(
        || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |a, b| ([a.0[0].min(b.0[0]), a.0[1].min(b.0[1]), a.0[2].min(b.0[2])], [a.1[0].max(b.1[0]), a.1[1].max(b.1[1]), a.1[2].max(b.1[2])]),
    );
    crate::geometry::norm(crate::geometry::sub(hi, lo))
}

/// Disjoint sets over `0..n` (union–find with path compression), for connected components.
pub(crate) struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    pub(crate) fn new(n: usize) -> Result<DisjointSets> {
        Ok(DisjointSets { parent: try_collect(0..n as u32, "the connected components")? })
    }

    /// The root of `x`'s set.
    pub(crate) fn find(&mut self, x: u32) -> u32 {
        let p = &mut self.parent;
        let mut r = x;
        while p[r as usize] != r {
            r = p[r as usize];
        }
        let mut y = x;
        while p[y as usize] != r {
            let next = p[y as usize];
            p[y as usize] = r;
            y = next;
        }
        r
    }

    /// Joins the sets of `a` and `b` (the smaller root stays the root); whether they were apart.
    pub(crate) fn union(&mut self, a: u32, b: u32) -> bool {
        let (a, b) = (self.find(a), self.find(b));
        if a == b {
            return false;
        }
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        self.parent[hi as usize] = lo;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_faces_and_normals_of_a_cube() {
        // Unit cube, outward quads.
        let x: Vec<Vec3> = (0..8).map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64]).collect();
        let quads = [[0u32, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let mesh = Mesh::from_polygons(8, &quads).unwrap();
        let vf = mesh.vertex_faces().unwrap();
        assert_eq!(vf.n_vertices(), 8);
        for v in 0..8 {
            let f = vf.of(v);
            assert_eq!(f.len(), 3);
            assert!(f.windows(2).all(|w| w[0] < w[1]));
            assert!(f.iter().all(|&f| quads[f as usize].contains(&(v as u32))));
        }
        let n = vertex_normals(&mesh, &vf, &x).unwrap();
        let u = unit_vertex_normals(&mesh, &vf, &x).unwrap();
        for v in 0..8 {
            // Three unit faces: the sum of their vector areas is (±1, ±1, ±1), outward.
            let out: Vec3 = std::array::from_fn(|k| x[v][k] * 2.0 - 1.0);
            assert_eq!(n[v], out);
            for k in 0..3 {
                assert!((u[v][k] - out[k] / 3f64.sqrt()).abs() < 1e-15);
            }
        }
    }
}
