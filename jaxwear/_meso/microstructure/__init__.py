"""Matrix microstructure: periodic bounded Voronoi strip, Inverse-Monte-Carlo size matching,
cleaning of short edges and acute angles, and the bond list between grains (thesis C.1.1.2).

Geometry generation is host-side set-up (numpy / scipy.spatial), done once per scene and
reproducible from a seed; its output, :class:`Microstructure`, holds plain arrays ready for the
JAX contact kernels.

Frame: x along the strip, periodic with period ``length``; y upwards. The non-degradable base
occupies ``-base_thickness <= y <= 0``, the degradable layer of Voronoi grains
``0 <= y <= thickness``; the free surface (exposed to the debris flow) is the line
``y = thickness``. A scene that wants the matrix above the debris flips y.

Modules: :mod:`.inverse_monte_carlo` (the target lognormal of the grain sizes and the Inverse
Monte Carlo on the seeds), :mod:`.mesh` (the periodic Voronoi mesh with shared vertices and its
cleaning), :mod:`.structure` (:class:`Microstructure`, the container the engine reads, and
:func:`surface_profile`), :mod:`.bonds` (the bond list and its contact nodes) and
:mod:`.generate` (:func:`generate_microstructure`, the one entry point).
"""

from .generate import generate_microstructure as generate_microstructure
from .inverse_monte_carlo import lognormal_parameters as lognormal_parameters
from .structure import BASE as BASE
from .structure import GenerationReport as GenerationReport
from .structure import Microstructure as Microstructure
from .structure import surface_profile as surface_profile

__all__ = [
    "BASE",
    "GenerationReport",
    "Microstructure",
    "generate_microstructure",
    "lognormal_parameters",
    "surface_profile",
]
