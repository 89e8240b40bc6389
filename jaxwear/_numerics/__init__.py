"""Numerics shared by both scales: Krylov solvers, multigrid, Newton with line search, least
squares.

Nothing here knows about lubrication or contact: each solver takes operators and settings as
values. The physics packages (``_macro``, ``_meso``, ``_calibration``) call into this one.
"""
