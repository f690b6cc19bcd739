"""A ready ParaView view of a case's series: coloured by curvature, points as glyphs, 2D camera.

Runs under ParaView's own Python (``pvpython`` or the ``paraview`` GUI), not the flow virtualenv:
it uses ``paraview.simple`` only and never imports ``flow``. It opens ``CASE_DIR/output/curve.pvd``,
draws the curve as a line and its vertices as sphere glyphs, both coloured by ``curvature``
(``--color``) with the 'Viridis (matplotlib)' colour map and a colour legend, the initial curve
as a grey outline, and fits a 2D camera (looking down -z, parallel projection) to the bounds of
the whole evolution (all times), so the view stays put while the animation plays.

Screenshot, headless (a virtual X display; ParaView's renderer needs one)::

    xvfb-run -a pvpython postprocess/paraview_view.py CASE_DIR --screenshot out.png --size 1200x900
    xvfb-run -a pvpython postprocess/paraview_view.py CASE_DIR --time 0.5 --screenshot t05.png

A ParaView state file (open it with File > Load State, or ``paraview --state=FILE``)::

    pvpython postprocess/paraview_view.py CASE_DIR --state CASE_DIR/output/curve.pvsm

With neither option, the screenshot goes to ``CASE_DIR/output/curve_paraview.png`` and the state
to ``CASE_DIR/output/curve.pvsm``.

In the GUI, where the script gets no arguments, name the case in the ``FLOW_CASE`` environment
variable; the pipeline is built in the running session and left there to explore::

    FLOW_CASE=cases/fig4a-curvature-left paraview --script=postprocess/paraview_view.py

Reuse in your own pvpython script::

    import sys; sys.path.insert(0, "postprocess")
    from paraview_view import build_view, evolution_bounds
    view, reader, camera = build_view("cases/fig4a-curvature-left/output/curve.pvd", size=(1200, 900))
    SaveScreenshot("mine.png", view, ImageResolution=[1200, 900])
"""

import argparse
import json
import os
import sys

from paraview import simple as pvs

COLOR_MAP = "Viridis (matplotlib)"


def find_pvd(path):
    """``CASE_DIR/output/curve.pvd``, ``OUTPUT_DIR/curve.pvd`` or the ``.pvd`` itself."""
    if path.endswith(".pvd") and os.path.isfile(path):
        return os.path.abspath(path)
    for candidate in (os.path.join(path, "output", "curve.pvd"), os.path.join(path, "curve.pvd")):
        if os.path.isfile(candidate):
            return os.path.abspath(candidate)
    raise FileNotFoundError(f"{path}: no curve.pvd in {os.path.join(path, 'output')} or {path} "
                            f"(run `flow run {path}`)")


def timesteps(reader):
    """The series' times as a list of floats (a single time is not a list in ParaView)."""
    values = reader.TimestepValues
    if values is None:
        return [0.0]
    return [float(t) for t in values] if hasattr(values, "__len__") else [float(values)]


def evolution_bounds(reader):
    """``[xmin, xmax, ymin, ymax, zmin, zmax]`` over every time of the series."""
    bounds = None
    for t in timesteps(reader):
        reader.UpdatePipeline(time=t)
        b = reader.GetDataInformation().GetBounds()
        if bounds is None:
            bounds = list(b)
        else:
            bounds = [min(bounds[k], b[k]) if k % 2 == 0 else max(bounds[k], b[k])
                      for k in range(6)]
    return bounds


def fit_camera(view, bounds, size, margin=0.06):
    """A 2D camera from +z with parallel projection, showing ``bounds`` whole in ``size`` pixels.

    The view then shows world y in [cy - s, cy + s] over the image height and x in
    [cx - s w/h, cx + s w/h], with (cx, cy) the focal point and s the parallel scale.
    """
    width, height = size
    cx, cy = 0.5 * (bounds[0] + bounds[1]), 0.5 * (bounds[2] + bounds[3])
    half_w, half_h = 0.5 * (bounds[1] - bounds[0]), 0.5 * (bounds[3] - bounds[2])
    scale = max(half_h, half_w * height / width) * (1.0 + margin)
    extent = max(half_w, half_h, 1e-12)
    view.InteractionMode = "2D"
    view.CameraPosition = [cx, cy, 10.0 * extent + 1.0]
    view.CameraFocalPoint = [cx, cy, 0.0]
    view.CameraViewUp = [0.0, 1.0, 0.0]
    view.CameraParallelProjection = 1
    view.CameraParallelScale = scale


def build_view(pvd, size=(1200, 900), color="curvature", time=None, glyph_scale=0.012,
               line_width=2.0, initial=True, view=None, render=True):
    """Open the series and set up the view; returns ``(view, reader, camera)``.

    ``camera`` is a dict: ``center`` (focal point x, y), ``parallel_scale``, ``time`` shown,
    ``times``, ``bounds`` over all times and ``size``.

    Parameters
    ----------
    pvd : str
        The series index ``curve.pvd``.
    size : (int, int)
        View size in pixels (the camera is fitted for this aspect).
    color : str
        Point array colouring line and glyphs.
    time : float or None
        Time shown (default the last).
    glyph_scale : float
        Glyph diameter as a fraction of the evolution's extent.
    initial : bool
        Also draw the initial curve as a grey outline.
    render : bool
        False: build the pipeline without rendering (saving a state needs no display).
    """
    reader = pvs.PVDReader(registrationName=os.path.basename(os.path.dirname(
        os.path.dirname(pvd))) or "curve", FileName=pvd)
    reader.UpdatePipelineInformation()
    times = timesteps(reader)
    bounds = evolution_bounds(reader)
    extent = max(bounds[1] - bounds[0], bounds[3] - bounds[2], 1e-12)
    if view is None:
        view = pvs.GetActiveViewOrCreate("RenderView")
    view.ViewSize = list(size)
    view.OrientationAxesVisibility = 0
    view.Background = [1.0, 1.0, 1.0]
    # ParaView 5.11 keeps a palette/background switch; ask for the explicit background.
    if hasattr(view, "UseColorPaletteForBackground"):
        view.UseColorPaletteForBackground = 0

    shown = times[-1] if time is None else float(time)
    if render:
        # The animation scene renders when its time changes: only with a display.
        scene = pvs.GetAnimationScene()
        scene.UpdateAnimationUsingDataTimeSteps()
        scene.AnimationTime = shown
    else:
        pvs.GetTimeKeeper().Time = shown
    view.ViewTime = shown

    lut = pvs.GetColorTransferFunction(color)
    lut.ApplyPreset(COLOR_MAP, True)

    line = pvs.Show(reader, view)
    line.SetRepresentationType("Surface")
    line.LineWidth = line_width
    pvs.ColorBy(line, ("POINTS", color))

    glyph = pvs.Glyph(registrationName="vertices", Input=reader, GlyphType="Sphere")
    glyph.OrientationArray = ["POINTS", "No orientation array"]
    glyph.ScaleArray = ["POINTS", "No scale array"]
    glyph.ScaleFactor = glyph_scale * extent
    glyph.GlyphMode = "All Points"
    glyph.GlyphType.ThetaResolution = 12
    glyph.GlyphType.PhiResolution = 12
    dots = pvs.Show(glyph, view)
    pvs.ColorBy(dots, ("POINTS", color))

    if initial and len(times) > 1:
        first = pvs.ForceTime(registrationName="initial curve", Input=reader)
        first.ForcedTime = times[0]
        first.IgnorePipelineTime = 1
        outline = pvs.Show(first, view)
        outline.SetRepresentationType("Surface")
        pvs.ColorBy(outline, None)
        outline.AmbientColor = outline.DiffuseColor = [0.6, 0.6, 0.6]
        outline.LineWidth = 1.0

    line.RescaleTransferFunctionToDataRange(False, True)
    line.SetScalarBarVisibility(view, True)
    legend = pvs.GetScalarBar(lut, view)
    legend.Title = color
    legend.ComponentTitle = ""
    legend.TitleColor = legend.LabelColor = [0.1, 0.1, 0.1]
    pvs.SetActiveSource(reader)
    if render:
        # paraview.simple resets the camera on its first Render: have it before fitting ours.
        pvs.Render(view)
    fit_camera(view, bounds, size)
    if render:
        pvs.Render(view)
    camera = {"center": [float(v) for v in view.CameraFocalPoint[:2]],
              "parallel_scale": float(view.CameraParallelScale),
              "time": shown, "times": times, "bounds": list(bounds), "size": list(size)}
    return view, reader, camera


def parse_size(text):
    try:
        width, height = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r}: must be WIDTHxHEIGHT, e.g. 1200x900")
    return width, height


def parser():
    p = argparse.ArgumentParser(
        prog="pvpython postprocess/paraview_view.py",
        description="Open a case's curve.pvd in ParaView coloured by curvature with point glyphs "
                    "and a 2D camera fitted to the whole evolution; save a screenshot and/or a "
                    "state file. In the GUI (paraview --script=...), set FLOW_CASE=CASE_DIR.")
    p.add_argument("case", metavar="CASE_DIR", nargs="?", default=os.environ.get("FLOW_CASE"),
                   help="case directory, output directory or curve.pvd (default $FLOW_CASE)")
    p.add_argument("--screenshot", metavar="PNG", help="save a screenshot (needs a display: "
                   "run under xvfb-run -a when headless)")
    p.add_argument("--state", metavar="PVSM", help="save a ParaView state file")
    p.add_argument("--size", type=parse_size, default=(1200, 900), metavar="WxH",
                   help="screenshot size in pixels (default 1200x900)")
    p.add_argument("--color", default="curvature", help="point array to colour by (curvature)")
    p.add_argument("--time", type=float, help="time to show (default the last)")
    p.add_argument("--no-initial", action="store_true", help="do not draw the initial curve")
    p.add_argument("--camera-json", metavar="FILE",
                   help="also write the fitted camera (center, parallel scale, bounds) as JSON")
    return p


def in_gui():
    """True inside the ParaView GUI (``paraview --script``), where there is no command line."""
    import paraview

    # ParaView 5.11's GUI leaves paraview.fromGUI False for --script files, but runs them with
    # sys.argv == [''] where pvpython puts the script's path.
    return bool(getattr(paraview, "fromGUI", False)) or not (sys.argv and sys.argv[0])


def main(argv):
    args = parser().parse_args(argv)
    if not args.case:
        parser().error("no case: give CASE_DIR or set FLOW_CASE")
    try:
        pvd = find_pvd(args.case)
    except FileNotFoundError as err:
        print(f"paraview_view.py: error: {err}", file=sys.stderr)
        return 2
    out_dir = os.path.dirname(pvd)
    screenshot, state = args.screenshot, args.state
    if screenshot is None and state is None:
        screenshot = os.path.join(out_dir, "curve_paraview.png")
        state = os.path.join(out_dir, "curve.pvsm")
    view, reader, camera = build_view(pvd, size=args.size, color=args.color, time=args.time,
                                      initial=not args.no_initial, render=bool(screenshot))
    if state:
        pvs.SaveState(state)
        print(state)
    if screenshot:
        pvs.SaveScreenshot(screenshot, view, ImageResolution=list(args.size),
                           TransparentBackground=0)
        print(screenshot)
    if args.camera_json:
        with open(args.camera_json, "w", encoding="utf-8") as f:
            json.dump(camera, f, indent=1)
    # Close the session before exit: tearing the render window down at interpreter exit
    # fails under Xvfb (GLXBadContext) and turns a good run into exit code 1.
    pvs.Disconnect()
    return 0


def gui_main():
    case = os.environ.get("FLOW_CASE")
    if not case:
        raise RuntimeError("paraview_view.py in the GUI: set FLOW_CASE=CASE_DIR before starting "
                           "paraview --script=postprocess/paraview_view.py")
    view = pvs.GetActiveViewOrCreate("RenderView")
    size = tuple(view.ViewSize) if view.ViewSize[0] > 0 else (1200, 900)
    # No rendering from here: the script runs before the main window is shown, and the GUI
    # renders (and picks up the series' times) by itself once it is.
    build_view(find_pvd(case), size=size, view=view, render=False)


if __name__ == "__main__":
    # The GUI runs --script files without a command line of their own (sys.argv is ParaView's).
    if in_gui():
        gui_main()
    else:
        sys.exit(main(sys.argv[1:]))
