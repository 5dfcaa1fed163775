"""Shared fixtures; strict numerics as the JAX ecosystem's own test suites use them; under
``CI=true`` no test may skip."""

import jax
import numpy as np
import pytest
from _ci import IN_CI

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture(scope="session")
def template():
    from scapekit.assets import load_template

    return load_template()


@pytest.fixture(scope="session")
def database(template):
    from scapekit.database import synthesize_bodies

    return synthesize_bodies(40, seed=3, template=template)


@pytest.fixture(scope="session")
def model(database, template):
    from scapekit.model import build_model

    return build_model(database, template=template, explained=1.0)


@pytest.fixture(scope="session")
def course_cache(tmp_path_factory):
    """One private model cache for the course notebooks, wherever they run (nbclient in
    test_notebooks, JupyterLab in test_browser): the first builds the 60-body model and the
    fit's saved programs, the others load them, as a student's later notebooks do."""
    return tmp_path_factory.mktemp("course-cache")


@pytest.fixture
def rng():
    return np.random.default_rng(0)


# Under CI=true (.ci/run sets it) a skip is a failure, whatever raised it: a module-level
# ``pytest.importorskip``, a ``skipif`` or a test's own ``pytest.skip``. CI installs everything
# the suite needs, so a skip there means a check did not run while the summary looks green.
# Tests that need an outside tool call ``_ci.missing`` for a clearer message; this is the
# backstop for the rest. Expected failures (xfail) are left alone.


def _ci_failure(report):
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    report.outcome = "failed"
    report.longrepr = f"skipped under CI=true, where every test must run ({reason.removeprefix('Skipped: ')})"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if IN_CI and report.skipped and not hasattr(report, "wasxfail"):
        _ci_failure(report)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    report = outcome.get_result()
    if IN_CI and report.skipped:
        _ci_failure(report)
