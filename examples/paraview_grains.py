"""Grains as spheres coloured by speed beside the fluid column, from a run's ParaView series.

Opens ``RUN_DIR/vtk/grains.pvd`` (one ``.vtu`` of grain centres per output time) and, when present,
``RUN_DIR/vtk/fluid.pvd`` (the 1D mixing-length column as a polyline along z). Grains are drawn as sphere
glyphs of their own radius, coloured by |velocity|; the fluid line is a tube coloured by u, and beside it
upstream of it the profile u(z) is drawn as a curve (u = 0 a quarter bed length left of the line, u_max
at the line), so the log layer above the bed is visible.
All quantities are in the code's units (d, rho_p, g~); velocities in sqrt(g~ d).

Run with ParaView's Python (Debian: ``apt install python3-paraview``)::

    pvpython examples/paraview_grains.py RUN_DIR                       # interactive window
    pvpython examples/paraview_grains.py RUN_DIR --screenshot out.png  # offscreen, last frame
    pvpython examples/paraview_grains.py RUN_DIR --screenshot out.png --time 2.0

Debian's ParaView renders through X only (``--force-offscreen-rendering`` still needs a display), so
without ``DISPLAY`` the script re-runs itself under ``xvfb-run`` (``apt install xvfb``). Cost: a few
seconds for 10^4 grains.
"""
import argparse
import os
import shutil
import subprocess
import sys

# Inputs
parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("run_dir", help="run folder holding vtk/grains.pvd (and vtk/fluid.pvd)")
parser.add_argument("--screenshot", help="write a PNG here instead of opening a window")
parser.add_argument("--time", type=float, default=None, help="simulated time to show (default: last frame)")
parser.add_argument("--resolution", type=int, nargs=2, default=[1600, 900], metavar=("W", "H"))
args = parser.parse_args()

grains_pvd = os.path.join(args.run_dir, "vtk", "grains.pvd")
fluid_pvd = os.path.join(args.run_dir, "vtk", "fluid.pvd")
if not os.path.isfile(grains_pvd):
    sys.exit(f"paraview_grains: {grains_pvd} not found")

if not os.environ.get("DISPLAY") and not os.environ.get("DEMCOUPLE_UNDER_XVFB"):
    xvfb, pvpython = shutil.which("xvfb-run"), shutil.which("pvpython")
    if xvfb is None or pvpython is None:
        sys.exit("paraview_grains: no DISPLAY and no xvfb-run; install xvfb or run with a display")
    os.environ["DEMCOUPLE_UNDER_XVFB"] = "1"
    # xvfb-run can hand over a display that does not accept the connection yet ("bad X server connection", VTK
    # aborts: exit 134; seen once in four CI runs of the test): start a fresh server, up to three times
    for attempt in range(1, 4):
        code = subprocess.call([xvfb, "-a", "-s", "-screen 0 1920x1080x24", pvpython, *sys.argv])
        if code != 134:
            break
        print(f"paraview_grains: the virtual X server refused the connection (try {attempt} of 3)", file=sys.stderr)
    sys.exit(code)

from paraview import simple as pv  # noqa: E402  (after the display check: importing needs no X, rendering does)

# Grains
grains = pv.PVDReader(registrationName="grains", FileName=grains_pvd)
times = list(grains.TimestepValues or [0.0])
t_show = times[-1] if args.time is None else min(times, key=lambda t: abs(t - args.time))
scene = pv.GetAnimationScene()
scene.UpdateAnimationUsingDataTimeSteps()
scene.AnimationTime = t_show

view = pv.GetActiveViewOrCreate("RenderView")
view.ViewSize = list(args.resolution)
view.Background = [1.0, 1.0, 1.0]
try:
    view.UseColorPaletteForBackground = 0  # ParaView >= 5.10; otherwise the palette wins over Background
except AttributeError:
    pass
view.OrientationAxesVisibility = 1

spheres = pv.Glyph(registrationName="spheres", Input=grains, GlyphType="Sphere")
spheres.ScaleArray = ["POINTS", "radius"]
spheres.ScaleFactor = 2.0  # the glyph source has radius 0.5, so this draws spheres of radius `radius`
spheres.GlyphMode = "All Points"
spheres.OrientationArray = ["POINTS", "No orientation array"]
spheres.GlyphType.ThetaResolution = 16
spheres.GlyphType.PhiResolution = 12
sphere_display = pv.Show(spheres, view)
pv.ColorBy(sphere_display, ("POINTS", "velocity", "Magnitude"))
speed_lut = pv.GetColorTransferFunction("velocity")
speed_lut.ApplyPreset("Viridis (matplotlib)", True)
sphere_display.RescaleTransferFunctionToDataRange(False, True)
sphere_display.SetScalarBarVisibility(view, True)
speed_bar = pv.GetScalarBar(speed_lut, view)
speed_bar.Title = "grain speed [sqrt(g~ d)]"
speed_bar.ComponentTitle = ""
speed_bar.WindowLocation = "Any Location"
speed_bar.Position = [0.90, 0.55]
speed_bar.TitleColor = speed_bar.LabelColor = [0.0, 0.0, 0.0]

# Fluid
if os.path.isfile(fluid_pvd):
    fluid = pv.PVDReader(registrationName="fluid", FileName=fluid_pvd)
    fluid.UpdatePipeline(t_show)
    if fluid.GetDataInformation().GetNumberOfPoints() > 0:
        (x0, x1, _, _, z0, z1) = grains.GetDataInformation().GetBounds()
        u_max = max(abs(v) for v in fluid.PointData["u"].GetRange()) or 1.0
        scale = 0.25 * (x1 - x0) / u_max  # the u(z) curve spans a quarter of the bed length

        tube = pv.Tube(registrationName="fluid_line", Input=fluid)
        tube.Radius = 0.15
        tube_display = pv.Show(tube, view)
        pv.ColorBy(tube_display, ("POINTS", "u"))
        u_lut = pv.GetColorTransferFunction("u")
        u_lut.ApplyPreset("Cool to Warm", True)
        tube_display.RescaleTransferFunctionToDataRange(False, True)
        tube_display.SetScalarBarVisibility(view, True)
        u_bar = pv.GetScalarBar(u_lut, view)
        u_bar.Title = "u [sqrt(g~ d)]"
        u_bar.WindowLocation = "Any Location"
        u_bar.Position = [0.90, 0.08]
        u_bar.TitleColor = u_bar.LabelColor = [0.0, 0.0, 0.0]

        curve = pv.Calculator(registrationName="u_of_z", Input=fluid)
        curve.CoordinateResults = 1
        curve.Function = f"coords + iHat*(u - {u_max!r})*{scale!r}"
        curve_display = pv.Show(curve, view)
        curve_display.DiffuseColor = [0.1, 0.2, 0.7]
        curve_display.AmbientColor = [0.1, 0.2, 0.7]
        pv.ColorBy(curve_display, None)
        curve_display.LineWidth = 3.0

# View: from -y (x to the right, z up), everything in frame
view.ViewTime = t_show
pv.Render(view)
view.CameraPosition = [0.0, -1.0, 0.0]
view.CameraFocalPoint = [0.0, 0.0, 0.0]
view.CameraViewUp = [0.0, 0.0, 1.0]
view.ResetCamera(False)
text = pv.Text(registrationName="time", Text=f"t = {t_show:g} sqrt(d/g~)")
text_display = pv.Show(text, view)
text_display.Color = [0.0, 0.0, 0.0]
text_display.WindowLocation = "Upper Left Corner"

# Run
if args.screenshot:
    pv.SaveScreenshot(args.screenshot, view, ImageResolution=list(args.resolution))
    print(f"paraview_grains: wrote {args.screenshot} (t = {t_show:g})")
else:
    pv.Interact(view)
