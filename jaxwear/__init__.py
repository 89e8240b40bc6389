"""jaxwear: differentiable simulation of the wear of diamond-tool metal matrices by a slurry.

Importing jaxwear switches JAX to float64 (``jax_enable_x64``): the lubrication and wear solvers
need it. All quantities are SI (m, s, Pa, N, kg) unless a name says otherwise.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

# --- rheology, flow-curve and scratch calibration (foundation) ---
from ._rheology import AbstractRheology as AbstractRheology
from ._rheology import Bingham as Bingham
from ._rheology import HerschelBulkley as HerschelBulkley
from ._rheology import Newtonian as Newtonian
from ._rheology import Papanastasiou as Papanastasiou
from ._rheology import PowerLaw as PowerLaw
from ._rheology import characteristic_shear_rate as characteristic_shear_rate
from ._rheology import cone_plate as cone_plate
from ._rheology import dimensionless_viscosity as dimensionless_viscosity
from ._rheology import herschel_bulkley_number as herschel_bulkley_number
from ._rheology import newtonian_equivalent_viscosity as newtonian_equivalent_viscosity
from ._rheology import solid_fraction as solid_fraction
from ._lsq import LeastSquaresResult as LeastSquaresResult
from ._lsq import curve_fit as curve_fit
from ._lsq import least_squares as least_squares
from ._rheology_fit import FlowCurveFit as FlowCurveFit
from ._rheology_fit import compare_flow_curve_models as compare_flow_curve_models
from ._rheology_fit import fit_flow_curve as fit_flow_curve
from ._scratch import HertzEquivalence as HertzEquivalence
from ._scratch import ScratchFit as ScratchFit
from ._scratch import attack_angle as attack_angle
from ._scratch import fit_scratch_hardness as fit_scratch_hardness
from ._scratch import hardening_law as hardening_law
from ._scratch import hertz_equivalent_load_2d as hertz_equivalent_load_2d
from ._scratch import scratch_half_width as scratch_half_width
from ._scratch import scratch_hardness as scratch_hardness
from ._data import FIG_B9 as FIG_B9
from ._data import TAB_B2 as TAB_B2
from ._data import load_flow_curve as load_flow_curve
from ._data import load_real_flow_curves as load_real_flow_curves
from ._data import load_scratch_series as load_scratch_series

# --- mesoscale: microstructure, debris, roughness ---
from ._debris import BimodalSizes as BimodalSizes
from ._debris import DebrisLayer as DebrisLayer
from ._debris import FourierSpectrum as FourierSpectrum
from ._debris import GaussianSizes as GaussianSizes
from ._debris import PackingReport as PackingReport
from ._debris import debris_contours as debris_contours
from ._debris import fourier_descriptors as fourier_descriptors
from ._debris import generate_debris_layer as generate_debris_layer
from ._debris import polygon_properties as polygon_properties
from ._microstructure import BASE as BASE
from ._microstructure import GenerationReport as GenerationReport
from ._microstructure import Microstructure as Microstructure
from ._microstructure import generate_microstructure as generate_microstructure
from ._microstructure import lognormal_parameters as lognormal_parameters
from ._microstructure import surface_profile as surface_profile
from ._roughness import Roughness as Roughness
from ._roughness import roughness_parameters as roughness_parameters

# --- mesoscale: contact laws ---
from ._contact import AbstractRelaxation as AbstractRelaxation
from ._contact import ExactRelaxation as ExactRelaxation
from ._contact import SmoothRelaxation as SmoothRelaxation
from ._contact import drive_contact as drive_contact
from ._contact import on_contacts as on_contacts
from ._czm import CZMParams as CZMParams
from ._czm import CZMState as CZMState
from ._czm import czm_fatigue as czm_fatigue
from ._czm import czm_fatigue_contacts as czm_fatigue_contacts
from ._czm import czm_initial_state as czm_initial_state
from ._mohr_coulomb import ImpactMohrCoulombParams as ImpactMohrCoulombParams
from ._mohr_coulomb import ImpactMohrCoulombState as ImpactMohrCoulombState
from ._mohr_coulomb import MohrCoulombParams as MohrCoulombParams
from ._mohr_coulomb import MohrCoulombState as MohrCoulombState
from ._mohr_coulomb import impact_mohr_coulomb as impact_mohr_coulomb
from ._mohr_coulomb import impact_mohr_coulomb_contacts as impact_mohr_coulomb_contacts
from ._mohr_coulomb import impact_mohr_coulomb_initial_state as impact_mohr_coulomb_initial_state
from ._mohr_coulomb import mohr_coulomb as mohr_coulomb
from ._mohr_coulomb import mohr_coulomb_contacts as mohr_coulomb_contacts
from ._mohr_coulomb import mohr_coulomb_initial_state as mohr_coulomb_initial_state
from ._contact_fit import CZMFit as CZMFit
from ._contact_fit import fit_czm as fit_czm

# --- macroscale: grid, geometry, classical Reynolds ---
from ._geometry import Gap as Gap
from ._geometry import PyramidDiamond as PyramidDiamond
from ._geometry import thesis_gap as thesis_gap
from ._grid import Grid as Grid
from ._reynolds import solve_classical_reynolds as solve_classical_reynolds

# --- macroscale: film, generalised Reynolds, cavitation ---
from ._cavitation import AbstractCavitation as AbstractCavitation  # noqa: E402
from ._cavitation import JFOCavitation as JFOCavitation  # noqa: E402
from ._cavitation import NoCavitation as NoCavitation  # noqa: E402
from ._film import FilmQuadrature as FilmQuadrature  # noqa: E402
from ._film import film_state as film_state  # noqa: E402
from ._generalised import NewtonSettings as NewtonSettings  # noqa: E402
from ._lubrication import ReynoldsProblem as ReynoldsProblem  # noqa: E402
from ._lubrication import ReynoldsSolution as ReynoldsSolution  # noqa: E402
from ._lubrication import solve_reynolds as solve_reynolds  # noqa: E402
