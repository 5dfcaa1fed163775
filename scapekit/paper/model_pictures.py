"""The model stage's pictures (``scapekit model`` / ``scapekit demo``): the body database,
the explained variance, the skeleton morphing with shape."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..viz import plot_bodies, save_figure
from .draw import display_parents, draw_fig3
from .numbers import fig3_numbers

__all__ = ["database_picture", "morphing_picture", "variance_picture", "write_model_pictures"]


def database_picture(database, faces, path, *, n_show=6, parents=None, caption=None,
                     bone_names=None):
    """A row of database bodies with their ground-truth skeletons (front view)."""
    n = min(n_show, database.n_bodies)
    joints = None if database.joints is None else list(database.joints[:n])
    titles = [_describe(database, i) for i in range(n)]
    if parents is not None:
        parents = display_parents(parents, bone_names)
    ax = plot_bodies(None, list(database.vertices[:n]), faces, joints_list=joints,
                     parents=parents, view="front", titles=titles)
    ax.figure.subplots_adjust(top=0.80)
    ax.figure.suptitle(caption or f"Body database: {n} of {database.n_bodies} bodies, "
                       "ground-truth joints", y=0.98)
    return save_figure(ax.figure, path, dpi=110)


def _describe(database, i):
    names = database.parameter_names
    if not names or "gender" not in names:
        return database.names[i]
    row = dict(zip(names, database.parameters[i]))
    from ..database import age_years

    height = np.ptp(database.vertices[i, :, 1])
    return f"g={row['gender']:.2f} age={float(age_years(row['age'])):.0f}\n{height:.2f} m"


def morphing_picture(model, path, *, component=0, steps=(-2.5, 0.0, 2.5), note=None):
    """Fig. 3's picture: the body and its MVC skeleton at β_c = -2.5σ, 0, +2.5σ, front and
    side; ``note`` (the measured numbers) under the title, none by default."""
    return draw_fig3(model, fig3_numbers(model, component=component, steps=steps), path,
                     note=note or "")


def variance_picture(model, path):
    """Cumulative explained variance of deformation-gradient PCA, with the chosen count."""
    from matplotlib.figure import Figure

    ratio = model.cumulative_explained_variance
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot(1, 1, 1)
    k = np.arange(1, len(ratio) + 1)
    ax.semilogx(k, 100 * ratio, color="#345")
    ax.axvline(model.n_components, color="#c44", ls="--",
               label=f"{model.n_components} components, {100 * ratio[model.n_components - 1]:.2f}%")
    ax.set_xlabel("components")
    ax.set_ylabel("explained variance (%)")
    ax.set_title("PCA of deformation gradients")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return save_figure(fig, path, dpi=110)


def write_model_pictures(model, database, folder):
    """All three pictures into ``folder``; returns their paths.

    ``database`` holds the bodies to show (e.g. the first few of the model's database).
    """
    folder = Path(folder)
    n_total = model.info.get("n_bodies", database.n_bodies)
    caption = (f"Body database: the first {min(6, database.n_bodies)} of {n_total} bodies "
               f"(seed {database.seed}) with their ground-truth joints")
    return [
        Path(database_picture(database, model.faces, folder / "database.png",
                              parents=model.parents, caption=caption,
                              bone_names=model.bone_names)),
        Path(variance_picture(model, folder / "explained_variance.png")),
        Path(morphing_picture(model, folder / "skeleton_morphing.png")),
    ]
