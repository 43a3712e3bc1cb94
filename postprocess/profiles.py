"""Coarse-grained height profiles from particle samples (Pähtz & Durán 2020, supplement Eqs. S5-S9).

Owns: ``BinningRule``, ``make_edges``, ``line_kernel_fractions``, ``ProfileAccumulator``, ``Profiles``,
``compute_profiles``. NumPy/SciPy only; reads nothing, imports no simulation code.

Coarse graining (stated rule): the delta kernels of Eqs. S5-S9 are box averages over boxes
Delta x Delta z (Delta = bed area). A particle belongs to the box holding its *centre* (the paper's centre
delta); ``phi_slice`` additionally gives phi from exact sphere-slice volumes. Contact terms use the line
kernel K: each box receives the fraction of the branch segment z^n -> z^m that lies inside it (exact
per-box overlap), divided by the box height. Time average = plain mean over the samples given.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
from scipy import sparse

from demcouple.diagnostics.bed_surface import MIN_COUNT, PHI_DENSE, merge_rarefied

__all__ = ["BinningRule", "make_edges", "line_kernel_fractions", "sphere_slice_volumes",
           "ProfileAccumulator", "Profiles", "compute_profiles"]


@dataclass(frozen=True)
class BinningRule:
    """How the boxes over z are chosen.

    The region where phi >= ``phi_dense`` (dense and dilute flow, paper: phi >~ 0.1) always gets boxes of
    height ``dz``. Rarefied regions (phi < ``phi_dense``, from a first pass with boxes ``dz``) get:

    - ``mode="merge"`` (default): consecutive rarefied fine boxes are merged, bottom to top, until a box
      holds at least ``min_count`` particle samples (centres summed over all samples) or reaches
      ``dz_max``; a short remainder at the top joins the box below it.
    - ``mode="geometric"``: above the highest dense box, heights grow as dz * growth^k, capped at ``dz_max``.
    - ``mode="uniform"``: boxes ``dz`` everywhere.

    Attributes
    ----------
    dz : float
        Box height in dense regions [d]. Paper: 0.05.
    phi_dense : float
        Volume fraction separating dense/dilute from rarefied [-]. Paper: ~0.1.
    min_count : int
        ``merge``: particle samples per rarefied box.
    growth : float
        ``geometric``: ratio of successive box heights.
    dz_max : float
        Largest box height [d].
    z_min, z_max : float or None
        Profile range [d]; default: from the lowest to the highest sampled centre.
    """

    mode: str = "merge"
    dz: float = 0.05
    phi_dense: float = PHI_DENSE
    min_count: int = MIN_COUNT
    growth: float = 1.2
    dz_max: float = 10.0
    z_min: float | None = None
    z_max: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("merge", "geometric", "uniform"):
            raise ValueError(f"BinningRule.mode must be merge, geometric or uniform, not {self.mode!r}")
        if self.dz <= 0 or self.dz_max < self.dz or self.growth < 1.0:
            raise ValueError("BinningRule needs dz > 0, dz_max >= dz, growth >= 1")


def make_edges(z: np.ndarray, volume: np.ndarray, area: float, n_samples: int,
               rule: BinningRule = BinningRule()) -> np.ndarray:
    """Box edges [d] for centres ``z`` (all samples concatenated) following ``rule``.

    Parameters
    ----------
    z : ndarray, shape (n,)
        Particle centre heights of all samples [d].
    volume : ndarray, shape (n,)
        Particle volumes [d^3].
    area : float
        Bed area Delta [d^2].
    n_samples : int
        Number of samples that ``z`` concatenates (for the time average of phi).
    """
    z = np.asarray(z, float)
    lo = rule.z_min if rule.z_min is not None else (np.floor(z.min() / rule.dz) * rule.dz if z.size else 0.0)
    hi = rule.z_max if rule.z_max is not None else (z.max() + 1e-9 if z.size else lo + rule.dz)
    n_fine = max(int(np.ceil((hi - lo) / rule.dz)), 1)
    fine = lo + rule.dz * np.arange(n_fine + 1)
    if rule.mode == "uniform" or z.size == 0:
        return fine
    idx = np.clip(np.searchsorted(fine, z, side="right") - 1, 0, n_fine - 1)
    inside = (z >= fine[0]) & (z <= fine[-1])
    counts = np.bincount(idx[inside], minlength=n_fine)
    phi = np.bincount(idx[inside], weights=volume[inside], minlength=n_fine) / (area * rule.dz * max(n_samples, 1))
    dense = phi >= rule.phi_dense
    if rule.mode == "geometric":
        top = int(np.nonzero(dense)[0].max()) + 1 if dense.any() else 0
        edges = list(fine[: top + 1])
        width = rule.dz
        while edges[-1] < fine[-1]:
            width = min(width * rule.growth, rule.dz_max)
            edges.append(edges[-1] + width)
        return np.asarray(edges)
    # merge: the one rarefied-box merge (demcouple.diagnostics.bed_surface), capped at dz_max
    return merge_rarefied(fine, phi, counts, rule.phi_dense, rule.min_count, rule.dz_max)[0]


def _box_index(edges: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Index of the box holding each z, or -1 outside [edges[0], edges[-1]]."""
    k = np.searchsorted(edges, z, side="right") - 1
    k[z == edges[-1]] = edges.size - 2
    k[(z < edges[0]) | (z > edges[-1])] = -1
    return k


def line_kernel_fractions(edges: np.ndarray, z_a: np.ndarray, z_b: np.ndarray):
    """Exact fraction of each segment [z_a, z_b] inside each box (the line kernel K times dz).

    Returns ``(segment, box, fraction)`` triplets (sparse form); for each segment the fractions over the
    boxes sum to 1 when the segment lies in the profile range (less when it sticks out). A horizontal
    segment (z_a == z_b) puts fraction 1 into the box holding it.
    """
    z_lo, z_hi = np.minimum(z_a, z_b), np.maximum(z_a, z_b)
    n_box = edges.size - 1
    k_lo = np.clip(np.searchsorted(edges, z_lo, side="right") - 1, 0, n_box - 1)
    k_hi = np.clip(np.searchsorted(edges, z_hi, side="right") - 1, 0, n_box - 1)
    length = z_hi - z_lo
    flat = length <= 1e-12
    seg_l, box_l, frac_l = [], [], []
    span = int((k_hi - k_lo).max()) + 1 if z_lo.size else 0
    seg = np.arange(z_lo.size)
    for o in range(span):
        k = k_lo + o
        ok = k <= k_hi
        kk = k[ok]
        lo = np.maximum(edges[kk], z_lo[ok])
        hi = np.minimum(edges[kk + 1], z_hi[ok])
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(flat[ok], 1.0 if o == 0 else 0.0, np.clip(hi - lo, 0.0, None) / length[ok])
        keep = frac > 0
        seg_l.append(seg[ok][keep])
        box_l.append(kk[keep])
        frac_l.append(frac[keep])
    if not seg_l:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    seg_o, box_o, frac_o = np.concatenate(seg_l), np.concatenate(box_l), np.concatenate(frac_l)
    # flat segments outside the range
    out = flat[seg_o] & ((z_lo[seg_o] < edges[0]) | (z_lo[seg_o] > edges[-1]))
    return seg_o[~out], box_o[~out], frac_o[~out]


def sphere_slice_volumes(edges: np.ndarray, z: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Exact volume of each sphere inside each box, summed over spheres, shape (n_box,) [d^3].

    Volume of a sphere of radius r below a plane at height h above its lowest point:
    pi h^2 (3 r - h)/3, 0 <= h <= 2r.
    """
    def below(plane, zc, r):
        h = np.clip(plane - (zc - r), 0.0, 2 * r)
        return np.pi * h * h * (3 * r - h) / 3.0

    n_box = edges.size - 1
    k_lo = np.clip(np.searchsorted(edges, z - radius, side="right") - 1, 0, n_box - 1)
    k_hi = np.clip(np.searchsorted(edges, z + radius, side="right") - 1, 0, n_box - 1)
    out = np.zeros(n_box)
    for o in range(int((k_hi - k_lo).max()) + 1 if z.size else 0):
        k = k_lo + o
        ok = k <= k_hi
        kk = k[ok]
        v = below(edges[kk + 1], z[ok], radius[ok]) - below(edges[kk], z[ok], radius[ok])
        out += np.bincount(kk, weights=v, minlength=n_box)
    return out


@dataclass(frozen=True)
class Profiles:
    """Time-averaged profiles on boxes (internal units d = rho_p = g~ = 1).

    Index convention of the paper: P_ij = rho_p phi <c_i c_j> + (1/2 Delta) < sum F^mn_j (x^m - x^n)_i K >,
    so P[:, 2, 0] is P_zx. Shapes: (n,) scalars, (n, 3) vectors, (n, 3, 3), (n, 3, 3, 3).

    Attributes
    ----------
    edges : (n+1,) [d];  z : (n,) box centres [d];  dz : (n,) [d]
    z_mass : (n,) mass-weighted mean centre height in each box [d] (nan when empty)
    phi : (n,) volume fraction from centre deltas (Eq. S6);  phi_slice : (n,) from exact slice volumes
    vel : (n, 3) <v> [sqrt(g~ d)];  acc : (n, 3) <a>, a = non-contact acceleration [g~]
    P_kin, P_con, P : (n, 3, 3) stress [rho_p g~ d] (Eq. S7)
    gamma_c, gamma_d : (n, 3, 3) dissipation tensors [rho_p g~^1.5 d^0.5] (Eqs. S8a, S8b)
    q : (n, 3, 3, 3) heat flux q_ijk (Eq. S9)
    contact_power, drag_power : (n,) (1/Delta)<sum F^c_(x v_z) delta(z - z^n)> and the fluid-force analogue
    count : (n,) particle samples per box;  n_samples : int;  area : float [d^2]
    load : (n, 3) box average over z of -int_z^top rho_p phi <a_i> dz' (the right side of the integrated
        momentum balance, exact per grain centre: a grain in the box counts for the part of the box below it),
        to compare with the box values of P_zi; for the contact part the comparison is an identity per sample
    """

    edges: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    z_mass: np.ndarray
    phi: np.ndarray
    phi_slice: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    P_kin: np.ndarray
    P_con: np.ndarray
    P: np.ndarray
    gamma_c: np.ndarray
    gamma_d: np.ndarray
    q: np.ndarray
    contact_power: np.ndarray
    drag_power: np.ndarray
    count: np.ndarray
    n_samples: int
    area: float
    load: np.ndarray | None = None

    def table(self) -> tuple[list[str], np.ndarray]:
        """Column names and a (n, n_columns) array for CSV output."""
        cols = {"z": self.z, "dz": self.dz, "phi": self.phi, "phi_slice": self.phi_slice,
                "vx": self.vel[:, 0], "vz": self.vel[:, 2], "ax": self.acc[:, 0], "az": self.acc[:, 2]}
        names = "xyz"
        for i, j in ((0, 0), (1, 1), (2, 2), (2, 0), (0, 2)):
            cols[f"P_{names[i]}{names[j]}"] = self.P[:, i, j]
            cols[f"Pkin_{names[i]}{names[j]}"] = self.P_kin[:, i, j]
        cols["gamma_c_xz_sym"] = 0.5 * (self.gamma_c[:, 0, 2] + self.gamma_c[:, 2, 0])
        cols["gamma_d_xz_sym"] = 0.5 * (self.gamma_d[:, 0, 2] + self.gamma_d[:, 2, 0])
        cols["gamma_c_ii"] = np.einsum("nii->n", self.gamma_c)
        cols["gamma_d_ii"] = np.einsum("nii->n", self.gamma_d)
        cols["q_zxz_sym"] = 0.5 * (self.q[:, 2, 0, 2] + self.q[:, 2, 2, 0])
        cols["q_zii"] = np.einsum("nii->n", self.q[:, 2])
        cols["contact_power"] = self.contact_power
        cols["drag_power"] = self.drag_power
        cols["count"] = self.count
        return list(cols), np.column_stack(list(cols.values()))


class ProfileAccumulator:
    """Sums the box moments of Eqs. S5-S9 sample by sample; ``result()`` gives the time average.

    Parameters
    ----------
    edges : ndarray, shape (n+1,)
        Box edges [d] (``make_edges``).
    area : float
        Bed area Delta [d^2].
    mass, radius : ndarray, shape (n_particles,)
        [rho_p d^3], [d].
    gravity : ndarray, shape (3,)
        Body acceleration added to fluid_force/m to give the non-contact acceleration a [g~].
    added_mass_ratio : float
        epsilon = C_a rho_f/rho_p when the run had added mass carried in the inertial mass m (1 + epsilon)
        and ``fluid_force`` is the drag only (run.h5 before commit 35e0606); 0 when ``fluid_force`` already
        includes the added-mass force (then m dv/dt = F^c + m g + fluid_force and a = fluid_force/m + g).
    fixed : ndarray, shape (n_particles,), bool, optional
        Glued grains.

    Non-contact acceleration ``a`` (so that m a + F^c = m dv/dt with the grain mass m, as in the paper):

    - mobile grains: a = F^d/m + g + a^am, with the added-mass force -epsilon m dv/dt and
      dv/dt = (F^c + F^d + m g) / (m (1 + epsilon)) (the simulation carries added mass in the inertial
      mass; ``fluid_force`` is drag only), i.e. a = [(F^d/m + g) - epsilon F^c/m] / (1 + epsilon);
    - glued grains: dv/dt = 0, so a = -F^c/m (drag, gravity and the glue's support force).
    Without this the momentum balance dP_zi/dz = rho_p phi <a_i> misses -epsilon dP^kin_zi/dz in the
    transport layer (~8 % of tau for s = 2.65) and fails inside the glued layer.
    """

    def __init__(self, edges, area, mass, radius, gravity, added_mass_ratio=0.0, fixed=None):
        self.edges = np.asarray(edges, float)
        self.area = float(area)
        self.mass = np.asarray(mass, float)
        self.radius = np.asarray(radius, float)
        self.volume = 4.0 / 3.0 * np.pi * self.radius ** 3
        self.gravity = np.asarray(gravity, float)
        self.added_mass_ratio = float(added_mass_ratio)
        self.fixed = np.zeros(self.mass.size, bool) if fixed is None else np.asarray(fixed, bool)
        n = self.edges.size - 1
        self.n = n
        self.n_samples = 0
        self.S = {k: np.zeros((n,) + shp) for k, shp in {
            "count": (), "vol": (), "vol_slice": (), "m": (), "mz": (), "mv": (3,), "mvv": (3, 3),
            "mvvv": (3, 3, 3), "ma": (3,), "mav": (3, 3), "con": (3, 3), "con_v": (3, 3, 3),
            "gam_c": (3, 3), "pc": (), "pd": (), "ma_frac": (3,)}.items()}

    def _deposit(self, rows: np.ndarray, boxes: np.ndarray, weights: np.ndarray, values: np.ndarray) -> np.ndarray:
        """sum over rows of weights * values[rows] into boxes -> (n, ...) ."""
        if rows.size == 0:
            return np.zeros((self.n,) + values.shape[1:])
        mat = sparse.csr_matrix((weights, (boxes, rows)), shape=(self.n, values.shape[0]))
        flat = values.reshape(values.shape[0], -1)
        return np.asarray(mat @ flat).reshape((self.n,) + values.shape[1:])

    def noncontact_acceleration(self, contact_force, fluid_force) -> np.ndarray:
        """Per-grain non-contact acceleration a (class docstring), shape (n_particles, 3) [g~]."""
        m = self.mass[:, None]
        eps = self.added_mass_ratio
        a = (np.asarray(fluid_force, float) / m + self.gravity - eps * np.asarray(contact_force, float) / m) / (1 + eps)
        a[self.fixed] = -np.asarray(contact_force, float)[self.fixed] / m[self.fixed]
        return a

    def add(self, position, velocity, contact_force, fluid_force, pair_i, pair_j, pair_force, pair_branch):
        """Add one sample (arrays as in ``reader.Snapshot``)."""
        S, m = self.S, self.mass
        z = np.asarray(position)[:, 2]
        v = np.asarray(velocity, float)
        fc = np.asarray(contact_force, float)
        fd = np.asarray(fluid_force, float)
        a = self.noncontact_acceleration(fc, fd)
        k = _box_index(self.edges, z)
        inb = np.nonzero(k >= 0)[0]
        kb = k[inb]
        ones = np.ones(inb.size)
        vv = v[:, :, None] * v[:, None, :]
        particle_values = {
            "count": (ones, np.ones((z.size, 1))), "vol": (self.volume[inb], np.ones((z.size, 1))),
            "m": (m[inb], np.ones((z.size, 1))), "mz": (m[inb], z[:, None]), "mv": (m[inb], v),
            "mvv": (m[inb], vv), "mvvv": (m[inb], vv[:, :, :, None] * v[:, None, None, :]),
            "ma": (m[inb], a), "mav": (m[inb], a[:, :, None] * v[:, None, :]),
            "pc": (ones, (0.5 * (fc[:, 0] * v[:, 2] + fc[:, 2] * v[:, 0]))[:, None]),
            "pd": (ones, (0.5 * (fd[:, 0] * v[:, 2] + fd[:, 2] * v[:, 0]))[:, None]),
        }
        frac = (z[inb] - self.edges[kb]) / (self.edges[kb + 1] - self.edges[kb])
        particle_values["ma_frac"] = (m[inb] * frac, a)
        for key, (w, vals) in particle_values.items():
            S[key] += self._deposit(inb, kb, w, vals).reshape(S[key].shape)
        S["vol_slice"] += sphere_slice_volumes(self.edges, z, self.radius)
        pi, pj = np.asarray(pair_i, int), np.asarray(pair_j, int)
        if pi.size:
            F = np.asarray(pair_force, float)
            b = np.asarray(pair_branch, float)
            z_i = z[pi]
            z_j = z_i - b[:, 2]  # the image of j that touches i
            seg, box, frac = line_kernel_fractions(self.edges, z_i, z_j)
            bF = b[:, :, None] * F[:, None, :]  # (c, i, j) = b_i F_j
            S["con"] += self._deposit(seg, box, frac, bF)
            vmid = 0.5 * (v[pi] + v[pj])
            S["con_v"] += self._deposit(seg, box, frac, bF[:, :, :, None] * vmid[:, None, None, :])
            Fdv = F[:, :, None] * (v[pi] - v[pj])[:, None, :]  # F_a (v_i - v_j)_b
            for zz in (z_i, z[pj]):
                kk = _box_index(self.edges, zz)
                ok = np.nonzero(kk >= 0)[0]
                S["gam_c"] += self._deposit(ok, kk[ok], 0.5 * np.ones(ok.size), Fdv)
        self.n_samples += 1

    def result(self) -> Profiles:
        """Time-averaged profiles (divide the sums by the number of samples)."""
        S, n_s = self.S, max(self.n_samples, 1)
        dz = np.diff(self.edges)
        vol_norm = self.area * dz * n_s
        phi = S["vol"] / vol_norm
        with np.errstate(invalid="ignore", divide="ignore"):
            mm = np.where(S["m"] > 0, S["m"], np.nan)
            mean = lambda key: S[key] / mm.reshape((-1,) + (1,) * (S[key].ndim - 1))  # noqa: E731
            vel, acc, vv, vvv, av = mean("mv"), mean("ma"), mean("mvv"), mean("mvvv"), mean("mav")
            z_mass = S["mz"] / mm
        rho_phi = np.nan_to_num(S["m"] / vol_norm)  # rho_p phi with rho_p = mass / volume
        vel0, acc0 = np.nan_to_num(vel), np.nan_to_num(acc)
        cov = np.nan_to_num(vv) - vel0[:, :, None] * vel0[:, None, :]
        P_kin = rho_phi[:, None, None] * cov
        P_con = S["con"] / vol_norm[:, None, None]
        third = (np.nan_to_num(vvv)
                 - vel0[:, :, None, None] * np.nan_to_num(vv)[:, None, :, :]
                 - vel0[:, None, :, None] * np.nan_to_num(vv)[:, :, None, :]
                 - vel0[:, None, None, :] * np.nan_to_num(vv)[:, :, :, None]
                 + 2 * vel0[:, :, None, None] * vel0[:, None, :, None] * vel0[:, None, None, :])
        q_con = (S["con_v"] - S["con"][:, :, :, None] * vel0[:, None, None, :]) / vol_norm[:, None, None, None]
        # Eq. S9 contact part (1/2 Delta) sum_mn F^mn_j c^m_k b^mn_i K: the half list holds each pair once and
        # both orders give the same b_i F_j, so it equals the pair sum of b_i F_j K times the mean c_k of the two.
        q = 0.5 * rho_phi[:, None, None, None] * third + q_con
        gamma_c = -S["gam_c"] / vol_norm[:, None, None]
        gamma_d = -rho_phi[:, None, None] * (np.nan_to_num(av) - acc0[:, :, None] * vel0[:, None, :])
        per_box = S["ma"] / (self.area * n_s)  # int over the box of rho_p phi <a>
        above = np.concatenate([np.cumsum(per_box[::-1], axis=0)[::-1][1:], np.zeros((1, 3))])
        load = -(above + S["ma_frac"] / (self.area * n_s))
        return Profiles(edges=self.edges.copy(), z=0.5 * (self.edges[1:] + self.edges[:-1]), dz=dz,
                        z_mass=z_mass, phi=phi, phi_slice=S["vol_slice"] / vol_norm, vel=vel0, acc=acc0,
                        P_kin=P_kin, P_con=P_con, P=P_kin + P_con, gamma_c=gamma_c, gamma_d=gamma_d, q=q,
                        contact_power=S["pc"] / vol_norm, drag_power=S["pd"] / vol_norm, count=S["count"],
                        n_samples=self.n_samples, area=self.area, load=load)


def compute_profiles(samples: Iterable, mass, radius, area: float, gravity, edges=None,
                     rule: BinningRule = BinningRule(), added_mass_ratio: float = 0.0, fixed=None) -> Profiles:
    """Profiles from an iterable of samples (objects with the ``reader.Snapshot`` fields).

    When ``edges`` is None the samples are consumed twice (first pass: centres for ``make_edges``), so pass
    a list or a re-iterable.
    """
    radius = np.asarray(radius, float)
    if edges is None:
        samples = samples if isinstance(samples, (list, tuple)) else list(samples)
        zs = np.concatenate([np.asarray(s.position)[:, 2] for s in samples])
        vol = np.tile(4.0 / 3.0 * np.pi * radius ** 3, len(samples))
        edges = make_edges(zs, vol, area, len(samples), rule)
    acc = ProfileAccumulator(edges, area, mass, radius, gravity, added_mass_ratio, fixed)
    for s in samples:
        acc.add(s.position, s.velocity, s.contact_force, s.fluid_force, s.pair_i, s.pair_j, s.pair_force,
                s.pair_branch)
    return acc.result()
