# SPDX-License-Identifier: GPL-3.0-or-later
"""What the stack keeps between evaluations (in memory only, never saved): the results by digest,
what each helper holds, the reasons a step passed through, and the switches benchmarks turn.

Everything here is keyed by the object's ``session_uid`` (stable while Blender runs, new after a
reload), so a rename or a duplicate never reads another object's entry."""

from .. import cache

#: (object session_uid, step position) -> (digest, float32 result): what the helper holds now.
memo = {}
#: Results by input digest, so scrubbing back over frames already computed costs the reads, the
#: hash and the helper write (a result is a pure function of the digested inputs). Bounded:
#: 256 results and 8M vertices in all (~100 MB of float32), least recently used dropped first.
results = cache.register_cache(cache.Kept(max_entries=256, max_size=8_000_000))
#: (object session_uid, step position) -> the step's last captured input (``inputs.Kept``): what a
#: λ change or a frame with an unchanged input reads instead of a stage evaluation.
inputs = {}
#: (object session_uid, step position) -> why the step passed its input through (kept in renders).
reasons = {}
#: Inside our own writes: property callbacks and our handler do not re-enter.
busy = [False]
stats = {"evaluations": 0, "computed": 0, "last_seconds": 0.0, "stages": 0, "reused": 0}
#: Seconds spent per phase of the evaluations (capture, read, digest, solve, write, final), summed:
#: for benchmarks (scripts/bench_stack_lambda.py), reset by them.
times = {}
#: Switches for benchmarks and diagnosis: the λ-family for a keyed λ, its background precompute,
#: the kept input standing for a capture (``inputs.py``), and computing ahead in a parameter's
#: callback (``compute.compute_ahead``; None: in an interactive session only, True: always), and
#: the kept Krylov basis of an un-keyed λ from this many input vertices (``compute.krylov_path``).
switches = {"family": True, "prefetch": True, "reuse_input": True, "ahead": None, "krylov": True,
            "krylov_min": 20_000}


def forget(uid=None):
    """Drop what is kept for the object ``uid`` (all objects when None)."""
    for table in (memo, reasons, inputs):
        for key in [k for k in table if uid is None or k[0] == uid]:
            del table[key]
