"""Shared fixtures; strict numerics as the JAX ecosystem's own test suites use them."""

import jax
import numpy as np
import pytest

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


@pytest.fixture
def rng():
    return np.random.default_rng(0)
