"""run.h5 (ARCHITECTURE.md layout, format_version 1) read back into arrays; synthetic runs for the CLI."""
import json
import math

import h5py
import numpy as np
import pytest

from postprocess.reader import read_run, scene_parameters
from postprocess.transport import analyze_run

M = math.pi / 6


@pytest.fixture
def rng():
    return np.random.default_rng(168001)


def synthetic_samples(rng, theta, s=2.65, n_col=40, layers=4, n_samples=6, theta_t=0.04, mu_b=0.63,
                      vx_t=2.0, c_m=1.7):
    """A resting bed of columns (contacts carry the weight above) and grains hopping above it.

    The hopping layer holds M* = (Theta - theta_t)/mu_b with a mean speed vx* = vx_t (1 + c_m M*) and
    v_x growing with height, so that P_zz d<v_x>/dz peaks at the bed top.
    """
    area = float(n_col)
    n_mob = max(int(round((theta - theta_t) / mu_b * area / M)), 3)
    m_star = n_mob * M / area
    vbar = vx_t * (1 + c_m * m_star) * math.sqrt(s)
    z_top = 0.505 + layers - 1  # centres just above the box edges (dz = 0.05)
    out = []
    for _ in range(n_samples):
        bed = np.array([[c + 0.5, 0.5, 0.505 + k] for c in range(n_col) for k in range(layers)])
        zh = z_top + 1.0 + rng.uniform(0, 3.0, n_mob)
        hop = np.column_stack([rng.uniform(0, n_col, n_mob), np.full(n_mob, 0.5), zh])
        pos = np.vstack([bed, hop])
        vel = np.zeros_like(pos)
        vel[len(bed):, 0] = vbar * (zh - z_top) / 2.5
        vel[len(bed):, 2] = 0.05 * rng.standard_normal(n_mob)
        vel[layers - 1:len(bed):layers, 0] = 0.002 * vbar  # the top bed layer creeps (contact dissipation)
        fc = np.zeros_like(pos)
        fd = np.zeros_like(pos)
        fd[len(bed):, 0] = 0.05 * M
        pi, pj, pf, pb = [], [], [], []
        load = n_mob * M / n_col
        for c in range(n_col):
            for k in range(layers - 1):
                F = np.array([0.0, 0.0, load + M * (layers - 1 - k)])
                i, j = c * layers + k + 1, c * layers + k
                pi.append(i), pj.append(j), pf.append(F), pb.append([0, 0, 1.0])
                fc[i] += F
                fc[j] -= F
        out.append(dict(position=pos, velocity=vel, contact_force=fc, fluid_force=fd, pair_i=pi, pair_j=pj,
                        force=pf, branch=pb))
    fixed = np.zeros(len(out[0]["position"]), np.uint8)
    fixed[: n_col * layers: layers] = 1
    return out, area, fixed


def write_run(path, samples, fixed, s=2.65, Ga=50.0, Theta=0.1, length=40.0, width=1.0, summary=None):
    """Write a run folder in the run.h5 layout of ARCHITECTURE.md."""
    path.mkdir(parents=True, exist_ok=True)
    n = len(fixed)
    scene = {"physics": {"s": s, "Ga": Ga, "Theta": Theta, "slope_deg": 0.0},
             "domain": {"dims": "quasi2d", "length": length, "width": width}}
    with h5py.File(path / "run.h5", "w") as f:
        f.attrs["format_version"] = 1
        f.attrs["code_version"] = "test"
        f.attrs["scene_toml"] = ""
        f.attrs["scene_json"] = json.dumps(scene)
        f.attrs["units"] = json.dumps({"length": "d"})
        f["particles/radius"] = np.full(n, 0.5)
        f["particles/mass"] = np.full(n, M)
        f["particles/fixed"] = fixed
        f["timeseries/t"] = np.arange(len(samples), dtype=float)
        sn = f.create_group("snapshots")
        sn["t"] = np.arange(len(samples), dtype=float)
        for key in ("position", "velocity", "contact_force", "fluid_force"):
            sn[key] = np.array([smp[key] for smp in samples])
        sn["omega"] = np.zeros((len(samples), n, 3))
        counts = np.array([len(smp["pair_i"]) for smp in samples])
        sn["contact_start"] = np.concatenate([[0], np.cumsum(counts)[:-1]])
        sn["contact_count"] = counts
        c = f.create_group("contacts")
        c["pair_i"] = np.concatenate([smp["pair_i"] for smp in samples]).astype(np.int32)
        c["pair_j"] = np.concatenate([smp["pair_j"] for smp in samples]).astype(np.int32)
        c["force"] = np.concatenate([smp["force"] for smp in samples])
        c["branch"] = np.concatenate([smp["branch"] for smp in samples])
    (path / "summary.json").write_text(json.dumps(summary or {}))
    return path


def test_round_trip_arrays_and_scene(tmp_path, rng):
    samples, area, fixed = synthetic_samples(rng, 0.2)
    write_run(tmp_path / "r", samples, fixed, Theta=0.2, length=area, summary={"steady_from": 2.0})
    run = read_run(tmp_path / "r")
    assert (run.s, run.Ga, run.Theta, run.slope_deg, run.area) == (2.65, 50.0, 0.2, 0.0, area)
    assert run.n_snapshots == len(samples) and run.steady_start() == 2
    assert run.fixed.sum() == fixed.sum()
    snaps = list(run.snapshots())
    for smp, sn in zip(samples, snaps):
        assert np.array_equal(sn.position, smp["position"])
        assert np.array_equal(sn.pair_i, smp["pair_i"]) and np.array_equal(sn.pair_force, np.array(smp["force"]))
    assert np.allclose(run.gravity, [0, 0, -1])


def test_scene_parameters_quasi2d_width_zero_is_one_d():
    p = scene_parameters({"physics": {"s": 2000, "Ga": 5, "Theta": 0.05}, "domain": {"length": 1181, "width": 0}})
    assert p["area"] == 1181 and p["slope_deg"] == 0.0
    with pytest.raises(KeyError):
        scene_parameters({"physics": {"s": 2000, "Ga": 5}, "domain": {"length": 1}})


def test_analyze_run_on_synthetic_bed(tmp_path, rng):
    theta = 0.2
    samples, area, fixed = synthetic_samples(rng, theta)
    run = read_run(write_run(tmp_path / "r", samples, fixed, Theta=theta, length=area))
    prof, res = analyze_run(run)
    assert res.z_r == pytest.approx(3.525)  # centre of the box at the bed top (the velocity jumps there)
    above = np.mean([np.sum(M * (s["position"][:, 2] >= res.z_r)) for s in samples]) / area
    assert res.M_star == pytest.approx(above, rel=1e-12)
    assert res.M_star == pytest.approx((len(fixed) - 160) * M / area, rel=1e-12)  # the hoppers, not the bed
    q = np.mean([np.sum(M * s["velocity"][:, 0]) for s in samples]) / area
    assert res.Q_star == pytest.approx(q / math.sqrt(2.65), rel=1e-12)
    assert res.vx_star == pytest.approx(res.Q_star / res.M_star, rel=1e-12)


def test_postprocess_reads_run_folders_only_through_demcouple_io():
    """One run.h5 reader (demcouple.io.hdf5.RunFileReader, via demcouple.io.run_folder.open_run): no module of
    postprocess opens HDF5 itself or parses the stored scene (issue 11)."""
    from pathlib import Path

    import postprocess

    for path in sorted(Path(postprocess.__file__).parent.glob("*.py")):
        text = path.read_text()
        assert "import h5py" not in text and "scene_json" not in text, path.name
