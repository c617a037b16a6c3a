"""The design of a sweep: the swept parameters' value of every configuration."""

from __future__ import annotations

import numpy as np

from .config import SweepConfig

__all__ = ["design"]


def design(config: SweepConfig) -> dict[str, np.ndarray]:
    """The swept parameters' values, ``{name: (n_configs,) float64}``, in configuration order.

    grid: Cartesian product of the axes in ``SWEEPABLE`` order (the first varies slowest);
    random: uniform in [low, high] from ``numpy.random.default_rng(base_seed)``; sobol
    (scrambled) and lhs: ``scipy.stats.qmc`` engines seeded with ``base_seed``, scaled to
    [low, high].
    """
    specs = [config.spec(n) for n in config.swept]
    if config.method == "grid":
        axes = [
            np.asarray(s.values, np.float64)
            if s.values is not None
            else np.linspace(s.low, s.high, s.count)
            for s in specs
        ]
        mesh = np.meshgrid(*axes, indexing="ij")
        return {s.name: m.reshape(-1) for s, m in zip(specs, mesh, strict=True)}
    d, n = len(specs), config.n
    if config.method == "random":
        u = np.random.default_rng(config.base_seed).random((n, d))
    else:
        import warnings

        from scipy.stats import qmc

        if config.method == "sobol":
            engine = qmc.Sobol(d, scramble=True, rng=config.base_seed)
        else:
            engine = qmc.LatinHypercube(d, rng=config.base_seed)
        with warnings.catch_warnings():  # Sobol's "n is not a power of 2" note
            warnings.simplefilter("ignore", UserWarning)
            u = engine.random(n)
    out = {}
    for k, s in enumerate(specs):
        v = s.low + u[:, k] * (s.high - s.low)
        out[s.name] = np.clip(v, s.low, s.high)
    return out
