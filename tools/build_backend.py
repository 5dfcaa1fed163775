"""setuptools' build backend, with ``[tool.setuptools.data-files]`` in editable wheels too.

A regular wheel carries the data files (the course's JupyterLab extension, the course
notebooks) in ``scapekit-<version>.data/data/``, which pip installs under the environment's
prefix (``share/jupyter/labextensions/scapekit-course``, ``share/scapekit/notebooks``). The
editable wheel that ``pip install -e .`` builds does not: setuptools (checked with 84.2)
leaves data files out of it, so the README's install would give a JupyterLab that opens the
course notebooks as text. This backend is setuptools' (every PEP 517 / 660 hook re-exported)
except that ``build_editable`` adds the data files to the editable wheel exactly as a regular
wheel holds them. They are copies, a snapshot of the checkout at install time, like every
non-Python file of an editable install: reinstall after changing them.
"""

from __future__ import annotations

import base64
import hashlib
import tomllib
import zipfile
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403 (every hook, build_editable overridden below)


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    """PEP 660's hook: setuptools' editable wheel, plus the project's data files."""
    name = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    add_data_files(Path(wheel_directory) / name, Path.cwd())
    return name


def data_files(root: Path) -> list[tuple[str, Path]]:
    """``[tool.setuptools.data-files]`` of ``root/pyproject.toml`` as (path in the prefix,
    file) pairs, glob patterns expanded as setuptools expands them."""
    table = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    mapping = table.get("tool", {}).get("setuptools", {}).get("data-files", {})
    out = []
    for target, patterns in mapping.items():
        for pattern in patterns:
            matches = sorted(p for p in root.glob(pattern) if p.is_file())
            if not matches:
                raise FileNotFoundError(f"data-files pattern {pattern!r} matches no file in {root}")
            out += [(f"{target.strip('/')}/{p.name}", p) for p in matches]
    return out


def _record_hash(data: bytes) -> str:
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def add_data_files(wheel: Path, root: Path) -> list[str]:
    """Add ``root``'s data files to ``wheel`` under ``<name>-<version>.data/data/`` and to its
    RECORD; the archive names added (none when the wheel already has data files)."""
    files = data_files(root)
    with zipfile.ZipFile(wheel) as old:
        names = old.namelist()
        record = next(n for n in names if n.endswith(".dist-info/RECORD"))
        data_dir = record.split("/")[0].removesuffix(".dist-info") + ".data/data/"
        if not files or any(n.startswith(data_dir) for n in names):
            return []
        entries = [(info, old.read(info)) for info in old.infolist() if info.filename != record]
        lines = [line for line in old.read(record).decode().splitlines()
                 if line and not line.startswith(record + ",")]
    added = []
    tmp = wheel.with_name(wheel.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as new:
        for info, data in entries:
            new.writestr(info, data)
        for target, path in files:
            data = path.read_bytes()
            arcname = data_dir + target
            new.writestr(arcname, data)
            lines.append(f"{arcname},{_record_hash(data)},{len(data)}")
            added.append(arcname)
        lines.append(f"{record},,")  # RECORD lists itself without a hash
        new.writestr(record, "\n".join(lines) + "\n")
    tmp.replace(wheel)
    return added
