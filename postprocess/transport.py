"""Transport quantities of one steady run: z_r, Q, M, vx, D^c, D^d, D^c-up/down, z_c, h_c, energy balance.

Owns: ``TransportResult``, ``bed_elevation``, ``dissipation_split``, ``transport_layer_thickness``,
``momentum_balance``, ``analyze_samples``, ``analyze_run``. Definitions: Pähtz & Durán 2020, paper Eq. (2)
and supplement (D^c, D^d integral forms; z_r). Internal units d = rho_p = g~ = 1, so
Q* = Q/sqrt(s), M* = M, vx* = vx/sqrt(s), D* = D/sqrt(s). Imports no simulation code.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable, Iterable

import numpy as np

from demcouple.diagnostics.bed_surface import ZR_WINDOW, reference_height
from demcouple.diagnostics.energy_balance import energy_balance_residual, eq2_power_input
from demcouple.diagnostics.steady_averages import mean_with_error

from .profiles import BinningRule, Profiles, ProfileAccumulator, make_edges

__all__ = ["TransportResult", "bed_elevation", "dissipation_split", "split_at", "transport_layer_thickness",
           "momentum_balance", "momentum_balance_residual", "block_sem", "analyze_samples", "analyze_run",
           "analyze_run_split", "every_step_energy_balance", "analysis_window", "glued_layer_top", "with_split"]


@dataclass(frozen=True)
class TransportResult:
    """Transport numbers of one run; ``*_err`` are standard errors of the time mean (block averaging).

    Starred forms: Q* = Q/(rho_p d sqrt(s g~ d)), M* = M/(rho_p d), vx* = vx/sqrt(s g~ d),
    D* = D/(rho_p g~ d sqrt(s g~ d)). ``D_c_star``/``D_d_star``: paper Eq. (2) definitions
    (1/Delta) <sum F_(x v_z)>; ``D_c_star_S``/``D_d_star_S``: supplement integral forms -int Gamma^c_(xz) dz
    and -int Gamma^d_(xz) dz + Q (a_z^q + g~ cos alpha)/2. ``balance_residual`` =
    (Q* cos(alpha)/2 - D_c* - D_d*) / (Q* cos(alpha)/2). z_c = z_r + ``zc_offset`` (single-run rule; the
    multi-run collapse of ``scaling.fit_zc_collapse`` gives the offset). ``mu_b`` = -P_zx(z_r)/P_zz(z_r).
    Supplement Eqs. S19: ``P_zz_zr`` ~ M g~ cos(alpha), ``-P_zx_zr`` = tau - ``tau_f_zr`` + M g sin(alpha)
    (``tau_f_zr`` from ``/fluid/tau_f`` averaged over the same window; nan without fluid output).
    ``momentum_residual_zz``/``_zx``: max over the boxes above the glued layer of
    |P_zi - (-int_z rho_p phi <a_i>)| / max|P_zi| (``momentum_balance_residual``).

    Sources (``analyze_run``). ``energy_balance_source``: "timeseries" when run.h5 has the every-step D^c*, D^d*
    (then ``D_c_star``, ``D_d_star``, ``balance_residual`` and its error come from ``/timeseries`` over the same
    window, with ``balance_Q_star`` = the mean Q* of those rows), else "snapshots" (the particle sums of the
    snapshots, always kept in ``D_c_star_snapshots``, ``D_d_star_snapshots``). ``momentum_balance_source``:
    "profiles_onthefly" when run.h5 has ``/profiles_onthefly`` rows covering the window (the momentum residuals
    then come from them, ``onthefly.py``), else "snapshots". ``dissipation_split_source``: the same for the
    contact dissipation split D^c-up/down(z) and the phi profile, hence for ``D_c_up_star_zc``,
    ``D_c_down_star_zc`` and ``h_c`` (z_c = z_r + offset is a height); ``D_c_star_split`` = D^c-up*(0), the
    integral of the split's profile (equals ``D_c_star`` up to sampling: every ``every``-th step against every
    step). ``bed_surface_source``: "profiles_onthefly" when rows cover the window: then z_r, M, ``M_star`` and
    its error are ``demcouple.diagnostics.bed_surface.bed_surface_from_rows`` of those rows (M* = int phi above z_r), the
    function summary.json's z_r and M* come from, so the two agree by construction on the same window, and
    every number at z_r (mu_b, P_zz_zr, tau_f_zr, z_c) uses that z_r; ``vx_star`` = Q*/M* with the errors
    combined in quadrature; ``z_r_onthefly`` = that z_r (nan without rows); ``z_r_err``, ``M_star_err_zr`` its
    jackknife errors (``bed_surface.z_r_jackknife``, as summary.json's; nan without rows). Else "snapshots": z_r from the
    snapshot profiles and M from the grains centred above it. ``z_r_snapshots``, ``M_star_snapshots``: always
    the snapshot rule (a check: the two rules estimate one z_r).
    """

    s: float
    Ga: float
    Theta: float
    slope_deg: float
    area: float
    n_samples: int
    z_r: float
    Q: float
    M: float
    vx: float
    Q_star: float
    Q_star_err: float
    M_star: float
    M_star_err: float
    vx_star: float
    vx_star_err: float
    D_c_star: float
    D_c_star_err: float
    D_d_star: float
    D_d_star_err: float
    D_c_star_S: float
    D_d_star_S: float
    balance_residual: float
    balance_residual_err: float
    mu_b: float
    z_c: float
    h_c: float
    D_c_up_star_zc: float
    D_c_down_star_zc: float
    P_zz_zr: float = float("nan")
    P_zx_zr: float = float("nan")
    tau_f_zr: float = float("nan")
    momentum_residual_zz: float = float("nan")
    momentum_residual_zx: float = float("nan")
    D_c_star_snapshots: float = float("nan")
    D_d_star_snapshots: float = float("nan")
    balance_Q_star: float = float("nan")
    energy_balance_source: str = "snapshots"
    momentum_balance_source: str = "snapshots"
    dissipation_split_source: str = "snapshots"
    D_c_star_split: float = float("nan")
    z_r_onthefly: float = float("nan")
    z_r_err: float = float("nan")
    M_star_err_zr: float = float("nan")
    z_r_snapshots: float = float("nan")
    M_star_snapshots: float = float("nan")
    bed_surface_source: str = "snapshots"

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def block_sem(x: np.ndarray, n_blocks: int | None = None) -> float:
    """Standard error of the mean of a correlated series: ``demcouple.diagnostics.steady_averages.mean_with_error``, the estimator
    of summary.json (blocking grown to its plateau; NaN for fewer than 2 finite samples). ``n_blocks`` is kept
    for callers and ignored: a fixed number of blocks gave errors too small when the blocks were shorter than
    the correlation time (issue 10 item 23)."""
    return float(mean_with_error(x).std_error)


def bed_elevation(prof: Profiles, window: float = ZR_WINDOW) -> float:
    """z_r: the height of the maximum of P_zz d<v_x>/dz (rule: ``demcouple.diagnostics.bed_surface.reference_height``) [d]."""
    return reference_height(prof.z, prof.dz, prof.phi, prof.vel[:, 0], prof.P[:, 2, 2], prof.count > 0, window)


def dissipation_split(prof) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D^c-up(z) and D^c-down(z) at the box edges (unstarred) [rho_p g~^1.5 d^1.5].

    D^c-up(z) = (1/Delta)<sum_{z^i >= z} F^ci_(x v_z)>, D^c-down(z) = (1/Delta)<sum_{z^i < z} F^ci_(x v_z)>
    = D^c - D^c-up(z) (paper, text before Eq. 3 and Fig. 2), from the box densities ``prof.contact_power``
    (grain centres in the box, per unit volume) of ``profiles.Profiles`` (snapshots) or
    ``onthefly.OnTheFlyProfiles`` (run.h5 ``/profiles_onthefly``). Exact at the box edges; between edges the
    centres are taken as uniform in the box (linear interpolation, ``split_at``). Physics (Eq. 3): above z_c
    binary collisions, D^c-up*(z_c) = b_c M*^2; below, bed contacts, D^c-down*(z_c) = a_c M* (the paper's
    defining sentence swaps the letters).

    Returns
    -------
    edges : (n+1,), d_up : (n+1,), d_down : (n+1,)
    """
    per_box = np.asarray(prof.contact_power, float) * np.asarray(prof.dz, float)
    d_up = np.concatenate([np.cumsum(per_box[::-1])[::-1], [0.0]])
    return np.asarray(prof.edges, float), d_up, d_up[0] - d_up


def split_at(prof, z: float, s: float) -> tuple[float, float]:
    """(D^c-up*(z), D^c-down*(z)) [starred: / sqrt(s) in internal units] of ``dissipation_split(prof)``."""
    e, up, down = dissipation_split(prof)
    rs = math.sqrt(s)
    return float(np.interp(z, e, up)) / rs, float(np.interp(z, e, down)) / rs


def transport_layer_thickness(prof, z_c: float) -> float:
    """h_c = int_{z_c} phi z dz / int_{z_c} phi dz - z_c (paper, caption of Fig. 2) [d]; box-wise, the box
    holding z_c contributes its part above z_c with phi uniform in the box."""
    lo = np.maximum(prof.edges[:-1], z_c)
    w = np.clip(prof.edges[1:] - lo, 0.0, None)
    zm = 0.5 * (lo + prof.edges[1:])
    den = np.sum(prof.phi * w)
    return float(np.sum(prof.phi * w * zm) / den - z_c) if den > 0 else float("nan")


def momentum_balance(prof: Profiles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrated steady momentum balance dP_zi/dz = rho_p phi <a_i>: at the box edges, the contact +
    kinetic stress P_zi interpolated from the boxes, and -int_z^top rho_p phi <a_i> dz'.

    Returns
    -------
    z : (n-1,) interior edges [d];  P_zi : (n-1, 3);  load : (n-1, 3)  [rho_p g~ d]
    """
    rho_phi_a = prof.phi[:, None] * prof.acc  # rho_p = 1
    per_box = rho_phi_a * prof.dz[:, None]
    load = -np.cumsum(per_box[::-1], axis=0)[::-1]  # at lower edges: -int_{e_k}^{top}
    Pz = prof.P[:, 2, :]
    w = prof.dz[1:] / (prof.dz[1:] + prof.dz[:-1])
    P_edge = w[:, None] * Pz[:-1] + (1 - w[:, None]) * Pz[1:]
    return prof.edges[1:-1], P_edge, load[1:]


def momentum_balance_residual(prof: Profiles, z_min: float = -np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P_zi - load_i)/scale_i per box above ``z_min``, scale_i = max |P_zi| there.

    Box form: the box values of P_zi against ``prof.load`` (the box average of -int_z rho_p phi <a_i>), which
    makes the contact part an identity per sample, so that what is left is statistics and the kinetic part.
    (The edge form of ``momentum_balance``, box averages interpolated to edges, adds an interpolation error of
    ~0.7 % of P_zz in a layered bed.) Falls back to the edge form when ``prof.load`` is None.
    Returns ``z (n,)``, ``residual (n, 3)`` and ``scale (3,)``; component y is 0/0 -> nan in quasi-2D.
    Use ``z_min`` = top of the glued layer: the bottom-wall contacts are not in the pair list.
    """
    if prof.load is not None:
        z, P, load = prof.z, prof.P[:, 2, :], prof.load
    else:
        z, P, load = momentum_balance(prof)
    keep = (z >= z_min) & np.isfinite(P).all(axis=1)
    z, P, load = z[keep], P[keep], load[keep]
    scale = np.abs(P).max(axis=0) if z.size else np.full(3, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        return z, (P - load) / scale, scale


def analyze_samples(samples: Callable[[], Iterable], mass, radius, area: float, s: float, Ga: float = float("nan"),
                    Theta: float = float("nan"), slope_deg: float = 0.0, rule: BinningRule = BinningRule(),
                    zc_offset: float = 0.0, n_blocks: int = 10, added_mass_ratio: float = 0.0,
                    fixed=None, zr_window: float = ZR_WINDOW,
                    z_r: float | None = None) -> tuple[Profiles, TransportResult]:
    """Profiles and transport numbers from samples of a steady run.

    Parameters
    ----------
    samples : callable
        Returns a fresh iterable of samples (``reader.Snapshot`` fields) each time; it is called twice.
    mass, radius : ndarray, shape (n_particles,)
        [rho_p d^3], [d].
    area : float
        Bed area Delta [d^2].
    s, Ga, Theta, slope_deg : float
        Scene numbers (for the starred forms, gravity and the slope).
    rule : BinningRule
        Box rule of the profiles.
    zc_offset : float
        z_c - z_r [d] for D^c-up/down(z_c) and h_c.
    added_mass_ratio, fixed
        epsilon = C_a/s when the run had added mass that ``fluid_force`` does not include (old files; 0 when
        it does, ``RunData.added_mass_correction``), and the glued grains (``ProfileAccumulator``).
    z_r : float, optional
        The bed surface to use [d] (``analyze_run`` passes the one of the on-the-fly rows); default: the z_r rule
        on these samples' profiles. ``z_r_snapshots`` and ``M_star_snapshots`` are always the samples' own.
    """
    mass = np.asarray(mass, float)
    radius = np.asarray(radius, float)
    alpha = math.radians(slope_deg)
    gravity = np.array([s / (s - 1.0) * math.sin(alpha), 0.0, -math.cos(alpha)])
    # pass 1: heights (kept for M), edges
    zs = np.array([np.asarray(smp.position)[:, 2] for smp in samples()])
    n_s = zs.shape[0]
    if n_s == 0:
        raise ValueError("no samples to analyse")
    vol = 4.0 / 3.0 * np.pi * radius ** 3
    edges = make_edges(zs.ravel(), np.tile(vol, n_s), area, n_s, rule)
    # pass 2: profiles and per-sample sums
    acc = ProfileAccumulator(edges, area, mass, radius, gravity, added_mass_ratio, fixed)
    Q_t, Dc_t, Dd_t = np.zeros(n_s), np.zeros(n_s), np.zeros(n_s)
    for k, smp in enumerate(samples()):
        v = np.asarray(smp.velocity, float)
        fc = np.asarray(smp.contact_force, float)
        fd = np.asarray(smp.fluid_force, float)
        acc.add(smp.position, v, fc, fd, smp.pair_i, smp.pair_j, smp.pair_force, smp.pair_branch)
        Q_t[k] = np.sum(mass * v[:, 0]) / area
        Dc_t[k] = np.sum(0.5 * (fc[:, 0] * v[:, 2] + fc[:, 2] * v[:, 0])) / area
        Dd_t[k] = np.sum(0.5 * (fd[:, 0] * v[:, 2] + fd[:, 2] * v[:, 0])) / area
    prof = acc.result()
    z_r_own = bed_elevation(prof, zr_window)
    M_own = float(np.mean(np.sum(np.where(zs >= z_r_own, mass[None, :], 0.0), axis=1) / area))
    z_r = z_r_own if z_r is None else float(z_r)
    M_t = np.sum(np.where(zs >= z_r, mass[None, :], 0.0), axis=1) / area
    rs = math.sqrt(s)
    Q, M, Dc, Dd = Q_t.mean(), M_t.mean(), Dc_t.mean(), Dd_t.mean()
    vx = Q / M if M > 0 else float("nan")
    # error of vx = Q/M: delta method, the standard error of the mean of (Q(t) - vx M(t)) / M
    vx_err = block_sem((Q_t - vx * M_t) / M) if M > 0 and n_s >= 2 else float("nan")
    half = eq2_power_input(Q_t, slope_deg)  # paper Eq. (2), the formula of summary.json (diagnostics/dissipation.py)
    res_t = half - Dc_t - Dd_t
    half_mean = half.mean()
    residual = energy_balance_residual(Q, Dc, Dd, slope_deg)
    residual_err = block_sem(res_t, n_blocks) / abs(half_mean) if half_mean != 0 else float("nan")
    # supplement forms
    sym = lambda T: 0.5 * (T[:, 0, 2] + T[:, 2, 0])  # noqa: E731
    Dc_S = float(-np.sum(sym(prof.gamma_c) * prof.dz))
    Dd_S = float(-np.sum(sym(prof.gamma_d) * prof.dz)
                 + 0.5 * np.sum(prof.phi * prof.vel[:, 0] * (prof.acc[:, 2] + math.cos(alpha)) * prof.dz))
    # mu_b at z_r
    Pzx = np.interp(z_r, prof.z, prof.P[:, 2, 0])
    Pzz = np.interp(z_r, prof.z, prof.P[:, 2, 2])
    mu_b = float(-Pzx / Pzz) if Pzz != 0 else float("nan")
    z_c = z_r + zc_offset
    d_up_zc, d_down_zc = split_at(prof, z_c, s)
    fixed_arr = np.zeros(mass.size, bool) if fixed is None else np.asarray(fixed, bool)
    z_min = glued_layer_top(radius, fixed_arr)
    _, mres, _ = momentum_balance_residual(prof, z_min)
    mres = np.abs(mres)
    result = TransportResult(
        s=s, Ga=Ga, Theta=Theta, slope_deg=slope_deg, area=area, n_samples=n_s, z_r=z_r, Q=float(Q), M=float(M),
        vx=float(vx), Q_star=float(Q / rs), Q_star_err=block_sem(Q_t, n_blocks) / rs, M_star=float(M),
        M_star_err=block_sem(M_t, n_blocks), vx_star=float(vx / rs), vx_star_err=vx_err / rs,
        D_c_star=float(Dc / rs), D_c_star_err=block_sem(Dc_t, n_blocks) / rs, D_d_star=float(Dd / rs),
        D_d_star_err=block_sem(Dd_t, n_blocks) / rs, D_c_star_S=Dc_S / rs, D_d_star_S=Dd_S / rs,
        balance_residual=residual, balance_residual_err=float(residual_err), mu_b=mu_b, z_c=float(z_c),
        D_c_star_snapshots=float(Dc / rs), D_d_star_snapshots=float(Dd / rs), balance_Q_star=float(Q / rs),
        h_c=transport_layer_thickness(prof, z_c), D_c_up_star_zc=d_up_zc, D_c_down_star_zc=d_down_zc,
        D_c_star_split=float(dissipation_split(prof)[1][0]) / rs, P_zz_zr=float(Pzz), P_zx_zr=float(Pzx),
        momentum_residual_zz=float(np.nanmax(mres[:, 2])) if mres.size else float("nan"),
        momentum_residual_zx=float(np.nanmax(mres[:, 0])) if mres.size else float("nan"),
        z_r_snapshots=float(z_r_own), M_star_snapshots=M_own)
    return prof, result


def analyze_run(run, start: int | None = None, stop: int | None = None, stride: int = 1,
                rule: BinningRule = BinningRule(), zc_offset: float = 0.0,
                zr_window: float = ZR_WINDOW) -> tuple[Profiles, TransportResult]:
    """``analyze_samples`` on a ``reader.RunData`` (snapshots from ``run.steady_start()`` unless ``start``),
    with the every-step data of run.h5 where it has them (``analyze_run_split``)."""
    prof, res, _ = analyze_run_split(run, start, stop, stride, rule, zc_offset, zr_window)
    return prof, res


def analyze_run_split(run, start: int | None = None, stop: int | None = None, stride: int = 1,
                      rule: BinningRule = BinningRule(), zc_offset: float = 0.0,
                      zr_window: float = ZR_WINDOW):
    """``analyze_run`` plus the profile that carries the dissipation split: (Profiles, TransportResult, split),
    split = the window mean of ``/profiles_onthefly`` (``onthefly.OnTheFlyProfiles``) when run.h5 has rows in
    the window, else the snapshot ``Profiles`` (``res.dissipation_split_source`` says which). Pass the third
    item to ``scaling.fit_scaling`` and ``plots.fig2``."""
    import dataclasses

    from demcouple.diagnostics.bed_surface import bed_surface_from_rows, z_r_jackknife

    first = run.steady_start() if start is None else start

    def samples():
        return run.snapshots(first, stop, stride)

    t_from, t_to = analysis_window(run, first, stop)
    rows = run.onthefly_rows()
    # summary.json's z_r and M* rule on the same rows (TransportResult docstring: bed_surface_source)
    surface = bed_surface_from_rows(rows, t_from, t_to, zr_window) if rows is not None else None
    prof, res = analyze_samples(samples, run.mass, run.radius, run.area, run.s, run.Ga, run.Theta, run.slope_deg,
                                rule=rule, zc_offset=zc_offset, added_mass_ratio=run.added_mass_correction,
                                fixed=run.fixed, zr_window=zr_window,
                                z_r=surface.z_r if surface is not None else None)
    if surface is not None:
        m, m_err = surface.M_star, surface.M_star_err
        vx_star = res.Q_star / m if m > 0 else float("nan")
        vx_err = (abs(vx_star) * math.hypot(res.Q_star_err / res.Q_star, m_err / m)
                  if m > 0 and res.Q_star != 0 else float("nan"))
        z_r_err, m_err_zr = z_r_jackknife(rows, t_from, t_to, zr_window)
        res = dataclasses.replace(res, M=m, M_star=m, M_star_err=m_err, vx=vx_star * math.sqrt(run.s),
                                  vx_star=vx_star, vx_star_err=vx_err, bed_surface_source="profiles_onthefly",
                                  z_r_onthefly=surface.z_r, z_r_err=z_r_err, M_star_err_zr=m_err_zr)

    fl = run.fluid
    if {"t", "z", "tau_f"} <= set(fl) and run.n_snapshots > first and fl["t"].size:
        sel = fl["t"] >= run.snapshot_t[first]
        if sel.any():
            zc = 0.5 * (fl["z"][1:] + fl["z"][:-1])
            tau_f = float(np.interp(res.z_r, zc, fl["tau_f"][sel].mean(axis=0)))
            res = dataclasses.replace(res, tau_f_zr=tau_f)
    eq2 = every_step_energy_balance(run.timeseries, t_from, t_to, run.s, run.slope_deg)
    if eq2 is not None:
        res = dataclasses.replace(res, **eq2)
    split = prof
    if rows is not None:
        from .onthefly import onthefly_profiles, select_rows

        if select_rows(rows, t_from, t_to).size:
            fly = onthefly_profiles(rows, t_from, t_to)
            _, mres, _ = momentum_balance_residual(fly, glued_layer_top(run.radius, run.fixed))
            mres = np.abs(mres)
            res = dataclasses.replace(
                res, momentum_balance_source="profiles_onthefly",
                momentum_residual_zz=float(np.nanmax(mres[:, 2])) if mres.size else float("nan"),
                momentum_residual_zx=float(np.nanmax(mres[:, 0])) if mres.size else float("nan"))
            res = with_split(res, fly, res.z_c, "profiles_onthefly")
            split = fly
    return prof, res, split


def with_split(res: TransportResult, split, z_c: float, source: str | None = None) -> TransportResult:
    """``res`` with z_c and the numbers at z_c (h_c, D^c-up*(z_c), D^c-down*(z_c), D_c_star_split) taken from
    the profile ``split`` (``Profiles`` or ``OnTheFlyProfiles``); ``source`` names it (unchanged when None)."""
    import dataclasses

    up, down = split_at(split, z_c, res.s)
    kw = dict(z_c=float(z_c), h_c=transport_layer_thickness(split, z_c), D_c_up_star_zc=up, D_c_down_star_zc=down,
              D_c_star_split=float(dissipation_split(split)[1][0]) / math.sqrt(res.s))
    if source is not None:
        kw["dissipation_split_source"] = source
    return dataclasses.replace(res, **kw)


def glued_layer_top(radius, fixed) -> float:
    """Lowest height [d] the momentum checks start at: 2 r_max of the glued grains + 0.1 d (-inf without)."""
    fixed = np.asarray(fixed, bool)
    return float(2.0 * np.asarray(radius)[fixed].max() + 0.1) if fixed.any() else -np.inf


def analysis_window(run, first: int, stop: int | None = None) -> tuple[float, float]:
    """(t_from, t_to) [sqrt(d/g~)] of the snapshots first:stop (t_to = inf when the window runs to the end)."""
    t = run.snapshot_t
    t_from = float(t[first]) if first < t.size else math.inf
    t_to = math.inf if stop is None or stop >= t.size else float(t[max(stop - 1, 0)])
    return t_from, t_to


def every_step_energy_balance(ts: dict, t_from: float, t_to: float, s: float, slope_deg: float = 0.0,
                              n_blocks: int = 10) -> dict | None:
    """Paper Eq. (2) from the every-step time series rows with t_from < t <= t_to (each row's D^c*, D^d* is the
    mean over the DEM steps since the previous row, so these rows cover (t_from, t_to]); None when run.h5 has no
    such columns or fewer than 2 finite rows in the window. Keys are ``TransportResult`` fields."""
    if "D_c_star" not in ts or "D_d_star" not in ts or "Q_star" not in ts:
        return None
    t = np.asarray(ts["t"], float)
    tol = 1e-9 * max(1.0, abs(t_from) if math.isfinite(t_from) else 1.0)
    dc, dd, q = (np.asarray(ts[k], float) for k in ("D_c_star", "D_d_star", "Q_star"))
    sel = (t > t_from + tol) & (t <= t_to + tol) & np.isfinite(dc) & np.isfinite(dd) & np.isfinite(q)
    if np.count_nonzero(sel) < 2:
        return None
    dc, dd, q = dc[sel], dd[sel], q[sel]
    half = eq2_power_input(q, slope_deg)  # paper Eq. (2), the formula of summary.json (diagnostics/dissipation.py)
    res_t = half - dc - dd
    half_mean = float(half.mean())
    ok = half_mean != 0
    return {"D_c_star": float(dc.mean()), "D_c_star_err": block_sem(dc, n_blocks), "D_d_star": float(dd.mean()),
            "D_d_star_err": block_sem(dd, n_blocks), "balance_Q_star": float(q.mean()),
            "balance_residual": energy_balance_residual(q.mean(), dc.mean(), dd.mean(), slope_deg),
            "balance_residual_err": block_sem(res_t, n_blocks) / abs(half_mean) if ok else float("nan"),
            "energy_balance_source": "timeseries"}
