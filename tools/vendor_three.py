"""Vendor the few three.js modules the avatar player page needs into ``scapekit/data/web/three/``.

:func:`scapekit.export.write_player_html` inlines these files into one HTML page that works
offline, so they ship inside the package instead of being fetched from a CDN. This script

1. runs ``npm pack three@VERSION`` in a temporary folder (or takes a local tarball),
2. checks the tarball's sha256 against the pin below,
3. copies only the files in ``FILES`` — byte for byte — plus three.js's MIT ``LICENSE``,
4. checks that every relative ``import`` / ``export ... from`` in them names another vendored
   file (so the page's import map is complete), and
5. writes ``manifest.json`` (what each file is and the bare specifier the page maps it to) and
   ``PROVENANCE.md``.

Deterministic: running it twice gives the same bytes. Usage::

    python tools/vendor_three.py                      # npm pack into a temporary folder
    python tools/vendor_three.py --tarball three-0.185.1.tgz
    python tools/vendor_three.py --check              # verify the committed copy, write nothing

0.185.1 is the newest release that still ships the minified ``build/*.min.js`` (0.186.x and
0.187.0 on the registry have only the unminified builds, about 2 MB more per page).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import posixpath
import re
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

VERSION = "0.185.1"
TARBALL_SHA256 = "a2143f5bf978bd3470a51024b2b6bdd581913ba8f36ff1538d433f3a95adf2df"
TARBALL_URL = f"https://registry.npmjs.org/three/-/three-{VERSION}.tgz"

# flat file name in scapekit/data/web/three/ -> (path in the tarball, bare specifier in the page)
FILES = {
    "three.module.min.js": ("build/three.module.min.js", "three"),
    "three.core.min.js": ("build/three.core.min.js", "three/build/three.core.min.js"),
    "GLTFLoader.js": ("examples/jsm/loaders/GLTFLoader.js", "three/addons/loaders/GLTFLoader.js"),
    "OrbitControls.js": ("examples/jsm/controls/OrbitControls.js",
                         "three/addons/controls/OrbitControls.js"),
    "BufferGeometryUtils.js": ("examples/jsm/utils/BufferGeometryUtils.js",
                               "three/addons/utils/BufferGeometryUtils.js"),
    "SkeletonUtils.js": ("examples/jsm/utils/SkeletonUtils.js", "three/addons/utils/SkeletonUtils.js"),
}
LICENSE = "LICENSE"

ROOT = Path(__file__).resolve().parents[1]
DEST = ROOT / "scapekit" / "data" / "web" / "three"

# Module specifiers in static imports and re-exports (``from 'x'``, ``import 'x'``), minified or
# not. scapekit/export/_html.py uses the same pattern to rewrite the relative ones.
IMPORT = re.compile(
    r"""((?:\}\s*|\*\s*as\s+[\w$]+\s+|\*\s*|\bimport\s+[\w$]+\s+)from\s*|\bimport\s*)"""
    r"""(["'])([^"'\n]+)\2""")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _npm_pack(folder: Path) -> Path:
    try:
        subprocess.run(["npm", "pack", f"three@{VERSION}", "--silent"], cwd=folder, check=True,
                       stdout=subprocess.PIPE)
    except FileNotFoundError:
        sys.exit("npm not found: install Node.js, or pass --tarball three-VERSION.tgz")
    return folder / f"three-{VERSION}.tgz"


def _imports(text: str) -> list[str]:
    """The module specifiers a file imports (comment lines of JSDoc excluded)."""
    found = []
    for line in text.splitlines():
        if line.lstrip().startswith(("*", "//", "/*")):
            continue
        found += [m.group(3) for m in IMPORT.finditer(line)]
    return found


def read_tarball(tarball: Path) -> dict[str, bytes]:
    """The vendored files' bytes, by flat name, from a checked ``three`` tarball."""
    data = tarball.read_bytes()
    digest = _sha256(data)
    if digest != TARBALL_SHA256:
        sys.exit(f"{tarball}: sha256 {digest}, expected {TARBALL_SHA256} (three@{VERSION})")
    wanted = {f"package/{src}": name for name, (src, _) in FILES.items()}
    wanted["package/LICENSE"] = LICENSE
    out: dict[str, bytes] = {}
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for member in tar.getmembers():
            if member.name in wanted and member.isfile():
                out[wanted[member.name]] = tar.extractfile(member).read()
    missing = sorted(set(wanted.values()) - set(out))
    if missing:
        sys.exit(f"{tarball}: lacks {missing}")
    return out


def check_closure(contents: dict[str, bytes]) -> None:
    """Every import is ``three`` or a relative path to another vendored file."""
    by_path = {src: spec for src, spec in FILES.values()}
    specs = set(by_path.values())
    problems = []
    for name, (src, _) in FILES.items():
        for spec in _imports(contents[name].decode("utf-8")):
            if spec.startswith(("./", "../")):
                target = posixpath.normpath(posixpath.join(posixpath.dirname(src), spec))
                if target not in by_path:
                    problems.append(f"{name} imports {spec} ({target}), which is not vendored")
            elif spec not in specs:
                problems.append(f"{name} imports {spec!r}, which the import map lacks")
    if problems:
        sys.exit("incomplete vendoring:\n  " + "\n  ".join(problems))


def manifest(contents: dict[str, bytes]) -> bytes:
    files = {name: {"source": f"three@{VERSION}/{src}", "path": src, "specifier": spec,
                    "sha256": _sha256(contents[name]), "bytes": len(contents[name])}
             for name, (src, spec) in FILES.items()}
    doc = {"package": "three", "version": VERSION, "tarball": TARBALL_URL,
           "tarball_sha256": TARBALL_SHA256, "license": "MIT", "license_file": LICENSE,
           "files": files}
    return (json.dumps(doc, indent=2, sort_keys=True) + "\n").encode()


def provenance(contents: dict[str, bytes]) -> bytes:
    rows = "\n".join(f"| `{name}` | `{src}` | `{spec}` | `{_sha256(contents[name])}` |"
                     for name, (src, spec) in FILES.items())
    return f"""# Vendored three.js

The avatar player page (`scapekit.export.write_player_html`) inlines these files, so a page
written by scapekit opens offline, from disk, with nothing fetched from a CDN.

- Package: [`three`](https://www.npmjs.com/package/three) version **{VERSION}** (npm)
- Tarball: {TARBALL_URL}
- Tarball sha256: `{TARBALL_SHA256}`
- License: MIT, copyright © 2010-2026 three.js authors; the full text is `LICENSE` here and is
  repeated in every page that embeds these files.
- Regenerate or verify: `python tools/vendor_three.py` / `python tools/vendor_three.py --check`

The files are copied byte for byte. When a page is written, relative imports such as
`'../utils/BufferGeometryUtils.js'` are rewritten to the bare specifiers below, which the page's
import map resolves to `data:` URLs.

| file | path in the package | specifier in the page | sha256 |
|---|---|---|---|
{rows}
""".encode()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tarball", type=Path, help=f"a local three-{VERSION}.tgz")
    parser.add_argument("--check", action="store_true",
                        help="compare the committed files with the tarball; write nothing")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        tarball = args.tarball or _npm_pack(Path(tmp))
        contents = read_tarball(tarball)
    check_closure(contents)
    contents["manifest.json"] = manifest(contents)
    contents["PROVENANCE.md"] = provenance(contents)

    if args.check:
        stale = [name for name, data in contents.items()
                 if not (DEST / name).is_file() or (DEST / name).read_bytes() != data]
        extra = sorted(p.name for p in DEST.iterdir() if p.name not in contents) if DEST.is_dir() else []
        if stale or extra:
            print(f"{DEST} differs from three@{VERSION}: stale {stale}, extra {extra}")
            return 1
        print(f"{DEST}: matches three@{VERSION} ({len(contents)} files)")
        return 0

    DEST.mkdir(parents=True, exist_ok=True)
    for name, data in sorted(contents.items()):
        (DEST / name).write_bytes(data)
        print(f"{DEST / name}  {len(data):>9,} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
