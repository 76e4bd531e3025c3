#!/bin/sh
# Re-renders every README picture of a shipped scene with this code (the GUI pictures
# are made apart: README "Reproduce the pictures"). Needs a release build of gasfx on
# PATH or in target/release, and Blender for the explosion's Cycles frame.
#
#   sh docs/pictures.sh [WORK_DIR]     (default /tmp/pictures; ~10 min on 2 cores)
set -eu
cd "$(dirname "$0")/.."
GASFX=${GASFX:-$(command -v gasfx || echo target/release/gasfx)}
W=${1:-/tmp/pictures}
mkdir -p "$W"
big="--set render.width=960 --set render.height=540"
small="--set render.width=256 --set render.height=144"
run() { # graph frames out [args...] (sh has no locals: names apart from the loops')
  _g=$1; _f=$2; _o=$3; shift 3
  "$GASFX" run "graphs/$_g.ron" --frames "$_f" --out "$W/$_o" --no-checkpoints --quiet "$@"
}
frame() { printf '%s/%s/frames/beauty.%04d.png' "$W" "$1" "$2"; }

# the first table at 960x540: `--frames N` simulates 1..N and writes frame N
for g in jet:40 rocket:40 missile:40 arch:24 smokestack:90 missile_fire:40; do
  run "${g%%:*}" "${g##*:}" "${g%%:*}" $big
  cp "$(frame "${g%%:*}" "${g##*:}")" "assets/${g%%:*}.png"
done
# the explosion at frames 12 and 40, its frame-12 VDB rendered by Cycles, and its
# flipbook (the graph's flipbook_output, frames 1-72) over grey with tiles 3 -> 4 blended
run explosion 1-72 explosion --volumes vdb --volume-up z $big
cp "$(frame explosion 12)" assets/explosion_12.png
cp "$(frame explosion 40)" assets/explosion_40.png
play="${PYTHON:-python3} docs/flipbook_play.py"
$play "$W/explosion/flipbooks/explosion.json" --preview assets/flipbook_explosion.png \
  --shrink 2 --tile 3 --out assets/flipbook_explosion_blend.png --check
# the burning missile's flipbook of frames 1-48 (--flipbook: 7x7 tiles of 256 px)
run missile_fire 1-48 missile_fire_flipbook --flipbook --set render.width=64 --set render.height=36
$play "$W/missile_fire_flipbook/flipbooks/flipbook.json" --preview assets/flipbook_missile_fire.png --shrink 2
if command -v blender >/dev/null; then
  blender -b --factory-startup --python docs/blender_render.py -- \
    "$W/explosion/volumes/volume.0012.vdb" graphs/explosion.ron assets/explosion_blender_12.png 960 540
fi
# moving and mesh obstacles, keyed paths (frames 80, 40 and 60), the sparse Jet and two
# plumes at 256³ (960x540)
for g in rocket_body:80 missile_tube:40 flyby:60 jet_sparse:40 two_plumes:40; do
  run "${g%%:*}" "${g##*:}" "${g%%:*}" $big
  cp "$(frame "${g%%:*}" "${g##*:}")" "assets/${g%%:*}.png"
done
# the comparison strips of Figs 3 and 4 (same simulations, a smaller render)
for g in jet jet_grid_150 jet_grid_450 jet_grid_450_dt90; do
  run "$g" 1-40 "small_$g" $small
  for f in 10 25 40; do cp "$(frame "small_$g" $f)" "assets/fig3_${g}_$f.png"; done
done
for g in arch arch_divergence; do
  run "$g" 1-33 "small_$g" $small
  for f in 06 15 24 33; do cp "$(frame "small_$g" "${f#0}")" "assets/fig4_${g}_$f.png"; done
done
# the GUI pictures: the app drawn by its test harness through wgpu (lavapipe without a GPU)
if [ -z "${NO_GUI_PICTURES:-}" ]; then
  XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}" GASFX_GUI_PICTURES=assets \
    cargo test --release --test gui gui_pictures -- --ignored
fi
echo "pictures written to assets/"
