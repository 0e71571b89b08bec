"""A picture of a run's last frame in ParaView, the way docs/output.md (Opening a run in ParaView)
describes it by hand: particles as glyphs scaled by radius and coloured by damage, the joints
with broken elements as red lines.

    pvbatch scripts/report/paraview_view.py RUN.xmf OUT.png      # needs ParaView (not installed
                                                                 # by scripts/setup.sh); headless:
                                                                 # under Xvfb, e.g. xvfb-run -a
"""
import sys

from paraview.simple import (ColorBy, CreateView, ExtractBlock, GetColorTransferFunction, GetScalarBar, Glyph, Render,
                             SaveScreenshot, Show, Threshold, XDMFReader)


def main(xmf, png, width=700, height=900):
    reader = XDMFReader(FileNames=[xmf])  # the XDMF 2 reader: ParaView's Xdmf3 readers do not read HyperSlabs
    reader.UpdatePipelineInformation()
    time = reader.TimestepValues[-1] if reader.TimestepValues else 0.0
    particles = ExtractBlock(Input=reader, Selectors=["/Root/particles"])
    joints = ExtractBlock(Input=reader, Selectors=["/Root/joints"])
    particles.UpdatePipeline(time)
    bounds = particles.GetDataInformation().GetBounds()
    flat = bounds[5] - bounds[4] <= 0.0

    glyph = Glyph(Input=particles, GlyphType="2D Glyph" if flat else "Sphere")
    if flat:
        glyph.GlyphType.GlyphType = "Circle"
        glyph.GlyphType.Filled = 1
    glyph.OrientationArray = ["POINTS", "No orientation array"]
    glyph.ScaleArray = ["POINTS", "radius"]
    glyph.ScaleFactor = 2.0  # glyphs have unit diameter
    glyph.GlyphMode = "All Points"

    view = CreateView("RenderView")
    view.ViewSize = [width, height]
    view.ViewTime = time
    view.OrientationAxesVisibility = 0
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    view.Background = [1, 1, 1]

    shown = Show(glyph, view)
    if flat:
        shown.Ambient, shown.Diffuse = 1.0, 0.0  # flat disks in the colour map's own colours
    ColorBy(shown, ("POINTS", "damage"))
    lut = GetColorTransferFunction("damage")
    lut.ApplyPreset("Inferno (matplotlib)", True)
    lut.InvertTransferFunction()
    lut.RescaleTransferFunction(0.0, 1.0)
    shown.SetScalarBarVisibility(view, True)
    bar = GetScalarBar(lut, view)
    bar.Title = "damage (broken share of bonds)"
    bar.ComponentTitle = ""
    bar.TitleColor = bar.LabelColor = [0, 0, 0]

    damaged = Threshold(Input=joints, Scalars=["CELLS", "state"], LowerThreshold=2, UpperThreshold=3)
    lines = Show(damaged, view)
    lines.ColorArrayName = ["POINTS", ""]  # solid colour (ColorBy(rep, None) fails on an uncoloured representation)
    lines.AmbientColor = lines.DiffuseColor = [0.85, 0.1, 0.1]
    lines.LineWidth = 1.5
    if flat:
        lines.Position = [0.0, 0.0, bounds[1] - bounds[0]]  # in front of the disks

    view.CameraParallelProjection = 1  # no perspective: the lines in front stay on their disks
    view.ResetCamera()
    if flat:
        focus = view.CameraFocalPoint
        view.CameraPosition = [focus[0], focus[1], focus[2] + 1.0]
        view.CameraViewUp = [0, 1, 0]
        view.ResetCamera()
    Render(view)
    SaveScreenshot(png, view, ImageResolution=[width, height])


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
