"""The pipeline, composed once: scan → fit → rig → reshaper.

:class:`Pipeline` loads a scan, fits the morphable model (§4.3), rigs the scan (§5.2, eqs. 6–7)
and sets up reshaping (§5.1), each stage computed on first use and then kept, so a notebook can
stop after any of them::

    p = Pipeline("scan.ply", progress=print)
    p.fit                                  # loads the scan and the model, then fits
    p.rig                                  # eq. 6 joints, eq. 7 weights on the scan
    p.reshaper.reshape({"height": 5.0})    # the regression is loaded (or built) on the way

The command line (``fit``, ``rig``, ``reshape``, ``stimuli``, ``demo``),
:func:`scapekit.demo.run_demo` and :func:`scapekit.paper.prepare_paper_stages` run their
stages through it.

**One failure policy.** ``throw`` means the same at every entry point (as optimistix's
``throw=``): with ``throw=True`` (the default) a fit that failed its quality check raises
:class:`~scapekit.errors.QualityError` at the first stage that consumes it — the rig
(:func:`scapekit.rig.rig_scan`), the reshaper (:class:`scapekit.reshape.Reshaper`), or
:meth:`Pipeline.checked_fit` before the fit itself is written; with ``throw=False`` (the command
line's ``--force``) every stage goes on, and the fit keeps its verdict (``fit.passed``,
``fit.quality``, and its summary line in the progress). Fitting itself never raises for the
fit's quality: the fit is what is being judged. The refusal is worded in one place,
:meth:`scapekit.fit.Fit.raise_if_failed`.
"""

from __future__ import annotations

import os
import time
from functools import cached_property
from pathlib import Path

__all__ = ["Pipeline", "SKELETONS", "WEIGHT_METHODS"]

#: The skin-weight methods of the rig stage: eq. 7 (harmonic) and the two baselines.
WEIGHT_METHODS = ("harmonic", "barycentric", "boneheat")
#: The skeletons a model (and so a rig) can be built with: Unreal-style names, or Mixamo's
#: exactly as Mixamo writes them (``mixamorig:Hips`` ...).
SKELETONS = ("game_engine", "mixamo")

_STAGES = ("scan", "model", "fit", "rig", "parts", "regression", "reshaper")


class Pipeline:
    """One scan's stages, computed lazily in the order the data flows and then kept.

    Parameters
    ----------
    scan : str, path-like or scapekit.scan.Scan
        The scan file (read by :func:`scapekit.scan.load_scan` with ``units``, ``up`` and
        ``max_faces``), or a scan already loaded.
    model : scapekit.model.ShapeModel, optional
        Default: :func:`scapekit.model.load_or_build_model` with ``n_bodies`` (cached).
    regression : scapekit.reshape.AttributeRegression, optional
        Default: :func:`scapekit.reshape.load_or_build_regression` for the model (cached).
    fit : scapekit.fit.Fit, optional
        A fit already made (e.g. ``Fit.load``) of this scan with this model; not refitted.
    n_bodies : int
        Database size of the default model.
    units, up : str, optional
        Override the loader's unit and up-axis detection (see :func:`scapekit.scan.load_scan`).
    height_cm : float, optional
        The person's known height: sets the scan's scale (instead of ``units``).
    skeleton : {"game_engine", "mixamo"}
        The skeleton of the default model, so of the fit, the rig and every avatar written.
        Ignored when ``model`` is given (its skeleton is used).
    keep_support : bool
        Keep what the scan stood on (a floor or plinth the loader removed: ``scan.support``)
        in the avatars, as an unskinned part.
    max_faces : int
        Refuse scans with more triangles than this.
    fit_options : scapekit.fit.FitOptions, optional
        The fit's settings (its seed among them); default ``FitOptions()``.
    weights : {"harmonic", "barycentric", "boneheat"}
        The rig's skin weights: eq. 7, or one of the baselines.
    throw : bool
        ``True``: a fit that failed its quality check raises
        :class:`~scapekit.errors.QualityError` where it is first consumed; ``False``: go on.
    verbose : bool
        Also report every round of the fit.
    progress : callable or None
        ``progress(message: str)``, called once per stage done (and by the model and
        regression builders); the one place the pipeline reports.

    Attributes
    ----------
    scan : scapekit.scan.Scan
    model : scapekit.model.ShapeModel
    fit : scapekit.fit.Fit
        Made whatever its verdict (see ``throw``).
    rig : scapekit.rig.Rig
        Needs a scan with faces.
    parts : scapekit.export.AvatarParts
        What every GLB of the rigged scan shares (faces, UVs, texture, colours, skeleton, weights).
    regression : scapekit.reshape.AttributeRegression
    reshaper : scapekit.reshape.Reshaper
        Set up on the rigged scan; its joints follow the rig's eq. 6 coordinates.

    Each is computed on first access (with the stages it needs) and kept; the settings are
    fixed once the pipeline is made.
    """

    def __init__(self, scan, *, model=None, regression=None, fit=None, n_bodies: int = 1000,
                 units: str | None = None, up: str | None = None, max_faces: int = 3_000_000,
                 height_cm: float | None = None, skeleton: str = "game_engine", keep_support: bool = False,
                 fit_options=None, weights: str = "harmonic", throw: bool = True, verbose: bool = False,
                 progress=None):
        from ._checks import as_choice

        as_choice(weights, WEIGHT_METHODS, "weights")
        as_choice(skeleton, SKELETONS, "skeleton")
        given = {"model": model, "regression": regression, "fit": fit}
        if not isinstance(scan, (str, os.PathLike)):
            given["scan"] = scan
        # Settings and given stages go straight into __dict__: a given stage is then simply
        # already "computed" (cached_property reads the instance dict first).
        self.__dict__.update({k: v for k, v in given.items() if v is not None})
        self.__dict__.update(source=scan if "scan" in given else Path(scan), n_bodies=n_bodies,
                             units=units, up=up, max_faces=max_faces, height_cm=height_cm,
                             skeleton=skeleton, keep_support=bool(keep_support), fit_options=fit_options,
                             weights=weights, throw=bool(throw), verbose=bool(verbose), progress=progress)

    def __setattr__(self, name, value):
        raise AttributeError(f"a Pipeline's settings and stages are fixed (setting {name!r}); "
                             "make a new Pipeline")

    def __repr__(self) -> str:
        source = getattr(self.source, "path", self.source)
        done = [s for s in _STAGES if s in self.__dict__]
        return f"Pipeline({str(source)!r}, throw={self.throw}, computed: {', '.join(done) or 'nothing'})"

    def _say(self, message: str) -> None:
        if self.progress is not None:
            self.progress(message)

    def _surface(self, verb: str):
        """The scan, refused before any work if it has no faces (a rig or a reshape needs them)."""
        from .errors import BadInputError

        scan = self.scan
        if scan.is_point_cloud:
            raise BadInputError(f"{scan.path}: a point cloud has no surface to {verb}; mesh it first")
        return scan

    @cached_property
    def scan(self):
        from .scan import load_scan

        scan = load_scan(self.source, units=self.units, up=self.up, height_cm=self.height_cm,
                         max_faces=self.max_faces)
        self._say(f"loaded {self.source}: {scan.n_scan_verts} vertices, {scan.n_scan_faces} faces, units "
                  f"{scan.units} ({scan.detected['units']}), up {scan.up} ({scan.detected['up']}), "
                  f"height {scan.height:.3f} m")
        return scan

    @cached_property
    def model(self):
        from .model import load_or_build_model

        return load_or_build_model(self.n_bodies, skeleton=self.skeleton, progress=self.progress)

    @cached_property
    def fit(self):
        from .fit import fit_scan

        scan, model = self.scan, self.model
        tic = time.perf_counter()
        fit = fit_scan(scan, model, options=self.fit_options, progress=self.progress if self.verbose else None)
        info = fit.info
        refits = info.get("refits", 0)
        again = f"; fitted again {refits}× after an arm lay where the scan has none" if refits else ""
        self._say(f"fitted in {time.perf_counter() - tic:.1f} s ({info.get('rounds', '?')} rounds, facing "
                  f"{info.get('yaw_deg', 0.0):.0f}°, arms {info.get('arms', '?')}{again})")
        self._say(f"fit: {fit.summary()}")
        return fit

    def checked_fit(self, consequence: str | None = None):
        """The fit, for a consumer outside the chain (writing the fit itself): under
        ``throw=True`` a fit that failed its quality check raises
        :class:`~scapekit.errors.QualityError`, saying ``consequence`` (what is not done).

        Returns
        -------
        scapekit.fit.Fit
        """
        fit = self.fit
        if self.throw:
            fit.raise_if_failed(consequence)
        return fit

    @cached_property
    def rig(self):
        from .rig import rig_scan

        scan = self._surface("skin")
        rig = rig_scan(scan, self.fit, self.model, method=self.weights, throw=self.throw)
        self._say(f"rigged: {len(rig.bone_names)} joints by eq. 6, {rig.method} weights "
                  f"({rig.report.get('weights_s', 0):.1f} s)")
        return rig

    @cached_property
    def parts(self):
        from .export import AvatarParts

        return AvatarParts.from_rig(self.scan, self.rig, keep_support=self.keep_support)

    @cached_property
    def regression(self):
        from .reshape import load_or_build_regression

        return load_or_build_regression(self.model, progress=self.progress)

    @cached_property
    def reshaper(self):
        from .reshape import Reshaper

        scan = self._surface("reshape")
        rig = self.rig
        reshaper = Reshaper(scan, self.fit, self.model, self.regression, rig, throw=self.throw)
        self._say(f"reshaper set up in {reshaper.report['setup_s']:.1f} s")
        return reshaper
