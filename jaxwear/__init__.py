"""jaxwear: differentiable simulation of the wear of diamond-tool metal matrices by a slurry.

Importing jaxwear switches JAX to float64 (``jax_enable_x64``): the lubrication and wear solvers
need it. All quantities are SI (m, s, Pa, N, kg) unless a name says otherwise.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"

from ._compilation_cache import compilation_cache_dir as compilation_cache_dir
from ._compilation_cache import enable_compilation_cache as enable_compilation_cache

# --- rheology, flow-curve and scratch calibration (foundation) ---
from ._rheology import AbstractRheology as AbstractRheology
from ._rheology import Bingham as Bingham
from ._rheology import HerschelBulkley as HerschelBulkley
from ._rheology import Newtonian as Newtonian
from ._rheology import Papanastasiou as Papanastasiou
from ._rheology import PowerLaw as PowerLaw
from ._calibration.rheometry import characteristic_shear_rate as characteristic_shear_rate
from ._calibration.rheometry import cone_plate as cone_plate
from ._calibration.rheometry import dimensionless_viscosity as dimensionless_viscosity
from ._calibration.rheometry import herschel_bulkley_number as herschel_bulkley_number
from ._calibration.rheometry import newtonian_equivalent_viscosity as newtonian_equivalent_viscosity
from ._calibration.rheometry import solid_fraction as solid_fraction
from ._numerics.least_squares import LeastSquaresResult as LeastSquaresResult
from ._numerics.curve_fit import curve_fit as curve_fit
from ._numerics.least_squares import least_squares as least_squares
from ._numerics.least_squares import AbstractLeastSquaresSolver as AbstractLeastSquaresSolver
from ._numerics.least_squares import LBFGS as LBFGS
from ._numerics.least_squares import LevenbergMarquardt as LevenbergMarquardt
from ._numerics.sweep import batch_sharding as batch_sharding
from ._numerics.sweep import sweep as sweep
from ._calibration.flow_curve_fit import FlowCurveFit as FlowCurveFit
from ._calibration.flow_curve_fit import FlowCurveFits as FlowCurveFits
from ._calibration.flow_curve_fit import compare_flow_curve_models as compare_flow_curve_models
from ._calibration.flow_curve_fit import fit_flow_curve as fit_flow_curve
from ._calibration.flow_curve_fit import fit_flow_curves as fit_flow_curves
from ._calibration.hertz import HertzEquivalence as HertzEquivalence
from ._calibration.scratch import ScratchFit as ScratchFit
from ._calibration.scratch import attack_angle as attack_angle
from ._calibration.scratch import fit_scratch_hardness as fit_scratch_hardness
from ._calibration.scratch import hardening_law as hardening_law
from ._calibration.hertz import hertz_equivalent_load_2d as hertz_equivalent_load_2d
from ._calibration.scratch import scratch_half_width as scratch_half_width
from ._calibration.scratch import scratch_hardness as scratch_hardness
from ._calibration.data import FIG_B9 as FIG_B9
from ._calibration.data import TAB_B2 as TAB_B2
from ._calibration.data import load_flow_curve as load_flow_curve
from ._calibration.data import load_real_flow_curves as load_real_flow_curves
from ._calibration.data import load_scratch_series as load_scratch_series

# --- mesoscale: microstructure, debris, roughness ---
from ._meso.debris import BimodalSizes as BimodalSizes
from ._meso.debris import DebrisLayer as DebrisLayer
from ._meso.debris import FourierSpectrum as FourierSpectrum
from ._meso.debris import GaussianSizes as GaussianSizes
from ._meso.debris import PackingReport as PackingReport
from ._meso.debris import debris_contours as debris_contours
from ._meso.debris import fourier_descriptors as fourier_descriptors
from ._meso.debris import generate_debris_layer as generate_debris_layer
from ._meso.debris import polygon_properties as polygon_properties
from ._meso.microstructure import BASE as BASE
from ._meso.microstructure import GenerationReport as GenerationReport
from ._meso.microstructure import Microstructure as Microstructure
from ._meso.microstructure import generate_microstructure as generate_microstructure
from ._meso.microstructure import lognormal_parameters as lognormal_parameters
from ._meso.microstructure import surface_profile as surface_profile
from ._meso.roughness import Roughness as Roughness
from ._meso.roughness import roughness_parameters as roughness_parameters

# --- mesoscale: contact laws ---
from ._meso.contact.base import AbstractRelaxation as AbstractRelaxation
from ._meso.contact.base import ExactRelaxation as ExactRelaxation
from ._meso.contact.base import SmoothRelaxation as SmoothRelaxation
from ._meso.contact.base import drive_contact as drive_contact
from ._meso.contact.base import on_contacts as on_contacts
from ._meso.contact.czm import CZMParams as CZMParams
from ._meso.contact.czm import CZMState as CZMState
from ._meso.contact.czm import czm_fatigue as czm_fatigue
from ._meso.contact.czm import czm_fatigue_contacts as czm_fatigue_contacts
from ._meso.contact.czm import czm_initial_state as czm_initial_state
from ._meso.contact.mohr_coulomb import ImpactMohrCoulombParams as ImpactMohrCoulombParams
from ._meso.contact.mohr_coulomb import ImpactMohrCoulombState as ImpactMohrCoulombState
from ._meso.contact.mohr_coulomb import MohrCoulombParams as MohrCoulombParams
from ._meso.contact.mohr_coulomb import MohrCoulombState as MohrCoulombState
from ._meso.contact.mohr_coulomb import impact_mohr_coulomb as impact_mohr_coulomb
from ._meso.contact.mohr_coulomb import impact_mohr_coulomb_contacts as impact_mohr_coulomb_contacts
from ._meso.contact.mohr_coulomb import impact_mohr_coulomb_initial_state as impact_mohr_coulomb_initial_state
from ._meso.contact.mohr_coulomb import mohr_coulomb as mohr_coulomb
from ._meso.contact.mohr_coulomb import mohr_coulomb_contacts as mohr_coulomb_contacts
from ._meso.contact.mohr_coulomb import mohr_coulomb_initial_state as mohr_coulomb_initial_state
from ._meso.contact.fit import CZMFit as CZMFit
from ._meso.contact.fit import fit_czm as fit_czm

# --- mesoscale: the engine (bodies, detection, explicit steps, runs, RVE scene) ---
from ._meso.engine.acceleration import CycleJump as CycleJump
from ._meso.engine.acceleration import CycleJumpRun as CycleJumpRun
from ._meso.engine.acceleration import InvariantLimits as InvariantLimits
from ._meso.engine.acceleration import RunInvariants as RunInvariants
from ._meso.engine.acceleration import cycle_jump_simulate as cycle_jump_simulate
from ._meso.engine.acceleration import extrapolate_damage as extrapolate_damage
from ._meso.engine.elastic import ElasticConstants as ElasticConstants
from ._meso.engine.elastic import compression_test as compression_test
from ._meso.engine.geometry import debris_from_polygons as debris_from_polygons
from ._meso.engine.geometry import square_grid_microstructure as square_grid_microstructure
from ._meso.engine.model import LawSet as LawSet
from ._meso.engine.model import MesoModel as MesoModel
from ._meso.engine.model import build_meso_model as build_meso_model
from ._meso.engine.outputs import DamageProfile as DamageProfile
from ._meso.engine.outputs import WearHistory as WearHistory
from ._meso.engine.outputs import damage_depth_profile as damage_depth_profile
from ._meso.engine.outputs import wear_history as wear_history
from ._meso.engine.run import MesoRun as MesoRun
from ._meso.engine.run import meso_frame as meso_frame
from ._meso.engine.run import load_meso_checkpoint as load_meso_checkpoint
from ._meso.engine.run import meso_rollout as meso_rollout
from ._meso.engine.run import meso_simulate as meso_simulate
from ._meso.engine.run import meso_scene_checks as meso_scene_checks
from ._meso.engine.scene import build_meso_scene as build_meso_scene
from ._meso.engine.scene import load_meso_scene as load_meso_scene
from ._meso.engine.state import MesoState as MesoState
from ._meso.engine.state import meso_initial_state as meso_initial_state
from ._meso.engine.step import meso_step as meso_step
from ._meso.engine.batch import MesoBatch as MesoBatch
from ._meso.engine.batch import MesoBatchRun as MesoBatchRun
from ._meso.engine.batch import meso_batch_simulate as meso_batch_simulate
from ._meso.engine.batch import meso_batch_step as meso_batch_step
from ._meso.engine.batch import stack_meso_models as stack_meso_models
from ._meso.engine.batch import stack_meso_states as stack_meso_states

# --- mesoscale: the numerical scratch (C.3) and the cohesive law calibrated against it ---
from ._meso.engine.scene import CALIBRATION_SCRATCH as CALIBRATION_SCRATCH
from ._meso.engine.scene import THESIS_SCRATCH as THESIS_SCRATCH
from ._meso.engine.scratch import ScratchPass as ScratchPass
from ._meso.engine.scratch import ScratchRun as ScratchRun
from ._meso.engine.scratch import experimental_wear_depths as experimental_wear_depths
from ._meso.engine.scratch import scratch_run as scratch_run
from ._meso.engine.scratch import scratch_window_means as scratch_window_means
from ._meso.engine.scratch_fit import SCRATCH_FIT_PARAMETERS as SCRATCH_FIT_PARAMETERS
from ._meso.engine.scratch_fit import ScratchCalibration as ScratchCalibration
from ._meso.engine.scratch_fit import ScratchObjective as ScratchObjective
from ._meso.engine.scratch_fit import fit_scratch_czm as fit_scratch_czm
from ._meso.engine.scratch_fit import scratch_objective as scratch_objective
from ._meso.engine.scratch_fit import smooth_deactivation as smooth_deactivation
from ._meso.engine.scratch_fit import with_scratch_parameters as with_scratch_parameters

# --- macroscale: grid, geometry, classical Reynolds ---
from ._macro.geometry import Gap as Gap
from ._macro.geometry import PyramidDiamond as PyramidDiamond
from ._macro.geometry import thesis_gap as thesis_gap
from ._macro.geometry import TipResolution as TipResolution
from ._macro.geometry import tip_resolution as tip_resolution
from ._macro.grid import Grid as Grid
from ._macro.reynolds.classical import solve_classical_reynolds as solve_classical_reynolds

# --- macroscale: film, generalised Reynolds, cavitation ---
from ._macro.cavitation import AbstractCavitation as AbstractCavitation  # noqa: E402
from ._macro.cavitation import JFOCavitation as JFOCavitation  # noqa: E402
from ._macro.cavitation import NoCavitation as NoCavitation  # noqa: E402
from ._macro.film import FilmQuadrature as FilmQuadrature  # noqa: E402
from ._macro.film import film_state as film_state  # noqa: E402
from ._macro.reynolds.generalised import NewtonSettings as NewtonSettings  # noqa: E402
from ._macro.reynolds.problem import ReynoldsProblem as ReynoldsProblem  # noqa: E402
from ._macro.reynolds.problem import ReynoldsSolution as ReynoldsSolution  # noqa: E402
from ._macro.reynolds.problem import solve_reynolds as solve_reynolds  # noqa: E402

# --- result codes and strategies of the solvers ---
from ._numerics.results import RESULTS as RESULTS  # noqa: E402
from ._numerics.smoother import AbstractSmoother as AbstractSmoother  # noqa: E402
from ._numerics.smoother import LineSmoother as LineSmoother  # noqa: E402
from ._numerics.smoother import PointSmoother as PointSmoother  # noqa: E402
from ._numerics.linear_solver import AbstractLinearSolver as AbstractLinearSolver  # noqa: E402
from ._numerics.linear_solver import CG as CG  # noqa: E402
from ._numerics.linear_solver import GMRES as GMRES  # noqa: E402
from ._macro.geometry import AbstractGap as AbstractGap  # noqa: E402
from ._macro.geometry import InclinedSlider as InclinedSlider  # noqa: E402
from ._macro.reynolds.start import AbstractStart as AbstractStart  # noqa: E402
from ._macro.reynolds.start import B30Start as B30Start  # noqa: E402
from ._macro.reynolds.start import CouetteStart as CouetteStart  # noqa: E402
from ._macro.reynolds.start import WarmStart as WarmStart  # noqa: E402

# --- macroscale: wear in time ---
from ._macro.wear import AbstractWearLaw as AbstractWearLaw  # noqa: E402
from ._macro.wear import ArchardWearLaw as ArchardWearLaw  # noqa: E402
from ._macro.wear import MultiscaleWearLaw as MultiscaleWearLaw  # noqa: E402
from ._macro.wear import WearFields as WearFields  # noqa: E402
from ._macro.wear import WearSolution as WearSolution  # noqa: E402
from ._macro.wear import clearance_height as clearance_height  # noqa: E402
from ._macro.wear import crater_height as crater_height  # noqa: E402
from ._macro.wear import crater_heights as crater_heights  # noqa: E402
from ._macro.wear import crater_location as crater_location  # noqa: E402
from ._macro.wear import crater_pwr as crater_pwr  # noqa: E402
from ._macro.wear import protrusion_height as protrusion_height  # noqa: E402
from ._macro.wear import solve_wear as solve_wear  # noqa: E402
from ._macro.wear import wear_fields as wear_fields  # noqa: E402
from ._macro.wear import wear_stiffness as wear_stiffness  # noqa: E402
