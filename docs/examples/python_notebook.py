# The notebook example of docs/python.md, cell by cell (`# %%` cells run in VS Code, Spyder and
# Jupyter's jupytext). Run as a script it writes docs/images/python-notebook.png:
#   PYTHONPATH=build/python /usr/bin/python3 docs/examples/python_notebook.py
# %% Load the stack with tifffile: an ImageJ hyperstack, (Z, C, Y, X) as tifffile reads it.
import matplotlib
import numpy as np
import tifffile

import tinviz

with tifffile.TiffFile("../shared/data/mesc-spindle-3ch.tif") as tif:
    series = tif.series[0]
    stack = series.asarray()
    pixels, microns = tif.pages[0].tags["XResolution"].value  # pixels per micron, as a fraction
    z_um = tif.imagej_metadata["spacing"]
print(series.axes, stack.shape, stack.dtype)  # ZCYX (40, 3, 100, 100) uint16

# tinviz takes (C, Z, Y, X): a view with the channel axis first, no copy. Spacing is (x, y, z).
stack = np.moveaxis(stack, series.axes.index("C"), 0)
volume = tinviz.Volume.from_numpy(stack, spacing_um=(microns / pixels, microns / pixels, z_um),
                                  names=["DNA", "tubulin", "puncta"])
print(volume)

# %% Render: one image per channel and the combined image, merged voxel by voxel.
scene = tinviz.Scene({
    "channels": [
        {"color": [0.3, 0.5, 1.0]},                      # DNA blue; windows stay automatic
        {"color": [0.2, 1.0, 0.3], "transfer": {"max_opacity": 0.35}},
        {"color": [1.0, 0.3, 0.8], "window": [1500, 6000]},
    ],
    "camera": {"eye": [11, -25, -30], "look_at": [11.2, 11.2, 9.75], "up": [0, -1, 0], "fov_deg": 35},
    "render": {"width": 384, "height": 384},
})
frame = tinviz.render(volume, scene)
print(frame)

# %% Show it with matplotlib: the channels and the combined image side by side.
import matplotlib.pyplot as plt

figure, axes = plt.subplots(1, 4, figsize=(13, 3.6))
for ax, image, title in zip(axes, [*frame.channels, frame.combined], [*frame.channel_names, "combined"]):
    ax.imshow(np.clip(image, 0, 1))
    ax.set_title(title)
    ax.axis("off")
figure.tight_layout()

# %% Histograms and windows: what the automatic windows were chosen from.
hist = tinviz.histogram(volume, 1)
print("tubulin: 99.8th percentile at", np.searchsorted(np.cumsum(hist), 0.998 * hist.sum()))

if __name__ == "__main__" and matplotlib.get_backend().lower() == "agg":
    figure.savefig("docs/images/python-notebook.png", dpi=80)
