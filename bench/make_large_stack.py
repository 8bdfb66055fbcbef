#!/usr/bin/env python3
"""Writes the synthetic large stack of docs/large-stacks.md and issue 12: a 3-channel uint16
ImageJ hyperstack, 0.2 x 0.2 x 0.5 um, a membrane shell (channel 0), vesicles (channel 1) and a
torus (channel 2) over Poisson noise. Default 1024 x 1024 x 100 (629 MB).

    /usr/bin/python3 bench/make_large_stack.py /tmp/big/big1024.tif [--size 1024,1024,100]

Needs numpy and tifffile (Debian: python3-numpy, python3-tifffile). Deterministic (seed 12).
"""
import argparse
import sys

import numpy as np
import tifffile


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output")
    parser.add_argument("--size", default="1024,1024,100", help="X,Y,Z voxels")
    args = parser.parse_args()
    try:
        nx, ny, nz = (int(v) for v in args.size.split(","))
    except ValueError:
        print(f"--size {args.size}: expected X,Y,Z whole numbers", file=sys.stderr)
        return 2
    if min(nx, ny, nz) < 8:
        print(f"--size {args.size}: each of X, Y, Z must be at least 8", file=sys.stderr)
        return 2
    sx, sy, sz = 0.2, 0.2, 0.5
    rng = np.random.default_rng(12)
    x = (np.arange(nx) * sx)[None, :]
    y = (np.arange(ny) * sy)[:, None]
    cx, cy, cz = nx * sx / 2, ny * sy / 2, nz * sz / 2
    # The cell: an ellipsoid whose shell is the membrane; vesicles inside it; a torus around
    # its nucleus.
    ax, ay, az = 0.42 * nx * sx, 0.38 * ny * sy, 0.45 * nz * sz
    vesicles = np.stack([cx + rng.uniform(-0.6, 0.6, 60) * ax, cy + rng.uniform(-0.6, 0.6, 60) * ay,
                         cz + rng.uniform(-0.5, 0.5, 60) * az], axis=1)
    torus_r, torus_t = 0.25 * ax, 0.06 * ax
    data = np.empty((nz, 3, ny, nx), dtype=np.uint16)
    for k in range(nz):
        z = k * sz
        r = np.sqrt(((x - cx) / ax) ** 2 + ((y - cy) / ay) ** 2 + ((z - cz) / az) ** 2)
        membrane = 3000.0 * np.exp(-((r - 1.0) / 0.02) ** 2)
        vesicle = np.zeros((ny, nx))
        for vx, vy, vz in vesicles:
            d2 = (x - vx) ** 2 + (y - vy) ** 2 + 4 * (z - vz) ** 2
            if abs(z - vz) < 3:
                vesicle = np.maximum(vesicle, 2500.0 * np.exp(-d2 / 0.5))
        ring = np.sqrt((np.sqrt((x - cx) ** 2 + (y - cy) ** 2) - torus_r) ** 2 + (z - cz) ** 2)
        torus = 2000.0 * np.exp(-(ring / torus_t) ** 2)
        for c, signal in enumerate((membrane, vesicle, torus)):
            data[k, c] = np.minimum(rng.poisson(100.0 + signal), 65535).astype(np.uint16)
    tifffile.imwrite(args.output, data, imagej=True, resolution=(1 / sx, 1 / sy),
                     metadata={"axes": "ZCYX", "spacing": sz, "unit": "um"})
    print(f"{args.output}: {nx}x{ny}x{nz} x 3 channels, uint16, {data.nbytes / 1e6:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
