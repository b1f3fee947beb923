# SPDX-License-Identifier: GPL-3.0-or-later
"""Background precompute of a keyed λ, and what the animation system says about a stack.

When the first step's λ is keyed and everything else about its input is unchanged from frame to
frame, the frames a scrub or a playback will visit are known: λ at each frame of the scene's
range, from the F-curve. A background thread computes them through the same kept Smoother with
the same arguments a frame uses (``family=True``), so each result is exactly what that frame
would compute (the determinism rule holds: a precomputed result is found only by the digest of
the frame's own inputs, and a frame whose inputs differ — a modifier above is animated too, the
F-curve is edited — simply misses and computes). The thread releases the GIL inside the core;
the main thread moves its results into :data:`state.results` (:func:`drain`) at the start of the
next evaluation. Never started during renders; stopped when the inputs change, on file load,
undo and unregister.
"""

import threading

import numpy as np

from .. import smoothing
from . import digests, state


def _curves(ad):
    """The F-curves of ``ad``'s action: Blender 4.2's ``Action.fcurves``, or the channelbag of the
    assigned slot of 4.4+ (``Action.fcurves`` is gone in 5.0)."""
    action = ad.action
    if action is None:
        return ()
    curves = getattr(action, "fcurves", None)
    if curves is None:
        try:
            from bpy_extras import anim_utils

            bag = anim_utils.action_get_channelbag_for_slot(action, ad.action_slot)
            curves = () if bag is None else bag.fcurves
        except (ImportError, AttributeError, TypeError):
            curves = ()
    return curves


def animated_paths(id_data):
    """The RNA paths of ``id_data`` with an F-curve in its action or a driver."""
    ad = id_data.animation_data
    if ad is None:
        return set()
    paths = {d.data_path for d in ad.drivers}
    paths.update(fc.data_path for fc in _curves(ad))
    return paths


def keyed_values(obj, path, frames):
    """``path``'s value at each of ``frames`` from its F-curve, rounded as the float property
    stores it, or None when something else may set it there (a driver, NLA, a muted curve)."""
    ad = obj.animation_data
    if ad is None or ad.action is None or len(ad.nla_tracks) or any(d.data_path == path for d in ad.drivers):
        return None
    for fc in _curves(ad):
        if fc.data_path == path and fc.array_index == 0 and not fc.mute:
            return [float(np.float32(fc.evaluate(f))) for f in frames]
    return None



_prefetch = {"thread": None, "stop": None, "base": None}
_prefetched = []  # (results key, digest, float32 result) made by the thread, for the main thread


def drain():
    while _prefetched:
        key, digest, out32 = _prefetched.pop(0)
        if state.results.get(key, digest) is None:
            state.results.put(key, digest, out32, len(out32))


def stop(wait=False):
    """Ask the running precompute to stop (after its current solve); ``wait`` joins it."""
    thread, event = _prefetch["thread"], _prefetch["stop"]
    if event is not None:
        event.set()
    if wait and thread is not None:
        thread.join(timeout=30.0)
    _prefetch.update(thread=None, stop=None, base=None)


def wait(timeout=600.0):
    """Wait for the running precompute (benchmarks, tests) and keep its results. True when done."""
    thread = _prefetch["thread"]
    if thread is not None:
        thread.join(timeout=timeout)
    drain()
    return thread is None or not thread.is_alive()


def _prefetch_job(job, event):
    kw = smoothing.solver_kwargs(job["params"])
    seen = set(job["known"])
    for lam in job["lambdas"]:
        if event.is_set():
            return
        # The digest a frame at this λ computes in ``evaluate``; hashlib releases the GIL on the
        # large buffers, so the main thread does not pay for the frames' digests either.
        digest = digests.step_digest(job["topo"], job["x32"], job["weights"], dict(job["params"], lambda_factor=lam), "family")
        if digest in seen:
            continue
        seen.add(digest)
        kw["lambda_factor"] = lam
        try:
            out = job["smoother"].smooth(job["x"], weights=job["weights"], family=True, **kw)
        except Exception:  # the frame computes it again and reports the error itself
            return
        _prefetched.append(((job["uid"], 0, digest), digest, np.asarray(out, dtype=np.float32)))


def start(obj, i, depsgraph, smoother, topo, x32, weights, params):
    """Precompute the first step's keyed λ over the scene's frame range, nearest frames first."""
    scene = depsgraph.scene
    current = scene.frame_current
    frames = sorted(range(scene.frame_start, scene.frame_end + 1), key=lambda f: (abs(f - current), f))
    values = keyed_values(obj, f"tq_smooth_stack.modifiers[{i}].lambda_factor", frames)
    if values is None:
        return
    base = digests.step_digest(topo, x32, weights, dict(params, lambda_factor=None), "family")  # all but λ
    if base == _prefetch["base"] and _prefetch["thread"] is not None and _prefetch["thread"].is_alive():
        return
    stop()
    uid = obj.session_uid
    lambdas = list(dict.fromkeys(values))  # unique, nearest frames first
    known = [key[2] for key, _ in state.results.items() if key[0] == uid and key[1] == 0]
    job = dict(uid=uid, smoother=smoother, x=x32.astype(np.float64), weights=None if weights is None else weights.copy(),
               x32=x32.copy(), topo=topo, params=dict(params), lambdas=lambdas, known=known)
    event = threading.Event()
    thread = threading.Thread(target=_prefetch_job, args=(job, event), name="TQ stack precompute", daemon=True)
    _prefetch.update(thread=thread, stop=event, base=base)
    thread.start()
