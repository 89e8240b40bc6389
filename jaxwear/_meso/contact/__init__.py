"""Contact laws (thesis C.1.2, Annex III) as pure per-contact kernels vmapped over contacts.

``base`` holds the relaxation strategies and the drivers shared by all laws; ``czm`` the
cohesive zone with fatigue (matrix–matrix bonds), ``mohr_coulomb`` the frictional laws
(debris–matrix, debris–debris, debris–workpiece), ``fit`` the calibration of the CZM parameters.
"""
