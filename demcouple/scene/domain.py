"""The ``[domain]`` section: the periodic box, the bed size (grain count) and the reflective top wall."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from demcouple.bed_lattice import glued_layer_shape
from demcouple.scene.defaults import BED_PACKING_FRACTION_3D, DEFAULT_BED_LAYERS, MIN_HEADROOM
from demcouple.scene.validation import SceneError, _choice, _err, _range, _Section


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
