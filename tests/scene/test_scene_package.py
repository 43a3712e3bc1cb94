"""The scene package's shape (issue 11): it imports nothing from dem/, and the old import paths keep working."""
import subprocess
import sys

import demcouple.config
import demcouple.contact_time
import demcouple.dem.timestep
import demcouple.scene
from tests.scene.scene_cases import ROOT


def test_importing_the_scene_loads_no_dem_module():
    code = ("import sys, demcouple.scene; demcouple.scene.load_scene('examples/fluvial.toml').to_toml(); "
            "print(sorted(m for m in sys.modules if m.startswith(('demcouple.dem', 'numba'))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.strip() == "[]", done.stdout


def test_the_old_config_path_reexports_the_scene():
    assert set(demcouple.config.__all__) == set(demcouple.scene.__all__)
    for name in demcouple.scene.__all__:
        assert getattr(demcouple.config, name) is getattr(demcouple.scene, name), name


def test_dem_timestep_reexports_the_closed_forms_defined_once():
    for name in demcouple.dem.timestep.__all__:
        assert getattr(demcouple.dem.timestep, name) is getattr(demcouple.contact_time, name), name
