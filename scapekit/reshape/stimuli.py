"""Batches of reshaped avatars for studies: a grid of attribute changes → GLB + PNG + manifest.

``scapekit stimuli SCAN --grid height=-10:10:5 --grid weight=-8:8:4 -o DIR`` fits and rigs the
scan once, sets up one :class:`~scapekit.reshape.Reshaper`, solves every variant in the parent
process (each a few back-substitutions, deterministic), and hands the writing — the slow part:
GLB encoding and the front/side render — to local worker processes or to a Dask cluster.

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
import re
from pathlib import Path

import numpy as np

from ..errors import BadInputError
from .measure import ATTRIBUTES

__all__ = ["parse_change", "parse_grid", "grid_variants", "make_stimuli", "MAX_VARIANTS"]

#: a grid larger than this needs ``allow_many=True`` (``--yes`` on the command line).
MAX_VARIANTS = 100
_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)"


def parse_change(text: str) -> tuple[str, float]:
    """``"height=+10"`` → ``("height", 10.0)`` (centimetres)."""
    m = re.fullmatch(rf"\s*([a-z_]+)\s*=\s*({_NUMBER})\s*", text)
    if not m:
        raise BadInputError(f"{text!r}: expected NAME=CENTIMETRES, e.g. height=+10")
    if m.group(1) not in ATTRIBUTES:
        raise BadInputError(f"unknown attribute {m.group(1)!r}; valid attributes: {', '.join(ATTRIBUTES)}")
    return m.group(1), float(m.group(2))


def parse_grid(text: str) -> tuple[str, list[float]]:
    """``"height=-10:10:5"`` → ``("height", [-10, -5, 0, 5, 10])``; ``"hip=-2,0,3"`` lists values."""
    m = re.fullmatch(rf"\s*([a-z_]+)\s*=\s*(.+?)\s*", text)
    if not m:
        raise BadInputError(f"{text!r}: expected NAME=START:STOP:STEP or NAME=V1,V2,..., e.g. height=-10:10:5")
    name, spec = m.group(1), m.group(2)
    if name not in ATTRIBUTES:
        raise BadInputError(f"unknown attribute {name!r}; valid attributes: {', '.join(ATTRIBUTES)}")
    if re.fullmatch(rf"{_NUMBER}:{_NUMBER}:{_NUMBER}", spec):
        start, stop, step = map(float, spec.split(":"))
        if step <= 0 or stop < start:
            raise BadInputError(f"{text!r}: a range needs START <= STOP and a positive STEP")
        count = int(np.floor((stop - start) / step + 1e-9)) + 1
        if count > 10_000:
            raise BadInputError(f"{text!r}: {count} values in one range is too many")
        values = [round(start + i * step, 6) for i in range(count)]
    elif re.fullmatch(rf"{_NUMBER}(?:,{_NUMBER})*", spec):
        values = [float(v) for v in spec.split(",")]
    else:
        raise BadInputError(f"{text!r}: expected NAME=START:STOP:STEP or NAME=V1,V2,..., e.g. height=-10:10:5")
    return name, values


def grid_variants(grids: list[tuple[str, list[float]]]) -> list[dict[str, float]]:
    """Every combination of the grids' values, in a fixed order (the last grid varies fastest)."""
    names = [n for n, _ in grids]
    if len(set(names)) != len(names):
        raise BadInputError("each attribute may have one --grid only")
    return [dict(zip(names, combo)) for combo in itertools.product(*[v for _, v in grids])]


def _variant_name(index: int, change: dict) -> str:
    parts = [f"{k}{v:+g}" for k, v in change.items()]
    return f"{index:04d}_" + ("_".join(parts) if parts else "base")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _export(parts, name, vertices, joints, out_dir, render):
    """Write one variant's GLB and PNG (in a worker); returns their names and hashes."""
    from ..export._avatar import write_avatar
    from ..viz._render import render_png

    out_dir = Path(out_dir)
    glb = write_avatar(out_dir / f"{name}.glb", parts, vertices, joints, name=f"scapekit {name}")
    # Render in the body's own frame (the fit's rotation undone), so every view is front/side.
    rotation, extent, floor = render
    centre = vertices.mean(axis=0)
    upright = (vertices - centre) @ rotation + centre
    png = out_dir / f"{name}.png"
    render_png(png, upright, parts.faces, uvs=parts.uvs, texture=parts.texture,
               vertex_colors=parts.vertex_colors, extent=extent, floor=floor)
    return {"variant": name, "glb": glb.name, "glb_sha256": _sha256(glb), "png": png.name,
            "png_sha256": _sha256(png)}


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


def _complete(row: dict, out_dir: Path) -> bool:
    try:
        return all((out_dir / row[k]).is_file() and _sha256(out_dir / row[k]) == row[f"{k}_sha256"]
                   for k in ("glb", "png"))
    except KeyError:
        return False


def make_stimuli(reshaper, parts, grids, out_dir, *, correlated=False, scheduler=None, workers=None,
                 allow_many=False, seed=0, progress=None):
    """Write every variant of a grid of attribute changes, with a manifest; resumable.

    Parameters
    ----------
    reshaper : Reshaper
        Set up on the fitted, rigged scan.
    parts : scapekit.export.AvatarParts
        The scan's shared GLB parts (from its rig).
    grids : list of (name, values)
        From :func:`parse_grid`: centimetre changes per attribute.
    out_dir : path
        Created if missing (its parent must exist).
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``) or a ``distributed.Client``; the writing
        then runs on that cluster.
    workers : int, optional
        Local worker processes (default: up to 2; 0 or 1 writes in this process).
    allow_many : bool
        Needed for more than :data:`MAX_VARIANTS` variants.

    Returns
    -------
    list of dict
        The manifest rows, in variant order.
    """
    from .. import __version__

    variants = grid_variants(grids)
    if len(variants) > MAX_VARIANTS and not allow_many:
        raise BadInputError(f"the grid makes {len(variants)} variants (more than {MAX_VARIANTS}); "
                            "pass --yes (allow_many=True) to write them all")
    out_dir = Path(out_dir)
    if not out_dir.parent.is_dir():
        raise BadInputError(f"cannot write into {out_dir}: folder {out_dir.parent} does not exist")
    if out_dir.exists() and not out_dir.is_dir():
        raise BadInputError(f"{out_dir} is a file; give a folder for the stimuli")
    # Solve every variant first: a request outside the database fails before any file is written.
    for change in variants:
        reshaper.requested_change(change, correlated=correlated)
    out_dir.mkdir(exist_ok=True)
    for stale in out_dir.glob(".*.tmp"):          # temporaries of a killed run
        stale.unlink()
    manifest_path = out_dir / "manifest.csv"
    previous = _read_manifest(manifest_path)
    # One scale and floor line for all variants, so the pictures compare at true size.
    base = reshaper.vertices0
    render = (np.asarray(reshaper.fit.rotation), 1.3 * float(np.ptp(base[:, 1])), float(base[:, 1].min()))
    names = [_variant_name(i, change) for i, change in enumerate(variants)]
    rows: dict[str, dict] = {}
    todo = []
    for i, (name, change) in enumerate(zip(names, variants)):
        if name in previous and _complete(previous[name], out_dir):
            rows[name] = previous[name]
        else:
            todo.append(i)
    if progress:
        progress(f"{len(variants)} variants: {len(rows)} already complete, {len(todo)} to write")

    def row_for(i, files, result):
        row = {"variant": names[i], **{k: files[k] for k in ("glb", "png", "glb_sha256", "png_sha256")}}
        for a in ATTRIBUTES:
            row[f"change_{a}_cm"] = f"{variants[i].get(a, 0.0):g}"
        for a in ATTRIBUTES:
            row[f"requested_{a}_cm"] = f"{result.requested[a]:.2f}"
            row[f"achieved_{a}_cm"] = f"{result.achieved[a]:.2f}"
        row.update(correlated=str(bool(correlated)).lower(), seed=seed, scapekit_version=__version__,
                   betas=" ".join(f"{b:.6g}" for b in result.betas[:12]))
        return row

    def finish(i, files, result):
        rows[names[i]] = row_for(i, files, result)
        _write_manifest(manifest_path, [rows[n] for n in names if n in rows])
        if progress:
            progress(f"wrote {files['glb']} and {files['png']} ({len(rows)}/{len(variants)})")

    def solved(i):
        result = reshaper.reshape(variants[i], correlated=correlated)
        return result, result.joints
    if scheduler is not None:
        _run_dask(scheduler, parts, todo, solved, names, out_dir, render, finish)
    elif (workers if workers is not None else min(2, os.cpu_count() or 1)) <= 1:
        for i in todo:
            result, joints = solved(i)
            finish(i, _export(parts, names[i], result.vertices, joints, out_dir, render), result)
    else:
        _run_local(workers or min(2, os.cpu_count() or 1), parts, todo, solved, names, out_dir, render, finish)
    _write_manifest(manifest_path, [rows[n] for n in names if n in rows])
    return [rows[n] for n in names]


def _run_local(workers, parts, todo, solved, names, out_dir, render, finish):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: the parent has JAX's threads running.
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_worker, initargs=(parts,)) as pool:
        futures = {}
        for i in todo:
            result, joints = solved(i)
            futures[pool.submit(_export_in_worker, names[i], result.vertices, joints, str(out_dir), render)] = (i, result)
        for future in as_completed(futures):
            i, result = futures[future]
            finish(i, future.result(), result)


_WORKER_PARTS = None


def _init_worker(parts):
    global _WORKER_PARTS
    _WORKER_PARTS = parts


def _export_in_worker(name, vertices, joints, out_dir, render):
    return _export(_WORKER_PARTS, name, vertices, joints, out_dir, render)


def _run_dask(scheduler, parts, todo, solved, names, out_dir, render, finish):
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise BadInputError("a Dask scheduler was given but dask.distributed is not installed; "
                            "pip install 'dask[distributed]'") from exc
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        shared = client.scatter(parts, broadcast=True)
        futures = {}
        for i in todo:
            result, joints = solved(i)
            f = client.submit(_export, shared, names[i], result.vertices, joints, str(out_dir), render,
                              pure=False)
            futures[f] = (i, result)
        for future in as_completed(list(futures)):
            i, result = futures[future]
            finish(i, future.result(), result)
    finally:
        if not isinstance(scheduler, Client):
            client.close()
