"""The cache of built artefacts (the model, the regression, saved JAX programs): one "load or
build" that checks what it opens and heals what is damaged.

Everything lives under :func:`cache_dir` (``$SCAPEKIT_CACHE``, default ``~/.cache/scapekit``):

* ``<kind>-<key hash>.npz`` — a stage file (``model-….npz``, ``regression-….npz``);
* ``jax/programs/<key>.bin`` — traced JAX programs (:class:`scapekit._jax.saved_program`);
* ``jax/`` — otherwise JAX's own persistent compilation cache;
* ``<file>.json`` beside each artefact — its record: kind, key, size, SHA-256 of the whole
  file and of a sample of it, written when the artefact is;
* ``<file>.lock`` — the lock a builder holds, so that processes racing on an empty (or
  damaged) entry build it once.

**What is checked when an entry is opened.** Its record must exist and name the same kind and
key (else the entry is *stale*, or was left by an interrupted write); its size must match
(a *truncated* file: a full disk, a killed copy); and the SHA-256 of a sample — the first and
last MiB and 64 blocks of 4 KiB spread evenly — must match (a *zeroed* file or run, a sparse
copy, a *foreign* file put in its place). Hashing the sample reads ~2.3 MB, a few
milliseconds, where hashing the 200 MB model would cost more than memory-mapping it does and
would read pages fitting never touches. Damage confined between the samples (a zeroed run
under 1/64 of the file, a flipped bit) is not seen at open; ``cache_info(verify=True)`` hashes
whole files. Then the artefact is loaded; a load that fails (a damaged zip, another schema)
also counts as damage. A damaged entry is rebuilt under the lock, with a one-line
:class:`CacheWarning`, and the call succeeds.

Only cache entries heal: a user's own stage file (``--save-fit fit.npz``) that is damaged is
refused with a one-line :class:`~scapekit.errors.BadInputError` by its ``load``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TypeVar

from ._io import atomic_write_bytes
from .errors import ScapekitError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: write-then-rename alone keeps entries whole
    fcntl = None

__all__ = ["CacheWarning", "CacheEntry", "cache_dir", "entry_path", "load_or_build", "write_entry",
           "check_entry", "cache_info", "clear_cache", "format_cache_info"]

T = TypeVar("T")

_EDGE = 1 << 20        # bytes hashed at each end of a file
_BLOCKS = 64           # evenly spread blocks hashed in between
_BLOCK = 4096
_RECORD_VERSION = 1
_ENTRY_NAME = re.compile(r"^[a-z][a-z0-9-]*-[0-9a-f]{16}\.[a-z0-9]+$")   # what entry_path names


class CacheWarning(UserWarning):
    """A cached artefact was damaged or stale and is being rebuilt (or could not be written)."""


def cache_dir() -> Path:
    """Where built artefacts are kept: ``$SCAPEKIT_CACHE`` or ``~/.cache/scapekit``."""
    return Path(os.environ.get("SCAPEKIT_CACHE", Path.home() / ".cache" / "scapekit"))


def _canonical(key: dict) -> dict:
    """The key as it reads back from JSON (tuples become lists), so records compare equal."""
    return json.loads(json.dumps(key, sort_keys=True))


def entry_path(kind: str, key: dict, suffix: str = ".npz") -> Path:
    """The cache file of an artefact: ``cache_dir() / f"{kind}-{sha256(key)[:16]}{suffix}"``."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return cache_dir() / f"{kind}-{digest}{suffix}"


def _record_path(path: Path) -> Path:
    return path.with_name(path.name + ".json")


def _lock_path(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


# ---------------------------------------------------------------------- fingerprints
def _spans(size: int) -> list[tuple[int, int]]:
    """(offset, length) of the sampled parts of a file of ``size`` bytes."""
    spans = [(0, min(_EDGE, size)), (max(0, size - _EDGE), min(_EDGE, size))]
    spans += [(size * i // _BLOCKS, min(_BLOCK, size - size * i // _BLOCKS)) for i in range(_BLOCKS)]
    return spans


def _sample_digest(read: Callable[[int, int], bytes], size: int) -> str:
    digest = hashlib.sha256(str(size).encode())
    for offset, length in _spans(size):
        digest.update(read(offset, length))
    return digest.hexdigest()


def _file_sample_digest(path: Path, size: int) -> str:
    with open(path, "rb") as handle:
        fd = handle.fileno()
        return _sample_digest(lambda offset, length: os.pread(fd, length, offset), size)


def _file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 22), b""):
            digest.update(chunk)
    return digest.hexdigest()


# ---------------------------------------------------------------------- writing and checking
def write_entry(path: str | os.PathLike, data: bytes, *, kind: str, key: dict) -> Path:
    """Write a cache artefact and its record, each atomically (a temporary name, a rename).

    The record goes second: a reader between the two sees a record that does not match and
    treats the entry as not yet there.
    """
    path = Path(path)
    view = memoryview(data)
    record = {"record": _RECORD_VERSION, "kind": kind, "key": _canonical(key), "size": len(data),
              "sample_sha256": _sample_digest(lambda offset, length: bytes(view[offset:offset + length]),
                                              len(data)),
              "sha256": hashlib.sha256(data).hexdigest()}
    try:
        from importlib.metadata import version

        record["scapekit"] = version("scapekit")
    except Exception:  # noqa: BLE001 — an uninstalled checkout: the record is complete without it
        pass
    atomic_write_bytes(path, data)
    atomic_write_bytes(_record_path(path), json.dumps(record, sort_keys=True, indent=1).encode())
    return path


def _read_record(path: Path) -> dict | None:
    try:
        record = json.loads(_record_path(path).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def check_entry(path: str | os.PathLike, *, kind: str | None = None, key: dict | None = None,
                verify: bool = False) -> str | None:
    """Why the cache artefact at ``path`` cannot be used, or ``None`` when it checks out.

    Checks the record (present, same ``kind`` and ``key`` when given), the size and the
    sampled SHA-256; ``verify=True`` also hashes the whole file.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError:
        return "missing"
    record = _read_record(path)
    if record is None:
        return "it has no readable record (an interrupted write, or an older scapekit)"
    if kind is not None and record.get("kind") != kind:
        return f"its record is of a {record.get('kind')!r} artefact, not a {kind!r} one (stale)"
    if key is not None and record.get("key") != _canonical(key):
        return "its record was written for other build settings (stale)"
    if size != record.get("size"):
        return f"it is {size} bytes, {record.get('size')} were written (truncated or overwritten)"
    try:
        sample = _file_sample_digest(path, size)
        whole = _file_digest(path) if verify else None
    except OSError as exc:
        return f"it cannot be read ({exc})"
    if sample != record.get("sample_sha256") or (verify and whole != record.get("sha256")):
        return "its content differs from what was written (zeroed, overwritten or a foreign file)"
    return None


def _acquire(path: Path, progress, what: str) -> int | None:
    """Take ``<path>.lock`` exclusively (``fcntl.flock``); the lock goes with the descriptor,
    on :func:`_release` or when the process dies."""
    if fcntl is None:  # pragma: no cover
        return None
    fd = os.open(_lock_path(path), os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if progress:
                progress(f"waiting for another process building the {what}")
            fcntl.flock(fd, fcntl.LOCK_EX)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _release(fd: int | None) -> None:
    if fd is not None:
        os.close(fd)


def _open(path: Path, kind: str, key: dict, load: Callable[[Path], T], progress, what: str):
    """(value, None) for a usable entry, else (None, why not)."""
    reason = check_entry(path, kind=kind, key=key)
    if reason is not None:
        return None, reason
    if progress:
        progress(f"loading cached {what} {path}")
    try:
        return load(path), None
    except ScapekitError as exc:
        message = str(exc)
        return None, message.removeprefix(f"{path}: ")


def load_or_build(kind: str, key: dict, build: Callable[[], T], *, load: Callable[[Path], T],
                  dump: Callable[[T], bytes], path: str | os.PathLike | None = None,
                  what: str | None = None, cache: bool = True, progress=None) -> T:
    """The artefact for ``key``: loaded from the cache when a sound copy is there, else built,
    written to the cache atomically, and returned.

    Parameters
    ----------
    kind : str
        What it is (``"model"``, ``"regression"``, ``"jax-program"``), recorded and checked.
    key : dict
        Every build input (JSON-able); the file name is a hash of it and the record holds it.
    build : callable () -> value
    load : callable (Path) -> value
        Raises :class:`~scapekit.errors.ScapekitError` for a file it cannot read (a
        :class:`~scapekit._stage.Stage`'s ``load`` does).
    dump : callable (value) -> bytes
    path : path, optional
        Default :func:`entry_path` ``(kind, key)``.
    what : str, optional
        Its name in messages (default ``kind``).
    cache : bool
        ``False``: build, neither read nor write the cache.
    progress : callable (str) -> None, optional
        Told "loading cached …", "cached … at …", "waiting for another process …".

    Notes
    -----
    Safe when processes race: a process that finds no usable entry takes ``<file>.lock``,
    checks again (another may have built it meanwhile) and only then builds, so two or more
    processes starting on an empty cache build once and all get the one file. A damaged or
    stale entry is rebuilt with a one-line :class:`CacheWarning`. When the cache cannot be
    written (a read-only home), the artefact is built, returned, and a warning says so.
    """
    what = what or kind
    if not cache:
        return build()
    path = Path(path) if path is not None else entry_path(kind, key)
    value, reason = _open(path, kind, key, load, progress, what)
    if reason is None:
        return value
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = _acquire(path, progress, what)
    except OSError as exc:
        warnings.warn(f"cannot use the cache folder {path.parent} ({exc}); building the {what} "
                      "without caching it", CacheWarning, stacklevel=2)
        return build()
    try:
        value, reason = _open(path, kind, key, load, progress, what)  # built while we waited?
        if reason is None:
            return value
        if reason != "missing":
            warnings.warn(f"the cached {what} {path} is unusable ({reason}); rebuilding it",
                          CacheWarning, stacklevel=2)
        value = build()
        try:
            write_entry(path, dump(value), kind=kind, key=key)
        except (OSError, ScapekitError) as exc:
            warnings.warn(f"cannot write the {what} to the cache ({exc}); it is built but not cached",
                          CacheWarning, stacklevel=2)
            return value
        if progress:
            progress(f"cached {what} at {path}")
        return value
    finally:
        _release(lock)


# ---------------------------------------------------------------------- info and clear
@dataclass(frozen=True)
class CacheEntry:
    """One thing in the cache, as :func:`cache_info` reports it.

    Attributes
    ----------
    path : Path
    kind : str
        ``"model"``, ``"regression"``, ``"jax-program"``, ``"xla"`` (JAX's compilation cache,
        one entry for the folder), ``"partial"`` (a write that never finished), or
        ``"unknown"`` (not scapekit's: left alone by :func:`clear_cache`).
    size : int
        Bytes (for ``"xla"``, of the whole folder).
    key : dict or None
        The build settings from the record.
    status : str
        ``"ok"`` or ``"damaged: <why>"`` (or, for ``"unknown"``, ``"not scapekit's"``).
    """

    path: Path
    kind: str
    size: int
    key: dict | None
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _is_temp(path: Path) -> bool:
    return path.name.startswith(".") and path.name.endswith(".tmp")


def _classify(path: Path, programs: Path) -> str:
    """``"entry"``, ``"record"`` (of an entry that exists), ``"orphan"`` (a record without its
    entry), ``"partial"``, ``"lock"`` or ``"unknown"``."""
    if path.suffix == ".lock":
        return "lock"
    if _is_temp(path):
        return "partial"
    if path.suffix == ".json":
        entry = path.with_suffix("")
        if entry.is_file():
            return "record"
        return "orphan" if _read_record(entry) is not None else "unknown"
    if path.parent == programs or _ENTRY_NAME.match(path.name):
        return "entry"
    return "unknown"


def _files(root: Path):
    """(path, class) of every file at the cache's top level and among the saved programs."""
    programs = root / "jax" / "programs"
    for path in sorted(root.glob("*")) + sorted(programs.glob("*")):
        if path.is_file():
            yield path, _classify(path, programs)


def cache_info(*, verify: bool = False) -> list[CacheEntry]:
    """What the cache holds: one :class:`CacheEntry` per artefact, checked as
    :func:`load_or_build` checks it when opening (``verify=True``: the whole-file hash too)."""
    root = cache_dir()
    entries = []
    if not root.is_dir():
        return entries
    for path, what in _files(root):
        if what in ("lock", "record"):
            continue
        size = path.stat().st_size
        if what == "partial":
            entries.append(CacheEntry(path, "partial", size, None, "damaged: an unfinished write"))
        elif what == "orphan":
            entries.append(CacheEntry(path, "record", size, None, "damaged: its artefact is missing"))
        elif what == "unknown":
            entries.append(CacheEntry(path, "unknown", size, None, "not scapekit's"))
        else:
            record = _read_record(path) or {}
            kind = record.get("kind") or ("jax-program" if path.suffix == ".bin" else path.stem.split("-")[0])
            reason = check_entry(path, verify=verify)
            entries.append(CacheEntry(path, kind, size, record.get("key"),
                                      "ok" if reason is None else f"damaged: {reason}"))
    xla = root / "jax"
    files = [p for p in xla.rglob("*") if p.is_file() and (xla / "programs") not in p.parents]
    if files:
        entries.append(CacheEntry(xla, "xla", sum(p.stat().st_size for p in files), None, "ok"))
    return entries


def clear_cache() -> list[Path]:
    """Remove everything scapekit keeps in the cache (artefacts, records, locks, unfinished
    writes, the JAX folder); files that are not scapekit's are left. Returns what was removed.

    Run it when no other scapekit process is using the cache.
    """
    root = cache_dir()
    removed: list[Path] = []
    if not root.is_dir():
        return removed
    for path, what in _files(root):
        if what != "unknown":
            path.unlink()
            removed.append(path)
    if (root / "jax").is_dir():
        shutil.rmtree(root / "jax")
        removed.append(root / "jax")
    return removed


def format_cache_info(entries: list[CacheEntry] | None = None, *, verify: bool = False) -> str:
    """``scapekit cache info``'s table: path, kind, size, status and key, one line each."""
    entries = cache_info(verify=verify) if entries is None else entries
    if not entries:
        return f"{cache_dir()}: empty"
    lines = [f"{cache_dir()}: {len(entries)} entries, {sum(e.size for e in entries) / 1e6:.1f} MB"]
    for e in entries:
        key = "" if e.key is None else " " + json.dumps(e.key, sort_keys=True, separators=(",", ":"))
        lines.append(f"{e.kind:<12} {e.size / 1e6:9.1f} MB  {e.status:<8}  {e.path}{key}")
    return "\n".join(lines)

