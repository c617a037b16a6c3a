"""Flying: the public, jitted entry points of the simulator.

- :func:`simulate`: the metrics of every (parameter set, seed) pair, no stored trajectory;
- :func:`fly`: also the full time series of each flight, for the few flights one plots.

A flight is the control loop of ``fpid_jax.tick`` (the paper's Fig. 2, one 10 ms tick at a
time) over the scenario's reference; ``fpid_jax.batch`` spreads the flights over the devices
and ``fpid_jax.rollout`` flies each device's flights at once. A flight's seed fixes its wind
and sensor noise whatever the controller (``fpid_jax.streams``).
"""

from __future__ import annotations

import jax

from .batch import flights
from .metrics import Metrics
from .plant import FlightState, plant_derivative
from .scenario import Scenario
from .tick import Trajectory

__all__ = ["FlightState", "Trajectory", "fly", "plant_derivative", "simulate"]


@jax.jit
def simulate(scenario: Scenario, controller, seeds) -> Metrics:
    """Fly every parameter set of ``controller`` (and of the scenario) with every seed.

    Args:
      scenario: the world (:func:`fpid_jax.paper_scenario`); its vehicle, autopilot, wind and
        sensing leaves may carry a leading batch shape.
      controller: ``FPIDGains``, ``T1Gains``, ``PIDGains`` or ``MixedGains``; leaves may carry
        any leading batch shape (broadcast together with the scenario's).
      seeds: (S,) integers; each seed fixes the wind and the sensor noise of a flight.

    Returns:
      ``Metrics`` whose leaves have shape ``batch_shape + (S,)`` (+ (3,) for ``rmse_axis``).
      Jitted here: a second call with the same shapes and controller type does not
      recompile. Differentiable w.r.t. every controller and scenario leaf.
    """
    return flights(scenario, controller, seeds, record=False)


@jax.jit
def fly(scenario: Scenario, controller, seeds) -> tuple[Metrics, Trajectory]:
    """Like :func:`simulate`, and also returns every flight's full :class:`Trajectory`
    (leading axes ``batch_shape + (S,)``, then time)."""
    return flights(scenario, controller, seeds, record=True)
