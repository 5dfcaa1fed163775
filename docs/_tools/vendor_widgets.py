"""Vendor the widget JavaScript the docs pages need, from the npm registry, into
``docs/_static/vendor/`` (committed), so the built site renders its widgets offline.

Run from the checkout: ``python docs/_tools/vendor_widgets.py`` (needs ``npm``). It fetches
each pinned package with ``npm pack``, checks the tarball against the pinned sha512
integrity, copies the files the pages load, and writes ``manifest.json`` (versions,
integrity, the sha256 of every copied file). Rerunning it gives the same bytes.

What comes from where:

- ``requirejs@2.3.8`` (MIT): ``require.js``, the AMD loader the embed manager needs.
- ``@jupyter-widgets/html-manager@1.0.15`` (BSD-3-Clause, the ipywidgets 8.1 embed manager,
  with ``@jupyter-widgets/base``, ``controls`` and ``output`` inside): ``embed-amd.js`` and the
  Font Awesome web fonts it loads next to itself (woff2 and woff only: every browser that
  runs WebGL takes one of those; the eot/ttf/svg copies are left out).
- The pythreejs widget code (``jupyter-threejs``, three.js r97) is *not* vendored here: it
  ships inside the installed ``pythreejs`` wheel (``pythreejs/static/``), and ``docs/conf.py``
  copies it into each build, so it always matches the pythreejs that made the widget state.
"""

from __future__ import annotations

import base64
import hashlib
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "_static" / "vendor"
PACKAGES = {
    "requirejs": {
        "version": "2.3.8",
        "integrity": "sha512-7/cTSLOdYkNBNJcDMWf+luFvMriVm7eYxp4BcFCsAX0wF421Vyce5SXP17c+Jd5otXKGNehIonFlyQXSowL6Mw==",
        "license": "MIT",
        "files": {"package/require.js": "require.js"},
    },
    "@jupyter-widgets/html-manager": {
        "version": "1.0.15",
        "integrity": "sha512-5thBIV6ymNgmPVOHvzx+gGy8ZSKmSazhtGw4/c4xJDVzRhG9PTeQsRjF3FUTopvFi//SABeNz1yp47bCrJ3CQA==",
        "license": "BSD-3-Clause",
        # embed-amd.js finds its fonts next to itself (webpack public path = its own URL)
        "files": {"package/dist/embed-amd.js": "html-manager/embed-amd.js",
                  "package/dist/embed.js.LICENSE.txt": "html-manager/THIRD-PARTY-LICENSES.txt",
                  "package/dist/*.woff2": "html-manager/",
                  "package/dist/*.woff": "html-manager/"},
    },
}


def _integrity(data: bytes) -> str:
    return "sha512-" + base64.b64encode(hashlib.sha512(data).digest()).decode()


def main() -> int:
    npm = shutil.which("npm")
    if npm is None:
        print("npm is needed (Node.js); apt-get install npm", file=sys.stderr)
        return 2
    manifest = {"generator": "docs/_tools/vendor_widgets.py", "packages": {}, "files": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec in PACKAGES.items():
            out = subprocess.run([npm, "pack", f"{name}@{spec['version']}", "--json", "--silent"],
                                 cwd=tmp, check=True, capture_output=True, text=True)
            tgz = Path(tmp) / json.loads(out.stdout)[0]["filename"]
            got = _integrity(tgz.read_bytes())
            if got != spec["integrity"]:
                print(f"{name}@{spec['version']}: integrity {got} != pinned {spec['integrity']}",
                      file=sys.stderr)
                return 1
            with tarfile.open(tgz) as tar:
                members = {m.name: m for m in tar.getmembers() if m.isfile()}
                for pattern, dest in spec["files"].items():
                    names = sorted(n for n in members if Path(n).match(pattern)) \
                        if "*" in pattern else [pattern]
                    if not names or any(n not in members for n in names):
                        print(f"{name}: {pattern} not in the package", file=sys.stderr)
                        return 1
                    for n in names:
                        target = OUT / (dest + Path(n).name if dest.endswith("/") else dest)
                        target.parent.mkdir(parents=True, exist_ok=True)
                        data = tar.extractfile(members[n]).read()
                        target.write_bytes(data)
                        manifest["files"][target.relative_to(OUT).as_posix()] = {
                            "package": name, "path": n,
                            "sha256": hashlib.sha256(data).hexdigest()}
            manifest["packages"][name] = {k: spec[k] for k in ("version", "integrity", "license")}
    # The npm tarball of html-manager carries no LICENSE file; it is the ipywidgets
    # monorepo's BSD-3-Clause text, which the installed ipywidgets wheel ships.
    from importlib import metadata

    dist = metadata.distribution("ipywidgets")
    lic = next(f for f in dist.files if f.name == "LICENSE")
    (OUT / "html-manager" / "LICENSE").write_text(
        f"@jupyter-widgets/html-manager (ipywidgets {dist.version} monorepo), BSD-3-Clause:\n\n"
        + Path(dist.locate_file(lic)).read_text())
    (OUT / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    print(f"vendored {len(manifest['files'])} files into {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
