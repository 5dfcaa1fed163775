"""Issue 18 item 3: long stimulus batches hold steady.

A batch keeps only a few solved variants ahead of its writers (memory does not grow with the
batch; ``bench/bench_batch.py`` measures 200 against 20 variants), and a Dask worker that dies
mid-batch has its variant redone on another worker: the batch completes, byte-identical to a
local one, and the manifest lists exactly the complete files.
"""

import csv
import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
VICTIM = "0001_"  # the variant whose first writer dies


@pytest.fixture(scope="module")
def batch(model):
    """``(reshaper, parts)``: the model's own mean body as the scan, fitted exactly, rigged."""
    from types import SimpleNamespace

    from scapekit.export._avatar import AvatarParts
    from scapekit.fit import Fit
    from scapekit.reshape import PosedBody, Reshaper, build_regression
    from scapekit.rig import rig_scan

    k = model.n_components
    base = Fit(pose=np.zeros((model.n_joints, 3)), betas=np.zeros(k), rotation=np.eye(3),
               translation=np.zeros(3), scale=1.0, vertices=np.zeros((1, 3)), joints=np.zeros((1, 3)),
               residuals=np.zeros(1), quality={"passed": True, "reasons": []})
    vertices, joints = PosedBody(model, base)(base.betas)
    fit = Fit(**{**base.__dict__, "vertices": vertices, "joints": joints})
    scan = SimpleNamespace(vertices=np.asarray(vertices), faces=np.asarray(model.faces))
    rig = rig_scan(scan, fit, model, method="barycentric")
    reshaper = Reshaper(scan, fit, model, build_regression(model), rig)
    parts = AvatarParts(faces=scan.faces, bone_names=tuple(rig.bone_names), parents=rig.parents,
                        bone_rotations=rig.bone_rotations, weights=rig.weights, shift=np.zeros(3),
                        animate=False)
    return reshaper, parts


GRIDS = [("height", [-1.0, 0.0, 1.0]), ("hip_girth", [-0.5, 0.5])]  # 6 variants


def _small_pictures():
    """Small, singly sampled pictures: the batch machinery is under test, not the renderer."""
    from scapekit.reshape.stimuli import StimulusRendering

    return StimulusRendering(views=("front",), resolution=96, samples=1, look="neutral")


def _listed_and_on_disk(out: Path):
    """The manifest's rows, the files they list (each checked against its SHA-256), and the
    variant files on disk (all but the manifest and ``render.json``)."""
    with (out / "manifest.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    listed = set()
    for r in rows:
        for k in [k[: -len("_sha256")] for k in r if k.endswith("_sha256") and k[: -len("_sha256")] in r]:
            assert hashlib.sha256((out / r[k]).read_bytes()).hexdigest() == r[f"{k}_sha256"]
            listed.add(r[k])
    assert all(r["glb"] in listed for r in rows)
    return rows, listed, {p.name for p in out.iterdir()} - {"manifest.csv", "render.json"}


def _files(folder: Path):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _dying_export(parts, name, vertices, joints, out_dir, render):
    """The real writer, except that the first writer of :data:`VICTIM` dies half-way through
    its GLB (a machine lost, a worker killed by its memory limit)."""
    from scapekit.reshape import stimuli

    marker = Path(os.environ["SCAPEKIT_TEST_DEAD_WORKER"])
    if name.startswith(VICTIM) and not marker.exists():
        marker.write_text(str(os.getpid()))
        (Path(out_dir) / f".{name}.glb.half.tmp").write_bytes(b"glTF half a file")
        os._exit(1)
    return stimuli._export(parts, name, vertices, joints, out_dir, render)


def test_a_dask_worker_dying_mid_batch_has_its_variant_redone(batch, tmp_path, monkeypatch):
    from distributed import Client, LocalCluster

    from scapekit.reshape import stimuli

    reshaper, parts = batch
    stimuli.make_stimuli(reshaper, parts, GRIDS, tmp_path / "local", workers=1, rendering=_small_pictures())

    marker = tmp_path / "dead-worker"
    monkeypatch.setenv("SCAPEKIT_TEST_DEAD_WORKER", str(marker))
    # the workers are new processes: they import this module (for _dying_export) from here
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setattr(stimuli, "_export", _dying_export)
    out = tmp_path / "dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        rows = stimuli.make_stimuli(reshaper, parts, GRIDS, out, scheduler=client, rendering=_small_pictures())
    assert marker.exists(), "no worker died: the test did not test anything"
    with pytest.raises(ProcessLookupError):
        os.kill(int(marker.read_text()), 0)            # that worker is gone
    listed_rows, listed, on_disk = _listed_and_on_disk(out)
    assert len(rows) == len(listed_rows) == 6
    assert on_disk == listed                           # the dead writer's half file is gone too
    assert _files(out) == _files(tmp_path / "local")   # same bytes as a batch nobody interrupted


def test_a_dask_batch_that_loses_its_scattered_parts_scatters_them_again(batch, tmp_path):
    """The race behind a rare failure of the test above: a worker died before the scheduler had
    registered the other copies of the broadcast parts, so the parts were lost and every task
    needing them was cancelled. Here the first scatter is cancelled outright: the batch scatters
    again, redoes the cancelled variants and completes, byte-identical to a local batch."""
    from distributed import Client, LocalCluster

    from scapekit.reshape import stimuli

    reshaper, parts = batch
    stimuli.make_stimuli(reshaper, parts, GRIDS, tmp_path / "local", workers=1, rendering=_small_pictures())
    out = tmp_path / "dask"
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        scatter, scatters = client.scatter, []

        def losing_scatter(data, **kwargs):
            future = scatter(data, **kwargs)
            scatters.append(future)
            if len(scatters) == 1:
                client.cancel(future)                    # lost, as with the dying worker
            return future

        client.scatter = losing_scatter
        rows = stimuli.make_stimuli(reshaper, parts, GRIDS, out, scheduler=client, rendering=_small_pictures())
    assert len(scatters) == 2                            # scattered again once, not per variant
    listed_rows, listed, on_disk = _listed_and_on_disk(out)
    assert len(rows) == len(listed_rows) == 6 and on_disk == listed
    assert _files(out) == _files(tmp_path / "local")


@pytest.mark.parametrize("runner", ["local-processes", "dask-threads"])
def test_a_batch_solves_only_a_few_variants_ahead_of_its_writers(batch, tmp_path, monkeypatch, runner):
    """Memory stays flat in a long batch: at most a window of solved variants waits for writers."""
    from scapekit.reshape import stimuli

    reshaper, parts = batch
    counts = {"solved": 0, "finished": 0, "ahead": 0}
    real_reshape, real_manifest = reshaper.reshape, stimuli._write_manifest

    def counting_reshape(*args, **kwargs):
        counts["solved"] += 1
        counts["ahead"] = max(counts["ahead"], counts["solved"] - counts["finished"])
        return real_reshape(*args, **kwargs)

    def counting_manifest(path, rows):
        counts["finished"] = len(rows)
        return real_manifest(path, rows)

    monkeypatch.setattr(reshaper, "reshape", counting_reshape)
    monkeypatch.setattr(stimuli, "_write_manifest", counting_manifest)
    grids = [("height", [-1.0, -0.5, 0.0, 0.5, 1.0]), ("hip_girth", [-0.5, 0.0, 0.5])]  # 15 variants
    if runner == "local-processes":
        rows = stimuli.make_stimuli(reshaper, parts, grids, tmp_path / "out", workers=2,
                                    rendering=_small_pictures())
        window = stimuli._window(2)
    else:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None,
                          silence_logs=50) as cluster, Client(cluster) as client:
            rows = stimuli.make_stimuli(reshaper, parts, grids, tmp_path / "out", scheduler=client,
                                        rendering=_small_pictures())
        window = stimuli._window(2)
    assert counts["solved"] == len(rows) == 15
    assert counts["ahead"] <= window, counts
    _, listed, on_disk = _listed_and_on_disk(tmp_path / "out")
    assert listed == on_disk and len(listed) >= 30   # a GLB and at least one picture each
