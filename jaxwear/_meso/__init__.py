"""Mesoscale (thesis Part C): the polycrystalline matrix abraded by debris grains.

``microstructure`` builds the Voronoi matrix and its bonds, ``debris`` the rigid third-body
grains, ``roughness`` the surface statistics, ``contact/`` the contact laws as vmapped kernels.
"""
