"""scapekit._progress: lines where there is no terminal, bars where there is one, quiet with None.

The notebook bar (tqdm.auto's ipywidget) is exercised by the notebooks themselves
(tests/test_notebooks.py runs them in a real kernel, where ``progress=True`` draws it).
"""

import io
import sys

import pytest

from scapekit._progress import Progress, as_progress, bar_kind, steps


def test_callable_gets_one_line_per_step_message():
    lines = []
    with steps(lines.append, total=3, desc="rounds", unit="round") as step:
        for i in range(3):
            step(f"round {i + 1}")
    assert lines == ["round 1", "round 2", "round 3"]


def test_loop_without_messages_reports_its_count_once_at_the_end():
    lines = []
    with steps(lines.append, total=1000, desc="bodies", unit="bodies") as step:
        for _ in range(4):
            step(n=250)
    assert len(lines) == 1 and lines[0].startswith("bodies: 1000 bodies in ")


def test_nothing_is_reported_when_the_loop_raises():
    lines = []
    with pytest.raises(RuntimeError):
        with steps(lines.append, total=4, desc="fit") as step:
            step(n=2)
            raise RuntimeError("boom")
    assert lines == []


def test_quiet_without_a_sink(capsys):
    with steps(None, total=2, desc="quiet") as step:
        step("not shown")
        step()
    with steps(False, total=2, desc="quiet") as step:
        step("not shown")
    assert capsys.readouterr() == ("", "")


def test_as_progress_forms():
    assert as_progress(None) is None and as_progress(False) is None
    sink = Progress(print, bars=None)
    assert as_progress(sink) is sink
    wrapped = as_progress(print)
    assert isinstance(wrapped, Progress) and wrapped.kind is None and wrapped.write is print
    assert isinstance(as_progress(True), Progress)
    with pytest.raises(TypeError, match="progress must be"):
        as_progress(3)
    with pytest.raises(ValueError, match="bars must be"):
        Progress(bars="fancy")


def test_auto_is_lines_outside_a_kernel_and_without_a_terminal(monkeypatch):
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # not a terminal
    assert bar_kind("auto") is None
    assert Progress().kind is None


def test_auto_is_a_terminal_bar_on_a_tty(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", Tty())
    assert bar_kind("auto") == "terminal"


def test_terminal_bar_goes_to_stderr_and_lines_stay_lines(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    lines = []
    sink = Progress(lines.append, bars="terminal")
    with sink.steps(total=5, desc="fitting", unit="step") as step:
        sink("a message while the bar is drawn")
        for i in range(3):
            step(f"round {i + 1}: 2.50 mm")
    bar = err.getvalue()
    # stopped after 3 of 5 (a converged fit): the bar is closed as complete, 3/3
    assert "fitting" in bar and "3/3" in bar and "round 3: 2.50 mm" in bar
    assert lines == ["a message while the bar is drawn"]  # step texts went to the bar only
