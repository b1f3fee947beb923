# SPDX-License-Identifier: GPL-3.0-or-later
"""Mesh files in and out, polygons kept: OBJ, PLY, OFF, STL; skeleton graphs; atomic writes.

A mesh is held in tqlbo's own layout (:class:`Mesh`: ``positions``, ``corner_verts``,
``face_offsets``), vertex order and face order exactly as in the file, every face with its own
corner count — the TQLBO operator is built on the quads and n-gons themselves, so a reader
that triangulates would change the result.

Library choice (measured on the shared models, see docs/batch.md for the numbers):

* trimesh is a triangle-mesh library (faces are ``(F, 3)``): polygons are triangulated on load;
* meshio 5.3.5 (last release 2024-01) raises on OBJ files whose ``vt`` count differs from the
  ``v`` count (every UV-mapped model: spot_control_mesh.obj), and its OFF writer silently
  drops every non-triangle;
* VTK 9.7's OBJ reader (140 MB wheel; pyvista uses it) splits vertices along UV seams (spot:
  188 → 732 vertices, the surface torn apart), and VTK has no OFF reader of its own;
* pygel3d 0.8.2 reorders vertices and duplicates non-manifold ones, and writes no PLY / STL;
* openmesh has no wheel for CPython 3.11.

So PLY goes through **plyfile** (maintained, reads and writes list properties of any length
in text and binary PLY), and OBJ, OFF and STL — line-based formats of a few rules each — are
read and written here with numpy (~100 lines, tested by round trips and against the files'
own counts). STL stores triangles only: on reading, coincident corners are welded (exactly
equal coordinates, first appearance order); on writing, n-gons are fanned from their first
corner (the report says so).

Writes are atomic: every file goes to a temporary name in the destination folder first and is
renamed over the target only when complete (:func:`atomic_path`), so a crash, a kill or a
Ctrl-C never leaves a half-written output under the real name.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import struct
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "FORMATS",
    "TMP_MARK",
    "Mesh",
    "MeshFileError",
    "atomic_path",
    "read_mesh",
    "write_mesh",
    "write_skeleton_graph",
    "write_skeleton_polyline",
]

#: Mesh formats by file extension.
FORMATS = ("obj", "ply", "off", "stl")
#: Marker in the names of temporary files (swept after an interrupted run).
TMP_MARK = ".tqlbo-tmp-"


class MeshFileError(ValueError):
    """A file that cannot be read as a mesh (or a mesh that cannot be used); names the file."""


@dataclass
class Mesh:
    positions: np.ndarray  # (N, 3) float64
    corner_verts: np.ndarray  # (C,) int32
    face_offsets: np.ndarray  # (F + 1,) int32

    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    @property
    def n_faces(self) -> int:
        return len(self.face_offsets) - 1

    @property
    def face_sizes(self) -> np.ndarray:
        return np.diff(self.face_offsets)

    def faces(self):
        """Python lists of corner indices, face after face."""
        cv, fo = self.corner_verts, self.face_offsets
        return [cv[fo[i]:fo[i + 1]] for i in range(self.n_faces)]


def _from_faces(positions, faces, path):
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    sizes = np.fromiter((len(f) for f in faces), dtype=np.int64, count=len(faces))
    offsets = np.zeros(len(faces) + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    corners = np.fromiter((i for f in faces for i in f), dtype=np.int64, count=int(offsets[-1]))
    return _checked(Mesh(positions, corners, offsets), path)


def _checked(mesh, path):
    n = len(mesh.positions)
    cv = np.asarray(mesh.corner_verts, dtype=np.int64)
    if len(cv) and (cv.min() < 0 or cv.max() >= n):
        bad = int(np.argmax((cv < 0) | (cv >= n)))
        face = int(np.searchsorted(mesh.face_offsets, bad, side="right") - 1)
        raise MeshFileError(f"{path}: face {face} refers to vertex {int(cv[bad])}, but the file has {n} vertices")
    sizes = np.diff(mesh.face_offsets)
    if len(sizes) and sizes.min() < 3:
        face = int(np.argmax(sizes < 3))
        raise MeshFileError(f"{path}: face {face} has {int(sizes[face])} corners (a face needs at least 3)")
    return Mesh(np.ascontiguousarray(mesh.positions, dtype=np.float64), cv.astype(np.int32),
                np.asarray(mesh.face_offsets, dtype=np.int64).astype(np.int32))


def validate(mesh, path):
    """Raise :class:`MeshFileError` for meshes no tool can use: empty, or non-finite coordinates."""
    if mesh.n_vertices == 0 or mesh.n_faces == 0:
        raise MeshFileError(f"{path}: empty mesh ({mesh.n_vertices} vertices, {mesh.n_faces} faces)")
    bad = ~np.isfinite(mesh.positions).all(axis=1)
    if bad.any():
        v = int(np.argmax(bad))
        raise MeshFileError(f"{path}: vertex {v} has non-finite coordinates {mesh.positions[v].tolist()} "
                            f"({int(bad.sum())} such vertices)")


# --- OBJ ------------------------------------------------------------------------------------


def _read_obj(path):
    try:
        text = Path(path).read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as ex:
        raise MeshFileError(f"{path}: not a text OBJ file ({ex.reason} at byte {ex.start})") from None
    lines = text.splitlines()
    vl = [ln for ln in lines if ln.startswith("v ")]
    fl = [ln for ln in lines if ln.startswith("f ")]
    if not vl and not fl:
        raise MeshFileError(f"{path}: no vertices or faces found: not an OBJ mesh")
    # Fast path (numpy on the joined records): three coordinates per vertex, no relative indices.
    if "-" not in "".join(ln[2:] for ln in fl):
        try:
            sizes = [len(ln.split()) - 1 for ln in fl]
            pos = np.array(" ".join(ln[2:] for ln in vl).split(), dtype=np.float64)
            if pos.size == 3 * len(vl):
                ftext = " ".join(ln[2:] for ln in fl)
                if "/" in ftext:
                    ftext = re.sub(r"/\S*", "", ftext)
                corners = np.array(ftext.split(), dtype=np.int64) - 1
                if len(corners) == sum(sizes):
                    offsets = np.zeros(len(fl) + 1, dtype=np.int64)
                    np.cumsum(sizes, out=offsets[1:])
                    return _checked(Mesh(pos.reshape(-1, 3), corners, offsets), path)
        except ValueError:
            pass  # the line-by-line reader below names the offending line
    return _read_obj_lines(path, lines)


def _read_obj_lines(path, lines):
    verts, faces = [], []
    lineno = 0
    try:
        for lineno, line in enumerate(lines, 1):
            if line.startswith("v "):
                parts = line.split()
                if len(parts) < 4:
                    raise MeshFileError(f"{path}: line {lineno}: a vertex needs 3 coordinates")
                verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
            elif line.startswith("f "):
                n = len(verts)
                face = []
                for tok in line.split()[1:]:
                    i = int(tok.split("/", 1)[0])
                    face.append(i - 1 if i > 0 else n + i)
                faces.append(face)
    except ValueError as ex:
        if isinstance(ex, MeshFileError):
            raise
        raise MeshFileError(f"{path}: line {lineno}: not OBJ ({ex})") from None
    return _from_faces(verts, faces, path)


def _fmt(x):
    return repr(float(x))  # shortest round-trip representation: bit-exact re-read


def _write_obj(path, mesh, lines=None):
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write("# written by tqlbo batch\n")
        f.writelines(f"v {_fmt(x)} {_fmt(y)} {_fmt(z)}\n" for x, y, z in mesh.positions.tolist())
        cv, fo = (mesh.corner_verts + 1).tolist(), mesh.face_offsets.tolist()
        f.writelines("f " + " ".join(map(str, cv[fo[i]:fo[i + 1]])) + "\n" for i in range(len(fo) - 1))
        if lines is not None:
            f.writelines(f"l {a + 1} {b + 1}\n" for a, b in lines.tolist())


# --- OFF ------------------------------------------------------------------------------------


def _read_off(path):
    with open(path, encoding="utf-8", errors="replace") as f:
        lines = [ln.split("#", 1)[0].strip() for ln in f]
    lines = [ln for ln in lines if ln]
    if not lines or not lines[0].split()[0].endswith("OFF"):
        raise MeshFileError(f"{path}: no OFF header: not an OFF mesh")
    if "\ufffd" in "".join(lines[:3]):
        raise MeshFileError(f"{path}: not a text OFF file")
    head = lines[0].split()[1:]
    rest = lines[1:]
    if not head:
        head, rest = rest[0].split(), rest[1:]
    try:
        nv, nf = int(head[0]), int(head[1])
        verts = [tuple(float(t) for t in rest[i].split()[:3]) for i in range(nv)]
        faces = []
        for i in range(nf):
            toks = rest[nv + i].split()
            k = int(toks[0])
            if len(toks) < k + 1:
                raise MeshFileError(f"{path}: face {i} lists {k} corners but has {len(toks) - 1} numbers")
            faces.append([int(t) for t in toks[1:k + 1]])
    except IndexError:
        raise MeshFileError(f"{path}: truncated OFF file (header promises {head[:2]} vertices/faces)") from None
    except ValueError as ex:
        if isinstance(ex, MeshFileError):
            raise
        raise MeshFileError(f"{path}: not OFF ({ex})") from None
    return _from_faces(verts, faces, path)


def _write_off(path, mesh):
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(f"OFF\n{mesh.n_vertices} {mesh.n_faces} 0\n")
        f.writelines(f"{_fmt(x)} {_fmt(y)} {_fmt(z)}\n" for x, y, z in mesh.positions.tolist())
        cv, fo = mesh.corner_verts.tolist(), mesh.face_offsets.tolist()
        f.writelines(f"{fo[i + 1] - fo[i]} " + " ".join(map(str, cv[fo[i]:fo[i + 1]])) + "\n"
                     for i in range(len(fo) - 1))


# --- PLY (plyfile) --------------------------------------------------------------------------


def _read_ply(path):
    from plyfile import PlyData

    try:
        ply = PlyData.read(str(path))
        v = ply["vertex"]
        positions = np.column_stack([np.asarray(v[c], dtype=np.float64) for c in ("x", "y", "z")])
    except Exception as ex:  # plyfile raises PlyParseError, KeyError, ValueError, struct errors...
        raise MeshFileError(f"{path}: not a PLY mesh ({type(ex).__name__}: {ex})") from None
    faces = []
    if "face" in ply:
        fe = ply["face"]
        names = [p.name for p in fe.properties]
        name = next((n for n in ("vertex_indices", "vertex_index") if n in names), None)
        if name is None:
            raise MeshFileError(f"{path}: PLY face element has no vertex_indices property")
        faces = [np.asarray(f, dtype=np.int64) for f in fe[name]]
    return _from_faces(positions, faces, path)


def _write_ply(path, mesh):
    from plyfile import PlyData, PlyElement

    vert = np.empty(mesh.n_vertices, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    vert["x"], vert["y"], vert["z"] = mesh.positions.T
    face = np.empty(mesh.n_faces, dtype=[("vertex_indices", "O")])
    face["vertex_indices"] = [np.asarray(f, dtype=np.int32) for f in mesh.faces()]
    len_type = "u1" if mesh.n_faces == 0 or mesh.face_sizes.max() < 256 else "u4"
    els = [PlyElement.describe(vert, "vertex"),
           PlyElement.describe(face, "face", val_types={"vertex_indices": "i4"},
                               len_types={"vertex_indices": len_type})]
    PlyData(els, text=False).write(str(path))


# --- STL ------------------------------------------------------------------------------------


def _read_stl(path):
    data = Path(path).read_bytes()
    tris = None
    if len(data) >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            tris = rec["v"].astype(np.float64).reshape(-1, 3)
    if tris is None:
        text = data.decode("ascii", errors="replace")
        if not text.lstrip().startswith("solid") or "\ufffd" in text:
            raise MeshFileError(f"{path}: neither binary nor ASCII STL: not an STL mesh")
        try:
            tris = np.array([[float(t) for t in ln.split()[1:4]] for ln in text.splitlines()
                             if ln.strip().startswith("vertex")], dtype=np.float64).reshape(-1, 3)
        except ValueError as ex:
            raise MeshFileError(f"{path}: bad ASCII STL ({ex})") from None
        if len(tris) % 3:
            raise MeshFileError(f"{path}: ASCII STL with {len(tris)} vertices, not a multiple of 3")
    # Weld exactly coincident corners, vertices numbered by first appearance.
    uniq, first, inverse = np.unique(tris, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    corners = rank[inverse.reshape(-1)]
    offsets = np.arange(0, len(corners) + 1, 3)
    return _checked(Mesh(uniq[order], corners, offsets), path)


def _write_stl(path, mesh):
    tris = []
    for f in mesh.faces():
        tris.extend((f[0], f[k], f[k + 1]) for k in range(1, len(f) - 1))
    t = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    v = mesh.positions[t]
    nrm = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec = np.zeros(len(t), dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    rec["n"], rec["v"] = nrm, v
    with open(path, "wb") as f:
        f.write(b"binary STL written by tqlbo batch".ljust(80, b" "))
        f.write(struct.pack("<I", len(t)))
        f.write(rec.tobytes())


# --- public ---------------------------------------------------------------------------------

_READERS = {"obj": _read_obj, "ply": _read_ply, "off": _read_off, "stl": _read_stl}
_WRITERS = {"obj": _write_obj, "ply": _write_ply, "off": _write_off, "stl": _write_stl}


def format_of(path) -> str:
    ext = Path(path).suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise MeshFileError(f"{path}: unknown mesh format '.{ext}' (supported: {', '.join(FORMATS)})")
    return ext


def readable(path) -> Path:
    """``path`` as a Path when it is a file this process can read; else a :class:`MeshFileError`
    that names it and says why — missing, not a file, locked by another program (Windows) or
    without permission — so the report gets its own row, never a traceback."""
    path = Path(path)
    if not path.exists():
        raise MeshFileError(f"{path}: no such file")
    if not path.is_file():
        raise MeshFileError(f"{path}: not a file")
    try:
        with open(path, "rb") as f:
            f.read(1)
    except PermissionError as ex:
        raise MeshFileError(f"{path}: cannot be read: locked by another program, or no permission "
                            f"({ex.strerror or ex})") from None
    except OSError as ex:
        raise MeshFileError(f"{path}: cannot be read ({ex.strerror or ex})") from None
    return path


def read_mesh(path) -> Mesh:
    """Read ``path`` (format from its extension) and validate it (not empty, finite)."""
    path = readable(path)
    mesh = _READERS[format_of(path)](path)
    validate(mesh, path)
    return mesh


def write_mesh(path, mesh, *, lines=None) -> list:
    """Write atomically; returns notes for the report (e.g. STL fan triangulation).
    ``lines`` (OBJ only): extra ``l a b`` polylines, 0-based vertex pairs."""
    fmt = format_of(path)
    notes = []
    if fmt == "stl" and mesh.n_faces and mesh.face_sizes.max() > 3:
        notes.append("STL holds triangles only: quads and n-gons written as fans")
    with atomic_path(path) as tmp:
        if lines is not None:
            _write_obj(tmp, mesh, lines=lines)
        else:
            _WRITERS[fmt](tmp, mesh)
    return notes


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` (``os.replace``,
    atomic on POSIX and Windows within a folder), on any exception — KeyboardInterrupt
    included — it is removed."""
    path = Path(path)
    # The extension is kept (Blender's save_as_mainfile wants .blend).
    tmp = path.with_name(f".{path.stem}{TMP_MARK}{uuid.uuid4().hex[:12]}{path.suffix}")
    try:
        yield tmp
        if tmp.is_dir():
            # A directory output (families of shapes): move the old one aside first.
            old = None
            if path.exists():
                old = path.with_name(f".{path.name}{TMP_MARK}old-{uuid.uuid4().hex[:8]}")
                os.replace(path, old)
            os.replace(tmp, path)
            if old is not None:
                _remove(old)
        else:
            os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise


def _remove(p):
    import shutil

    p = Path(p)
    if p.is_dir():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


def write_json(path, obj, indent=1):
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(obj, indent=indent, default=_jsonable) + "\n", encoding="utf-8")


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def write_skeleton_graph(path, sk, *, source=None):
    """The skeleton as JSON (format ``tqlbo-skeleton`` version 1, see docs/batch.md):
    ``nodes`` [[x, y, z], ...], ``edges`` [[a, b], ...] (0-based node indices, a < b),
    ``vertex_node`` [node of mesh vertex i, or -1 for loose vertices], ``node_component``,
    ``components`` (per mesh component: iterations, stop reason, cycles, ...)."""
    write_json(path, {
        "format": "tqlbo-skeleton", "version": 1, "source": None if source is None else str(source),
        "nodes": np.asarray(sk.nodes), "edges": np.asarray(sk.edges), "vertex_node": np.asarray(sk.vertex_node),
        "node_component": np.asarray(sk.node_component), "components": sk.components,
    }, indent=None)


def write_skeleton_polyline(path, sk):
    """The skeleton as an OBJ of ``v`` nodes and ``l`` edges (Blender's OBJ importer makes a
    mesh of loose edges of it; Convert → Curve or the Skin modifier take it from there)."""
    empty = Mesh(np.asarray(sk.nodes, dtype=np.float64), np.zeros(0, np.int32), np.zeros(1, np.int32))
    write_mesh(path, empty, lines=np.asarray(sk.edges))


def sweep_temporaries(folders, stem=None):
    """Remove the temporary files a killed or interrupted run left in ``folders`` (only those of
    the outputs named ``stem``…, output and sidecar, when ``stem`` is given)."""
    import glob

    pattern = f".{glob.escape(stem) if stem else ''}*{TMP_MARK}*"
    removed = 0
    for d in {Path(x) for x in folders}:
        if d.is_dir():
            for p in d.glob(pattern):
                _remove(p)
                removed += 1
    return removed
