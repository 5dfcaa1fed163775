"""The README's main job, ``scapekit demo``, end to end on a small model."""

import csv

from scapekit.cli import main


def test_demo_writes_every_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SCAPEKIT_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "demo-output"
    assert main(["demo", "-o", str(out), "--bodies", "200"]) == 0
    printed = capsys.readouterr().out
    names = {"scan.ply", "fit.npz", "fit.glb", "avatar.glb", "avatar-taller.glb", "avatar-heavier.glb",
             "avatar-long-legs.glb", "measurements.csv", "index.html"}
    assert {p.name for p in out.iterdir()} == names
    for name in names:
        assert f"demo-output/{name}" in printed           # it ends by naming the files
    with (out / "measurements.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    asked = {(r["avatar"], r["attribute"]): (float(r["requested_cm"]), float(r["achieved_cm"])) for r in rows}
    for key in (("avatar-taller", "height"), ("avatar-heavier", "weight"), ("avatar-long-legs", "leg_length")):
        requested, achieved = asked[key]
        assert abs(achieved - requested) < 1.0, (key, requested, achieved)
    page = (out / "index.html").read_text()
    assert "https://" not in page and "http://" not in page
