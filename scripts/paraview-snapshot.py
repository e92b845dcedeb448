# Render the first particle snapshot of a CTC run as a PNG with ParaView, offscreen:
#   xvfb-run -a pvbatch scripts/paraview-snapshot.py OUT/vtk docs/paraview/snapshot_ctc_8000.png
# (OUT from `triax shear … --path ctc --vtk-every N --out OUT`). Spheres are glyphs scaled by the
# radius, coloured by their contact count; the periodic cell is the wireframe box.
from paraview.simple import *
import sys
d = sys.argv[1]; out = sys.argv[2]
p = XMLUnstructuredGridReader(FileName=[d + '/ctc_particles_000000000.vtu'])
c = XMLUnstructuredGridReader(FileName=[d + '/ctc_cell_000000000.vtu'])
v = GetActiveViewOrCreate('RenderView')
v.ViewSize = [640, 500]
v.Background = [1, 1, 1]
try:
    v.UseColorPaletteForBackground = 0
except Exception:
    pass
g = Glyph(Input=p, GlyphType='Sphere')
g.ScaleArray = ['POINTS', 'radius']
g.ScaleFactor = 2.0
g.GlyphMode = 'All Points'
g.GlyphType.ThetaResolution = 12
g.GlyphType.PhiResolution = 12
gd = Show(g, v)
ColorBy(gd, ('POINTS', 'contacts'))
gd.RescaleTransferFunctionToDataRange(True, False)
gd.SetScalarBarVisibility(v, True)
lut = GetColorTransferFunction('contacts')
bar = GetScalarBar(lut, v)
bar.Title = 'contacts'
bar.ComponentTitle = ''
bar.TitleColor = [0, 0, 0]
bar.LabelColor = [0, 0, 0]
cd = Show(c, v)
cd.SetRepresentationType('Wireframe')
cd.AmbientColor = [0, 0, 0]
cd.DiffuseColor = [0, 0, 0]
cd.LineWidth = 2
v.CameraPosition = [0.2, -0.15, 0.12]
v.CameraFocalPoint = [0.0175, 0.0175, 0.0175]
v.CameraViewUp = [0, 0, 1]
v.ResetCamera()
SaveScreenshot(out, v, ImageResolution=[640, 500])
print('saved', out)
