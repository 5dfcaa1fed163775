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
    # the ISO set with units; achieved is each written GLB read back and measured
    asked = {(r["avatar"], r["measurement"]): (float(r["requested"]), float(r["achieved"]), r["unit"])
             for r in rows if r["requested"]}
    for key, tolerance in ((("avatar-taller", "stature"), 0.5), (("avatar-heavier", "bmi"), 0.2),
                           (("avatar-long-legs", "inseam"), 0.5)):
        requested, achieved, _ = asked[key]
        assert abs(achieved - requested) < tolerance, (key, requested, achieved)
    assert asked[("avatar-long-legs", "stature")][2] == "cm" and asked[("avatar-heavier", "bmi")][2] == "kg/m²"
    page = (out / "index.html").read_text()
    assert "https://" not in page and "http://" not in page
