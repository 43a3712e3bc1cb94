"""Unit tests of the fixes found on real runs: added mass / glue in the non-contact acceleration, the z_r rule."""
import numpy as np
import pytest

from postprocess.profiles import ProfileAccumulator, Profiles
from postprocess.transport import bed_elevation

EPS = 0.5 / 2.65


def _acc(n, fixed=None):
    return ProfileAccumulator(np.linspace(0, 2, 5), 1.0, np.full(n, np.pi / 6), np.full(n, 0.5), [0, 0, -1.0],
                              added_mass_ratio=EPS, fixed=fixed)


def test_noncontact_acceleration_free_grain_is_its_acceleration():
    """A grain in flight (no contacts): m a = m dv/dt, where the simulation has m (1 + eps) dv/dt = F^d + m g."""
    m = np.pi / 6
    fd = np.array([[0.3, 0.0, 0.1]])
    a = _acc(1).noncontact_acceleration(np.zeros((1, 3)), fd)
    dvdt = (fd / m + np.array([0, 0, -1.0])) / (1 + EPS)
    assert np.allclose(a, dvdt)
    # without the added-mass force the old definition F^d/m + g is larger by (1 + eps)
    assert not np.allclose(a, fd / m + np.array([0, 0, -1.0]), rtol=0.1)


def test_noncontact_acceleration_resting_and_glued_grains():
    """Resting grain (F^c = -m g, dv/dt = 0): a = g, the added-mass force vanishes; glued grain: a = -F^c/m."""
    m = np.pi / 6
    fc = np.array([[0.0, 0.0, m], [0.2, 0.0, 3.0]])
    a = _acc(2, fixed=np.array([False, True])).noncontact_acceleration(fc, np.zeros((2, 3)))
    assert np.allclose(a[0], [0, 0, -1.0])
    assert np.allclose(a[1], -fc[1] / m)


def _profiles(z, vx, pzz, phi):
    n = z.size
    dz = np.full(n, z[1] - z[0])
    edges = np.concatenate([z - dz / 2, [z[-1] + dz[-1] / 2]])
    zeros3, zeros33 = np.zeros((n, 3)), np.zeros((n, 3, 3))
    P = zeros33.copy()
    P[:, 2, 2] = pzz
    vel = zeros3.copy()
    vel[:, 0] = vx
    return Profiles(edges=edges, z=z, dz=dz, z_mass=z, phi=phi, phi_slice=phi, vel=vel, acc=zeros3, P_kin=zeros33,
                    P_con=P, P=P, gamma_c=zeros33, gamma_d=zeros33, q=np.zeros((n, 3, 3, 3)),
                    contact_power=np.zeros(n), drag_power=np.zeros(n), count=np.full(n, 100.0), n_samples=1,
                    area=1.0)


def test_bed_elevation_window_resists_box_noise():
    """P_zz dvx/dz with a known maximum at z0 = 8.03 (between box centres); box-scale noise on <v_x> moves the
    raw argmax, the windowed rule stays within a box of z0."""
    rng = np.random.default_rng(3)
    z = np.arange(6.0, 10.0, 0.05) + 0.025
    z0, width = 8.03, 0.4
    # vx = integral of a Gaussian production / P_zz with P_zz linear: choose dvx/dz = G(z)/P_zz
    pzz = np.clip(1.0 - 0.1 * (z - 6.0), 0.05, None)
    g = np.exp(-0.5 * ((z - z0) / width) ** 2)
    vx = np.cumsum(g / pzz) * 0.05
    hits_raw, hits_win = [], []
    for _ in range(20):
        noisy = vx + 0.02 * rng.standard_normal(z.size)
        prof = _profiles(z, noisy, pzz, np.full(z.size, 0.5))
        hits_win.append(abs(bed_elevation(prof, 0.25) - z0))
        hits_raw.append(abs(bed_elevation(prof, 0.0) - z0))
    assert np.median(hits_win) < 0.05
    assert np.median(hits_raw) > np.median(hits_win)
    # noiseless: both find the maximum to a fraction of a box
    prof = _profiles(z, vx, pzz, np.full(z.size, 0.5))
    assert bed_elevation(prof, 0.25) == pytest.approx(z0, abs=0.03)
    assert bed_elevation(prof, 0.0) == pytest.approx(z0, abs=0.03)


def test_box_momentum_balance_is_exact_for_a_loaded_column():
    """A resting column (contacts carry the weight above, a = g): the box form of the momentum balance holds to
    round-off in every box, including the boxes holding grain centres, where the edge form interpolates."""
    from postprocess.transport import momentum_balance, momentum_balance_residual

    m = np.pi / 6
    n = 5
    pos = np.column_stack([np.full(n, 0.5), np.full(n, 0.5), 0.5 + np.arange(n) * 0.97 + 0.013])
    fc = np.zeros((n, 3))
    pi, pj, pf, pb = [], [], [], []
    for k in range(n - 1):
        F = np.array([0.02 * (n - 1 - k), 0.0, m * (n - 1 - k)])  # weight above, plus a shear load
        pi.append(k + 1), pj.append(k), pf.append(F), pb.append(pos[k + 1] - pos[k])
        fc[k + 1] += F
        fc[k] -= F
    fd = np.zeros((n, 3))
    fd[:, 0] = -fc[:, 0]  # the "drag" balances the shear: every grain at rest
    fd[0, 0] = 0.0
    fixed = np.zeros(n, bool)
    fixed[0] = True
    acc = ProfileAccumulator(np.arange(0.0, 5.01, 0.05), 1.0, np.full(n, m), np.full(n, 0.5), [0, 0, -1.0],
                             added_mass_ratio=EPS, fixed=fixed)
    acc.add(pos, np.zeros((n, 3)), fc, fd, pi, pj, np.array(pf), np.array(pb))
    prof = acc.result()
    z, r, scale = momentum_balance_residual(prof, z_min=1.0)
    assert np.nanmax(np.abs(r[:, [0, 2]])) < 1e-12
    ze, Pe, le = momentum_balance(prof)  # the edge form is only second-order accurate here
    assert np.nanmax(np.abs(Pe - le)[ze > 1.0, 2]) > 1e-3


def test_fluid_force_added_mass_detection():
    from postprocess.reader import RunData

    def rd(desc):
        return RunData(path=None, s=2.65, Ga=50, Theta=0.2, slope_deg=0, area=1, radius=np.zeros(1),
                       mass=np.zeros(1), fixed=np.zeros(1, bool), timeseries={}, summary={},
                       scene={"resolved": {"added_mass_enabled": True}}, snapshot_t=np.zeros(0),
                       fluid_force_description=desc)

    old = rd("drag on each grain (buoyancy and gravity excluded; added mass is in the inertial mass)")
    new = rd("drag + added-mass force on each grain (buoyancy and gravity excluded): m dv/dt = contact_force + m g "
             "+ fluid_force")
    reverted = rd("drag on each grain (buoyancy and gravity excluded); with added mass on, (1 + 0.5/s) m dv/dt = "
                  "contact_force + m g + fluid_force")
    assert old.added_mass_correction == pytest.approx(0.5 / 2.65) and not old.fluid_force_has_added_mass
    assert reverted.added_mass_correction == pytest.approx(0.5 / 2.65)
    assert new.added_mass_correction == 0.0 and new.fluid_force_has_added_mass
