"""The file layer under stage values: one ``.npz`` with the arrays and a JSON header.

Stage results (a database, a morphable model, a fit ...) are frozen dataclasses saved through
:class:`scapekit._stage.Stage`, which turns every field into ``.npz`` members and a ``header``
entry (UTF-8 JSON with the stage name, a schema version and the other fields) and calls the
functions here. Files are written to a temporary name in the destination folder and renamed,
so a crash never leaves a half-written file.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import BadInputError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block ends
    without an exception (the usual file permissions, not mkstemp's owner-only), removed when
    it raises — so a reader never sees a half-written file."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise BadInputError(f"cannot write {path}: folder {folder} does not exist; create it first")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename (:func:`atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)
    return Path(path)


def npz_bytes(header: dict[str, Any], arrays: dict[str, np.ndarray], *, compress: bool = True) -> bytes:
    """The bytes of an ``.npz`` holding ``arrays`` and ``header`` (JSON) as a ``header`` member.

    Deterministic: members in sorted order, a fixed timestamp, the header's keys sorted, so
    the same value gives the same bytes in any process.
    """
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    buffer = io.BytesIO()
    members = dict(arrays)
    members["header"] = np.frombuffer(
        json.dumps(header, sort_keys=True, separators=(",", ":")).encode(), dtype=np.uint8
    )
    with zipfile.ZipFile(buffer, "w", compression=method) as zf:
        for key in sorted(members):
            member = io.BytesIO()
            array = np.asarray(members[key])  # (np.ascontiguousarray would make a 0-d array 1-d)
            np.lib.format.write_array(member, array if array.flags.c_contiguous else np.copy(array, order="C"),
                                      allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            zf.writestr(info, member.getvalue())
    return buffer.getvalue()


def save_npz(path: str | os.PathLike, header: dict[str, Any], arrays: dict[str, np.ndarray],
             *, compress: bool = True) -> Path:
    """Save arrays and a JSON header as one ``.npz`` (deterministic bytes, atomic).

    ``compress=False`` stores the arrays as they are: a bigger file that loads several times
    faster (the morphable model uses it, since loading it must take under a second).
    """
    return atomic_write_bytes(path, npz_bytes(header, arrays, compress=compress))


def _mapped_members(path: Path) -> dict[str, np.ndarray]:
    """The uncompressed ``.npy`` members of an ``.npz``, as read-only arrays on a memory map.

    ``np.load`` memory-maps a ``.npy`` but reads every member of an ``.npz``; a member stored
    without compression is a ``.npy`` at a known offset, so it can be mapped too. Only the
    pages a caller touches are read (fitting never touches the model's 131 MB of PCA
    components in feature space). Compressed members are read as usual.
    """
    import mmap

    arrays = {}
    with open(path, "rb") as handle, zipfile.ZipFile(handle) as zf:
        mapped = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
        for info in zf.infolist():
            key = info.filename.removesuffix(".npy")
            if info.compress_type != zipfile.ZIP_STORED:
                with zf.open(info) as member:
                    arrays[key] = np.lib.format.read_array(member, allow_pickle=False)
                continue
            handle.seek(info.header_offset)
            local = handle.read(30)  # the local file header: its name and extra field lengths
            start = info.header_offset + 30 + int.from_bytes(local[26:28], "little") \
                + int.from_bytes(local[28:30], "little")
            handle.seek(start)
            version = np.lib.format.read_magic(handle)
            read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                           (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            shape, fortran, dtype = read_header(handle) if read_header else ((), False, np.dtype(object))
            if dtype.hasobject:  # an unknown .npy version, or objects: read it the usual way
                with zf.open(info) as member:
                    arrays[key] = np.lib.format.read_array(member, allow_pickle=False)
                continue
            count = int(np.prod(shape, dtype=np.int64))
            array = np.frombuffer(mapped, dtype=dtype, count=count, offset=handle.tell())
            arrays[key] = array.reshape(shape, order="F" if fortran else "C")
    return arrays


def load_npz(path: str | os.PathLike, stage: str, schema_version: int, *,
             mmap: bool = False) -> tuple[dict, dict]:
    """Load a stage file saved by :func:`save_npz`, checking its stage name and schema.

    ``mmap=True`` maps uncompressed members instead of reading them (read-only arrays).
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such file")
    try:
        if mmap:
            arrays = _mapped_members(path)
        else:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        header = json.loads(bytes(arrays.pop("header")).decode()) if "header" in arrays else None
        if not isinstance(header, dict):
            raise ValueError("no header")
    except Exception as exc:  # noqa: BLE001 — whatever a damaged zip or .npy raises: one message
        reason = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
        raise BadInputError(f"{path}: not a readable scapekit stage file ({reason}); it is damaged or "
                            "another kind of file: save or build it again") from None
    if header.get("stage") != stage:
        raise BadInputError(f"{path}: holds a {header.get('stage')!r} stage, expected {stage!r}; give a "
                            f"{stage} file saved by scapekit")
    if header.get("schema_version") != schema_version:
        raise BadInputError(
            f"{path}: schema version {header.get('schema_version')}, this scapekit reads "
            f"{schema_version}; rebuild it with this version"
        )
    return header, arrays
