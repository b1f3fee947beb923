# SPDX-License-Identifier: GPL-3.0-or-later
"""Native objects kept between operator calls: one policy for every cache of the add-on.

Building a ``tqlbo.Smoother`` costs the topology setup (operator pattern, edge table, Cholesky
analysis): about a quarter of a first run on big meshes. Kept, a redo-panel tweak, a second run,
every member of a family and every evaluation of a TQ modifier stack skip it. The policy:

* **Key**: the mesh's identity (``ID.session_uid``: stable across renames and undo steps,
  shared by linked duplicates, which have the same topology) and the Laplacian kind. An entry
  also holds the *topology signature* it was built for (:func:`topology_signature`: the
  element counts and a hash of the corner and face arrays) and is used only while the mesh
  still has that signature; a topology change (Edit Mode extrude, delete, …) replaces it.
* **Bounded**: at most :data:`MAX_ENTRIES` entries and :data:`MAX_VERTICES` vertices in all,
  least recently used dropped first; the newest entry always stays. (A first run on 1.4M
  vertices peaks at about 1 GB, docs/smooth.md: two such meshes are not kept side by side,
  while the stacks of a few ordinary objects are.) Before this module the operators kept one
  Smoother and the stack up to four, each in its own cache.
* **Cleared** when a file is loaded (``load_post``) and when the add-on is unregistered: nothing
  is kept for data that is gone.

:data:`smoothers` is the Smoother cache of the operators (``core/smoothing.py``), the family
and the stack (``core/stack/``). :class:`Kept` is the policy itself; the Enhance brush keeps
its ``tqlbo.EnhanceBrush`` in one too (``tools/brush.py``, one entry: it checks a cheaper CRC
fingerprint before every stroke).
"""

import hashlib
from collections import OrderedDict

import bpy
import numpy as np
from bpy.app.handlers import persistent

MAX_ENTRIES = 4
MAX_VERTICES = 2_000_000


class Kept:
    """An LRU map ``key -> (signature, value, size)``: :meth:`get` returns the value only while
    the caller's signature matches the stored one."""

    def __init__(self, max_entries=MAX_ENTRIES, max_size=MAX_VERTICES):
        self.max_entries = max_entries
        self.max_size = max_size
        self._entries = OrderedDict()

    def get(self, key, signature):
        hit = self._entries.get(key)
        if hit is None:
            return None
        if hit[0] != signature:  # stale: free it before the caller builds the new one
            del self._entries[key]
            return None
        self._entries.move_to_end(key)
        return hit[1]

    def put(self, key, signature, value, size=0):
        self._entries.pop(key, None)
        self._entries[key] = (signature, value, size)
        while len(self._entries) > 1 and (len(self._entries) > self.max_entries
                                          or sum(e[2] for e in self._entries.values()) > self.max_size):
            self._entries.popitem(last=False)
        return value

    def drop(self, match):
        """Drop the entries whose key satisfies ``match(key)``."""
        for key in [k for k in self._entries if match(k)]:
            del self._entries[key]

    def clear(self):
        self._entries.clear()

    def items(self):
        """``(key, value)`` of the kept entries, least recently used first (tests, benchmarks)."""
        return [(key, entry[1]) for key, entry in self._entries.items()]

    def values(self):
        return [value for _, value in self.items()]

    def __len__(self):
        return len(self._entries)


smoothers = Kept()
_caches = [smoothers]


def topology_signature(mesh, corner_verts, face_offsets):
    """Counts and a hash of the connectivity: equal signatures mean the same topology. (The TQ
    stack stores it in the .blend: changing the format re-evaluates every saved stack.)"""
    h = hashlib.blake2b(digest_size=16)
    h.update(memoryview(np.ascontiguousarray(corner_verts)))
    h.update(memoryview(np.ascontiguousarray(face_offsets)))
    counts = f"{len(mesh.vertices)}v {len(mesh.edges)}e {len(mesh.polygons)}f {len(mesh.loops)}c"
    return counts + " " + h.hexdigest()


def smoother(tqlbo, mesh, positions, corner_verts, face_offsets, laplacian, signature=None):
    """The kept ``tqlbo.Smoother`` of ``mesh``'s topology for ``laplacian``, built when missing
    or stale. ``signature``: :func:`topology_signature` when the caller has it already."""
    if signature is None:
        signature = topology_signature(mesh, corner_verts, face_offsets)
    key = (mesh.session_uid, laplacian)
    kept = smoothers.get(key, signature)
    if kept is not None:
        return kept
    built = tqlbo.Smoother(positions, corner_verts, face_offsets, laplacian=laplacian)
    return smoothers.put(key, signature, built, len(positions))


def drop_mesh(mesh):
    """Forget what is kept for ``mesh`` (every kind)."""
    uid = mesh.session_uid
    smoothers.drop(lambda key: key[0] == uid)


def register_cache(cache):
    """Have ``cache`` cleared with the others on file load and unregister."""
    if cache not in _caches:
        _caches.append(cache)
    return cache


def clear():
    for cache in _caches:
        cache.clear()


@persistent
def on_load_post(*_args):
    clear()


def register():
    if on_load_post not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(on_load_post)


def unregister():
    while on_load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(on_load_post)
    clear()


def smoother_for(tqlbo, key, signature, positions, corner_verts, face_offsets, laplacian):
    """The kept ``tqlbo.Smoother`` under ``key`` (any hashable; the TQ stack uses one per object
    and step) while ``signature`` matches, built otherwise."""
    kept = smoothers.get(key, signature)
    if kept is not None:
        return kept
    built = tqlbo.Smoother(positions, corner_verts, face_offsets, laplacian=laplacian)
    return smoothers.put(key, signature, built, len(positions))
