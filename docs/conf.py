"""Sphinx configuration for the scapekit docs (sphinx + myst-nb), built offline.

Build: ``sphinx-build -b html docs docs/_build/html`` (after ``pip install -e ".[docs]"``).

- **The course** is ``notebooks/*.py`` (jupytext py:percent, read by myst-nb through jupytext),
  reached through the committed symlink ``docs/notebooks -> ../notebooks``. By default they are
  rendered *without* executing (code and prose only; the build takes seconds). With
  ``SCAPEKIT_DOCS_EXECUTE=1`` every notebook is executed at build time on small data
  (``SCAPEKIT_BODIES=60`` unless set), its widgets saved into the page; that build takes
  minutes on two cores. ``viewer.md`` is always executed (it is small) so every build shows
  a live pythreejs view.
- **Widgets render offline.** myst-nb embeds the widget state of executed pages and loads the
  embed manager through ``nb_ipywidgets_js``; here those point at local copies, never a CDN:
  RequireJS and ``@jupyter-widgets/html-manager`` vendored from npm in ``_static/vendor/``
  (``_tools/vendor_widgets.py``, ``manifest.json``), and pythreejs' own AMD bundle
  (``jupyter-threejs``, three.js r97) copied into every build from the installed ``pythreejs``
  wheel, so it matches the Python side that wrote the state. ``_static/scapekit-widgets.js``
  tells RequireJS where they are.
- **API reference** from the numpydoc docstrings (autodoc + napoleon); ``api.md`` lists the
  modules and this file fills in each module's own public members.
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
import shutil
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent

project = "scapekit"
author = "scapekit developers"
copyright = "scapekit developers; MakeHuman assets CC0 1.0"
try:
    from scapekit import __version__ as release
except ImportError:  # pragma: no cover - the docs need scapekit installed
    release = "0"
version = release

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb", ".py": "myst-nb"}
exclude_patterns = [
    "_build", "_tools", "_static", "conf.py", "**/.ipynb_checkpoints", "notebooks/*.ipynb",
    "notebooks/__pycache__", "README.md",
]
# the notebooks are jupytext py:percent files
nb_custom_formats = {".py": ["jupytext.reads", {"fmt": "py:percent"}]}

# ---- execution -------------------------------------------------------------------------
EXECUTE = os.environ.get("SCAPEKIT_DOCS_EXECUTE", "").lower() in ("1", "true", "yes")
os.environ.setdefault("SCAPEKIT_BODIES", "60")  # the kernels inherit this process's environment
nb_execution_mode = "force" if EXECUTE else "off"  # viewer.md forces its own execution
nb_execution_timeout = 900
nb_execution_raise_on_error = True  # a notebook that breaks breaks the build
nb_execution_show_tb = True
nb_merge_streams = True

# ---- widgets, offline ------------------------------------------------------------------
# Order matters: RequireJS, then where our AMD modules live, then the embed manager. The
# `data-jupyter-widgets-cdn` fallback is a local path too: a module not vendored fails to
# load on this site instead of being fetched from elsewhere.
nb_ipywidgets_js = {
    "vendor/require.js": {},
    "scapekit-widgets.js": {},
    "vendor/html-manager/embed-amd.js": {"data-jupyter-widgets-cdn": "/_scapekit-no-cdn/"},
}
THREEJS_FILES = ("index.js", "three.js", "index.js.LICENSE.txt")

# ---- HTML ------------------------------------------------------------------------------
html_theme = "alabaster"
html_static_path = ["_static"]
html_title = "scapekit"
html_theme_options = {
    "page_width": "1180px",
    "sidebar_width": "230px",
    "description": "3D scan → animatable, reshapeable avatar",
    "show_powered_by": False,
}
html_show_sourcelink = False

# ---- API reference ---------------------------------------------------------------------
API_MODULES = ("assets", "database", "model", "fit", "rig", "reshape", "export", "viz",
               "scan", "cli")
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "groupwise"
autodoc_typehints = "signature"
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_param = False  # types as text: "(n_verts, 3) float array" is not a cross-reference
napoleon_use_ivar = True  # "Attributes" as fields: no second description of dataclass fields
myst_heading_anchors = 3
suppress_warnings = [
    "myst.header",  # notebooks number their sections from ## after one #
    # numpydoc types name shapes, "(n_verts, 3) float array": Sphinx tries each word as a
    # cross-reference and finds several `n_verts` properties; the type reads right either way
    "ref.python",
]


def own_members(modname: str) -> list[str]:
    """Public names of ``modname`` defined in it or its submodules (what it re-exports from
    elsewhere, e.g. ``database.Template`` from ``assets``, is documented where it lives)."""
    module = importlib.import_module(modname)
    names = getattr(module, "__all__", None) or [n for n in vars(module) if not n.startswith("_")]
    own = []
    for name in names:
        obj = getattr(module, name, None)
        if inspect.ismodule(obj) or obj is None:
            continue
        home = getattr(obj, "__module__", "") or ""
        if home == modname or home.startswith(modname + "."):
            own.append(name)
    return sorted(own)


_OWN = re.compile(r"^\.\. automodule:: (scapekit\.\w+)\n   :members: OWN\n", re.M)


def _directive(modname: str, name: str) -> str:
    obj = getattr(importlib.import_module(modname), name)
    if inspect.isclass(obj):
        kind = "autoexception" if issubclass(obj, BaseException) else "autoclass"
    elif callable(obj):
        kind = "autofunction"
    else:
        kind = "autodata"
    return f".. {kind}:: {modname}.{name}\n"


def _fill_members(app, docname, source):
    """In api.md, ``:members: OWN`` under an automodule becomes one autodoc directive per
    public name the module defines (autodoc's own ``:members:`` skips what a package
    re-exports from its submodules, and ``:imported-members:`` takes in ``Path`` and co.)."""
    if docname != "api":
        return

    def expand(m):
        modname = m.group(1)
        return (f".. automodule:: {modname}\n   :no-members:\n\n"
                + "\n".join(_directive(modname, n) for n in own_members(modname)))

    source[0] = _OWN.sub(expand, source[0])


def _copy_threejs(app, exception):
    """Put pythreejs' AMD bundle (from the installed wheel) into the built site."""
    if exception is not None or app.builder.format != "html":
        return
    from importlib import metadata

    import pythreejs

    src = Path(pythreejs.__file__).parent / "static"
    dest = Path(app.outdir) / "_static" / "vendor" / "jupyter-threejs"
    dest.mkdir(parents=True, exist_ok=True)
    for name in THREEJS_FILES:
        shutil.copyfile(src / name, dest / name)
    (dest / "SOURCE.txt").write_text(
        f"Copied from the installed pythreejs {metadata.version('pythreejs')} wheel "
        f"(pythreejs/static/, BSD-3-Clause; three.js r97, MIT) by docs/conf.py.\n")


def setup(app):
    app.connect("source-read", _fill_members)
    app.connect("build-finished", _copy_threejs)
