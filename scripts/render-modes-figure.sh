#!/usr/bin/env bash
# docs/images/render-modes.png: the combined image of the demo phantom and the three real stacks
# (../shared/data) in each render mode — composite, mip, additive, iso — one row per specimen,
# plus an iso row cut open by a clipping plane. Needs /usr/bin/python3 with PIL (Debian
# python3-pil) to put the tiles together.
#   bash scripts/render-modes-figure.sh [path/to/tinviz] [data folder]
set -euo pipefail
cd "$(dirname "$0")/.."
tinviz=${1:-build/tinviz}
data=${2:-../shared/data}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

render() {  # name mode extra-flags... -- inputs...
    local name=$1 mode=$2
    shift 2
    "$tinviz" render --width 256 --height 256 --mode "$mode" -o "$work/$name-$mode" "$@" >/dev/null
}
for mode in composite mip additive iso; do
    render demo "$mode" --demo
    render mesc "$mode" "$data/mesc-spindle-3ch.tif"
    render coloc "$mode" "$data/coloc-green.tif" "$data/coloc-red.tif"
done
# The demo cell opened by a plane through its middle (the far half kept), in iso and composite.
render demo-clipped iso --clip 20.4,20.4,16,0,0,1 --demo
render demo-clipped composite --clip 20.4,20.4,16,0,0,1 --demo

/usr/bin/python3 - "$work" docs/images/render-modes.png <<'EOF'
import sys
from PIL import Image, ImageDraw
work, out = sys.argv[1], sys.argv[2]
rows = [("demo", ["composite", "mip", "additive", "iso"]),
        ("mesc", ["composite", "mip", "additive", "iso"]),
        ("coloc", ["composite", "mip", "additive", "iso"]),
        ("demo-clipped", ["composite", "iso"])]
tile, label = 256, 18
sheet = Image.new("RGB", (4 * tile, len(rows) * (tile + label)), (32, 32, 32))
draw = ImageDraw.Draw(sheet)
for r, (name, modes) in enumerate(rows):
    for c, mode in enumerate(modes):
        image = Image.open(f"{work}/{name}-{mode}/combined.png").convert("RGB")
        x, y = c * tile, r * (tile + label)
        sheet.paste(image, (x, y + label))
        draw.text((x + 4, y + 3), f"{name}: {mode}", fill=(230, 230, 230))
sheet.save(out, optimize=True)
EOF
echo "wrote docs/images/render-modes.png"
