"""``scapekit cache info|clear`` on a cache folder of the test's own."""

from scapekit._cache import entry_path, write_entry
from scapekit.cli import main


def test_cache_info_lists_and_clear_removes(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SCAPEKIT_CACHE", str(tmp_path))
    good = write_entry(entry_path("regression", {"n": 3}), b"regression bytes", kind="regression", key={"n": 3})
    bad = write_entry(entry_path("model", {"n": 4}), b"model bytes " * 100, kind="model", key={"n": 4})
    bad.write_bytes(bad.read_bytes()[:50])                       # truncated after it was recorded
    (tmp_path / "notes.txt").write_text("the user's own file")

    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines()[1:]}
    assert "ok" in lines["regression"] and str(good) in lines["regression"]
    assert "damaged" in lines["model"] and str(bad) in lines["model"]
    assert "not scapekit's" in lines["unknown"]

    assert main(["cache", "clear"]) == 0
    assert not good.exists() and not bad.exists()
    assert (tmp_path / "notes.txt").read_text() == "the user's own file"   # not scapekit's: kept
    capsys.readouterr()
    assert main(["cache", "info"]) == 0
    rest = capsys.readouterr().out.splitlines()[1:]
    assert len(rest) == 1 and "not scapekit's" in rest[0]             # only the user's file is left
