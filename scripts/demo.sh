#!/usr/bin/env bash
# make demo: a procedural living room (5 training views), reconstructed on the CPU, evaluated.
#   bash scripts/demo.sh [OUT]      (default out/demo; rerunning resumes and skips finished stages)
# OUT/scene is the generated room; OUT holds the reconstruction (mesh.*, splats*.ply, cameras/,
# renders/, depth/, metrics.json, manifest.json).
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${1:-out/demo}
METHOD=${METHOD:-}
G4=.venv/bin/g4splat
[ -x "$G4" ] || G4=g4splat
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1

mkdir -p "$OUT"
if [ ! -f "$OUT/scene/scene.json" ]; then
  rm -rf "$OUT/scene"
  echo "demo: generating a procedural living room in $OUT/scene"
  "$G4" scene synth --seed 1 --kind living --out "$OUT/scene"
fi

start=$(date +%s)
# Without --method, g4splat run takes the most complete method available. Its last stage is
# `g4splat eval` (same code, same cpu budget): it writes OUT/metrics.json and run prints the
# table; evaluating again would repeat minutes of mesh sampling for the same numbers.
"$G4" run --input "$OUT/scene" --out "$OUT" --preset cpu --seed 1 ${METHOD:+--method "$METHOD"}
if [ ! -f "$OUT/metrics.json" ]; then
  "$G4" eval --pred "$OUT" --scene "$OUT/scene" --preset cpu
fi
echo "demo: reconstruction and evaluation took $(( $(date +%s) - start )) s"
echo "demo: outputs"
for path in mesh.ply mesh.glb mesh.obj splats.ply splats_3dgs.ply cameras renders/mesh_preview.png \
            renders/test depth/test metrics.json manifest.json; do
  if [ -e "$OUT/$path" ]; then echo "  $OUT/$path"; fi
done
