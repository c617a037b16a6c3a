"""The lab: experiments on the project itself, beside the installed packages and not part of
them (as diffrax and equinox keep ``benchmarks/``). Run from a checkout as
``python -m lab NAME [options]`` (``python -m lab --help`` lists them): the benchmarks of
``lab.bench``, the calibration fits that make the shipped calibration record
(``lab.calibrate``, ``lab.calibrate_wind``), the wind-fit experiments
(``lab.wind_experiments``), and the independent float64 NumPy model the tests check the
simulator against (``lab.numpy_model``).

Imports point one way: ``lab -> sims -> optimise -> fpid_jax``.
"""
