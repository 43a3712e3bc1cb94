"""Profiles summed during the run (run.h5 ``/profiles_onthefly``, written by demcouple/diagnostics/box_profiles.py).

Owns: ``OnTheFlyProfiles``, ``onthefly_profiles``, ``onthefly_blocks``, ``momentum_balance_forms``. NumPy only;
reads the rows that ``reader.RunData.onthefly_rows`` returns, imports no simulation code.

Each row holds the means over the DEM steps of one output interval (every ``every`` steps) of box densities
(field list and units: ARCHITECTURE.md, run.h5 layout). The time average over a window is the mean of the rows
weighted by their ``n_samples``; nonlinear quantities (<v> = rho_phi_v/phi, P_kin = rho_phi_vv -
rho_phi_v rho_phi_v/phi) are formed from the averaged moments, as ``profiles.ProfileAccumulator`` does.

Momentum balance, box form (docs/postprocess.md): in steady state P_zi = load_i in every box, with
P_zi = P_con_zi + P_kin_zi and load_i = box average of -int_z^top rho_p phi <a_i> dz', a the non-contact
acceleration including the added-mass force -m_a dv/dt (m dv/dt = F^c + m a with the grain mass m).
Equivalent form without the added-mass force: P_con_zi + (1 + eps) P_kin_zi = load_i - load_am_i
(eps = C_a rho_f/rho_p; the added mass is inertia: -<sum m_a dv/dt> = -eps d P_kin/dz in steady state).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from demcouple.diagnostics.bed_surface import DECORRELATION_TIME, rows_in_window, surface_boxes  # the one z_r rule

__all__ = ["OnTheFlyProfiles", "onthefly_profiles", "onthefly_blocks", "momentum_balance_forms", "select_rows",
           "merged_for_zr", "DECORRELATION_TIME"]

_VECTOR = {"rho_phi_v": ("rho_phi_vx", None, "rho_phi_vz"), "f": ("f_x", None, "f_z"),
           "load": ("load_x", None, "load_z"), "load_am": ("load_am_x", None, "load_am_z"),
           "f_am": ("f_am_x", None, "f_am_z")}


@dataclass(frozen=True)
class OnTheFlyProfiles:
    """Time-averaged on-the-fly profiles on the run's boxes (internal units d = rho_p = g~ = 1).

    Same index convention and shapes as ``profiles.Profiles`` (P[:, 2, 0] = P_zx; y components are 0: not
    summed). ``P_full`` (n, 3): P_con_zc + rho_p phi <v_z v_c> (full velocities, not fluctuations);
    ``momentum_rate`` (n, 3): (Pi_c(t_end) - Pi_c(t_start)) / (t_end - t_start), the change of the momentum above
    each box over the window (None when the row ending at t_start is not in the file, e.g. a window from t = 0).
    ``load``/``load_am`` (n, 3): box averages of -int_z^top rho_p phi <a> dz' (all non-contact forces /
    the added-mass part alone); ``f``, ``f_am`` (n, 3) the force densities rho_p phi <a>. ``n_samples``: DEM
    steps averaged; ``t_start``, ``t_end``: the window covered; ``every``: DEM steps between samples.
    """

    edges: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    count: np.ndarray
    phi: np.ndarray
    phi_slice: np.ndarray
    vel: np.ndarray
    P_kin: np.ndarray
    P_con: np.ndarray
    P: np.ndarray
    f: np.ndarray
    f_am: np.ndarray
    load: np.ndarray
    load_am: np.ndarray
    contact_power: np.ndarray
    fluid_power: np.ndarray
    n_samples: int
    n_rows: int
    t_start: float
    t_end: float
    every: int
    P_full: np.ndarray | None = None
    momentum_rate: np.ndarray | None = None


def select_rows(rows: dict, t_from: float = -math.inf, t_to: float = math.inf) -> np.ndarray:
    """Indices of the rows whose interval lies inside [t_from, t_to] (a row partly before t_from is left out)."""
    return rows_in_window(rows, t_from, t_to)


def _mean(rows: dict, name: str, w: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return np.einsum("r,rk->k", w, np.asarray(rows[name], float)[idx])


def onthefly_profiles(rows: dict, t_from: float = -math.inf, t_to: float = math.inf,
                      idx: np.ndarray | None = None) -> OnTheFlyProfiles:
    """Mean of the rows inside [t_from, t_to] (or of the rows ``idx``), weighted by their sample counts."""
    idx = select_rows(rows, t_from, t_to) if idx is None else np.asarray(idx)
    if idx.size == 0:
        raise ValueError("no on-the-fly profile rows in the window")
    n = np.asarray(rows["n_samples"], float)[idx]
    w = n / n.sum()
    edges = np.asarray(rows["edges"], float)
    nb = edges.size - 1
    m = {k: _mean(rows, k, w, idx) for k in ("count", "phi", "phi_slice", "rho_phi_vxvx", "rho_phi_vzvz",
                                             "rho_phi_vzvx", "P_con_xx", "P_con_zz", "P_con_zx", "P_con_xz",
                                             "contact_power", "fluid_power")}
    vec = {}
    for key, names in _VECTOR.items():
        v = np.zeros((nb, 3))
        for c, name in enumerate(names):
            if name is not None:
                v[:, c] = _mean(rows, name, w, idx)
        vec[key] = v
    phi = m["phi"]  # = rho_p phi (m = rho_p V, rho_p = 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        vel = np.where(phi[:, None] > 0, vec["rho_phi_v"] / phi[:, None], 0.0)
    mvv = np.zeros((nb, 3, 3))
    mvv[:, 0, 0], mvv[:, 2, 2] = m["rho_phi_vxvx"], m["rho_phi_vzvz"]
    mvv[:, 2, 0] = mvv[:, 0, 2] = m["rho_phi_vzvx"]
    P_kin = mvv - phi[:, None, None] * vel[:, :, None] * vel[:, None, :]
    P_con = np.zeros((nb, 3, 3))
    P_con[:, 0, 0], P_con[:, 2, 2] = m["P_con_xx"], m["P_con_zz"]
    P_con[:, 2, 0], P_con[:, 0, 2] = m["P_con_zx"], m["P_con_xz"]
    t0, t1 = np.asarray(rows["t_start"])[idx], np.asarray(rows["t"])[idx]
    P_full = np.zeros((nb, 3))
    P_full[:, 0] = m["P_con_zx"] + m["rho_phi_vzvx"]
    P_full[:, 2] = m["P_con_zz"] + m["rho_phi_vzvz"]
    rate = None
    t_all = np.asarray(rows["t"], float)
    before = np.nonzero(np.abs(t_all - t0.min()) <= 1e-6 * max(1.0, abs(t0.min())))[0]
    if "momentum_above_x" in rows and before.size and idx.size == idx.max() - idx.min() + 1:
        last, first = int(idx[np.argmax(t1)]), int(before[0])
        rate = np.zeros((nb, 3))
        for c, name in ((0, "momentum_above_x"), (2, "momentum_above_z")):
            rate[:, c] = (np.asarray(rows[name][last], float) - np.asarray(rows[name][first], float)) / (
                t1.max() - t0.min())
    return OnTheFlyProfiles(
        edges=edges, z=0.5 * (edges[1:] + edges[:-1]), dz=np.diff(edges), count=m["count"], phi=phi,
        phi_slice=m["phi_slice"], vel=vel, P_kin=P_kin, P_con=P_con, P=P_kin + P_con, f=vec["f"],
        f_am=vec["f_am"], load=vec["load"], load_am=vec["load_am"], contact_power=m["contact_power"],
        fluid_power=m["fluid_power"], n_samples=int(n.sum()), n_rows=int(idx.size), t_start=float(t0.min()),
        t_end=float(t1.max()), every=int(rows.get("every", 1)), P_full=P_full, momentum_rate=rate)


def onthefly_blocks(rows: dict, t_from: float = -math.inf, t_to: float = math.inf,
                    n_blocks: int = 10) -> list[OnTheFlyProfiles]:
    """The window's rows split into ``n_blocks`` contiguous blocks, each averaged (for standard errors)."""
    idx = select_rows(rows, t_from, t_to)
    return [onthefly_profiles(rows, idx=b) for b in np.array_split(idx, min(n_blocks, idx.size)) if b.size]


def momentum_balance_forms(prof: OnTheFlyProfiles, added_mass_ratio: float) -> dict[str, tuple[np.ndarray,
                                                                                                 np.ndarray]]:
    """(stress, load) pairs, (n, 3) each, of three ways to write the steady balance:

    - ``"added_mass_force"``: P_con + P_kin against the load of all non-contact forces incl. -m_a dv/dt;
    - ``"added_mass_inertia"``: P_con + (1 + eps) P_kin against the load without the added-mass force;
    - ``"no_added_mass"``: P_con + P_kin against the load without the added-mass force (misses -eps P_kin);
    - ``"unsteady"`` (when ``prof.momentum_rate`` is known): P_con + rho_p phi <v_z v> (full velocities) against
      load + dPi/dt, the exact balance of the finite window (what is left is O(dt) and the sampling every k
      steps).
    The first two are the same equation; the third is the balance with the added mass left out.
    """
    Pz = prof.P[:, 2, :]
    Pz_inertia = prof.P_con[:, 2, :] + (1.0 + added_mass_ratio) * prof.P_kin[:, 2, :]
    drag_only = prof.load - prof.load_am
    out = {"added_mass_force": (Pz, prof.load), "added_mass_inertia": (Pz_inertia, drag_only),
           "no_added_mass": (Pz, drag_only)}
    if prof.momentum_rate is not None and prof.P_full is not None:
        out["unsteady"] = (prof.P_full, prof.load + prof.momentum_rate)
    return out


def merged_for_zr(prof: OnTheFlyProfiles, decorrelation_time: float = DECORRELATION_TIME):
    """The on-the-fly profiles on boxes merged in rarefied regions as the snapshot profiles are
    (``profiles.make_edges`` "merge": phi < 0.1 boxes joined until they hold 100 grain samples), with the grain
    samples counted as independent every ``decorrelation_time`` (the snapshot interval that rule was chosen for):
    ``demcouple.diagnostics.bed_surface.surface_boxes`` of the profile's moments. ``demcouple.diagnostics.bed_surface.bed_surface_from_rows``
    (summary.json's and ``analyze``'s z_r) applies the same function to the raw row means. On the run's 0.05 d boxes the dilute layer of a
    saltation run holds ~0.03 grains per box and <v_x> is noisy box to box.

    Returns (z, dz, phi, vx, P_zz, occupied), arrays on the merged boxes, for ``demcouple.diagnostics.bed_surface``.
    Densities are dz-weighted means of the box densities; <v_x> and the kinetic stress are formed from the merged
    moments (P_zz = P_con_zz + rho_p phi <v_z v_z> - rho_p phi <v_z>^2).
    """
    mvz = prof.phi * prof.vel[:, 2]
    mean = {"count": prof.count, "phi": prof.phi, "rho_phi_vx": prof.phi * prof.vel[:, 0], "rho_phi_vz": mvz,
            "rho_phi_vzvz": prof.P_kin[:, 2, 2] + mvz * prof.vel[:, 2], "P_con_zz": prof.P_con[:, 2, 2]}
    return surface_boxes(prof.edges, mean, prof.t_end - prof.t_start, decorrelation_time)
