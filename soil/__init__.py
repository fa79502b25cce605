"""The soil: a plane bonded-particle DEM (numpy and numba only).

Disks in the plane stand for spheres in a slab one mean diameter thick (see
:mod:`soil.params`); contacts are Hertz-Mindlin (no slip) with EPSD rolling resistance,
bonds are Potyondy-Cundall parallel bonds (see :mod:`soil.laws`). :mod:`soil.dem3d` is the
same soil in three dimensions, slower, which checks the plane model's side restraint.

Typical use::

    import soil
    params = soil.get_params("sandy_clay_loam")
    bed = soil.build_bed(params, length_m=3.5, depth_m=0.2, seed=0)
    sim = soil.SoilSim(bed, tools=[soil.Tool(points_local_m=..., width_m=...)])
    loads = sim.advance(0.001, poses=..., velocities=...)
"""

from .bed import Bed, build_bed, cache_dir
from .params import SoilParams, get_params, param_set_names
from .sim import SideRestraint, SoilSim
from .tools import Loads, Tool

__all__ = [
    "Bed",
    "Loads",
    "SoilParams",
    "SideRestraint",
    "SoilSim",
    "Tool",
    "build_bed",
    "cache_dir",
    "get_params",
    "param_set_names",
]
