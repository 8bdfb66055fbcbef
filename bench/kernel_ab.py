#!/usr/bin/env python3
"""Compare kernel sources frame by frame: one renderer per kernel folder, in one process, the
cameras of an orbit rendered by each renderer in turn.

On a shared machine, separate `tinviz bench` runs of the same build differ by ±15 % (the host's
load drifts between them); interleaving the renderers camera by camera lets the drift fall on all
of them alike, and the median of the per-camera ratios then resolves differences of a few per cent.
Which renderer goes first rotates camera by camera: a frame cast right after another renderer's
is slower (the same kernels twice in a fixed order: 1.063-1.111x for the second; rotated: 1.010x),
so a fixed order flatters the first folder.
Each folder holds a full set of kernel sources (like kernels/); the first is the yardstick.
Each folder's line gives the geometric mean of its per-camera ratios to the yardstick with a
bootstrap 95 % interval. The interval only covers the spread within the run; giving the
yardstick a second time (as another folder) shows what the run's noise does to identical kernels:
on this machine (2026-12-24) identical kernels measured up to 1.053 against themselves, and the
same comparison moved by 2-3 % from one run to the next.

    git show HEAD:kernels/raycast_packet.cl > /tmp/base/raycast_packet.cl   # ... and the others
    PYTHONPATH=build/python /usr/bin/python3 bench/kernel_ab.py STACK --scene SCENE /tmp/base kernels

A folder may be given as FOLDER@SCENE to render it with another scene (e.g. shading off), which
times a part of the frame's work rather than a kernel, and as FOLDER#LANES (8 or 16) to cast its
packets with that many rays (TINVIZ_PACKET_LANES; otherwise the device's choice). With --check the frames are compared too
and any difference is printed (kernel changes meant to be exact must show none).
"""
import argparse
import json
import math
import os
import statistics
import sys

import numpy as np

import tinviz


def orbit(volume, count, radius_factor):
    """Eyes on a circle around the volume's centre, 20° above it, radius_factor times its largest
    extent away (`tinviz bench --orbit` takes the scene camera's distance instead)."""
    (sx, sy, sz), (nx, ny, nz) = volume.spacing_um, volume.size
    centre = [(nx - 1) * sx / 2, (ny - 1) * sy / 2, (nz - 1) * sz / 2]
    radius = radius_factor * max((nx - 1) * sx, (ny - 1) * sy, (nz - 1) * sz)
    elevation = math.radians(20)
    eyes = []
    for i in range(count):
        theta = 2 * math.pi * i / count
        eyes.append([centre[0] + radius * math.cos(elevation) * math.sin(theta),
                     centre[1] - radius * math.sin(elevation),
                     centre[2] - radius * math.cos(elevation) * math.cos(theta)])
    return centre, eyes


def bootstrap_interval(ratios, resamples=2000):
    """The 2.5th and 97.5th percentiles of the geometric mean over resamplings of the per-camera
    ratios (with replacement; a fixed seed, so a run's report is reproducible from its frames).
    It says how far this run's frames pin the mean down; it cannot see drift between runs, which
    on this machine reached 2-3 % (docs/performance.md, "Subnormal highlights"): a yardstick
    folder given twice shows it."""
    logs = np.log(np.asarray(ratios, dtype=float))
    picks = np.random.default_rng(1).integers(0, len(logs), size=(resamples, len(logs)))
    means = np.exp(logs[picks].mean(axis=1))
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stack", help="a stack tinviz.load reads, files separated by commas (or 'demo' for the phantom)")
    parser.add_argument("folders", nargs="+", help="kernel folders (FOLDER or FOLDER@SCENE); the first is the yardstick")
    parser.add_argument("--scene", help="scene file (JSON); its camera's fov is kept, the eye orbits")
    parser.add_argument("--cameras", type=int, default=12, help="cameras on the orbit")
    parser.add_argument("--rounds", type=int, default=2, help="times round the orbit")
    parser.add_argument("--radius", type=float, default=3.1, help="orbit radius in volume extents")
    parser.add_argument("--check", action="store_true", help="also compare the frames with the first folder's")
    args = parser.parse_args()

    volume = tinviz.demo() if args.stack == "demo" else tinviz.load(args.stack.split(","))
    base_scene = json.load(open(args.scene)) if args.scene else {}
    centre, eyes = orbit(volume, args.cameras, args.radius)

    def scene_at(scene, eye):
        s = json.loads(json.dumps(scene))
        s["camera"] = dict(s.get("camera", {}), eye=eye, look_at=centre, up=[0, -1, 0])
        return s

    # The kernel sources are read when a renderer builds its program, on its first frame.
    renderers, scenes = [], []
    for folder in args.folders:
        path, _, scene_file = folder.partition("@")
        path, _, lanes = path.partition("#")
        if lanes:
            os.environ["TINVIZ_PACKET_LANES"] = lanes
        else:
            os.environ.pop("TINVIZ_PACKET_LANES", None)
        if not os.path.isfile(os.path.join(path, "raycast_packet.cl")):
            sys.exit(f"{path}: not a kernel folder (no raycast_packet.cl)")
        os.environ["TINVIZ_KERNEL_DIR"] = path
        renderer = tinviz.Renderer()
        scene = json.load(open(scene_file)) if scene_file else base_scene
        for _ in range(2):  # build, then one warm frame
            renderer.render(volume, scene_at(scene, eyes[0]))
        renderers.append(renderer)
        scenes.append(scene)

    times = [[] for _ in args.folders]
    worst = [0.0 for _ in args.folders]
    for _ in range(args.rounds):
        for c, eye in enumerate(eyes):
            frames = [None] * len(renderers)
            # The renderers take turns in an order that rotates camera by camera: in a fixed
            # order the second renderer's frames measured 1.07x the first's with the same kernels
            # (2026-12-24), rotated 1.01x.
            order = [(c + i) % len(renderers) for i in range(len(renderers))]
            for k in order:
                frame = renderers[k].render(volume, scene_at(scenes[k], eye))
                times[k].append(frame.frame_ms)
                frames[k] = [*frame.channels, frame.combined] if args.check else None
            if args.check:
                for k in range(1, len(renderers)):
                    worst[k] = max(worst[k], max(float(np.max(np.abs(a - b))) for a, b in zip(frames[k], frames[0])))
    for k, folder in enumerate(args.folders):
        ratios = [a / b for a, b in zip(times[k], times[0])]
        # With the order rotating, a renderer's ratios alternate between its turns first and
        # second: their geometric mean is the estimate, their median only bounds it.
        mean = math.exp(statistics.fmean(math.log(r) for r in ratios))
        low, high = bootstrap_interval(ratios)
        line = (f"{folder:40s} median {statistics.median(times[k]):7.1f} ms   per-camera ratio to the first: "
                f"geometric mean {mean:.3f} (95 % interval {low:.3f}-{high:.3f}), median {statistics.median(ratios):.3f}")
        if args.check and k > 0:
            line += f"   largest difference {worst[k]:g}"
        print(line)


if __name__ == "__main__":
    main()
