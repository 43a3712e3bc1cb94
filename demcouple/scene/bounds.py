"""Bounds of the box derived from the scene's sections: the ballistic top-wall height, the automatic
``domain.height`` and the width range of a quasi-2D slab (lengths in d)."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from demcouple import constants as C

if TYPE_CHECKING:
    from demcouple.scene.domain import Domain
    from demcouple.scene.physics import Physics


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
