"""The old import path of the scene: ``demcouple.config`` became the ``demcouple.scene`` package (issue 11).

Kept so that user scripts written against ``from demcouple.config import load_scene, Scene, ...`` keep working;
new code imports from ``demcouple.scene``. Every public name of ``demcouple.scene`` is re-exported here.
"""
from demcouple.scene import (BED_PACKING_FRACTION_3D, DEFAULT_BED_CACHE, DEFAULT_BED_LAYERS, DEFAULT_SKIN, LATER_KEYS,
                             MIN_HEADROOM, PERIODS_PER_CONTACT_DISTANCE, Domain, Fluid, Material, Numerics,
                             OpenFOAMOptions, Physics, RunControl, Scene, SceneError, apply_overrides,
                             auto_domain_height, ballistic_top_height, load_scene, quasi2d_width_range,
                             scene_from_dict, without_later_defaults)

__all__ = ["SceneError", "Physics", "Domain", "Numerics", "RunControl", "Fluid", "OpenFOAMOptions", "Material", "Scene",
           "scene_from_dict", "load_scene", "apply_overrides", "DEFAULT_BED_LAYERS", "BED_PACKING_FRACTION_3D",
           "DEFAULT_SKIN", "DEFAULT_BED_CACHE", "MIN_HEADROOM", "PERIODS_PER_CONTACT_DISTANCE", "LATER_KEYS",
           "without_later_defaults", "auto_domain_height", "ballistic_top_height", "quasi2d_width_range"]
