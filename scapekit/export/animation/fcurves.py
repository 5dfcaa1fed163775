"""Blender f-curves, evaluated as Blender does, and the walk file sampled over one cycle.

The walk file stores, per bone and channel, Blender keyframes: (frame, value), the two
handles and the interpolation. Between keys the curve is a cubic Bézier in (frame, value)
whose parameter is solved for each sample frame; only the two seam keys (frames 0 and 40),
whose stored handles are flat end-of-curve "ease" handles, get Blender's auto-clamped handles
recomputed from their neighbours across the seam, so the repeated cycle has no stop at each
loop.
"""

from __future__ import annotations

import numpy as np

from ..._checks import as_positive

__all__ = ["sample_walk_cycle", "SOURCE_FPS"]

SOURCE_FPS = 24.0  # Blender's default scene rate; the walk file does not record its own


def _auto_clamped_handles(prev, key, nxt):
    """Blender's AUTO_CLAMPED handles of ``key`` between ``prev`` and ``nxt`` ((frame, value)).

    As ``calchandleNurb_intern`` computes them for F-curves with handles a third of each
    interval long: slope the mean of the two secants, flat at a local extremum, and clamped
    so no handle overshoots its neighbour's value.
    """
    (x0, y0), (x, y), (x1, y1) = prev, key, nxt
    dxa, dxb = x - x0, x1 - x
    tvec = np.array([2.0, (y1 - y) / dxb + (y - y0) / dxa])
    left, right = np.array([x, y]) - tvec * dxa / 6.0, np.array([x, y]) + tvec * dxb / 6.0
    ydiff1, ydiff2 = y0 - y, y1 - y
    if (ydiff1 <= 0 and ydiff2 <= 0) or (ydiff1 >= 0 and ydiff2 >= 0):
        left[1] = right[1] = y
        return left, right
    left_violate = ydiff1 <= 0 and y0 > left[1] or ydiff1 > 0 and y0 < left[1]
    right_violate = ydiff1 <= 0 and y1 < right[1] or ydiff1 > 0 and y1 > right[1]
    if left_violate:
        left[1] = y0
        right[1] = y + (y - left[1]) / (left[0] - x) * (x - right[0])
    elif right_violate:
        right[1] = y1
        left[1] = y + (y - right[1]) / (x - right[0]) * (left[0] - x)
    return left, right


def _periodic_curve(keys, period):
    """One channel's keys as arrays, closed over ``[0, period]``.

    ``keys``: list of (frame, value, handle_left, handle_right, interpolation, auto) sorted
    by frame. A channel without a key at ``period`` repeats its first key there; the seam
    keys get auto-clamped handles from their neighbours across the seam (the curve repeats
    with the offset ``value(period) - value(0)``, the forward travel of location channels).
    """
    keys = [list(k) for k in keys]
    if len(keys) == 1:
        return keys
    if keys[-1][0] != period:
        f, v, hl, hr, interp, auto = keys[0]
        keys.append([f + period, v, hl + (period, 0.0), hr + (period, 0.0), interp, auto])
    offset = keys[-1][1] - keys[0][1]
    before = (keys[-2][0] - period, keys[-2][1] - offset)
    after = (keys[1][0] + period, keys[1][1] + offset)
    for k, prev, nxt in ((keys[0], before, keys[1][:2]), (keys[-1], keys[-2][:2], after)):
        if k[5]:
            k[2], k[3] = _auto_clamped_handles(prev, k[:2], nxt)
    return keys


def _evaluate_curve(keys, frames):
    """Blender's F-curve value at ``frames``: Bézier, linear or constant between keys."""
    frames = np.asarray(frames, dtype=float)
    x = np.array([k[0] for k in keys], dtype=float)
    y = np.array([k[1] for k in keys], dtype=float)
    if len(x) == 1:
        return np.full_like(frames, y[0])
    seg = np.clip(np.searchsorted(x, frames, side="right") - 1, 0, len(x) - 2)
    # Control points of every segment; BKE_fcurve_correct_bezpart keeps the handles' time
    # inside their segment (a handle on the wrong side collapses onto its key).
    p0, p3 = np.stack([x[:-1], y[:-1]], 1), np.stack([x[1:], y[1:]], 1)
    p1 = np.array([k[3] for k in keys[:-1]], dtype=float)
    p2 = np.array([k[2] for k in keys[1:]], dtype=float)
    p1 = np.where((p1[:, 0] < p0[:, 0])[:, None], p0, p1)
    p2 = np.where((p2[:, 0] > p3[:, 0])[:, None], p3, p2)
    h1, h2, span = p1[:, 0] - p0[:, 0], p3[:, 0] - p2[:, 0], p3[:, 0] - p0[:, 0]
    scale = np.where(h1 + h2 > span, span / np.maximum(h1 + h2, 1e-300), 1.0)[:, None]
    p1, p2 = p0 + (p1 - p0) * scale, p3 + (p2 - p3) * scale
    c0, c1, c2, c3 = p0[seg], p1[seg], p2[seg], p3[seg]
    f = np.clip(frames, c0[:, 0], c3[:, 0])

    def bezier(u, k):
        return ((1 - u) ** 3 * c0[:, k] + 3 * (1 - u) ** 2 * u * c1[:, k]
                + 3 * (1 - u) * u ** 2 * c2[:, k] + u ** 3 * c3[:, k])

    lo, hi = np.zeros_like(f), np.ones_like(f)
    for _ in range(52):  # x(u) is monotone on [0, 1]: bisection to float precision
        u = 0.5 * (lo + hi)
        below = bezier(u, 0) < f
        lo, hi = np.where(below, u, lo), np.where(below, hi, u)
    out = bezier(0.5 * (lo + hi), 1)
    interp = np.array([k[4] for k in keys[:-1]])[seg]
    t = (f - c0[:, 0]) / (c3[:, 0] - c0[:, 0])
    out = np.where(interp == "LINEAR", c0[:, 1] + t * (c3[:, 1] - c0[:, 1]), out)
    return np.where(interp == "CONSTANT", np.where(f < c3[:, 0], c0[:, 1], c3[:, 1]), out)


def _channels(walk):
    """{(bone, channel): [keys per component]} from the walk file's nested dicts."""
    out = {}
    for bone, by_frame in walk["animation_data"].items():
        for frame in sorted(by_frame, key=int):
            for channel, data in by_frame[frame].items():
                comps = out.setdefault((bone, channel), [[] for _ in data["values"]])
                for c, (value, meta) in enumerate(zip(data["values"], data["metadata"])):
                    auto = {meta.get("handle_left_type"), meta.get("handle_right_type")} <= {
                        "AUTO", "AUTO_CLAMPED"}
                    co = (int(frame), value)
                    comps[c].append((float(int(frame)), float(value),
                                     np.asarray(meta.get("handle_left", co), float),
                                     np.asarray(meta.get("handle_right", co), float),
                                     meta.get("interpolation", "BEZIER"), auto))
    return out


def sample_walk_cycle(walk=None, *, fps=30.0, source_fps=SOURCE_FPS):
    """The walk's f-curves sampled over one cycle.

    Parameters
    ----------
    walk : dict, optional
        The walk file as shipped (``Template.walk_cycle``); the template's by default.
    fps : float
        Samples per second of the result.
    source_fps : float
        Frames per second the cycle was keyed at (Blender's default, 24).

    Returns
    -------
    times : (n_keys,) float array
        Seconds, ``0`` to one cycle inclusive (first and last sample are the same pose, up to
        the cycle's forward travel).
    frames : (n_keys,) float array
        The same instants in the walk's frames.
    channels : dict
        ``channels[bone][channel]`` is an (n_keys, 3) array: ``"rotation_euler"`` (XYZ
        Euler, radians, relative to the bone's rest frame), ``"location"`` (metres, in the
        bone's rest frame), ``"scale"``.
    """
    if walk is None:
        from ...assets import load_template

        walk = load_template().walk_cycle
    fps = as_positive(fps, "fps")
    curves = _channels(walk)
    period = max(k[0] for comps in curves.values() for keys in comps for k in keys)
    n = int(np.ceil(period * fps / source_fps - 1e-9)) + 1
    frames = np.linspace(0.0, period, n)
    channels = {}
    for (bone, channel), comps in curves.items():
        channels.setdefault(bone, {})[channel] = np.stack(
            [_evaluate_curve(_periodic_curve(keys, period), frames) for keys in comps], axis=1)
    return frames / source_fps, frames, channels


# --------------------------------------------------------------------------------------------
# The walk on the template's default_no_toes skeleton
