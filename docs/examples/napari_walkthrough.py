# The napari walkthrough of docs/python.md as a script; it writes docs/images/napari-widget.png:
#   xvfb-run -a -s "-screen 0 1280x1024x24" env QT_QPA_PLATFORM=xcb PYTHONPATH=build/python \
#       build/napari-venv/bin/python docs/examples/napari_walkthrough.py
import napari
import tifffile

from tinviz.napari_widget import TinvizWidget

with tifffile.TiffFile("../shared/data/mesc-spindle-3ch.tif") as tif:
    stack = tif.series[0].asarray()                            # (Z, C, Y, X)
    pixels, microns = tif.pages[0].tags["XResolution"].value
    z_um = tif.imagej_metadata["spacing"]

viewer = napari.Viewer()
viewer.add_image(stack, channel_axis=1, name=["DNA", "tubulin", "puncta"],
                 colormap=["blue", "green", "magenta"], scale=(z_um, microns / pixels, microns / pixels),
                 blending="additive")
viewer.dims.ndisplay = 3
viewer.camera.angles = (10, -30, 70)
widget = TinvizWidget(viewer)            # what Plugins > tinviz renderer docks
viewer.window.add_dock_widget(widget, name="tinviz renderer", area="right")

if __name__ == "__main__":
    from qtpy.QtWidgets import QApplication
    viewer.window._qt_window.resize(1250, 700)
    for _ in range(50):
        QApplication.processEvents()
    widget.width_box.setValue(400)
    widget.height_box.setValue(400)
    layer = widget.render()              # the "Render" button: adds the layer "tinviz"
    # The figure: napari's window with its own view (the new layer hidden) and the dock widget,
    # then the layer tinviz added, at the same height.
    layer.visible = False
    for _ in range(20):
        QApplication.processEvents()
    import numpy as np
    from PIL import Image
    window = Image.fromarray(viewer.screenshot(canvas_only=False, flash=False)[..., :3])
    render = Image.fromarray((np.clip(layer.data, 0, 1) * 255 + 0.5).astype(np.uint8))
    render = render.resize((render.width * window.height // render.height, window.height))
    figure = Image.new("RGB", (window.width + render.width, window.height))
    figure.paste(window, (0, 0))
    figure.paste(render, (window.width, 0))
    figure.save("docs/images/napari-widget.png")
