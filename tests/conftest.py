"""Shared test fixtures: run numerics in float32 and in float64."""

import jax
import jax.numpy as jnp
import pytest
from hypothesis import settings

settings.register_profile("fpid", deadline=None, max_examples=60, derandomize=True)
settings.load_profile("fpid")


@pytest.fixture(params=["float32", "float64"])
def dtype(request):
    """The float dtype under test; float64 runs with ``jax_enable_x64`` switched on."""
    if request.param == "float64":
        with jax.enable_x64(True):
            yield jnp.float64
    else:
        yield jnp.float32


@pytest.fixture
def x64():
    """Run a test with float64 enabled."""
    with jax.enable_x64(True):
        yield


def pytest_configure(config):
    """Compile with the flags the ``fpid`` command uses (fpid_jax.parallel), before JAX
    starts in this test process."""
    from fpid_jax.parallel import use_codegen_flags

    use_codegen_flags()
