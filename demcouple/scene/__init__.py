"""The typed, validated scene: a tree of frozen keyword-only dataclasses loaded from TOML.

Sections (TOML tables) and their classes; the key names are a public contract, documented with defaults,
ranges and units in ``docs/scene_reference.md``:

    [physics]          Physics           s, Ga, Theta, slope, contact and drag parameters
    [domain]           Domain            periodic box and bed size
    [numerics]         Numerics          contact stiffness, time step, neighbour-list skin, threads
    [run]              RunControl        duration, seed, output intervals, stopping rules
    [fluid]            Fluid             fluid backend, coupling interval, vertical grid, closure
    [fluid.openfoam]   OpenFOAMOptions   options of the OpenFOAM backend only
    [material]         Material          optional SI inputs (or a planet preset) converted to s, Ga, Theta

All numbers are in the paper's internal units (d = rho_p = g~ = 1, see ARCHITECTURE.md) except [material],
which is SI.  Validation happens once, when a section is constructed (``__post_init__``); cross-section
checks are in ``Scene.__post_init__``.  Every problem raises :class:`SceneError`, a ``ValueError`` whose
message is one line naming the key, the allowed range and the fix.  Unknown keys are errors at every level,
with a "did you mean" suggestion.

Typical use::

    scene = load_scene("examples/fluvial.toml", overrides=["physics.Theta=0.1"])
    scene.physics.u_star, scene.dt, scene.domain.n_particles_resolved
    text = scene.to_toml()          # fully resolved; scene_from_dict(tomllib.loads(text)) == scene

This module is the facade: import from ``demcouple.scene``. The package (one job per module):

    validation.py    SceneError, type coercion, range/choice checks, unknown keys, the _Section base
    defaults.py      scene defaults that are not model constants (bed layers, skin, bed cache, ...)
    bounds.py        box bounds: ballistic top height, automatic domain.height, quasi-2D width range
    physics.py, domain.py, numerics.py, run_control.py, fluid.py, material.py    the sections
    scene.py         Scene (cross-section rules, derived values, replace, to_dict/to_toml) and scene_from_dict
    toml_writer.py   TOML text of a nested dict
    overrides.py     the ``section.key=value`` overrides (``--set``): apply_overrides
    loader.py        load_scene (file -> overrides -> validated Scene)
    compat.py        keys added after run folders were written (old folders load and resume)
    presets.py       numerics.preset: the fast / balanced / accurate knobs, their measured errors, costs
    requirements.py  the forces and diagnostics a scene switches on, with reasons (run.log, check)

The scene imports nothing from ``demcouple.dem``: the contact-time closed forms it validates dt with are in
``demcouple.contact_time``.
"""
from demcouple.scene.bounds import auto_domain_height, ballistic_top_height, quasi2d_width_range
from demcouple.scene.compat import LATER_KEYS, without_later_defaults
from demcouple.scene.defaults import (BED_PACKING_FRACTION_3D, DEFAULT_BED_CACHE, DEFAULT_BED_LAYERS, DEFAULT_SKIN,
                                      MIN_HEADROOM, PERIODS_PER_CONTACT_DISTANCE)
from demcouple.scene.domain import Domain
from demcouple.scene.fluid import Fluid, OpenFOAMOptions
from demcouple.scene.loader import load_scene
from demcouple.scene.material import Material
from demcouple.scene.numerics import Numerics
from demcouple.scene.overrides import apply_overrides
from demcouple.scene.physics import Physics
from demcouple.scene.run_control import RunControl
from demcouple.scene.scene import Scene, scene_from_dict
from demcouple.scene.validation import SceneError

__all__ = [
    "SceneError",
    "Physics",
    "Domain",
    "Numerics",
    "RunControl",
    "Fluid",
    "OpenFOAMOptions",
    "Material",
    "Scene",
    "scene_from_dict",
    "load_scene",
    "apply_overrides",
    "DEFAULT_BED_LAYERS",
    "BED_PACKING_FRACTION_3D",
    "DEFAULT_SKIN",
    "DEFAULT_BED_CACHE",
    "MIN_HEADROOM",
    "PERIODS_PER_CONTACT_DISTANCE",
    "LATER_KEYS",
    "without_later_defaults",
    "auto_domain_height",
    "ballistic_top_height",
    "quasi2d_width_range",
]
