"""Shared test fixtures (float32 and float64), and the test session's setup: the code
generation flags of the ``fpid`` command and one persistent compilation cache for every test
process and subprocess (the suite is compile-bound; each program compiles once per run)."""

import os
from pathlib import Path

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
    """Before JAX starts in this test process (xdist's workers inherit the environment of the
    process that starts them): implicit rank and dtype promotion errors, the flags the ``fpid``
    command compiles with (``fpid_jax.parallel``), and a persistent compilation cache shared
    by the workers and every subprocess (``JAX_COMPILATION_CACHE_DIR``, default
    ``.pytest_cache/jax``)."""
    from fpid_jax.parallel import use_codegen_flags

    # The JAX projects we learn from raise on implicit rank promotion: broadcasting across
    # ranks without saying so hides shape bugs in batched code (the environment variable
    # carries it to the subprocesses).
    os.environ["JAX_NUMPY_RANK_PROMOTION"] = "raise"
    jax.config.update("jax_numpy_rank_promotion", "raise")
    # Strict dtype promotion, as diffrax and equinox test: a float32 array met by a float64
    # one (or an int by a float) must be cast where the code means it, never silently.
    os.environ["JAX_NUMPY_DTYPE_PROMOTION"] = "strict"
    jax.config.update("jax_numpy_dtype_promotion", "strict")
    use_codegen_flags()
    cache = os.environ.setdefault(
        "JAX_COMPILATION_CACHE_DIR", str(Path(config.rootpath) / ".pytest_cache" / "jax")
    )
    jax.config.update("jax_compilation_cache_dir", cache)
