# SPDX-License-Identifier: GPL-3.0-or-later
"""What a step's result is kept under: a digest of everything it is a function of (the input's
topology and positions, the weights, the parameters, whether the λ-family solved it), used by the
evaluation and the background precompute alike — so a result found in :data:`state.results` is
bit for bit what the frame would compute (determinism)."""

import hashlib

import numpy as np

_last_topology = {}  # (object session_uid, step position) -> (corner_verts, face_offsets, signature, n)


def digest(*parts):
    h = hashlib.blake2b(digest_size=16)
    for p in parts:
        h.update(p if isinstance(p, bytes) else memoryview(np.ascontiguousarray(p)))
    return h.digest()


def input_digest(topo, x):
    """The part of :func:`step_digest` that is the input itself (topology and positions): kept
    with a kept input (``inputs.py``), so a λ change does not hash the positions again (7 ms at
    439k vertices)."""
    return digest(topo, x)


def step_digest(topo, x, weights, params, path, head=None):
    """The key of a step's result: its input's topology signature and positions (``head``:
    their :func:`input_digest` when the caller has it), the weights, the parameters and the
    solve's path (``""``, ``"family"`` or ``"krylov"``: their results differ in the last digits)."""
    return digest(input_digest(topo, x) if head is None else head, b"" if weights is None else weights,
                  repr(sorted(params.items())).encode(), path.encode())


def topology(key, n, cv, fo):
    """Signature of an input's topology: counts and a hash of the corner and face arrays. The
    arrays of the last call for ``key`` are kept, so an unchanged topology costs a comparison
    (0.1 ms at 89k vertices), not a hash; no signature of counts and samples stands in for it."""
    last = _last_topology.get(key)
    if last is not None and np.array_equal(last[0], cv) and np.array_equal(last[1], fo) and last[3] == n:
        return last[2]
    signature = f"{n}v {len(fo) - 1}f".encode() + digest(cv, fo)
    _last_topology[key] = (cv, fo, signature, n)
    return signature


def clear():
    _last_topology.clear()
