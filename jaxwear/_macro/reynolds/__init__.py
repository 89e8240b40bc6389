"""Reynolds solvers: ``classical`` (linear, multigrid-CG), ``generalised`` (non-Newtonian
Newton–Krylov), ``jfo`` (mass-conserving cavitation); ``problem`` holds the public
``ReynoldsProblem``/``ReynoldsSolution``/``solve_reynolds`` that dispatch between them.
"""
