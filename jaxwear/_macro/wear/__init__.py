"""Wear of the matrix in time (thesis B.3–B.4).

Wear laws, the transient, and the protrusion (centre line and crater) and clearance measures.
"""

from .archard import ArchardWearLaw as ArchardWearLaw
from .base import AbstractWearLaw as AbstractWearLaw
from .crater import crater_height as crater_height
from .crater import crater_heights as crater_heights
from .crater import crater_location as crater_location
from .crater import crater_pwr as crater_pwr
from .measures import clearance_height as clearance_height
from .measures import protrusion_height as protrusion_height
from .measures import wear_rate_per_distance as wear_rate_per_distance
from .multiscale import MultiscaleWearLaw as MultiscaleWearLaw
from .transient import EXPOSURES as EXPOSURES
from .transient import WearFields as WearFields
from .transient import WearSolution as WearSolution
from .transient import matrix_fraction as matrix_fraction
from .transient import solve_wear as solve_wear
from .transient import wear_fields as wear_fields
from .transient import wear_stiffness as wear_stiffness
from .transient import worn_cap as worn_cap
