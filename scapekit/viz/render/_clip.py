"""Clips: a turntable (the camera circles the body) or the walk cycle, as MP4 (H.264) or GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import BadInputError

__all__ = ["CLIPS", "MAX_CLIP_SECONDS", "check_clip", "write_clip", "walk_vertices"]

#: the kinds of clip.
CLIPS = ("turntable", "walk")
#: the longest clip, seconds.
MAX_CLIP_SECONDS = 60.0
FORMATS = ("mp4", "gif")

#: x264 settings: near-transparent quality, every frame a key frame every second, no
#: timestamps or encoder strings in the file (``bitexact``), one thread (the same bytes
#: whatever the machine's core count; a batch runs one clip per worker process).
_X264 = ["-preset", "medium", "-crf", "16", "-threads", "1", "-x264-params", "threads=1",
         "-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1", "-movflags", "+faststart"]


def check_clip(kind, *, fps=24.0, duration=4.0, fmt="mp4"):
    """Validate clip options; returns ``(kind, fps, duration, fmt, n_frames)``."""
    if kind not in CLIPS:
        raise BadInputError(f"unknown clip {kind!r}; valid clips: {', '.join(CLIPS)}")
    if fmt not in FORMATS:
        raise BadInputError(f"unknown clip format {fmt!r}; valid formats: {', '.join(FORMATS)}")
    fps, duration = float(fps), float(duration)
    if not (np.isfinite(fps) and 1.0 <= fps <= 120.0):
        raise BadInputError(f"frame rate {fps:g}: give 1 to 120 frames a second")
    if not np.isfinite(duration) or duration <= 0:
        raise BadInputError(f"clip duration {duration:g} s: give a positive number of seconds")
    if duration > MAX_CLIP_SECONDS:
        raise BadInputError(f"clip duration {duration:g} s is over the limit of {MAX_CLIP_SECONDS:g} s")
    return kind, fps, duration, fmt, max(1, int(round(fps * duration)))


def write_clip(path, frames, *, fps, fmt=None) -> Path:
    """Encode RGB frames ((H, W, 3) uint8 each, even H and W for MP4) to ``path``, atomically.

    MP4 is H.264 (yuv420p, CRF 16) through the ffmpeg binary that ``imageio-ffmpeg`` ships;
    GIF goes through Pillow (an adaptive 256-colour palette per frame, no dithering).
    """
    path = Path(path)
    fmt = fmt or path.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise BadInputError(f"unknown clip format {fmt!r}; valid formats: {', '.join(FORMATS)}")
    if not path.parent.is_dir():
        raise BadInputError(f"cannot write {path}: folder {path.parent} does not exist")
    from ..._io import atomic_path

    with atomic_path(path) as tmp:
        if fmt == "mp4":
            _write_mp4(tmp, frames, fps)
        else:
            _write_gif(tmp, frames, fps)
    return path


def _write_mp4(target, frames, fps):
    import imageio_ffmpeg

    writer = None
    try:
        for frame in frames:
            frame = np.ascontiguousarray(frame[..., :3])
            if writer is None:
                h, w = frame.shape[:2]
                if h % 2 or w % 2:
                    raise BadInputError(f"an MP4 clip needs an even width and height, got {w}x{h}")
                writer = imageio_ffmpeg.write_frames(
                    target, (w, h), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                    quality=None, macro_block_size=1, ffmpeg_log_level="error",
                    output_params=["-f", "mp4", "-g", str(max(1, int(round(fps)))), *_X264])
                writer.send(None)
            writer.send(frame.tobytes())
    finally:
        if writer is not None:
            writer.close()


def _write_gif(target, frames, fps):
    from PIL import Image

    images = [Image.fromarray(np.ascontiguousarray(f[..., :3])).quantize(256, method=Image.Quantize.MEDIANCUT,
                                                                          dither=Image.Dither.NONE)
              for f in frames]
    images[0].save(target, format="GIF", save_all=True, append_images=images[1:], loop=0,
                   duration=int(round(1000.0 / fps)), optimize=False, disposal=1)


def walk_vertices(parts, vertices, joints, *, fps, n_frames):
    """The avatar walking in place: its vertices (n_frames, n, 3) at ``fps``, model frame.

    The CC0 walk cycle retargeted to this variant's skeleton (as its GLB carries it, stride
    by leg length), played on the spot and looped; skinned by the rig's weights (eq. 2).
    """
    from types import SimpleNamespace

    from ...export.animation import skin_clip, walk_cycle_for_rig

    shift = np.asarray(parts.shift, dtype=np.float64)
    joints = np.asarray(joints, dtype=np.float64)
    rig = SimpleNamespace(bone_names=parts.bone_names, joints=joints, bone_rotations=parts.bone_rotations,
                          parents=parts.parents)
    clip = walk_cycle_for_rig(rig, shift=shift, fps=fps, in_place=True)
    n_keys = len(clip["times"])
    cycle = n_keys - 1 if n_keys > 1 else 1          # both ends of the cycle are keys
    keys = [k % cycle for k in range(n_frames)]
    unique = sorted(set(keys))
    posed, _ = skin_clip(np.asarray(vertices, dtype=np.float64) - shift, parts.weights, clip,
                         rest_frames=parts.bone_rotations, joints=joints - shift, parents=parts.parents,
                         bone_names=parts.bone_names, keys=unique)
    at = {k: i for i, k in enumerate(unique)}
    return np.stack([posed[at[k]] for k in keys]) + shift
