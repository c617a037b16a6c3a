"""The benchmarks: each records its figures in ``results/bench/*.json`` with the command that
made them (``docs/performance.md`` tells what they show).

- ``sim`` (``fpid bench sim``): simulated flight-seconds per second against batch size,
  compile time, memory, the NumPy model and the plain oracle side by side;
- ``fuzzy`` (``fpid bench fuzzy``): evaluations per second of phi and the rule base;
- ``pareto`` (``fpid bench pareto``): every optimiser at equal budgets, several seeds;
- ``chunk``, ``flags``, ``hlo``, ``rng``: the simulator's speed against the batch per call,
  XLA's code generation flags, the compiled program counted, the noise draws;
- ``gradient``: gradients through whole flights, checkpointed or not;
- ``sweep``: the million-flight sweep;
- ``convergence``: the physics step study (RK4 steps per tick);
- ``records``: the head and the interleaved timing loop the records share.
"""
