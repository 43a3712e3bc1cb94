"""The contact-time closed forms under their DEM path (no Numba): defined once in ``demcouple.contact_time``.

The scene validates the time step with them without importing the DEM, so they live below both; this module
keeps ``demcouple.dem.timestep.X`` working for the DEM owners, tests, benchmarks and user scripts.
"""
from demcouple.contact_time import (auto_timestep, contact_time, damping_ratio, overlap_limited_stiffness,
                                    smallest_pair_mass, stability_limit, tangential_stability_limit)

__all__ = ["damping_ratio", "smallest_pair_mass", "contact_time", "stability_limit", "tangential_stability_limit",
           "auto_timestep", "overlap_limited_stiffness"]
