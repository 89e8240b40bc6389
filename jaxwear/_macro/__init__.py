"""Macroscale (thesis Part B): the slurry film around a protruding diamond.

``grid`` and ``geometry`` describe the domain and the gap; ``finite_volume`` the discrete
operators; ``film`` the non-Newtonian film integrals across the gap (``film_inverse`` the
tabulated inverse flow curve they evaluate, ``film_profiles`` the velocity and stress profiles
across a solved film); ``cavitation`` the choice of
cavitation condition; ``reynolds/`` the solvers (classical, generalised, JFO) behind the public
``solve_reynolds``.
"""
