"""Progress of long steps: a bar in a notebook or a terminal, plain lines otherwise.

Every long-running scapekit function (model build, fitting, a stimulus batch) takes a
``progress`` argument, which may be

- ``None`` or ``False``: quiet;
- a callable taking one line of text (``print``, the command line's line writer): one line
  per step, as before bars existed;
- ``True``: :class:`Progress` for wherever the code runs — a ``tqdm.auto`` bar (an ipywidget)
  in a Jupyter kernel, a text bar on stderr when stderr is a terminal, plain lines otherwise;
- a :class:`Progress`, e.g. ``Progress(write=my_log, bars="terminal")``.

Library code normalises the argument once with :func:`as_progress` and wraps each loop in
:func:`steps`::

    with steps(progress, total=n_rounds, desc="fit", unit="round") as step:
        for r in range(n_rounds):
            ...
            step(f"round {r + 1}: {score:.2f} mm")   # a bar advances (the text is its postfix);
                                                     # lines: the text is written

Examples
--------
>>> lines = []
>>> with steps(lines.append, total=3, desc="demo") as step:
...     for i in range(3):
...         step(f"item {i}")
>>> lines
['item 0', 'item 1', 'item 2']
>>> with steps(None, total=3, desc="quiet") as step:  # no sink: nothing at all
...     step("ignored")
"""

from __future__ import annotations

import sys
import time
from typing import Callable

__all__ = ["Progress", "as_progress", "steps", "bar_kind"]

# A loop without messages, in lines mode, reports at most this often (seconds).
LINE_EVERY_S = 5.0


def _in_kernel() -> bool:
    """True inside a Jupyter kernel (where tqdm.auto draws an ipywidget bar)."""
    shell = sys.modules.get("IPython")
    if shell is None:
        return False
    try:
        ip = shell.get_ipython()
    except AttributeError:
        return False
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def bar_kind(bars: str | None = "auto") -> str | None:
    """What ``bars`` resolves to here: ``"notebook"``, ``"terminal"`` or ``None`` (lines).

    ``"auto"`` is ``"notebook"`` in a Jupyter kernel with ipywidgets installed, ``"terminal"``
    when stderr is a terminal, else ``None``.
    """
    if bars not in ("auto", "notebook", "terminal", None):
        raise ValueError(f"bars must be 'auto', 'notebook', 'terminal' or None, got {bars!r}")
    if bars != "auto":
        return bars
    if _in_kernel():
        try:
            import ipywidgets  # noqa: F401  (tqdm.auto's notebook bar is a widget)
        except ImportError:
            return None
        return "notebook"
    return "terminal" if _stderr_is_terminal() else None


class Progress:
    """Where progress goes: ``write`` for lines, and bars of the kind ``bars`` resolves to.

    Parameters
    ----------
    write : callable (str) -> None
        Receives every line (messages, and the loop lines when there is no bar).
    bars : {"auto", "notebook", "terminal", None}
        See :func:`bar_kind`; ``None`` never draws a bar.
    """

    def __init__(self, write: Callable[[str], None] = print, *, bars: str | None = "auto"):
        self.write = write
        self.kind = bar_kind(bars)
        self._open = 0  # bars now drawn (a terminal bar must not be broken by plain prints)

    def __call__(self, message: str) -> None:
        if self.kind == "terminal" and self._open:
            from tqdm.std import tqdm

            # clear the bar (stderr) while the line is written, then redraw it below
            with tqdm.external_write_mode(file=sys.stdout):
                self.write(str(message))
        else:
            self.write(str(message))

    def steps(self, total: int | None, desc: str, unit: str = "it") -> "_Steps":
        """A context manager for one loop of ``total`` steps (see :func:`steps`)."""
        return _Steps(self, total, desc, unit)

    def __repr__(self) -> str:
        return f"Progress(write={self.write!r}, kind={self.kind!r})"


def as_progress(progress) -> Progress | None:
    """A ``progress`` argument (``None``, ``False``, ``True``, a callable or a :class:`Progress`)
    as a :class:`Progress` or ``None``. A plain callable gets lines only."""
    if progress is None or progress is False:
        return None
    if progress is True:
        return Progress()
    if isinstance(progress, Progress):
        return progress
    if callable(progress):
        return Progress(write=progress, bars=None)
    raise TypeError(f"progress must be None, True, a callable or a Progress, got {type(progress).__name__}")


class _Steps:
    """One loop's progress; call it once per step (optionally with a line of text)."""

    def __init__(self, sink: Progress | None, total, desc, unit):
        self.sink, self.total, self.desc, self.unit = sink, total, desc, unit
        self.n = 0
        self._bar = None
        self._said = False
        self._start = self._last = time.perf_counter()

    def __enter__(self):
        if self.sink is not None and self.sink.kind is not None:
            if self.sink.kind == "notebook":
                from tqdm.auto import tqdm
                kwargs = {}
            else:
                from tqdm.std import tqdm
                kwargs = {"file": sys.stderr, "dynamic_ncols": True}
            self._bar = tqdm(total=self.total, desc=self.desc, unit=self.unit, leave=True, **kwargs)
            self.sink._open += 1
        return self

    def __call__(self, message: str | None = None, n: int = 1) -> None:
        self.n += n
        if self.sink is None:
            return
        if self._bar is not None:
            if message:
                self._bar.set_postfix_str(str(message), refresh=False)
            self._bar.update(n)
            return
        now = time.perf_counter()
        if message:
            self.sink.write(str(message))
            self._said = True
        elif now - self._last >= LINE_EVERY_S:
            of = f"/{self.total}" if self.total else ""
            self.sink.write(f"{self.desc}: {self.n}{of} {self.unit} ({now - self._start:.0f} s)")
            self._last = now

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.sink is None:
            return
        if self._bar is not None:
            if exc_type is None and self.total is not None and self.n < self.total:
                self._bar.total = self.n  # finished early (a fit that converged): show it complete
                self._bar.refresh()
            self._bar.close()
            self.sink._open -= 1
        elif exc_type is None and not self._said and self.n:
            self.sink.write(f"{self.desc}: {self.n} {self.unit} in {time.perf_counter() - self._start:.1f} s")


def steps(progress, total: int | None, desc: str, unit: str = "it") -> _Steps:
    """A context manager reporting one loop to ``progress`` (any form :func:`as_progress` takes).

    Parameters
    ----------
    progress : None, bool, callable or Progress
    total : int or None
        Steps expected (a loop that stops early is shown complete at the step it stopped).
    desc : str
        The bar's label (lines mode: the prefix of its periodic lines).
    unit : str
        What one step is ("body", "round", "variant").

    Returns
    -------
    A context manager; inside, call it once per step, ``step(message=None, n=1)``. A bar
    advances by ``n`` and shows ``message`` beside it; lines mode writes ``message``, or,
    when a loop gives none, writes a count at most every 5 s and once at the end.
    """
    return _Steps(as_progress(progress), total, desc, unit)
