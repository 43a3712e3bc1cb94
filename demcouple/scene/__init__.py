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
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import numbers
import os
import sys
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from demcouple import constants as C
from demcouple import material as _material
from demcouple.bed_lattice import glued_layer_shape, poured_lattice_top
from demcouple.dem import timestep as _timestep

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
    "LATER_KEYS",
    "without_later_defaults",
]

# Scene defaults that are not model constants (so they live here rather than in constants.py).
DEFAULT_BED_LAYERS = 8.5  # [-] paper: about 10^4 grains in a 1181 d slab, "about 8-9 layers deep" [S]
BED_PACKING_FRACTION_3D = 0.6  # [-] solid fraction of a settled polydisperse 3D bed, for the grain count
DEFAULT_SKIN = 0.3  # [d] Verlet neighbour-list skin
MIN_HEADROOM = 5.0  # [d] domain.height must exceed the estimated bed height by at least this
DEFAULT_BED_CACHE = "~/.cache/demcouple/beds"
# Periodic images: the contact kernels take the minimum image only, which finds every contact while each
# period is at least twice the largest contact distance d_max = 1 + p (two of the largest grains).
PERIODS_PER_CONTACT_DISTANCE = 2.0  # [-]

_MATERIAL_CONSISTENCY_RTOL = 1e-9


def ballistic_top_height(physics: "Physics", domain: "Domain") -> float:
    """Height [d] below which the top wall is at risk: the bed estimate + AUTO_HEIGHT_MARGIN x the largest
    measured rise TOP_RISE_PER_U_STAR_SQUARED u*^2/g~ (constants.py; a launch at w rises w^2/(2 g~), w ~ u*)."""
    rise = C.TOP_RISE_PER_U_STAR_SQUARED * physics.u_star**2
    return domain.bed_height_estimate + C.AUTO_HEIGHT_MARGIN * rise


def auto_domain_height(physics: "Physics", domain: "Domain") -> float:
    """``domain.height = "auto"`` [d]: ``ballistic_top_height``, and at least AUTO_HEIGHT_MIN_HEADROOM above the
    bed estimate (rounded up to a whole d)."""
    top = max(ballistic_top_height(physics, domain), domain.bed_height_estimate + C.AUTO_HEIGHT_MIN_HEADROOM)
    return float(math.ceil(top))


def quasi2d_width_range(polydispersity: float) -> tuple[float, float]:
    """Range [lo, hi] [d] of the quasi-2D slab width W that holds one layer of grains of diameters (1 +- p) d.

    The slab spreads each grain's volume over the width W: phi(z) = sum_i pi c_i^2/4 / (L W) with c_i the chord
    of grain i at height z. Chords of touching grains do not overlap (sum c_i <= L) and c_i <= d_max = 1 + p, so
    phi(z) <= pi d_max/(4 W): W >= lo = pi (1 + p)/4 keeps phi <= 1 everywhere (equality for a row of the largest
    grains side by side, the fluid solver clips 1 - phi at mixing_length.PHI_FLOOR). A slab wider than the
    largest grain, hi = 1 + p, holds space no grain reaches and room for a second layer: that is a 3d bed.
    """
    d_max = 1.0 + polydispersity
    return math.pi * d_max / 4.0, d_max


class SceneError(ValueError):
    """An invalid scene: the (one-line) message names the key, the allowed range and the fix."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


# --------------------------------------------------------------------------------------------------------
# Helpers: value formatting, type coercion, unknown keys
# --------------------------------------------------------------------------------------------------------
def _fmt(value: Any) -> str:
    """A value as it would be written in TOML (for messages)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if value is None:
        return "(absent)"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _err(key: str, value: Any, message: str) -> SceneError:
    return SceneError(f"{key} = {_fmt(value)}: {message}")


def _suggest(word: str, candidates: Iterable[str]) -> str | None:
    candidates = list(candidates)
    lower = {c.lower(): c for c in candidates}
    if word.lower() in lower:
        return lower[word.lower()]
    match = difflib.get_close_matches(word, candidates, n=1, cutoff=0.6)
    if not match:
        match = difflib.get_close_matches(word.lower(), list(lower), n=1, cutoff=0.6)
        match = [lower[m] for m in match]
    return match[0] if match else None


def _unknown(prefix: str, key: str, valid: Iterable[str], what: str = "key") -> SceneError:
    valid = sorted(valid)
    full = f"{prefix}.{key}" if prefix else key
    hint = _suggest(key, valid)
    tip = f"; did you mean {prefix + '.' if prefix else ''}{hint}?" if hint else ""
    return SceneError(f"unknown {what} {full}{tip} (valid: {', '.join(valid)})")


_TYPE_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _hint_args(hint: Any) -> tuple:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _coerce(key: str, value: Any, hint: Any) -> Any:
    """Convert a TOML/Python value to the field's annotated type or raise a SceneError naming ``key``."""
    args = _hint_args(hint)
    allowed = [a for a in args if a is not type(None)]
    if value is None:
        if type(None) in args:
            return None
        raise SceneError(f"{key} is missing: it must be {' or '.join(_TYPE_WORDS.get(a, str(a)) for a in allowed)}")
    section_types = [a for a in allowed if isinstance(a, type) and issubclass(a, _Section)]
    if section_types:
        cls = section_types[0]
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return _build(cls, value, key)
        raise _err(key, value, f"must be a table ([{key}])")
    words = " or ".join(_TYPE_WORDS.get(a, str(a)) for a in allowed)
    if isinstance(value, bool):
        if bool in allowed:
            return value
    elif isinstance(value, str):
        if str in allowed:
            return value
    elif isinstance(value, numbers.Integral):
        if int in allowed:
            return int(value)
        if float in allowed:
            return float(value)
    elif isinstance(value, numbers.Real):
        v = float(value)
        if float in allowed:
            if not math.isfinite(v):
                raise _err(key, value, "must be a finite number")
            return v
        if int in allowed and math.isfinite(v) and v.is_integer():
            return int(v)
    raise _err(key, value, f"must be {words}")


def _hints(cls: type) -> dict[str, Any]:
    cache = cls.__dict__.get("_hint_cache")
    if cache is None:
        cache = typing.get_type_hints(cls)
        setattr(cls, "_hint_cache", cache)
    return cache


def _field_names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _build(cls: type, mapping: Mapping, prefix: str):
    """Construct a section from a mapping, rejecting unknown keys (with a suggestion)."""
    if not isinstance(mapping, Mapping):
        raise _err(prefix, mapping, f"must be a table ([{prefix}])")
    names = _field_names(cls)
    for key in mapping:
        if key not in names:
            raise _unknown(prefix, str(key), names)
    for f in dataclasses.fields(cls):
        if (f.name not in mapping and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING):
            raise SceneError(f"{prefix}.{f.name} is missing: it is required")
    return cls(**dict(mapping))


def _range(key: str, value: float, lo: float | None = None, hi: float | None = None, *,
           lo_open: bool = False, hi_open: bool = False, meaning: str = "", fix: str = "") -> None:
    ok = True
    if lo is not None:
        ok &= value > lo if lo_open else value >= lo
    if hi is not None:
        ok &= value < hi if hi_open else value <= hi
    if ok:
        return
    if lo is not None and hi is not None:
        rng = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        rng = f"{'>' if lo_open else '>='} {lo:g}"
    else:
        rng = f"{'<' if hi_open else '<='} {hi:g}"
    text = f"{meaning} must be {rng}" if meaning else f"must be {rng}"
    if fix:
        text += f" ({fix})"
    raise _err(key, value, text)


def _choice(key: str, value: Any, choices: Iterable[Any], meaning: str = "") -> None:
    choices = list(choices)
    if any(value == c and type(value) is type(c) for c in choices):
        return
    listed = " | ".join(_fmt(c) for c in choices)
    tip = ""
    if isinstance(value, str):
        hint = _suggest(value, [c for c in choices if isinstance(c, str)])
        if hint is not None:
            tip = f"; did you mean {_fmt(hint)}?"
    raise _err(key, value, f"{meaning + ' ' if meaning else ''}must be one of {listed}{tip}")


class _Section:
    """Base of the scene sections: coerce annotated types, then run ``_validate``."""

    _name: ClassVar[str] = ""

    def __post_init__(self):
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            new = _coerce(self._key(f.name), value, hints[f.name])
            if new is not value:
                object.__setattr__(self, f.name, new)
        self._validate()

    def _key(self, name: str) -> str:
        return f"{self._name}.{name}"

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def _validate(self) -> None:  # pragma: no cover - overridden
        pass

    def to_dict(self) -> dict[str, Any]:
        """The section as a plain dict (nested sections as dicts; ``None`` values kept)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Section) else v
        return out


# --------------------------------------------------------------------------------------------------------
# [physics]
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Physics(_Section):
    """Dimensionless control parameters and grain/fluid interaction constants (internal units).

    ``slope_deg`` > 0 tilts the bed so that gravity pulls grains and fluid towards +x (downhill flow).
    """

    _name: ClassVar[str] = "physics"

    s: float  # [-] density ratio rho_p/rho_f, > 1
    Ga: float  # [-] Galileo number sqrt(s g~ d^3)/nu, > 0
    Theta: float  # [-] Shields number tau/(rho_p g~ d), >= 0
    slope_deg: float = 0.0  # [deg] bed slope alpha, in (-30, 30)
    restitution: float = C.DEFAULT_RESTITUTION  # [-] normal restitution of a binary collision, (0, 1]
    friction: float = C.DEFAULT_FRICTION  # [-] Coulomb friction mu_c, >= 0
    polydispersity: float = C.DEFAULT_POLYDISPERSITY  # [-] relative half-width of uniform d distribution
    drag_c_inf: float = C.DRAG_C_INF  # [-] C_inf of the drag law
    drag_re_c: float = C.DRAG_RE_C  # [-] Re_c of the drag law
    added_mass: str | bool = "auto"  # "auto" | true | false

    def _validate(self) -> None:
        k = self._key
        _range(k("s"), self.s, 1.0, lo_open=True, meaning="the density ratio rho_p/rho_f",
               fix="grains heavier than the fluid")
        _range(k("Ga"), self.Ga, 0.0, lo_open=True, meaning="the Galileo number sqrt(s g~ d^3)/nu",
               fix="a viscous fluid has small Ga, e.g. 5 for aeolian, 50 for fluvial")
        _range(k("Theta"), self.Theta, 0.0, meaning="the Shields number tau/(rho_p g~ d)",
               fix="0 = no fluid shear")
        _range(k("slope_deg"), self.slope_deg, -30.0, 30.0, lo_open=True, hi_open=True,
               meaning="the bed slope in degrees", fix="steeper beds exceed the angle of repose")
        _range(k("restitution"), self.restitution, 0.0, 1.0, lo_open=True,
               meaning="the normal restitution coefficient", fix="1 = elastic; the paper uses 0.9")
        _range(k("friction"), self.friction, 0.0, meaning="the Coulomb friction coefficient",
               fix="the paper uses 0.5")
        _range(k("polydispersity"), self.polydispersity, 0.0, 0.5, hi_open=True,
               meaning="the relative half-width of the uniform diameter distribution",
               fix="0 = monodisperse; default 0.2")
        _range(k("drag_c_inf"), self.drag_c_inf, 0.0, lo_open=True, meaning="the drag constant C_inf",
               fix="0.5 for spheres, about 1 for natural grains")
        _range(k("drag_re_c"), self.drag_re_c, 0.0, meaning="the drag constant Re_c", fix="default 24")
        _choice(k("added_mass"), self.added_mass, ["auto", True, False], meaning="added mass")

    # --- derived values (internal units) ---
    @property
    def rho_f(self) -> float:
        """Fluid density [rho_p]."""
        return 1.0 / self.s

    @property
    def nu(self) -> float:
        """Kinematic viscosity [sqrt(g~ d^3)]."""
        return math.sqrt(self.s) / self.Ga

    @property
    def tau(self) -> float:
        """Fluid shear stress far above the bed [rho_p g~ d]."""
        return self.Theta

    @property
    def u_star(self) -> float:
        """Shear velocity sqrt(tau/rho_f) [sqrt(g~ d)]."""
        return math.sqrt(self.s * self.Theta)

    @property
    def gravity_full(self) -> float:
        """Full gravity g = s/(s - 1) [g~]."""
        return self.s / (self.s - 1.0)

    @property
    def slope_rad(self) -> float:
        return math.radians(self.slope_deg)

    @property
    def added_mass_enabled(self) -> bool:
        """Added mass on: true/false as given; "auto" = on when s < constants.ADDED_MASS_AUTO_MAX_S."""
        if self.added_mass == "auto":
            return self.s < C.ADDED_MASS_AUTO_MAX_S
        return bool(self.added_mass)

    @property
    def added_mass_ratio(self) -> float:
        """C_a rho_f/rho_p when added mass is on, else 0 (the ``added_mass_ratio`` of ParticleState)."""
        return C.ADDED_MASS_COEFFICIENT / self.s if self.added_mass_enabled else 0.0

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """Gravity plus buoyancy per unit grain mass [g~]: (g sin a, 0, -g~ cos a).

        Buoyancy has no streamwise part (paper supplement Eq. S16b), so the streamwise component carries the
        full gravity g = s/(s - 1) and the vertical one the reduced gravity g~ = 1.
        """
        a = self.slope_rad
        return (self.gravity_full * math.sin(a), 0.0, -math.cos(a))


# --------------------------------------------------------------------------------------------------------
# [domain]
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Domain(_Section):
    """Periodic box (x, and y in 3d), bed size, reflective top wall. Lengths in d.

    Grain count: ``n_particles`` if given, else from ``bed_layers`` (default 8.5):
      - quasi2d: N = round(bed_layers * length), one layer being a row of ``length`` grains (a row of disks of
        diameter d at the 2D random-close area fraction 0.82 is pi/(4*0.82) ~ 0.96 d thick, so the bed is
        about ``bed_layers`` d high); the paper's 1181 d slab with 8.5 layers gives ~1.0e4 grains;
      - 3d: N = round(bed_layers * length * width * 0.6 / (pi/6)), i.e. the solid volume of a bed
        ``bed_layers`` d thick at packing fraction 0.6.
    """

    _name: ClassVar[str] = "domain"

    dims: str = "quasi2d"  # "quasi2d" (centres in the x-z plane, spin about y) | "3d"
    length: float = 100.0  # [d] periodic length in x
    width: float = 1.0  # [d] quasi2d: slab width of the averaging area; 3d: periodic width (>= 2)
    bed_layers: float | None = None  # [d] bed thickness in layers (default 8.5 when n_particles is absent)
    n_particles: int | None = None  # [-] number of grains (alternative to bed_layers)
    height: float | str = "auto"  # [d] reflective top wall, or "auto" (the scene's ballistic bound, Scene)

    def _validate(self) -> None:
        k = self._key
        _choice(k("dims"), self.dims, ["quasi2d", "3d"])
        _range(k("length"), self.length, 5.0, meaning="the periodic length in d",
               fix="the box must hold several grains; the paper uses 1181")
        _range(k("width"), self.width, 0.0, lo_open=True, meaning="the width in d")
        if self.dims == "3d":
            _range(k("width"), self.width, 2.0, meaning="in 3d the periodic width in d",
                   fix="set domain.width >= 2, e.g. 10")
        if self.bed_layers is not None and self.n_particles is not None:
            raise SceneError(f"{k('bed_layers')} and {k('n_particles')} are both given: give at most one "
                             f"(bed_layers = bed thickness in grain layers, n_particles = grain count)")
        if self.n_particles is None and self.bed_layers is None:
            self._set("bed_layers", DEFAULT_BED_LAYERS)
        if self.bed_layers is not None:
            _range(k("bed_layers"), self.bed_layers, 0.0, lo_open=True, meaning="the bed thickness in layers",
                   fix="the paper uses about 8.5")
        if self.n_particles is not None:
            _range(k("n_particles"), self.n_particles, 0, lo_open=True, meaning="the grain count")
        # at least one mobile grain above the glued bottom layer (bed.settle has nothing to pour otherwise)
        n_glued = self.n_glued
        if self.n_particles is not None:
            _range(k("n_particles"), self.n_particles, n_glued + 1,
                   meaning=f"the grain count (the glued bottom layer takes {n_glued} grains)",
                   fix="at least one mobile grain above it")
        elif self.n_particles_resolved <= n_glued:
            # N = round(bed_layers * grains per layer) > n_glued  <=>  bed_layers > (n_glued + 1/2)/per layer
            _range(k("bed_layers"), self.bed_layers, (n_glued + 0.5) / self._grains_per_layer, lo_open=True,
                   meaning=f"the bed thickness in layers (the glued bottom layer takes {n_glued} of the "
                           f"{self.n_particles_resolved} grains)",
                   fix="at least one mobile grain above it; or give domain.n_particles")
        if isinstance(self.height, str):
            if self.height != "auto":
                raise _err(k("height"), self.height, 'must be "auto" or a number [d] (the reflective top wall)')
            return  # resolved by Scene (auto_domain_height needs u*)
        _range(k("height"), self.height, self.bed_height_estimate + MIN_HEADROOM,
               meaning=f"the top wall height in d (bed height estimate {self.bed_height_estimate:.4g} d "
                       f"+ {MIN_HEADROOM:g} d headroom)",
               fix="raise domain.height, or lower domain.bed_layers / domain.n_particles")

    @property
    def area(self) -> float:
        """Bed area Delta = length * width [d^2] (the averaging area of Q and M)."""
        return self.length * self.width

    @property
    def _grains_per_layer(self) -> float:
        """Grains per layer of ``bed_layers`` (class docstring): length (quasi2d), 0.6 area/(pi/6) (3d)."""
        if self.dims == "quasi2d":
            return self.length
        return self.area * BED_PACKING_FRACTION_3D / (math.pi / 6.0)

    @property
    def n_particles_resolved(self) -> int:
        """The grain count: ``n_particles``, else from ``bed_layers`` (class docstring)."""
        if self.n_particles is not None:
            return int(self.n_particles)
        return max(1, round(self.bed_layers * self._grains_per_layer))

    @property
    def n_glued(self) -> int:
        """Grains of the glued bottom layer (``glued_layer_shape``), part of ``n_particles_resolved``."""
        n_x, n_y = glued_layer_shape(self.length, self.width, self.dims)
        return n_x * n_y

    @property
    def bed_height_estimate(self) -> float:
        """Estimated settled bed top [d]: the bed thickness in layers + 1."""
        if self.n_particles is None:
            layers = self.bed_layers
        elif self.dims == "quasi2d":
            layers = self.n_particles / self.length
        else:
            layers = self.n_particles * (math.pi / 6.0) / (BED_PACKING_FRACTION_3D * self.area)
        return layers + 1.0

    @property
    def periodic_width(self) -> float:
        """The y period [d]: ``width`` in 3d, 0 (no periodicity) in quasi2d (``state.Box`` convention)."""
        return self.width if self.dims == "3d" else 0.0


# --------------------------------------------------------------------------------------------------------
# [numerics]
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Numerics(_Section):
    """Contact stiffness, time step and performance knobs."""

    _name: ClassVar[str] = "numerics"

    stiffness: float | str = "auto"  # [rho_p g~ d^2] normal spring k_n, or "auto" (see resolved_stiffness)
    dt: float | str = "auto"  # [sqrt(d/g~)] or "auto"
    dt_fraction: float = C.DEFAULT_DT_FRACTION  # [-] auto dt = fraction * t_c(smallest pair)
    skin: float = DEFAULT_SKIN  # [d] Verlet skin
    threads: int = 1  # 1 = serial kernels (fastest for small beds); > 1 = parallel kernels; 0 = all cores
    tangential_stiffness_ratio: float = C.TANGENTIAL_STIFFNESS_RATIO  # [-] k_t/k_n

    def _validate(self) -> None:
        k = self._key
        if isinstance(self.stiffness, str):
            if self.stiffness != "auto":
                raise _err(k("stiffness"), self.stiffness, 'must be "auto" or a positive number [rho_p g~ d^2]')
        else:
            _range(k("stiffness"), self.stiffness, 0.0, lo_open=True,
                   meaning="the normal contact stiffness k_n [rho_p g~ d^2]",
                   fix=f'model_notes value 5000 pi/6 = {C.DEFAULT_STIFFNESS:.6g}, or "auto"')
        if isinstance(self.dt, str):
            if self.dt != "auto":
                raise _err(k("dt"), self.dt, 'must be "auto" or a positive number [sqrt(d/g~)]')
        else:
            _range(k("dt"), self.dt, 0.0, lo_open=True, meaning="the time step [sqrt(d/g~)]",
                   fix='or use dt = "auto"')
        _range(k("dt_fraction"), self.dt_fraction, 0.0, 0.5, lo_open=True,
               meaning="the time step as a fraction of the contact time", fix="default 0.05")
        _range(k("skin"), self.skin, 0.0, 2.0, lo_open=True, meaning="the neighbour-list skin [d]",
               fix="default 0.3")
        _range(k("threads"), self.threads, 0, meaning="the thread count", fix="1 = serial, 0 = all cores")
        _range(k("tangential_stiffness_ratio"), self.tangential_stiffness_ratio, 0.0, 1.0, lo_open=True,
               meaning="k_t/k_n", fix="default 2/7")

    def resolved_stiffness(self, physics: Physics) -> float:
        """k_n [rho_p g~ d^2]: explicit, or "auto" = max(model_notes 5000 m g~/d, overlap-limited value).

        The overlap-limited value keeps a head-on impact of the largest grain at 2 u* below 4 % d
        (constants.AUTO_STIFFNESS_*); it exceeds the model_notes value only when u* > ~0.8 sqrt(g~ d).
        """
        if self.stiffness != "auto":
            return float(self.stiffness)
        return max(C.DEFAULT_STIFFNESS, _timestep.overlap_limited_stiffness(
            C.AUTO_STIFFNESS_IMPACT_SPEED * physics.u_star, physics.polydispersity, C.AUTO_STIFFNESS_OVERLAP))

    def stability_limits(self, physics: Physics) -> dict[str, float]:
        """Largest stable dt [sqrt(d/g~)] of the normal and of the tangential spring of the stiffest contact
        (two of the smallest grains); the tangential one with and without added mass, whichever is smaller."""
        k_n = self.resolved_stiffness(physics)
        m_ij = _timestep.smallest_pair_mass(physics.polydispersity)
        k_t = k_n * self.tangential_stiffness_ratio
        return {"normal": _timestep.stability_limit(k_n, physics.restitution, m_ij),
                "tangential": min(_timestep.tangential_stability_limit(k_t, physics.restitution, m_ij, c)
                                  for c in (0.0, physics.added_mass_ratio))}

    def stability_limit(self, physics: Physics) -> float:
        """Largest stable dt [sqrt(d/g~)] of the stiffest contact: the smaller of ``stability_limits``."""
        return min(self.stability_limits(physics).values())

    def resolved_dt(self, physics: Physics) -> float:
        """The DEM time step [sqrt(d/g~)]: explicit, or dt_fraction * contact time of the smallest pair."""
        if self.dt == "auto":
            return _timestep.auto_timestep(self.resolved_stiffness(physics), physics.restitution,
                                           physics.polydispersity,
                                           self.dt_fraction)
        return float(self.dt)


# --------------------------------------------------------------------------------------------------------
# [run]
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class RunControl(_Section):
    """Duration, seed, output schedule and stopping rules. Times in sqrt(d/g~) unless stated."""

    _name: ClassVar[str] = "run"

    duration: float = 100.0  # [sqrt(d/g~)]
    seed: int = 1
    timeseries_interval: float = 0.05  # [sqrt(d/g~)]
    snapshot_interval: float = 5.0  # [sqrt(d/g~)], 0 = never
    vtk_interval: float = 5.0  # [sqrt(d/g~)], 0 = never
    fluid_output_interval: float = 1.0  # [sqrt(d/g~)], 0 = never
    checkpoint_interval: float = 600.0  # [s wall clock], 0 = only at exit
    target_rel_error: float | None = None  # stop when SE(Q)/mean(Q) < this after steady state
    settle: bool = True  # prepare and cache a settled bed
    bed_cache: str = ""  # "" = ~/.cache/demcouple/beds
    max_wall_time: float = 0.0  # [s wall clock], 0 = no limit
    profile_every: int = 5  # [DEM steps] between samples of /profiles_onthefly (diagnostics/box_profiles.py), 0 = off
    profile_interval: float = 1.0  # [sqrt(d/g~)] rows of /profiles_onthefly (interval means), 0 = off
    profile_dz: float = 0.05  # [d] box height from the bottom wall to the bed estimate + profile_fine_height
    profile_fine_height: float = 5.0  # [d] above domain.bed_height_estimate kept at profile_dz
    profile_stretch: float = 1.2  # [-] growth of the box height per box above the fine region

    def _validate(self) -> None:
        k = self._key
        _range(k("profile_every"), self.profile_every, 0, meaning="the DEM steps between profile samples",
               fix="0 = no on-the-fly profiles")
        _range(k("profile_interval"), self.profile_interval, 0.0,
               meaning="the on-the-fly profile output interval [sqrt(d/g~)]", fix="0 = never")
        _range(k("profile_dz"), self.profile_dz, 0.0, 1.0, lo_open=True, meaning="the profile box height [d]",
               fix="default 0.05")
        _range(k("profile_fine_height"), self.profile_fine_height, 0.0,
               meaning="the height above the bed estimate with boxes of profile_dz [d]", fix="default 5")
        _range(k("profile_stretch"), self.profile_stretch, 1.0, 2.0,
               meaning="the growth of the profile box height above the fine region", fix="default 1.2")
        _range(k("duration"), self.duration, 0.0, lo_open=True, meaning="the simulated time [sqrt(d/g~)]")
        _range(k("seed"), self.seed, 0, 2**63 - 1, meaning="the random seed")
        _range(k("timeseries_interval"), self.timeseries_interval, 0.0, lo_open=True,
               meaning="the time-series sampling interval [sqrt(d/g~)]", fix="default 0.05")
        for name in ("snapshot_interval", "vtk_interval", "fluid_output_interval"):
            _range(k(name), getattr(self, name), 0.0, meaning="the output interval [sqrt(d/g~)]",
                   fix="0 = never")
        _range(k("checkpoint_interval"), self.checkpoint_interval, 0.0,
               meaning="the checkpoint interval [wall-clock s]", fix="0 = only at exit")
        if self.target_rel_error is not None:
            _range(k("target_rel_error"), self.target_rel_error, 0.0, 1.0, lo_open=True, hi_open=True,
                   meaning="the target relative standard error of Q",
                   fix="omit the key to run for the full duration")
        _range(k("max_wall_time"), self.max_wall_time, 0.0, meaning="the wall-clock limit [s]",
               fix="0 = no limit")

    @property
    def bed_cache_path(self) -> Path:
        """The settled-bed cache directory (``~`` expanded; "" = ~/.cache/demcouple/beds)."""
        return Path(os.path.expanduser(self.bed_cache or DEFAULT_BED_CACHE))


# --------------------------------------------------------------------------------------------------------
# [fluid], [fluid.openfoam]
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class OpenFOAMOptions(_Section):
    """Options of the OpenFOAM backend (``fluid.backend = "openfoam"``); ignored otherwise."""

    _name: ClassVar[str] = "fluid.openfoam"

    dims: int = 1  # 1 = column, 2 = x-z plane
    n_cells: int = 100  # vertical cells
    nx: int = 20  # streamwise columns (dims = 2)
    timeout_s: float = 120.0  # [s wall clock] per solver call
    closure: str = "duran"  # "duran" | "smagorinsky"
    max_iterations: int = 6000  # SIMPLE iterations per run (2000 left ~2 % tau unbalanced in a real 2D bed)
    residual: float = 1e-7
    picard_max: int = 30  # Picard iterations (OpenFOAM runs) per fluid solve, at most
    picard_tolerance: float = 1e-7  # [u*] the Picard loop stops when max|du| < picard_tolerance u*
    predictor: str = "newton"  # "newton" (start from the built-in Newton column) | "picard"
    keep_time_dirs: bool = False
    closure_filter: int = 0  # dims = 2: columns the closure averages over (0 = all: the x-mean; 1 = per column)
    bed_profile: str = ""  # "" = flat | "bump" (dims = 2)
    bump_height: float = 1.0  # [d]
    bump_width: float = 20.0  # [d]

    def _validate(self) -> None:
        k = self._key
        _choice(k("dims"), self.dims, [1, 2])
        _range(k("n_cells"), self.n_cells, 1, meaning="the vertical cell count")
        _range(k("nx"), self.nx, 1, meaning="the streamwise column count")
        _range(k("timeout_s"), self.timeout_s, 0.0, lo_open=True, meaning="the solver timeout [s]")
        _choice(k("closure"), self.closure, ["duran", "smagorinsky"])
        _range(k("max_iterations"), self.max_iterations, 1, meaning="the iteration limit")
        _range(k("residual"), self.residual, 0.0, 1.0, lo_open=True, hi_open=True,
               meaning="the residual target")
        _range(k("picard_max"), self.picard_max, 1, meaning="the Picard iteration limit per fluid solve",
               fix="default 30")
        _range(k("picard_tolerance"), self.picard_tolerance, 0.0, lo_open=True,
               meaning="the Picard stopping tolerance [u*]", fix="default 1e-7")
        _choice(k("predictor"), self.predictor, ["newton", "picard"], meaning="the Picard start")
        _range(k("closure_filter"), self.closure_filter, 0, meaning="the closure filter width in columns")
        _choice(k("bed_profile"), self.bed_profile, ["", "bump"], meaning='the bed profile ("" = flat)')
        if self.bed_profile and self.dims != 2:
            raise _err(k("bed_profile"), self.bed_profile,
                       "a non-flat bed profile needs fluid.openfoam.dims = 2")
        _range(k("bump_height"), self.bump_height, 0.0, meaning="the bump height [d]")
        _range(k("bump_width"), self.bump_width, 0.0, lo_open=True, meaning="the bump width [d]")


@dataclass(frozen=True, kw_only=True)
class Fluid(_Section):
    """Fluid backend, coupling interval and the nonuniform vertical grid (lengths in d).

    ``grid_top`` defaults to ``domain.height`` (filled in by ``Scene``).
    """

    _name: ClassVar[str] = "fluid"

    backend: str = "builtin"  # "builtin" | "openfoam" | "none" (vacuum: no fluid forces)
    coupling_interval: int = 20  # [DEM steps] between fluid solves
    grid_dz: float = 0.05  # [d] finest spacing
    grid_fine_height: float = 10.0  # [d] above the estimated bed top kept at grid_dz
    grid_stretch: float = 1.03  # [-] geometric stretch above the fine region
    grid_top: float | None = None  # [d] top of the fluid column, default domain.height
    kappa: float = C.KAPPA  # [-] von Karman constant
    R_c: float = C.MIXING_LENGTH_RC  # [-] mixing-length damping constant (Eq. S3)
    tolerance: float = 1e-8  # [-] relative residual of the nonlinear column solve
    max_iterations: int = 200  # nonlinear iterations of the column solve
    openfoam: OpenFOAMOptions = field(default_factory=OpenFOAMOptions)

    def _validate(self) -> None:
        k = self._key
        _choice(k("backend"), self.backend, ["builtin", "openfoam", "none"])
        _range(k("coupling_interval"), self.coupling_interval, 1, meaning="the coupling interval [DEM steps]")
        _range(k("grid_dz"), self.grid_dz, 0.0, 0.2, lo_open=True, meaning="the finest grid spacing [d]",
               fix="default 0.05")
        _range(k("grid_fine_height"), self.grid_fine_height, 0.0,
               meaning="the height of the fine region above the bed [d]")
        _range(k("grid_stretch"), self.grid_stretch, 1.0, 1.2, meaning="the grid stretch factor",
               fix="1 = uniform")
        if self.grid_top is not None:
            _range(k("grid_top"), self.grid_top, 0.0, lo_open=True, meaning="the top of the fluid column [d]")
        _range(k("kappa"), self.kappa, 0.0, lo_open=True, meaning="the von Karman constant", fix="default 0.4")
        _range(k("R_c"), self.R_c, 0.0, lo_open=True, meaning="the mixing-length constant R_c",
               fix="default 7")
        _range(k("tolerance"), self.tolerance, 0.0, 1.0, lo_open=True, hi_open=True,
               meaning="the solver tolerance")
        _range(k("max_iterations"), self.max_iterations, 1, meaning="the iteration limit")

    @property
    def enabled(self) -> bool:
        """False for ``backend = "none"`` (vacuum: no drag, no buoyancy change, no added mass)."""
        return self.backend != "none"


# --------------------------------------------------------------------------------------------------------
# [material]
# --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Material(_Section):
    """SI inputs converted to (s, Ga, Theta) by ``demcouple.material``.

    ``preset`` fills rho_f, nu, gravity and a typical rho_p; explicit keys override it. Give exactly one of
    ``u_star`` and ``Theta``. After construction every physical field is filled in (the preset name is kept).
    """

    _name: ClassVar[str] = "material"

    preset: str | None = None  # one of material.PLANET_PRESETS
    diameter: float | None = None  # [m] mean grain diameter
    rho_p: float | None = None  # [kg m^-3]
    rho_f: float | None = None  # [kg m^-3]
    nu: float | None = None  # [m^2 s^-1] kinematic viscosity
    gravity: float | None = None  # [m s^-2], default standard gravity (or the preset's)
    u_star: float | None = None  # [m s^-1] shear velocity
    Theta: float | None = None  # [-] Shields number (alternative to u_star)

    def _validate(self) -> None:
        k = self._key
        if self.preset is not None:
            _choice(k("preset"), self.preset, list(_material.PLANET_PRESETS))
            for name, value in _material.PLANET_PRESETS[self.preset].items():
                if getattr(self, name) is None:
                    self._set(name, float(value))
        if self.gravity is None:
            self._set("gravity", float(C.STANDARD_GRAVITY))
        what = {"diameter": "the mean grain diameter [m]", "rho_p": "the grain density [kg m^-3]",
                "rho_f": "the fluid density [kg m^-3]", "nu": "the kinematic viscosity [m^2 s^-1]"}
        for name, meaning in what.items():
            if getattr(self, name) is None:
                tip = "" if name == "diameter" else " or a preset"
                raise SceneError(f"{k(name)} is missing: give {meaning}{tip}")
        for name in ("diameter", "rho_p", "rho_f", "nu", "gravity"):
            _range(k(name), getattr(self, name), 0.0, lo_open=True, meaning=what.get(name, "gravity [m s^-2]"))
        if self.rho_p <= self.rho_f:
            raise _err(k("rho_p"), self.rho_p, f"the grain density must exceed material.rho_f = "
                                               f"{_fmt(self.rho_f)} (grains heavier than the fluid)")
        if (self.u_star is None) == (self.Theta is None):
            raise SceneError(f"{k('u_star')} / {k('Theta')}: give exactly one of them "
                             f"(shear velocity [m s^-1] or Shields number)")
        if self.u_star is not None:
            _range(k("u_star"), self.u_star, 0.0, meaning="the shear velocity [m s^-1]")
        else:
            _range(k("Theta"), self.Theta, 0.0, meaning="the Shields number")

    def dimensionless(self) -> tuple[float, float, float]:
        """(s, Ga, Theta)."""
        return _material.dimensionless_from_si(self.diameter, self.rho_p, self.rho_f, self.nu, self.gravity,
                                               u_star=self.u_star, theta=self.Theta)

    @property
    def reduced_gravity(self) -> float:
        """g~ = (1 - rho_f/rho_p) g [m s^-2]."""
        return _material.reduced_gravity(self.rho_p, self.rho_f, self.gravity)

    @property
    def shear_velocity(self) -> float:
        """u* [m s^-1], given or from Theta."""
        if self.u_star is not None:
            return self.u_star
        return _material.u_star_from_theta(self.Theta, self.diameter, self.rho_p, self.rho_f, self.gravity)

    @property
    def time_unit(self) -> float:
        """sqrt(d/g~) [s]."""
        return _material.time_unit(self.diameter, self.rho_p, self.rho_f, self.gravity)

    @property
    def velocity_unit(self) -> float:
        """sqrt(g~ d) [m s^-1]."""
        return _material.velocity_unit(self.diameter, self.rho_p, self.rho_f, self.gravity)


# --------------------------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------------------------
_SECTIONS: dict[str, type] = {
    "physics": Physics,
    "domain": Domain,
    "numerics": Numerics,
    "run": RunControl,
    "fluid": Fluid,
    "material": Material,
}
_IGNORED_SECTIONS = ("resolved",)  # written by to_dict/to_toml for provenance, recomputed on load

# Keys added after run folders were written, with the value every older run used (issue 11: the Picard
# options of the OpenFOAM backend). ``without_later_defaults`` drops them from a ``to_dict`` where they hold
# that value, so that what identifies a trajectory (io.checkpoint.scene_fingerprint) of an old run folder is
# unchanged and ``--resume`` of it still matches its checkpoint.
LATER_KEYS: dict[tuple[str, ...], Any] = {
    ("fluid", "openfoam", "picard_max"): 30,
    ("fluid", "openfoam", "picard_tolerance"): 1e-7,
    ("fluid", "openfoam", "predictor"): "newton",
}


def without_later_defaults(d: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a scene dict (``Scene.to_dict``) without the ``LATER_KEYS`` that hold their old value."""
    out = copy.deepcopy(dict(d))
    for path, old in LATER_KEYS.items():
        node = out
        for part in path[:-1]:
            node = node.get(part) if isinstance(node, Mapping) else None
        if isinstance(node, dict) and path[-1] in node and node[path[-1]] == old \
                and type(node[path[-1]]) is type(old):
            del node[path[-1]]
    return out


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=_MATERIAL_CONSISTENCY_RTOL, abs_tol=0.0)


@dataclass(frozen=True, kw_only=True)
class Scene:
    """The whole validated scene. Holds no runtime state.

    Cross-section rules checked here: physics matches [material] when given; ``fluid.grid_top`` (default
    ``domain.height``) lies above the bed; the time step is below the stability limit of the stiffest contact.
    """

    physics: Physics
    domain: Domain = field(default_factory=Domain)
    numerics: Numerics = field(default_factory=Numerics)
    run: RunControl = field(default_factory=RunControl)
    fluid: Fluid = field(default_factory=Fluid)
    material: Material | None = None
    # True when domain.height was "auto" (then resolved here; Scene.replace recomputes it)
    height_auto: bool = field(default=False, init=False, compare=False, repr=False)

    def __post_init__(self):
        for name, cls in _SECTIONS.items():
            value = getattr(self, name)
            if value is None and name == "material":
                continue
            if isinstance(value, Mapping):
                object.__setattr__(self, name, _build(cls, value, name))
            elif not isinstance(value, cls):
                raise _err(name, value, f"must be a {cls.__name__} or a table [{name}]")
        if self.material is not None:
            derived = dict(zip(("s", "Ga", "Theta"), self.material.dimensionless()))
            for name, value in derived.items():
                given = getattr(self.physics, name)
                if not _close(given, value):
                    raise _err(f"physics.{name}", given,
                               f"disagrees with {value!r} computed from [material]; remove physics.s, Ga and "
                               f"Theta when [material] is given (they are computed from it)")
        if self.domain.height == "auto":
            height = auto_domain_height(self.physics, self.domain)
            object.__setattr__(self, "domain", dataclasses.replace(self.domain, height=height))
            object.__setattr__(self, "height_auto", True)
        self._check_periods_and_slab()
        if not self.run.settle:  # the run starts from the poured lattice (bed.pour): it must fit under the top
            dm = self.domain
            top = poured_lattice_top(dm.length, dm.width, dm.dims, self.physics.polydispersity,
                                     dm.n_particles_resolved - dm.n_glued)
            _range("domain.height", dm.height, top + MIN_HEADROOM,
                   meaning=f"with run.settle = false the top wall height in d (the poured lattice reaches {top:.4g} d "
                           f"+ {MIN_HEADROOM:g} d headroom)",
                   fix="raise domain.height or omit it, or settle the bed (run.settle = true)")
        if self.fluid.grid_top is None:
            object.__setattr__(self, "fluid", dataclasses.replace(self.fluid, grid_top=float(self.domain.height)))
        bed = self.domain.bed_height_estimate
        _range("fluid.grid_top", self.fluid.grid_top, bed, lo_open=True,
               meaning=f"the top of the fluid column [d] (bed height estimate {bed:.4g} d)",
               fix="raise fluid.grid_top, or omit it to use domain.height")
        limits = self.numerics.stability_limits(self.physics)
        mode = min(limits, key=limits.get)
        limit = limits[mode]
        which = (f"{mode} spring, k_t/k_n = {self.numerics.tangential_stiffness_ratio:.4g}" if mode == "tangential"
                 else "normal spring")
        dt = self.dt
        if dt >= limit:
            if self.numerics.dt == "auto":
                raise _err("numerics.dt_fraction", self.numerics.dt_fraction,
                           f"gives dt = {dt:.4g}, which exceeds the stability limit {limit:.4g} of the stiffest "
                           f"contact ({which}); lower numerics.dt_fraction (default {C.DEFAULT_DT_FRACTION:g})")
            raise _err("numerics.dt", self.numerics.dt,
                       f"exceeds the stability limit {limit:.4g} of the stiffest contact ({which}); use dt <= "
                       f"{0.5 * limit:.3g} (half the limit) or dt = \"auto\"")

    def _check_periods_and_slab(self) -> None:
        """Every periodic length holds two contact distances; a quasi-2D slab holds one grain layer."""
        dm, p = self.domain, self.physics.polydispersity
        d_max = 1.0 + p
        periods = [("length", dm.length)] + ([("width", dm.width)] if dm.dims == "3d" else [])
        for name, value in periods:
            _range(f"domain.{name}", value, PERIODS_PER_CONTACT_DISTANCE * d_max,
                   meaning=f"the periodic {name} in d",
                   fix=f"the contacts see one periodic image only, so each period must be at least twice the "
                       f"largest contact distance 1 + physics.polydispersity = {d_max:g} d")
        if dm.dims == "quasi2d":
            lo, hi = quasi2d_width_range(p)
            _range("domain.width", dm.width, lo, hi,
                   meaning=f"the quasi-2D slab width in d for physics.polydispersity = {p:g}",
                   fix="the slab holds one grain layer: below pi (1 + p)/4 a row of the largest grains fills a "
                       "slice beyond phi = 1, above 1 + p it is wider than any grain (use dims = \"3d\"); "
                       "the paper uses 1")

    # --- derived ---
    @property
    def dt(self) -> float:
        """The DEM time step [sqrt(d/g~)] (``numerics.dt`` or the automatic one)."""
        return self.numerics.resolved_dt(self.physics)

    @property
    def stiffness(self) -> float:
        """The normal contact stiffness k_n [rho_p g~ d^2] (``numerics.stiffness`` or the automatic one)."""
        return self.numerics.resolved_stiffness(self.physics)

    @property
    def stability_limit(self) -> float:
        """Largest stable dt [sqrt(d/g~)] of the stiffest contact."""
        return self.numerics.stability_limit(self.physics)

    @property
    def added_mass_enabled(self) -> bool:
        """Added mass acts in this run: ``physics.added_mass_enabled`` and a fluid (``fluid.backend = "none"``
        is vacuum: no drag, no added mass)."""
        return self.physics.added_mass_enabled and self.fluid.enabled

    @property
    def added_mass_ratio(self) -> float:
        """C_a rho_f/rho_p of this run (0 without added mass or without fluid): the ``added_mass_ratio`` of
        ParticleState and of the every-step added-mass force."""
        return self.physics.added_mass_ratio if self.added_mass_enabled else 0.0

    @property
    def top_wall_bound(self) -> float:
        """``ballistic_top_height`` of this scene [d]: a top wall below it may be reached (``height_warning``)."""
        return ballistic_top_height(self.physics, self.domain)

    def height_warning(self) -> str | None:
        """One line when an explicit ``domain.height`` lies below ``top_wall_bound`` (logged in run.log), else None."""
        if self.domain.height >= self.top_wall_bound:
            return None
        return (f"domain.height = {self.domain.height:g} d is below the ballistic bound {self.top_wall_bound:.0f} d "
                f"of this scene (bed estimate + {C.AUTO_HEIGHT_MARGIN:g} x {C.TOP_RISE_PER_U_STAR_SQUARED:g} u*^2, "
                f"u* = {self.physics.u_star:.3g}): grains may reach the top wall, and summary.json then says "
                f"clean = false; omit domain.height (or set \"auto\") for {auto_domain_height(self.physics, self.domain):g} d")

    def resolved(self) -> dict[str, Any]:
        """Derived values written under ``resolved`` by :meth:`to_dict` (ignored when loading)."""
        p, dm = self.physics, self.domain
        out: dict[str, Any] = {
            "dt": self.dt,
            "stiffness": self.stiffness,
            "stability_limit": self.stability_limit,
            "stability_limit_normal": self.numerics.stability_limits(p)["normal"],
            "stability_limit_tangential": self.numerics.stability_limits(p)["tangential"],
            "n_particles": dm.n_particles_resolved,
            "bed_height_estimate": dm.bed_height_estimate,
            "height_auto": self.height_auto,
            "height_ballistic_bound": self.top_wall_bound,
            "area": dm.area,
            "rho_f": p.rho_f,
            "nu": p.nu,
            "u_star": p.u_star,
            "gravity_full": p.gravity_full,
            "added_mass_enabled": self.added_mass_enabled,
            "n_steps": int(math.ceil(self.run.duration / self.dt - 1e-9)),
        }
        if self.material is not None:
            m = self.material
            out.update({"time_unit_s": m.time_unit, "velocity_unit_m_per_s": m.velocity_unit,
                        "diameter_m": m.diameter, "u_star_m_per_s": m.shear_velocity})
        return out

    def to_dict(self) -> dict[str, Any]:
        """Fully resolved, JSON-serialisable dict (absent optional keys are ``None``).

        Includes a ``resolved`` table (dt, n_particles, ...) that ``scene_from_dict`` ignores.
        """
        out: dict[str, Any] = {name: getattr(self, name).to_dict() for name in _SECTIONS if name != "material"}
        if self.material is not None:
            out["material"] = self.material.to_dict()
        out["resolved"] = self.resolved()
        return out

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def to_toml(self) -> str:
        """TOML text of :meth:`to_dict` (``None`` values omitted); loads back to an equal Scene."""
        lines = ["# demcouple scene, fully resolved. The [resolved] table is informational: it is",
                 "# recomputed, not read, when this file is loaded.", ""]
        _toml_table(lines, "", self.to_dict())
        return "\n".join(lines).rstrip("\n") + "\n"

    def replace(self, **section_overrides) -> "Scene":
        """A new, re-validated Scene with some sections replaced.

        Each value is a section object, or a mapping of field overrides applied to the current section
        (``scene.replace(physics={"Theta": 0.1})``); ``material=None`` removes [material]. Conveniences:
        overriding one of domain.bed_layers / domain.n_particles clears the other; overriding [material]
        recomputes physics.s, Ga, Theta; a ``fluid.grid_top`` equal to the old ``domain.height`` follows a
        new domain height.
        """
        kwargs = {name: getattr(self, name) for name in _SECTIONS}
        for name, value in section_overrides.items():
            if name not in _SECTIONS:
                raise _unknown("", name, _SECTIONS, what="section")
            if isinstance(value, Mapping):
                current = kwargs[name]
                if current is None:
                    value = _build(_SECTIONS[name], value, name)
                else:
                    for key in value:
                        if key not in _field_names(_SECTIONS[name]):
                            raise _unknown(name, str(key), _field_names(_SECTIONS[name]))
                    changes = dict(value)
                    if name == "domain":
                        if "n_particles" in changes and "bed_layers" not in changes:
                            changes["bed_layers"] = None
                        if "bed_layers" in changes and "n_particles" not in changes:
                            changes["n_particles"] = None
                    if name == "material":
                        if "u_star" in changes and "Theta" not in changes:
                            changes["Theta"] = None
                        if "Theta" in changes and "u_star" not in changes:
                            changes["u_star"] = None
                    value = dataclasses.replace(current, **changes)
            kwargs[name] = value
        if "material" in section_overrides and kwargs["material"] is not None and "physics" not in section_overrides:
            mat = kwargs["material"]
            if isinstance(mat, Mapping):
                mat = _build(Material, mat, "material")
            s, ga, th = mat.dimensionless()
            kwargs["physics"] = dataclasses.replace(kwargs["physics"], s=s, Ga=ga, Theta=th)
        domain_given = section_overrides.get("domain")
        height_given = domain_given is not None and (not isinstance(domain_given, Mapping) or "height" in domain_given)
        if self.height_auto and not height_given:  # an automatic height follows the new scene
            kwargs["domain"] = dataclasses.replace(kwargs["domain"], height="auto")
        if ("domain" in section_overrides or self.height_auto) and "fluid" not in section_overrides:
            if self.fluid.grid_top == self.domain.height:
                kwargs["fluid"] = dataclasses.replace(self.fluid, grid_top=None)
        return Scene(**kwargs)

    def material_summary(self) -> str:
        """Printable multi-line summary: SI inputs -> s, Ga, Theta, u*, time unit [s], d [m]."""
        p = self.physics
        m = self.material
        if m is None:
            return "\n".join([
                "No [material] section: the scene is dimensionless.",
                f"  s = {p.s:.6g}, Ga = {p.Ga:.6g}, Theta = {p.Theta:.6g}",
                f"  internal units: u* = sqrt(s Theta) = {p.u_star:.6g} sqrt(g~ d), nu = sqrt(s)/Ga = {p.nu:.6g}",
            ])
        t_unit = m.time_unit
        v_unit = m.velocity_unit
        lines = [
            f"Material{' (preset ' + m.preset + ')' if m.preset else ''}, SI inputs:",
            f"  diameter d        = {m.diameter:.6g} m",
            f"  grain density     = {m.rho_p:.6g} kg/m^3",
            f"  fluid density     = {m.rho_f:.6g} kg/m^3",
            f"  kinematic visc.   = {m.nu:.6g} m^2/s",
            f"  gravity g         = {m.gravity:.6g} m/s^2",
            (f"  shear velocity u* = {m.u_star:.6g} m/s (given)" if m.u_star is not None
             else f"  Shields number    = {m.Theta:.6g} (given)"),
            "Dimensionless (Pähtz & Durán 2020):",
            f"  s = rho_p/rho_f          = {p.s:.6g}",
            f"  Ga = sqrt(s g~ d^3)/nu   = {p.Ga:.6g}",
            f"  Theta = u*^2/(s g~ d)    = {p.Theta:.6g}",
            f"  u* = {m.shear_velocity:.6g} m/s = {p.u_star:.6g} sqrt(g~ d)",
            "Units:",
            f"  g~ = (1 - 1/s) g         = {m.reduced_gravity:.6g} m/s^2",
            f"  d                        = {m.diameter:.6g} m",
            f"  time unit sqrt(d/g~)     = {t_unit:.6g} s",
            f"  velocity unit sqrt(g~ d) = {v_unit:.6g} m/s",
            f"  duration {self.run.duration:g} sqrt(d/g~) = {self.run.duration * t_unit:.6g} s",
        ]
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------------------
# TOML writing (no tomli_w dependency)
# --------------------------------------------------------------------------------------------------------
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_table(lines: list[str], prefix: str, table: Mapping[str, Any]) -> None:
    scalars = [(k, v) for k, v in table.items() if v is not None and not isinstance(v, Mapping)]
    tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    if prefix:
        lines.append(f"[{prefix}]")
    for k, v in scalars:
        lines.append(f"{k} = {_toml_value(v)}")
    if prefix or scalars:
        lines.append("")
    for k, v in tables:
        _toml_table(lines, f"{prefix}.{k}" if prefix else k, v)


# --------------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------------
def scene_from_dict(d: Mapping[str, Any]) -> Scene:
    """Build and validate a Scene from a TOML-like nested dict (unknown keys are errors).

    A ``resolved`` table (as written by ``Scene.to_dict``) is ignored. With [material], physics.s, Ga and
    Theta are computed from it; giving them in [physics] as well is an error unless they equal the computed
    values (as in a resolved file written by ``to_toml``).
    """
    if not isinstance(d, Mapping):
        raise SceneError(f"a scene must be a table of sections, got {type(d).__name__}")
    valid = list(_SECTIONS) + list(_IGNORED_SECTIONS)
    for key, value in d.items():
        if key not in valid and not isinstance(value, Mapping):
            owners = [name for name, cls in _SECTIONS.items() if key in _field_names(cls)]
            tip = f"; did you mean {owners[0]}.{key}?" if owners else ""
            raise _err(str(key), value, f"keys must be inside a section ([{'], ['.join(_SECTIONS)}]){tip}")
        if key not in valid:
            raise _unknown("", str(key), _SECTIONS, what="section")
        if not isinstance(value, Mapping):
            raise _err(key, value, f"must be a table [{key}]")
        if key in _SECTIONS:
            names = _field_names(_SECTIONS[key])
            for sub in value:
                if sub not in names:
                    raise _unknown(key, str(sub), names)
    physics = dict(d.get("physics", {}))
    material = None
    if d.get("material") is not None:
        material = _build(Material, d["material"], "material")
        derived = dict(zip(("s", "Ga", "Theta"), material.dimensionless()))
        for name, value in derived.items():
            if name in physics and not (isinstance(physics[name], numbers.Real) and _close(physics[name], value)):
                raise _err(f"physics.{name}", physics[name],
                           "is given together with [material]; remove physics.s, Ga and Theta (they are "
                           "computed from [material]) or remove the [material] section")
        physics.update(derived)
    else:
        for name, meaning in (("s", "the density ratio rho_p/rho_f (> 1)"), ("Ga", "the Galileo number (> 0)"),
                              ("Theta", "the Shields number (>= 0)")):
            if name not in physics:
                raise SceneError(f"physics.{name} is missing: give {meaning}, or give a [material] section")
    sections = {"physics": _build(Physics, physics, "physics"), "material": material}
    for name in ("domain", "numerics", "run", "fluid"):
        sections[name] = _build(_SECTIONS[name], d.get(name, {}), name)
    return Scene(**sections)


def _parse_override_value(text: str) -> Any:
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _override_target(path: list[str], raw: str) -> None:
    """Check an override key path against the schema; raise a SceneError naming it."""
    section = path[0]
    if section not in _SECTIONS:
        raise _unknown("", section, _SECTIONS, what="section") if len(path) > 1 else \
            SceneError(f"override {raw!r}: the key must be section.key, e.g. physics.Theta=0.1")
    if len(path) < 2:
        raise SceneError(f"override {raw!r}: the key must be section.key, e.g. {section}.KEY=VALUE")
    cls = _SECTIONS[section]
    prefix = section
    for i, key in enumerate(path[1:], start=1):
        names = _field_names(cls)
        if key not in names:
            raise _unknown(prefix, key, names)
        hint = _hints(cls)[key]
        nested = [a for a in _hint_args(hint) if isinstance(a, type) and issubclass(a, _Section)]
        last = i == len(path) - 1
        if nested and not last:
            cls, prefix = nested[0], f"{prefix}.{key}"
            continue
        if not last:
            raise SceneError(f"override {raw!r}: {prefix}.{key} is not a table")
        return


_EXCLUSIVE = {("domain", "bed_layers"): "n_particles", ("domain", "n_particles"): "bed_layers",
              ("material", "u_star"): "Theta", ("material", "Theta"): "u_star"}


def apply_overrides(d: Mapping[str, Any], overrides: Iterable[str] = ()) -> dict[str, Any]:
    """Return a deep copy of ``d`` with CLI overrides ``"section.key=value"`` applied.

    Values are parsed as TOML values (``0.1``, ``true``, ``"auto"``, ``[1, 2]``), falling back to the raw
    string. Nested keys work (``fluid.openfoam.dims=2``). Setting one of domain.bed_layers / n_particles (or
    material.u_star / Theta) drops the other. Unknown keys raise a SceneError naming them.
    """
    out = copy.deepcopy(dict(d))
    if isinstance(overrides, str):
        overrides = [overrides]
    for raw in overrides:
        if "=" not in raw:
            raise SceneError(f"override {raw!r}: expected section.key=value, e.g. physics.Theta=0.1")
        key, _, text = raw.partition("=")
        path = [p.strip() for p in key.strip().split(".")]
        if not all(path):
            raise SceneError(f"override {raw!r}: empty key component; expected section.key=value")
        _override_target(path, raw)
        value = _parse_override_value(text)
        node = out
        for part in path[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = dict(child) if isinstance(child, Mapping) else {}
                node[part] = child
            node = child
        node[path[-1]] = value
        if len(path) == 2 and tuple(path) in _EXCLUSIVE:
            node.pop(_EXCLUSIVE[tuple(path)], None)
    return out


def load_scene(path: str | os.PathLike, overrides: Iterable[str] = ()) -> Scene:
    """Read a scene TOML file, apply CLI overrides and validate (SceneError on any problem)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"scene file {str(path)!r} not found") from None
    except OSError as exc:
        raise SceneError(f"scene file {str(path)!r} cannot be read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: invalid TOML: {exc}") from None
    return scene_from_dict(apply_overrides(data, overrides))
