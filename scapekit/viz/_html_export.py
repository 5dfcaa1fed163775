"""A static HTML export of widget views (a :class:`~scapekit.viz.MeshViewer`, several side
by side) that renders in a browser from disk, offline.

The file is self-contained: the widget state (every model the views need, binary buffers as
base64) is embedded as the ipywidgets embed format (``ipywidgets.embed``), and every script
the page runs is inlined as ``<script>`` text, with no ``src`` attribute anywhere:

- RequireJS 2.3.8 and ``@jupyter-widgets/html-manager`` 1.0.15 (the ipywidgets 8 embed
  manager, which defines ``@jupyter-widgets/base``, ``controls`` and ``output``), vendored in
  ``scapekit/data/web/widgets/`` (see its ``PROVENANCE.md``);
- pythreejs' AMD bundle (``jupyter-threejs``) and its three.js r97 (``three``), read at export
  time from the installed ``pythreejs`` package (``pythreejs/static/``), so the JavaScript
  always matches the Python side that wrote the state.

pythreejs' bundles are anonymous AMD modules; each is wrapped in a function whose ``define``
adds the module name the embed manager will ask RequireJS for, so RequireJS finds them
defined and never builds a URL for them. The manager's CDN fallback is pointed at a relative
path that does not exist (``data-jupyter-widgets-cdn``): a module that is not inlined fails
to load instead of being fetched from the network, and :func:`save_html` refuses up front a
view that needs one.
"""

from __future__ import annotations

import html
import json
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes
from ..errors import BadInputError

__all__ = ["save_html"]

#: Widget modules whose JavaScript the page carries (the embed manager's three, pythreejs).
INLINED_MODULES = frozenset({
    "@jupyter-widgets/base", "@jupyter-widgets/controls", "@jupyter-widgets/output",
    "jupyter-threejs",
})
#: Where the embed manager would look for any other module: a relative path on disk that
#: does not exist, so nothing is ever requested from a CDN.
NO_CDN = "./scapekit-no-cdn/"

_MODEL_REF = re.compile(r"IPY_MODEL_([0-9A-Za-z]+)")
_SOURCE_MAP = re.compile(r"^//# sourceMappingURL=.*$", re.M)
_END_SCRIPT = re.compile(r"</(script)", re.I)

# `define` for a bundle wrapped as `(function (define) { ... })(__scapekitNamedDefine(name))`:
# an anonymous define(deps, factory) becomes define(name, deps, factory).
_NAMED_DEFINE = """window.__scapekitNamedDefine = function (name) {
  var named = function () {
    var args = Array.prototype.slice.call(arguments);
    if (typeof args[0] !== "string") args.unshift(name);
    return window.define.apply(this, args);
  };
  named.amd = window.define.amd;
  return named;
};"""

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="scapekit.viz.save_html">
<title>{title}</title>
<!--
  A static export of ipywidgets views, written by scapekit: it opens from disk and fetches
  nothing. Inlined: RequireJS {requirejs} (MIT), @jupyter-widgets/html-manager {html_manager}
  (BSD-3-Clause; third-party notices in its bundle's comments), pythreejs {pythreejs}
  (jupyter-threejs, BSD-3-Clause) and its three.js r97 (MIT).
-->
<style>
body {{ margin: 0; padding: 12px; background: #fff; font-family: sans-serif; }}
.scapekit-views {{ display: flex; flex-wrap: wrap; gap: 12px; align-items: flex-start; }}
</style>
{scripts}
</head>
<body>
<script type="application/vnd.jupyter.widget-state+json">
{state}
</script>
<div class="scapekit-views">
{views}
</div>
</body>
</html>
"""


def _script(text: str, attrs: str = "") -> str:
    """``text`` as the content of a ``<script>`` element.

    Source-map comments are dropped (the maps are not in the page), and ``</script`` is
    written ``<\\/script`` (the same characters inside a JavaScript string, regular
    expression or comment, the only places it can appear).
    """
    text = _END_SCRIPT.sub(r"<\\/\1", _SOURCE_MAP.sub("", text))
    if "<!--" in text:  # would change how the HTML parser looks for the closing tag
        raise RuntimeError("a widget bundle contains '<!--'; it cannot be inlined safely")
    return f"<script{attrs}>\n{text}\n</script>"


def _amd(name: str, text: str) -> str:
    """An anonymous AMD bundle registered under ``name``."""
    return _script(f"(function (define) {{\n{text}\n}})(window.__scapekitNamedDefine({json.dumps(name)}));")


def _bundles() -> tuple[dict[str, str], list[str]]:
    """(versions, the page's ``<script>`` elements in load order)."""
    from importlib import metadata

    import pythreejs

    ours = resources.files("scapekit") / "data" / "web" / "widgets"
    static = Path(pythreejs.__file__).parent / "static"
    scripts = [
        _script((ours / "require.js").read_text(encoding="utf-8")),
        _script(_NAMED_DEFINE),
        _amd("three", (static / "three.js").read_text(encoding="utf-8")),
        _amd("jupyter-threejs", (static / "index.js").read_text(encoding="utf-8")),
        # defines @jupyter-widgets/{base,controls,html-manager} by name, then renders the views
        _script((ours / "embed-amd.js").read_text(encoding="utf-8"),
                f' data-jupyter-widgets-cdn="{NO_CDN}"'),
    ]
    versions = {"requirejs": "2.3.8", "html_manager": "1.0.15",
                "pythreejs": metadata.version("pythreejs")}
    return versions, scripts


def _views(widgets: Any) -> list:
    """The DOM widgets to show, in order, from a widget, a viewer, a Box or a list of them."""
    from ipywidgets import DOMWidget

    items = list(widgets) if isinstance(widgets, (list, tuple)) else [widgets]
    if not items:
        raise BadInputError("save_html needs at least one widget to show, got an empty list")
    views = []
    for i, item in enumerate(items):
        widget = getattr(item, "widget", item)  # a MeshViewer shows its Renderer
        if not isinstance(widget, DOMWidget):
            raise BadInputError(
                f"item {i} should be an ipywidgets widget (a DOMWidget, e.g. a Box or a "
                f"pythreejs Renderer) or a MeshViewer, got {type(item).__name__}")
        if widget.comm is None:
            raise BadInputError(f"item {i} ({type(widget).__name__}) was closed; build it again")
        views.append(widget)
    return views


def _state(views: list) -> dict[str, Any]:
    """Embed state of ``views`` and of every model their state refers to, however deeply
    (``ipywidgets.embed.dependency_state`` follows references one list or dict deep)."""
    from ipywidgets.embed import dependency_state
    from ipywidgets.widgets.widget import _instances

    state = dependency_state(views, drop_defaults=True)
    todo = [m for m in state]
    while todo:
        found = set(_MODEL_REF.findall(json.dumps(state[todo.pop()]["state"])))
        for model_id in sorted(found - state.keys()):
            widget = _instances.get(model_id)
            if widget is None:
                raise BadInputError(
                    f"a view refers to widget {model_id}, which was closed; build the view again")
            state[model_id] = widget._get_embed_state(drop_defaults=True)
            todo.append(model_id)
    for model_id, entry in state.items():
        modules = {entry["model_module"], entry["state"].get("_view_module")} - {None}
        other = sorted(modules - INLINED_MODULES)
        if other:
            raise BadInputError(
                f"widget {entry['model_name']} ({model_id}) needs the JavaScript module "
                f"{other[0]!r}, which a scapekit HTML export does not carry (it carries "
                f"{', '.join(sorted(INLINED_MODULES))})")
    return state


def render_html(widgets: Any, title: str | None = None) -> str:
    """The page :func:`save_html` writes, as text."""
    from ipywidgets.embed import embed_data, escape_script

    views = _views(widgets)
    data = embed_data(views, drop_defaults=True, state=_state(views))
    versions, scripts = _bundles()
    view_html = "\n".join(
        '<div class="scapekit-view"><script type="application/vnd.jupyter.widget-view+json">'
        f"{escape_script(json.dumps(spec))}</script></div>"
        for spec in data["view_specs"])
    return _PAGE.format(
        title=html.escape(title if title is not None else "scapekit view"),
        scripts="\n".join(scripts),
        state=escape_script(json.dumps(data["manager_state"], separators=(",", ":"))),
        views=view_html,
        **versions,
    )


def save_html(widgets: Any, path: str | os.PathLike, title: str | None = None) -> Path:
    """Write one self-contained HTML file that shows widget views offline.

    The page embeds the widgets' state (mesh buffers included, base64) and inlines all the
    JavaScript that renders it (RequireJS, the ipywidgets embed manager, pythreejs and its
    three.js), so it opens from disk (``file://``) in a browser with WebGL and requests
    nothing from the network. It is a snapshot: Python callbacks (sliders that call
    :meth:`MeshViewer.update`) do not run in it; orbiting the camera and links made with
    ``ipywidgets.jslink`` do. Expect about 5 MB of JavaScript plus ~1.33 bytes per byte of
    mesh buffers (a 60K-vertex mesh: ~10 MB).

    Parameters
    ----------
    widgets : ipywidgets.DOMWidget, MeshViewer, or list of them
        What to show. A :class:`~scapekit.viz.MeshViewer` shows its ``widget``; an
        ``ipywidgets.Box`` (``HBox([v1.widget, v2.widget])``) shows its layout; several
        items are laid out side by side, wrapping to the page width.
    path : str or os.PathLike
        The ``.html`` file to write (atomically; the folder must exist).
    title : str, optional
        The page title (default ``"scapekit view"``).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    BadInputError
        An item is not a widget, or a view needs widget JavaScript the page does not carry
        (only ``@jupyter-widgets/{base,controls,output}`` and ``jupyter-threejs`` are inlined).

    Examples
    --------
    >>> viewer = MeshViewer(V, F)                            # doctest: +SKIP
    >>> save_html(viewer, "body.html", title="template")     # doctest: +SKIP
    >>> save_html([viewer, other], "two.html")               # doctest: +SKIP
    """
    text = render_html(widgets, title=title)
    return atomic_write_bytes(path, text.encode("utf-8"))
