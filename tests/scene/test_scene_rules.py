"""Scene's cross-section rules (scene/scene.py, scene/bounds.py): the time step against the stability limits,
the periods, the quasi-2D slab width, the glued layer; Scene.replace re-validates, sections are frozen."""
import dataclasses
import math
import re

import pytest

from demcouple import constants as C
from demcouple import contact_time as timestep
from demcouple.scene import Domain, RunControl, SceneError, scene_from_dict
from tests.scene.scene_cases import BASE, ROOT, expect_error, with_


# --- time step ------------------------------------------------------------------------------------------
def test_dt_above_the_stability_limit():
    scene = scene_from_dict(BASE)
    limit = scene.stability_limit
    m_ij = timestep.smallest_pair_mass(C.DEFAULT_POLYDISPERSITY)
    k_t = C.TANGENTIAL_STIFFNESS_RATIO * C.DEFAULT_STIFFNESS
    assert limit == min(timestep.stability_limit(C.DEFAULT_STIFFNESS, C.DEFAULT_RESTITUTION, m_ij),
                        timestep.tangential_stability_limit(k_t, C.DEFAULT_RESTITUTION, m_ij),
                        timestep.tangential_stability_limit(k_t, C.DEFAULT_RESTITUTION, m_ij, 0.5 / 2.65))
    message = expect_error(with_(numerics={"dt": 1.01 * limit}), "numerics.dt", "stability limit", '"auto"')
    assert re.search(r"limit [0-9.e-]+", message)
    scene_from_dict(with_(numerics={"dt": 0.99 * limit}))  # just below: fine


def test_auto_dt_fraction_too_large_for_a_damped_contact():
    expect_error(with_(physics={"restitution": 0.05}, numerics={"dt_fraction": 0.5}), "numerics.dt_fraction")


@pytest.mark.parametrize("ratio", [C.TANGENTIAL_STIFFNESS_RATIO, 0.6, 1.0])
def test_explicit_dt_is_checked_against_the_tangential_spring_too(ratio):
    """Item 4: a dt below the normal mode's limit but above the tangential spring's (tests/dem/test_timestep.py
    shows that spring blowing up there) is refused, naming numerics.dt and the mode."""
    scene = scene_from_dict(with_(numerics={"tangential_stiffness_ratio": ratio}))
    limits = scene.numerics.stability_limits(scene.physics)
    assert limits["tangential"] < limits["normal"] and scene.stability_limit == limits["tangential"]
    dt = 0.5 * (limits["tangential"] + limits["normal"])
    expect_error(with_(numerics={"tangential_stiffness_ratio": ratio, "dt": dt}), "numerics.dt", "tangential",
                 f"{limits['tangential']:.4g}")
    expect_error(with_(numerics={"tangential_stiffness_ratio": ratio, "dt_fraction": 0.5}),
                 "numerics.dt_fraction", "tangential")
    scene_from_dict(with_(numerics={"tangential_stiffness_ratio": ratio, "dt": 0.99 * limits["tangential"]}))
    resolved = scene.to_dict()["resolved"]
    assert resolved["stability_limit_tangential"] == limits["tangential"]
    assert resolved["stability_limit_normal"] == limits["normal"]


# --- issue 10: scenes that passed validation and then crashed or ran wrongly ----------------------------
def test_a_bed_without_a_mobile_grain_is_refused_at_load():
    """Item 1: the glued bottom layer of a 10 d slab takes 10 grains; bed.settle raised a ValueError later."""
    expect_error(with_(domain={"length": 10.0, "bed_layers": 1.0, "height": 50.0}), "domain.bed_layers", "> 1.05")
    expect_error(with_(domain={"length": 10.0, "n_particles": 10, "height": 50.0}), "domain.n_particles", ">= 11")
    smallest = scene_from_dict(with_(domain={"length": 10.0, "n_particles": 11, "height": 50.0})).domain
    assert smallest.n_particles_resolved - smallest.n_glued == 1
    assert scene_from_dict(with_(domain={"length": 10.0, "bed_layers": 1.06, "height": 50.0})).domain.n_particles_resolved == 11
    # 3d: 10 x 4 glued grains, 0.6 x 40/(pi/6) = 45.8 grains per layer
    expect_error(with_(domain={"dims": "3d", "length": 10.0, "width": 4.0, "bed_layers": 0.88, "height": 40.0}),
                 "domain.bed_layers", "> 0.8835")


@pytest.mark.parametrize("dims,length,width", [("quasi2d", 10.0, 1.0), ("quasi2d", 37.5, 1.0), ("3d", 10.0, 4.0),
                                               ("3d", 7.3, 2.6), ("3d", 5.0, 12.0)])
def test_the_glued_count_is_the_glued_layer_of_bed(dims, length, width):
    import numpy as np

    from demcouple.bed import glued_layer

    position, _ = glued_layer(np.random.default_rng(1), None, length, width, dims, 0.2)
    assert position.shape[0] == Domain(dims=dims, length=length, width=width, height=50.0).n_glued


def test_cli_refuses_a_bed_without_a_mobile_grain_with_exit_2():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(ROOT / "examples" / "fluvial.toml"),
                        "--set", "domain.length=10", "--set", "domain.bed_layers=1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "domain.bed_layers" in r.stderr and "1.05" in r.stderr


def test_periodic_lengths_hold_two_contact_distances():
    """Item 2: the kernels take one (the minimum) image: right while every period >= 2 d_max = 2 (1 + p)."""
    expect_error(with_(domain={"dims": "3d", "length": 10.0, "width": 2.0}), "domain.width", ">= 2.4")
    expect_error(with_(physics={"polydispersity": 0.4}, domain={"dims": "3d", "length": 10.0, "width": 2.7}),
                 "domain.width", ">= 2.8")
    assert scene_from_dict(with_(domain={"dims": "3d", "length": 10.0, "width": 2.4})).domain.periodic_width == 2.4
    # the length is checked too; its own lower bound 5 d already exceeds 2 (1 + p) for every p in [0, 0.5)
    assert 2.0 * (1.0 + 0.5) <= 5.0
    expect_error(with_(domain={"length": 4.0}), "domain.length")


def test_quasi2d_slab_width_has_the_range_of_one_grain_layer():
    """Item 3: W in [pi (1 + p)/4, 1 + p]; phi and the drag density scale with 1/W."""
    expect_error(with_(domain={"width": 0.9}), "domain.width", "[0.942478, 1.2]")
    expect_error(with_(domain={"width": 1.3}), "domain.width", "[0.942478, 1.2]")
    expect_error(with_(physics={"polydispersity": 0.3}), "domain.width", "physics.polydispersity = 0.3")
    for width in (0.95, 1.0, 1.2):
        assert scene_from_dict(with_(domain={"width": width})).domain.area == 100.0 * width
    assert scene_from_dict(with_(physics={"polydispersity": 0.0}, domain={"width": 0.8})).domain.width == 0.8


@pytest.mark.parametrize("polydispersity", [0.0, 0.2, 0.45])
def test_the_slab_width_bound_keeps_phi_below_one(polydispersity):
    """A row of the largest grains side by side, as the fluid coupling deposits it (exact sphere slices): phi of
    the cell at their centres is pi d_max/(4 W) (up to the O(dz^2) cell average), 1 at the lower bound."""
    import numpy as np

    from demcouple.scene import quasi2d_width_range
    from demcouple.coupling.averaging import deposit_to_cells

    lo, hi = quasi2d_width_range(polydispersity)
    d_max = 1.0 + polydispersity
    n, dz = 20, 1e-3
    faces = np.concatenate([[0.0], np.arange(-5, 6) * dz + 2.0 + 0.5 * dz, [5.0]])
    z = np.full(n, 2.0)
    for width, below_one in ((lo, True), (0.97 * lo, False)):
        phi, f, b = np.zeros(faces.size - 1), np.zeros(faces.size - 1), np.zeros(faces.size - 1)
        deposit_to_cells(z, np.full(n, 0.5 * d_max), np.zeros(n), np.zeros(n), faces, n * d_max * width, phi, f, b)
        assert phi.max() == pytest.approx(math.pi * d_max / (4.0 * width), rel=1e-6)
        assert (phi.max() <= 1.0) == below_one
    assert hi == d_max


# --- replace and frozen ---------------------------------------------------------------------------------
def test_replace_revalidates():
    scene = scene_from_dict(BASE)
    other = scene.replace(physics={"Theta": 0.1})
    assert other.physics.Theta == 0.1 and scene.physics.Theta == 0.3
    assert scene.replace(domain={"height": 50.0}).fluid.grid_top == 50.0
    with pytest.raises(SceneError, match="physics.s"):
        scene.replace(physics={"s": 0.5})
    with pytest.raises(SceneError, match="physiks"):
        scene.replace(physiks={})
    assert dataclasses.is_dataclass(scene.replace(run=RunControl(duration=5.0)).run)


def test_frozen():
    scene = scene_from_dict(BASE)
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.physics.s = 3.0  # type: ignore[misc]
