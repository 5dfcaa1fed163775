"""Batches of reshaped avatars for studies: a grid of measurement changes → GLB + PNGs (+ clip) + manifest.

``scapekit stimuli SCAN --grid bmi=-20%:+20%:10% -o DIR`` (changes: signed values or
percentages) or ``--grid bmi=18.5,22,25,30`` (unsigned values: absolute targets) fits and rigs
the scan once, sets up one :class:`~scapekit.reshape.Reshaper`, solves every variant in the
parent process (a few reads of the scan's measurements each, deterministic), and hands the
writing — the slow part: GLB encoding, the renders and clips — to local worker processes or to
a Dask cluster. Each written GLB is read back and measured by the definitions
(:meth:`~scapekit.reshape.Reshaper.measure_file`): the manifest's ``achieved_*`` columns are
that reading, not the solver's.

``manifest.csv`` holds, per variant, the files and their SHA-256, the grid's value, every ISO
measurement before / requested / achieved with its unit in the column name, what was held, and
what rebuilds the variant: all of β*, the fit (``fit.npz`` beside the manifest: θ′ and the
placement), the scan's and the model's fingerprints, the density, seed and scapekit version —
``Reshaper(load_scan(scan), Fit.load("fit.npz"), model, regression).transfer.apply(
PosedBody(model, fit)(betas)[0])`` is the variant's vertices.

The pictures (:class:`StimulusRendering`, :mod:`scapekit.viz.render`): one orthographic
camera per named view for the whole set (same scale and floor line for every variant), 1024²
per view by default, 3×3 supersampled, smooth-shaded under a fixed light rig, in the scan's
own texture or vertex colours (``look="scan"``) or a neutral clay; optionally a turntable or
walk clip (MP4 H.264 or GIF). ``render.json`` records all of it.

Every file is written under a temporary name and renamed; ``manifest.csv`` is rewritten
(atomically) after each variant completes and lists exactly the files that exist, with
their SHA-256. A batch killed half-way therefore leaves complete files and a true manifest;
run the same command again and it resumes, redoing only what is missing or does not match.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import os
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._progress import as_progress, steps
from ..errors import BadInputError
from .grid import (MAX_VARIANTS, Grid, _grid, _split, _unit_tag, _variant_name, grid_variants,  # noqa: F401
                   parse_change, parse_grid, parse_target)

__all__ = ["make_stimuli", "StimulusRendering"]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class StimulusRendering:
    """How a stimulus set's pictures and clips are made (recorded in ``render.json``).

    Parameters
    ----------
    views : tuple of str
        Named views (:data:`scapekit.viz.render.VIEWS`), one image each (or one sheet).
    resolution : int or (width, height) or "WxH"
        Pixels per view image (at most :data:`~scapekit.viz.render.MAX_RESOLUTION` a side).
    look : {"scan", "neutral"}
        The scan's texture / vertex colours, or a uniform clay material.
    background : str
        ``white``, ``grey``, ``black``, ``transparent`` (RGBA PNG) or ``#rrggbb``.
    sheet : bool
        One PNG with the views side by side instead of one PNG per view.
    samples : int
        Supersampling per axis of the stills (samples² per pixel).
    clip : {None, "turntable", "walk"}
        A clip per variant: the camera circling the body once, or the body walking on the spot
        (the retargeted CC0 walk cycle its GLB carries).
    clip_resolution, fps, duration, clip_format, clip_samples, clip_view :
        The clip's frame size (default 512², smaller than the stills to keep a batch fast),
        frame rate, length in seconds (at most 60), ``mp4`` (H.264) or ``gif``, supersampling
        per axis, and view (turntable: where the turn starts; default front; walk: default
        three_quarter). Clips with a transparent background are composited on white.
    """

    views: tuple = ("front", "left")
    resolution: object = 1024
    look: str = "scan"
    background: str = "white"
    sheet: bool = False
    samples: int = 3
    clip: str | None = None
    clip_resolution: object = 512
    fps: float = 24.0
    duration: float = 4.0
    clip_format: str = "mp4"
    clip_samples: int = 2
    clip_view: str | None = None

    def checked(self) -> "StimulusRendering":
        """This spec with every option validated (one-line :class:`BadInputError` otherwise)."""
        from ..viz.render import LOOKS, check_clip, parse_background, parse_size, view_direction

        views = (self.views,) if isinstance(self.views, str) else tuple(self.views)
        if not views:
            raise BadInputError("no views given; name at least one, e.g. front")
        for v in views:
            view_direction(v)
        if len(set(views)) != len(views):
            raise BadInputError(f"views {', '.join(views)}: each view once")
        if self.look not in LOOKS:
            raise BadInputError(f"unknown look {self.look!r}; valid looks: {', '.join(LOOKS)}")
        parse_background(self.background)
        for name, ss in (("samples", self.samples), ("clip_samples", self.clip_samples)):
            if not (isinstance(ss, (int, np.integer)) and 1 <= ss <= 8):
                raise BadInputError(f"{name} {ss!r}: give a whole number 1-8 (samples² per pixel)")
        clip_view = self.clip_view
        if self.clip is not None:
            _, fps, duration, fmt, _ = check_clip(self.clip, fps=self.fps, duration=self.duration,
                                                  fmt=self.clip_format)
            clip_view = clip_view or ("front" if self.clip == "turntable" else "three_quarter")
            view_direction(clip_view)
            size = parse_size(self.clip_resolution)
            if fmt == "mp4" and (size[0] % 2 or size[1] % 2):
                raise BadInputError(f"clip resolution {size[0]}x{size[1]}: an MP4 needs an even width and height")
        return StimulusRendering(views=views, resolution=parse_size(self.resolution), look=self.look,
                                 background=self.background, sheet=bool(self.sheet), samples=int(self.samples),
                                 clip=self.clip, clip_resolution=parse_size(self.clip_resolution),
                                 fps=float(self.fps), duration=float(self.duration), clip_format=self.clip_format,
                                 clip_samples=int(self.clip_samples), clip_view=clip_view)


_RENDERERS: dict = {}


def _renderer(parts, spec, *, clip=False, warn=True):
    """This process's renderer for a set (built once: the texture is converted once)."""
    from ..viz.render import Renderer

    background = spec.background
    if clip and background == "transparent":
        background = "white"
    key = (spec.look, background, spec.clip_samples if clip else spec.samples)
    cached = _RENDERERS.get(key)
    if cached is None or cached[0] is not parts:
        if len(_RENDERERS) > 4:
            _RENDERERS.clear()
        renderer = Renderer(parts.faces, look=spec.look, uvs=parts.uvs, texture=parts.texture,
                            vertex_colors=parts.vertex_colors, background=background, samples=key[2],
                            n_verts=parts.weights.shape[0], warn=warn)
        cached = _RENDERERS[key] = (parts, renderer)
    return cached[1]


def _upright(vertices, rotation, centre):
    return (np.asarray(vertices) - centre) @ rotation + centre


def _export(parts, name, vertices, joints, out_dir, render):
    """Write one variant's GLB, pictures and clip (in a worker); returns their names and hashes."""
    import warnings

    from .._io import atomic_write_bytes
    from ..export._avatar import write_avatar
    from ..viz.render import png_bytes, sheet, vertex_normals, walk_vertices, write_clip

    spec, rotation, cameras, clip_camera, render_id = render
    out_dir = Path(out_dir)
    files = {"variant": name}
    glb = write_avatar(out_dir / f"{name}.glb", parts, vertices, joints, name=f"scapekit {name}")
    files.update(glb=glb.name, glb_sha256=_sha256(glb))
    # Render in the body's own frame (the fit's rotation undone), so "front" is the front.
    centre = np.asarray(vertices).mean(axis=0)
    upright = _upright(vertices, rotation, centre)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the parent warned once already
        still = _renderer(parts, spec)
        movie = _renderer(parts, spec, clip=True) if spec.clip else None
    normals = vertex_normals(upright, still.mesh.faces)
    images = [still.image(upright, camera, normals=normals) for camera in cameras]
    meta = {"variant": name, "render_id": render_id}
    targets = ([("png", f"{name}.png", sheet(images, background=spec.background), "sheet")] if spec.sheet else
               [(f"png_{c.view}", f"{name}_{c.view}.png", im, c.view) for c, im in zip(cameras, images)])
    for key, filename, image, view in targets:
        path = atomic_write_bytes(out_dir / filename, png_bytes(image, metadata={**meta, "view": view}))
        files.update({key: path.name, f"{key}_sha256": _sha256(path)})
    if spec.clip:
        n = max(1, int(round(spec.fps * spec.duration)))
        if spec.clip == "turntable":
            frames = (movie.image(upright, clip_camera.turned(360.0 * k / n), normals=normals) for k in range(n))
        else:
            posed = walk_vertices(parts, vertices, joints, fps=spec.fps, n_frames=n)
            frames = (movie.image(_upright(v, rotation, centre), clip_camera) for v in posed)
        path = write_clip(out_dir / f"{name}_{spec.clip}.{spec.clip_format}", frames, fps=spec.fps,
                          fmt=spec.clip_format)
        files.update(clip=path.name, clip_sha256=_sha256(path))
    files["look"] = still.look.name
    return files


def _render_setup(reshaper, parts, spec, out_dir):
    """The set's cameras (one scale and floor line for all variants, from the unchanged scan),
    ``render.json`` and its id; warms this process's compiled renderer."""
    import json

    from .._io import atomic_write_bytes
    from ..viz.render import frame_cameras

    rotation = np.asarray(reshaper.fit.rotation)
    base = np.asarray(reshaper.vertices0)
    upright = _upright(base, rotation, base.mean(axis=0))
    cameras = frame_cameras(upright, spec.views, size=spec.resolution)
    clip_camera = None
    if spec.clip:
        clip_camera = frame_cameras(upright, (spec.clip_view,), size=spec.clip_resolution)[0]
    renderer = _renderer(parts, spec)                            # warns here if the look falls back
    description = {"stills": {**renderer.describe(), "sheet": spec.sheet,
                              "files": "one PNG per variant (views side by side, 16 px apart)" if spec.sheet
                              else "one PNG per view per variant"},
                   "cameras": [c.describe() for c in cameras],
                   "body_frame": "each variant turned upright by the fit's rotation about its centroid; "
                                 "cameras framed once on the unchanged scan (image height = 1.3 x its height)"}
    if spec.clip:
        clip_renderer = _renderer(parts, spec, clip=True, warn=False)
        description["clip"] = {"kind": spec.clip, "format": spec.clip_format,
                               "codec": "H.264 (libx264, yuv420p, CRF 16)" if spec.clip_format == "mp4"
                               else "GIF (256-colour palette per frame)",
                               "fps": spec.fps, "duration_s": spec.duration,
                               "frames": max(1, int(round(spec.fps * spec.duration))),
                               "camera": clip_camera.describe(),
                               "motion": "camera circles the body once, counter-clockwise seen from above"
                               if spec.clip == "turntable" else "the retargeted CC0 walk cycle, in place, looped",
                               "antialiasing": clip_renderer.describe()["antialiasing"],
                               "background": clip_renderer.describe()["background"]}
    text = json.dumps(description, indent=1, sort_keys=True)
    render_id = hashlib.sha256(text.encode()).hexdigest()[:16]
    atomic_write_bytes(Path(out_dir) / "render.json",
                       json.dumps({"render_id": render_id, **description}, indent=1, sort_keys=True).encode() + b"\n")
    renderer.image(upright, frame_cameras(upright, spec.views[:1], size=32)[0])   # compile once, here
    return (spec, rotation, cameras, clip_camera, render_id)


def _read_manifest(path: Path) -> dict[str, dict]:
    if not path.is_file():
        return {}
    with path.open(newline="") as handle:
        return {row["variant"]: row for row in csv.DictReader(handle)}


def _write_manifest(path: Path, rows: list[dict]):
    from .._io import atomic_write_bytes

    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_bytes(path, buffer.getvalue().encode())


def _complete(row: dict, out_dir: Path, render_id: str) -> bool:
    files = [k[:-len("_sha256")] for k in row if k.endswith("_sha256")]
    try:
        return (row.get("render_id") == render_id and "glb" in files
                and all((out_dir / row[k]).is_file() and _sha256(out_dir / row[k]) == row[f"{k}_sha256"]
                        for k in files))
    except KeyError:
        return False


def make_stimuli(reshaper, parts, grids, out_dir, *, correlated=False, scheduler=None, workers=None,
                 allow_many=False, seed=0, progress=None, rendering: StimulusRendering | None = None):
    """Write every variant of a grid of attribute changes, with a manifest; resumable.

    Parameters
    ----------
    reshaper : Reshaper
        Set up on the fitted, rigged scan.
    parts : scapekit.export.AvatarParts
        The scan's shared GLB parts (from its rig).
    grids : list of Grid or (name, values[, kind])
        From :func:`parse_grid`: changes (cm, kg, kg/m² or percentages) or targets per
        measurement.
    out_dir : path
        Created if missing (its parent must exist).
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``) or a ``distributed.Client``; the writing
        then runs on that cluster.
    workers : int, optional
        Local worker processes (default: up to 2; 0 or 1 writes in this process).
    allow_many : bool
        Needed for more than :data:`MAX_VARIANTS` variants.
    rendering : StimulusRendering, optional
        Views, resolution, look, background, sheet, clip (default: front and left, 1024²,
        the scan's look, white, no clip). Written to ``render.json`` beside the manifest
        (cameras, light rig, anti-aliasing, clip settings) under a ``render_id`` that each
        manifest row carries; a rerun with other settings redoes every variant.

    Returns
    -------
    list of dict
        The manifest rows, in variant order.
    """
    from .. import __version__

    progress = as_progress(progress)
    rendering = (rendering or StimulusRendering()).checked()
    grids = [_grid(g) for g in grids]
    kinds = {g.name: g.kind for g in grids}
    variants = grid_variants(grids)
    if len(variants) > MAX_VARIANTS and not allow_many:
        raise BadInputError(f"the grid makes {len(variants)} variants (more than {MAX_VARIANTS}); "
                            "pass --yes (allow_many=True) to write them all")
    out_dir = _output_folder(out_dir)
    # Solve every variant first: a request outside the database fails before any file is written.
    for change in variants:
        reshaper.goals(*_split(change, kinds), correlated=correlated)
    out_dir.mkdir(exist_ok=True)
    for stale in out_dir.glob(".*.tmp"):          # temporaries of a killed run
        stale.unlink()
    manifest_path = out_dir / "manifest.csv"
    previous = _read_manifest(manifest_path)
    # One camera, scale and floor line for all variants, so the pictures compare at true size.
    render = _render_setup(reshaper, parts, rendering, out_dir)
    names = [_variant_name(i, change, kinds) for i, change in enumerate(variants)]
    rebuild = _rebuild_record(reshaper, out_dir)
    rows: dict[str, dict] = {}
    todo = []
    for i, (name, change) in enumerate(zip(names, variants)):
        if name in previous and _complete(previous[name], out_dir, render[-1]):
            rows[name] = previous[name]
        else:
            todo.append(i)
    if progress:
        progress(f"{len(variants)} variants: {len(rows)} already complete, {len(todo)} to write")

    def row_for(i, files, result):
        row = {"variant": names[i], **{k: v for k, v in files.items() if k not in ("variant", "look")}}
        for g in grids:
            v = variants[i][g.name]
            row[f"{g.kind}_{g.name}"] = v if isinstance(v, str) else f"{v:g}"
        # achieved: the GLB as written, read back and measured by the definitions
        measured = reshaper.measure_file(out_dir / files["glb"], result.betas, shift=parts.shift)
        for a in reshaper.names:
            tag = f"{a}_{_unit_tag(a)}"
            row[f"before_{tag}"] = f"{result.before[a]:.2f}"
            row[f"requested_{tag}"] = f"{result.requested[a]:.2f}" if a in result.requested else ""
            row[f"achieved_{tag}"] = f"{measured[a]:.2f}" if a in measured else ""
        row.update(named=" ".join(result.named), held=" ".join(result.held), look=files["look"],
                   render_id=render[-1], attributes=reshaper.attributes, correlated=str(bool(correlated)).lower(),
                   density_kg_m3=f"{reshaper.density:g}", seed=seed, scapekit_version=__version__, **rebuild,
                   betas=" ".join(repr(float(b)) for b in result.betas))
        return row

    def finish(i, files, result):
        rows[names[i]] = row_for(i, files, result)
        _write_manifest(manifest_path, [rows[n] for n in names if n in rows])
        written = [v for k, v in files.items() if f"{k}_sha256" in files]
        report(f"wrote {', '.join(written)} ({len(rows)}/{len(variants)})")

    def solved(i):
        result = reshaper.reshape(*_split(variants[i], kinds), correlated=correlated)
        return result, result.joints
    with steps(progress, total=len(todo), desc="stimuli", unit="variant") as report:
        if scheduler is not None:
            _run_dask(scheduler, parts, todo, solved, names, out_dir, render, finish)
        elif (workers if workers is not None else min(2, os.cpu_count() or 1)) <= 1:
            for i in todo:
                result, joints = solved(i)
                finish(i, _export(parts, names[i], result.vertices, joints, out_dir, render), result)
        else:
            _run_local(workers or min(2, os.cpu_count() or 1), parts, todo, solved, names, out_dir,
                       render, finish)
    _write_manifest(manifest_path, [rows[n] for n in names if n in rows])
    for stale in out_dir.glob(".*.tmp"):          # left by a writer that died mid-file (redone since)
        stale.unlink(missing_ok=True)
    return [rows[n] for n in names]


def _output_folder(out_dir) -> Path:
    out_dir = Path(out_dir)
    if not out_dir.parent.is_dir():
        raise BadInputError(f"cannot write into {out_dir}: folder {out_dir.parent} does not exist")
    if out_dir.exists() and not out_dir.is_dir():
        raise BadInputError(f"{out_dir} is a file; give a folder for the stimuli")
    return out_dir


def _rebuild_record(reshaper, out_dir: Path) -> dict:
    """What rebuilds a variant besides its β*: the fit (θ′ and placement), written into the
    folder once, and the scan's and model's fingerprints — manifest columns of every row."""
    from dataclasses import replace

    from .._io import atomic_write_bytes

    # the fit without its run times (info's *_s), so two runs write the same bytes
    fit = reshaper.fit
    fit_bytes = replace(fit, info={k: v for k, v in fit.info.items() if not k.endswith("_s")}).to_bytes()
    fit_path = out_dir / "fit.npz"
    if not fit_path.is_file() or fit_path.read_bytes() != fit_bytes:
        atomic_write_bytes(fit_path, fit_bytes)
    model_bytes = np.ascontiguousarray(reshaper.model.mean_vertices).tobytes()
    return {"fit": fit_path.name, "fit_sha256": hashlib.sha256(fit_bytes).hexdigest(),
            "scan_fingerprint": _scan_fingerprint(reshaper.scan),
            "model_id": hashlib.sha256(model_bytes).hexdigest()[:16]}


def _scan_fingerprint(scan) -> str:
    """SHA-256 of the scan's file (of its vertices and faces when it has none)."""
    path = getattr(scan, "path", None)
    if path is not None and Path(path).is_file():
        return _sha256(Path(path))
    digest = hashlib.sha256(np.ascontiguousarray(scan.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(scan.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def _window(workers: int) -> int:
    """Variants solved and handed out ahead of the writers: enough to keep every writer busy,
    few enough that memory does not grow with the batch (each holds a reshaped scan)."""
    return 2 * max(1, workers)


def _run_local(workers, parts, todo, solved, names, out_dir, render, finish):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    queue = iter(todo)
    pending = {}
    # spawn, not fork: the parent has JAX's threads running.
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_worker, initargs=(parts,)) as pool:

        def submit(i):
            result, joints = solved(i)
            future = pool.submit(_export_in_worker, names[i], result.vertices, joints, str(out_dir), render)
            pending[future] = (i, result)

        try:
            for i in itertools.islice(queue, _window(workers)):
                submit(i)
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    i, result = pending.pop(future)
                    finish(i, future.result(), result)
                    for i in itertools.islice(queue, 1):
                        submit(i)
        except BaseException:  # interrupted or failed: nothing more is started
            pool.shutdown(wait=False, cancel_futures=True)
            raise


_WORKER_PARTS = None


def _init_worker(parts):
    global _WORKER_PARTS
    _WORKER_PARTS = parts


def _export_in_worker(name, vertices, joints, out_dir, render):
    return _export(_WORKER_PARTS, name, vertices, joints, out_dir, render)


#: how many times a Dask batch scatters the avatar's parts again after losing them with a worker
_MAX_RESCATTERS = 3


def _run_dask(scheduler, parts, todo, solved, names, out_dir, render, finish):
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise BadInputError("a Dask scheduler was given but dask.distributed is not installed; "
                            "pip install 'dask[distributed]'") from exc
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        # on every worker: a worker that dies takes one copy with it, the others keep theirs
        shared = client.scatter(parts, broadcast=True)
        queue = iter(todo)
        pending = {}
        running = as_completed()
        rescattered = 0

        def submit(i, result=None, joints=None):
            if result is None:
                result, joints = solved(i)
            future = client.submit(_export, shared, names[i], result.vertices, joints, str(out_dir), render,
                                   pure=False)
            pending[future] = (i, result, joints, shared)
            running.add(future)

        # A worker lost mid-batch has its variants redone on the others by the scheduler (it
        # keeps each task until its result is fetched); finish() lists a variant only once its
        # files are written and renamed, so the manifest never names a partial file.
        for i in itertools.islice(queue, _window(sum(client.nthreads().values()))):
            submit(i)
        for future in running:
            i, result, joints, used = pending.pop(future)
            try:
                files = future.result()
            except CancelledError:
                # the scattered parts were lost with a dying worker (the scheduler had not yet
                # registered the broadcast's other copies: "lose scattered data, which can't be
                # recovered"), and every task that needed them was cancelled: scatter them
                # again, once per loss, and redo those variants from their solved shapes
                if used is shared:
                    rescattered += 1
                    if rescattered > _MAX_RESCATTERS:
                        raise
                    shared = client.scatter(parts, broadcast=True)  # (submit reads the new one)
                submit(i, result, joints)
                continue
            finish(i, files, result)
            future.release()
            for i in itertools.islice(queue, 1):
                submit(i)
    finally:
        if not isinstance(scheduler, Client):
            client.close()
