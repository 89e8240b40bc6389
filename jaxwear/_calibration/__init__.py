"""Calibration from independent experiments (thesis B.1): slurry rheology and scratch hardness.

The constitutive laws they calibrate (Newtonian, power law, Bingham, Herschel–Bulkley,
Papanastasiou) are in ``jaxwear._rheology``; ``rheometry`` is the measurement side (cone–plate,
solid fraction, B.30 groups), ``flow_curve_fit`` and ``scratch`` the fits, ``hertz`` the
3D → 2D contact equivalence, ``data`` the shipped reference data.
"""
