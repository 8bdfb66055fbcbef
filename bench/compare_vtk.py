#!/usr/bin/python3
"""tinviz against VTK's CPU ray caster at equal work (issue 9 §5).

Renders one synthetic three-channel volume from the same twelve orbiting cameras, with the same
sample step, opacity ramps, colours and Phong coefficients, through VTK's
vtkFixedPointVolumeRayCastMapper (two threads) and through tinviz (`tinviz bench --orbit --json`,
run as a subprocess), and prints both median frame times and their ratio. The orbit is run in
rounds (`--rounds`, default 3), VTK and tinviz taking turns, and the ratio is the median of the
rounds' ratios, so that a load that drifts between minutes falls on both alike. Also writes one
image from each renderer at the same camera, side by side.

    xvfb-run -a /usr/bin/python3 bench/compare_vtk.py --tinviz build/tinviz \\
        --image docs/images/compare-vtk.png

Needs Debian's python3-vtk9, python3-numpy, python3-tifffile, python3-pil and xvfb (for
xvfb-run): `apt-get install -y python3-vtk9 python3-numpy python3-tifffile python3-pil xvfb`.
They serve this script only; tinviz itself, its tests and CI need none of them. Run it with
Debian's /usr/bin/python3, where those packages live.

The workload: 256×256×64 voxels, 3 channels of uint8, spacing 0.16×0.16×0.5 µm (a membrane
shell, vesicles and a tilted torus, as in tinviz's demo phantom, with seeded noise); 512×512
images; sample step 0.16 µm, opacity per 0.16 µm of path; per channel a linear opacity ramp,
0 at values ≤ 30 rising to 1 at 255; channel colours red, green, blue; Phong shading with
ambient 0.3, diffuse 0.7, specular 0.25, exponent 20, one white light at the eye; cameras as
`tinviz bench --orbit 12` defines them (docs/performance.md), which the script takes from
tinviz's JSON and hands to VTK unchanged.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SIZE = (256, 256, 64)           # x, y, z voxels
SPACING = (0.16, 0.16, 0.5)     # µm
STEP_UM = 0.16
RAMP_FROM = 30                  # opacity 0 at and below this value, rising linearly to 1 at 255
COLOURS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
NAMES = ["vesicles", "membrane", "dna"]
PHONG = dict(ambient=0.3, diffuse=0.7, specular=0.25, shininess=20)  # tinviz's defaults


def make_volume(seed=1):
    """Channels (vesicles, membrane, DNA) as uint8 arrays indexed [z, y, x]."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = SIZE
    sx, sy, sz = SPACING
    ex, ey, ez = (nx - 1) * sx, (ny - 1) * sy, (nz - 1) * sz
    cx, cy, cz = ex / 2, ey / 2, ez / 2
    z, y, x = np.meshgrid(np.arange(nz) * sz, np.arange(ny) * sy, np.arange(nx) * sx, indexing="ij")
    # The cell: an ellipsoidal membrane, flatter in z, blurred to 0.6 µm.
    rx, ry, rz = 0.42 * ex, 0.38 * ey, 0.40 * ez
    dx, dy, dz = (x - cx) / rx, (y - cy) / ry, (z - cz) / rz
    rho = np.sqrt(dx * dx + dy * dy + dz * dz)
    local_r = np.sqrt((dx * dx * rx * rx + dy * dy * ry * ry + dz * dz * rz * rz) / np.maximum(rho * rho, 1e-12))
    d_shell = (rho - 1.0) * local_r
    shell = np.exp(-0.5 * (d_shell / 0.6) ** 2)
    # The DNA torus, tilted 30° about x.
    major, tilt = 0.16 * min(ex, ey), np.pi / 6
    minor = 0.35 * major
    px = x - cx
    py = (y - cy) * np.cos(tilt) + (z - cz) * np.sin(tilt)
    pz = -(y - cy) * np.sin(tilt) + (z - cz) * np.cos(tilt)
    d_torus = np.sqrt((np.sqrt(px * px + py * py) - major) ** 2 + pz * pz) - minor
    dna = 1.0 / (1.0 + np.exp(np.clip(d_torus / 0.35, -50, 50)))
    # Vesicles: 60 spheres inside the cell, clear of the nucleus.
    vesicles = np.zeros_like(shell)
    count = 0
    while count < 60:
        u = rng.uniform(-1, 1, 3)
        q = float(u @ u)
        if q > 0.7 or q < 0.2:
            continue
        r, brightness = 0.5 + rng.uniform(), 0.6 + 0.4 * rng.uniform()
        centre = (cx + u[0] * rx, cy + u[1] * ry, cz + u[2] * rz)
        # Only the voxels within r + 1.5 µm: beyond it the sphere adds < 0.3 % of its peak.
        box = tuple(slice(max(0, int((centre[a] - r - 1.5) / SPACING[a])),
                          min(SIZE[a], int((centre[a] + r + 1.5) / SPACING[a]) + 2)) for a in (2, 1, 0))
        d = np.sqrt((x[box] - centre[0]) ** 2 + (y[box] - centre[1]) ** 2 + (z[box] - centre[2]) ** 2) - r
        np.maximum(vesicles[box], brightness / (1.0 + np.exp(np.clip(d / 0.25, -50, 50))), out=vesicles[box])
        count += 1
    # Counts: a dark level, the signal, shot-like and read noise; the membrane kept dim so the
    # inside shows through.
    channels = []
    for signal, peak in ((vesicles, 230.0), (shell, 55.0), (dna, 200.0)):
        mean = 8.0 + peak * signal
        value = mean + np.sqrt(0.5 * mean) * rng.standard_normal(mean.shape) + 2.0 * rng.standard_normal(mean.shape)
        channels.append(np.clip(np.rint(value), 0, 255).astype(np.uint8))
    return channels


def write_inputs(channels, work):
    """The volume as an ImageJ hyperstack and the tinviz scene that describes this workload."""
    import tifffile

    stack = np.stack(channels, axis=1)  # z, c, y, x: ImageJ's channel-fastest pages
    tif = work / "compare-vtk-3ch.tif"
    tifffile.imwrite(tif, stack, imagej=True, resolution=(1 / SPACING[0], 1 / SPACING[1]),
                     metadata={"spacing": SPACING[2], "unit": "um", "axes": "ZCYX"})
    scene = {
        "channels": [{"name": n, "color": list(c), "window": [0, 255],
                      "transfer": {"ramp": [RAMP_FROM / 255, 1.0], "max_opacity": 1.0}}
                     for n, c in zip(NAMES, COLOURS)],
        "camera": {"fov_deg": 30},
        "lighting": {"shading": True, **PHONG},
        "render": {"width": 512, "height": 512, "step_um": STEP_UM, "opacity_unit_um": STEP_UM},
    }
    scene_path = work / "compare-vtk-scene.json"
    scene_path.write_text(json.dumps(scene, indent=2) + "\n")
    return tif, scene_path


def run_tinviz(args, tif, scene):
    command = [args.tinviz, "bench", str(tif), "--scene", str(scene), "--orbit", str(args.cameras), "--json",
               "--configurations", "opencl,adaptive"]
    if args.device:
        command += ["--device", args.device]
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def tinviz_image(args, tif, scene, camera, out_dir, shade=True):
    def xyz(v):
        return ",".join(repr(float(a)) for a in v)

    command = [args.tinviz, "render", str(tif), "--scene", str(scene), "--eye", xyz(camera["eye"]),
               "--look-at", xyz(camera["look_at"]), "--up", xyz(camera["up"]), "--fov", repr(camera["fov_deg"]),
               "--shading", "on" if shade else "off", "-o", str(out_dir)]
    if args.device:
        command += ["--device", args.device]
    subprocess.run(command, check=True, capture_output=True, text=True)
    return out_dir / "combined.png"


class VtkRenderer:
    """The workload through VTK's fixed-point ray caster, set up once: `orbit` times a frame per
    camera, `write_png` saves one camera's frame."""

    def __init__(self, channels, threads, shade=True):
        import vtk
        from vtk.util import numpy_support

        vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(threads)
        data = vtk.vtkImageData()
        data.SetDimensions(*SIZE)
        data.SetSpacing(*SPACING)
        data.SetOrigin(0, 0, 0)  # voxel (i, j, k) at (i·sx, j·sy, k·sz), as in tinviz
        interleaved = np.stack(channels, axis=-1)  # z, y, x, c: x fastest, components interleaved
        scalars = numpy_support.numpy_to_vtk(interleaved.reshape(-1, 3), deep=True, array_type=vtk.VTK_UNSIGNED_CHAR)
        data.GetPointData().SetScalars(scalars)

        prop = vtk.vtkVolumeProperty()
        prop.IndependentComponentsOn()
        prop.SetInterpolationTypeToLinear()
        for c, colour in enumerate(COLOURS):
            opacity = vtk.vtkPiecewiseFunction()
            opacity.AddPoint(0, 0.0)
            opacity.AddPoint(RAMP_FROM, 0.0)
            opacity.AddPoint(255, 1.0)
            ctf = vtk.vtkColorTransferFunction()
            ctf.AddRGBPoint(0, *colour)
            ctf.AddRGBPoint(255, *colour)
            prop.SetScalarOpacity(c, opacity)
            prop.SetColor(c, ctf)
            prop.SetScalarOpacityUnitDistance(c, STEP_UM)
            prop.SetComponentWeight(c, 1.0)
            prop.SetShade(c, 1 if shade else 0)
            prop.SetAmbient(c, PHONG["ambient"])
            prop.SetDiffuse(c, PHONG["diffuse"])
            prop.SetSpecular(c, PHONG["specular"])
            prop.SetSpecularPower(c, PHONG["shininess"])

        mapper = vtk.vtkFixedPointVolumeRayCastMapper()
        mapper.SetInputData(data)
        mapper.SetNumberOfThreads(threads)
        mapper.AutoAdjustSampleDistancesOff()  # else VTK coarsens the step to meet a frame rate
        mapper.LockSampleDistanceToInputSpacingOff()
        mapper.SetSampleDistance(STEP_UM)
        mapper.SetImageSampleDistance(1.0)  # one ray per pixel
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)

        renderer = vtk.vtkRenderer()
        renderer.SetBackground(0, 0, 0)
        renderer.AddVolume(volume)
        window = vtk.vtkRenderWindow()
        window.SetSize(512, 512)
        window.AddRenderer(renderer)
        # The default light: one white headlight at the camera (created on the first render), the
        # "light at the eye" of tinviz.
        self.vtk, self.renderer, self.window, self.warm = vtk, renderer, window, False

    def set_camera(self, c):
        camera = self.renderer.GetActiveCamera()
        camera.SetPosition(*c["eye"])
        camera.SetFocalPoint(*c["look_at"])
        camera.SetViewUp(*c["up"])
        camera.OrthogonalizeViewUp()
        camera.SetViewAngle(c["fov_deg"])  # vertical, as tinviz's
        self.renderer.ResetCameraClippingRange()

    def orbit(self, cameras):
        """Frame ms, one per camera; the first call warms up on two cameras first (gradients,
        encoded normals, shading tables)."""
        if not self.warm:
            for c in cameras[:2]:
                self.set_camera(c)
                self.window.Render()
            self.warm = True
        ms = []
        for c in cameras:
            self.set_camera(c)
            start = time.perf_counter()
            self.window.Render()
            ms.append((time.perf_counter() - start) * 1e3)
        return ms

    def write_png(self, camera, image_path):
        vtk = self.vtk
        self.set_camera(camera)
        self.window.Render()
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.window)
        grab.ReadFrontBufferOff()
        grab.Update()
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(str(image_path))
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()


def side_by_side(rows, out_png, tile):
    """rows: [(vtk_png, tinviz_png, note)], one row each, VTK left, tinviz right."""
    from PIL import Image, ImageDraw

    combined = Image.new("RGB", (2 * tile, tile * len(rows)))
    draw = ImageDraw.Draw(combined)
    for r, (vtk_png, tinviz_png, note) in enumerate(rows):
        for i, (path, label) in enumerate(((vtk_png, "VTK fixed-point ray cast"), (tinviz_png, "tinviz (OpenCL)"))):
            img = Image.open(path).convert("RGB").resize((tile, tile), Image.LANCZOS)
            combined.paste(img, (i * tile, r * tile))
            draw.text((i * tile + 6, r * tile + 4), f"{label}, {note}", fill=(255, 255, 255))
    out_png.parent.mkdir(parents=True, exist_ok=True)
    combined.save(out_png, optimize=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tinviz", default="build/tinviz", help="the tinviz executable")
    parser.add_argument("--device", help="tinviz's OpenCL device (tinviz devices)")
    parser.add_argument("--cameras", type=int, default=12, help="cameras on the orbit")
    parser.add_argument("--threads", type=int, default=2, help="VTK's ray casting threads")
    parser.add_argument("--image-camera", type=int, default=1, help="the camera of the side-by-side image")
    parser.add_argument("--image", type=Path, help="write the side-by-side PNG here (e.g. docs/images/compare-vtk.png)")
    parser.add_argument("--unshaded-row", action="store_true",
                        help="add a second row to the image: both renderers with shading off")
    parser.add_argument("--tile", type=int, default=256, help="side of each image in the side-by-side PNG")
    parser.add_argument("--work", type=Path, default=Path("build/compare-vtk"), help="scratch folder")
    parser.add_argument("--rounds", type=int, default=3,
                        help="times round the orbit, VTK and tinviz taking turns (the ratio is each round's)")
    parser.add_argument("--json", action="store_true", help="also print all figures as JSON")
    args = parser.parse_args()
    if args.cameras < 1 or not 0 <= args.image_camera < args.cameras:
        parser.error("--cameras must be at least 1 and --image-camera one of them")
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    args.work.mkdir(parents=True, exist_ok=True)

    load_before = os.getloadavg()
    channels = make_volume()
    tif, scene = write_inputs(channels, args.work)
    # On a shared machine the load drifts between minutes: VTK's median moved 451 -> 695 ms
    # between runs an hour apart (2026-12-23), more than the gap to the target. Each round pairs
    # a VTK orbit with a tinviz orbit run right beside it (which goes first alternates), and the
    # ratio reported is the median of the rounds' ratios.
    vtk_renderer = VtkRenderer(channels, args.threads)
    rounds = []
    for r in range(args.rounds):
        if r % 2 == 0:
            bench = run_tinviz(args, tif, scene)
            vtk_ms = vtk_renderer.orbit(bench["specimens"][0]["cameras"])
        else:
            vtk_ms = vtk_renderer.orbit(rounds[0][0]["specimens"][0]["cameras"])
            bench = run_tinviz(args, tif, scene)
        rounds.append((bench, vtk_ms))
    load_after = os.getloadavg()
    bench = rounds[0][0]
    specimen = bench["specimens"][0]
    cameras = specimen["cameras"]

    if args.image:
        camera = cameras[args.image_camera]
        vtk_renderer.write_png(camera, args.work / "vtk.png")
        rows = [(args.work / "vtk.png", tinviz_image(args, tif, scene, camera, args.work / "tinviz"), "shaded")]
        if args.unshaded_row:
            VtkRenderer(channels, args.threads, shade=False).write_png(camera, args.work / "vtk-unshaded.png")
            rows.append((args.work / "vtk-unshaded.png",
                         tinviz_image(args, tif, scene, camera, args.work / "tinviz-unshaded", shade=False), "unshaded"))
        side_by_side(rows, args.image, args.tile)

    # Per round: VTK's median and each tinviz configuration's; the ratio of the two.
    configurations = (("opencl", "tinviz exact"), ("adaptive", "tinviz adaptive"))
    per_round = []
    for bench_r, vtk_r in rounds:
        results = bench_r["specimens"][0]["results"]
        per_round.append({"vtk_median_ms": statistics.median(vtk_r),
                          **{key: results[key]["median_ms"] for key, _ in configurations if key in results}})
    all_vtk = [ms for _, vtk_r in rounds for ms in vtk_r]
    rows = [("VTK vtkFixedPointVolumeRayCastMapper", f"{args.threads} threads", all_vtk, None)]
    for key, label in configurations:
        if key in specimen["results"]:
            frames = [ms for bench_r, _ in rounds for ms in bench_r["specimens"][0]["results"][key]["frame_ms"]]
            ratios = [p["vtk_median_ms"] / p[key] for p in per_round]
            rows.append((label, bench["device"]["name"], frames, ratios))
    print(f"{SIZE[0]}x{SIZE[1]}x{SIZE[2]}x3 uint8, spacing {SPACING} µm, 512x512, step {STEP_UM} µm, shaded, "
          f"{args.cameras} orbit cameras, {args.rounds} rounds; "
          f"load average {load_before[0]:.2f} before, {load_after[0]:.2f} after")
    print(f"{'renderer':<38} {'where':<28} {'median ms':>10} {'min–max ms':>16} {'VTK / it':>9}  rounds' ratios")
    for label, where, frames, ratios in rows:
        ratio = f"{statistics.median(ratios):>8.2f}x" if ratios else f"{1:>8.2f}x"
        spread = "  " + " ".join(f"{x:.2f}" for x in ratios) if ratios else ""
        print(f"{label:<38} {where[:28]:<28} {statistics.median(frames):>10.1f} "
              f"{min(frames):>7.1f}–{max(frames):<8.1f} {ratio}{spread}")
    if "adaptive" in specimen["results"]:
        print(f"tinviz adaptive: {specimen['results']['adaptive']['median_rays_per_pixel']:.3f} rays per pixel")
    if args.image:
        print(f"side by side (camera {args.image_camera}, VTK left, tinviz right): {args.image}")
    if args.json:
        print(json.dumps({"rounds": [{"vtk_frame_ms": vtk_r, "tinviz": bench_r} for bench_r, vtk_r in rounds],
                          "per_round": per_round, "load_average": [load_before, load_after]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
