"""Per-vertex scalars as colours: the one colour-map helper the viewer and the figures share."""

from __future__ import annotations

import numpy as np

from .errors import BadInputError

__all__ = ["scalar_colors"]


def scalar_colors(values, cmap="viridis", vmin=None, vmax=None) -> np.ndarray:
    """RGB colours of scalars through a matplotlib colour map.

    Parameters
    ----------
    values : (n,) float array
        NaN values get the colour map's "bad" colour.
    cmap : str or matplotlib.colors.Colormap
        A colour map or its name (``"viridis"``, ``"magma"``, ``"coolwarm"`` ...).
    vmin, vmax : float, optional
        The values mapped to the first and last colour (values outside are clipped); default
        the finite minimum and maximum of ``values``.

    Returns
    -------
    (n, 3) float64 array
        RGB in [0, 1].

    Examples
    --------
    >>> scalar_colors([0.0, 1.0, 2.0], "gray", 0.0, 2.0).round(2).tolist()
    [[0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [1.0, 1.0, 1.0]]
    """
    import matplotlib
    from matplotlib.colors import Colormap

    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim != 1:
        raise BadInputError(f"values should be an (n,) float array, got shape {vals.shape}")
    if isinstance(cmap, Colormap):
        cm = cmap
    else:
        try:
            cm = matplotlib.colormaps[cmap]
        except KeyError:
            raise BadInputError(f"unknown matplotlib colormap {cmap!r}") from None
    finite = np.isfinite(vals)
    if vmin is None:
        vmin = float(vals[finite].min()) if finite.any() else 0.0
    if vmax is None:
        vmax = float(vals[finite].max()) if finite.any() else 1.0
    vmin, vmax = float(vmin), float(vmax)
    if vmax < vmin:
        raise BadInputError(f"vmin ({vmin:g}) should not be larger than vmax ({vmax:g})")
    span = vmax - vmin
    t = np.clip((vals - vmin) / span, 0.0, 1.0) if span > 0 else np.zeros_like(vals)
    t = np.ma.masked_array(t, mask=~finite)
    return np.clip(np.asarray(cm(t), dtype=np.float64)[:, :3], 0.0, 1.0)
