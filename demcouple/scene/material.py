"""The optional ``[material]`` section: SI inputs (or a planet preset) converted to s, Ga, Theta by
``demcouple.material``."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from demcouple import constants as C
from demcouple import material as _material
from demcouple.scene.validation import SceneError, _choice, _err, _fmt, _range, _Section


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
