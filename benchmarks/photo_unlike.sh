#!/usr/bin/env bash
# Infinigen colonies of every factory as a user's photos: a source the photo model never saw, to fit
# and to check its σ on (benchmarks/second_opinion.py).
#
#   bash benchmarks/photo_unlike.sh /work/data [PER_FACTORY]
#
# Needs .venv-infinigen (make infinigen-env). Resumable: every step skips what it has written.
#
#   DATA/pu_fit     Infinigen corals of factory seeds >= 10 000 (coralmeter generate, dataset seed 41),
#                   PER_FACTORY (default 2) of each factory tried; FIT_MINUTES (default 30) stops starting
#                   new ones. σ may be fitted on these.
#   DATA/pu_check   Infinigen corals of factory seeds 300 and up (the evaluation range, below 10 000:
#                   benchmarks/infinigen.py, then import-mesh), PER_FACTORY of each factory tried. Never
#                   fitted on.
#
# Each is rendered as benchmarks/photo_eval.sh renders its colonies (reef floor, ArUco marker, 30
# photos, texture), reconstructed from its photos alone (full structure from motion) into
# DATA/<set>_rec and extracted as photos.pt's training clouds were. The factories tried are the 9
# whose corals the repair can close (bush and twig wrap into shells and are always refused:
# BENCHMARKS.md, "0.4.0"); some corals of the others are refused too. About 100 s a coral.
# DATA/<set>_r30 holds the same corals rendered as the rendered-depth model's training scenes (a ring
# of 30 views, 512×384, depth with the noise model), for the same check on that path.
source "$(dirname "$0")/photo_common.sh" "$@"
PER_FACTORY=${2:-2}
IPY=${IPY:-.venv-infinigen/bin/python}
[ -x "$IPY" ] || { echo "no Infinigen environment ($IPY): run 'make infinigen-env' first" >&2; exit 2; }

factories=(elkhorn tube fan star table leather cauliflower honeycomb brain)
$CM generate --out "$DATA/pu_fit" --count $((${#factories[@]} * PER_FACTORY)) --seed 41 --generator infinigen \
    --morphologies "${factories[@]}" --workers 2 --max-minutes "${FIT_MINUTES:-30}"
# keeps the meshes an interrupted run made (refused corals are tried again); one worker at a time
# may need 11 GB while it repairs a large coral, so run nothing big beside it
$PY benchmarks/infinigen.py --per-factory "$PER_FACTORY" --seed 300 --factories "${factories[@]}" --workers 2 \
    --out "$DATA/infinigen_300" || echo "infinigen.py stopped early: the meshes it made are kept" >&2
shopt -s nullglob
for mesh in "$DATA"/infinigen_300/*.ply; do  # one at a time: a refused mesh does not stop the rest
    grep -q "^import_$(basename "$mesh" .ply)_" "$DATA/pu_check/corals.csv" 2>/dev/null && continue
    $CM import-mesh "$mesh" --dataset "$DATA/pu_check" || echo "not imported: $mesh" >&2
done
for set in pu_fit pu_check; do
    $CM render --dataset "$DATA/$set" "${photo_like[@]}" --background reef --marker 0.25
    $CM reconstruct-dataset --source "$DATA/$set" --out "$DATA/${set}_rec" --stereo fast --sfm-share 1.0 --workers 2
    $CM extract --dataset "$DATA/${set}_rec" --extractor depth --workers 2
done
for set in pu_fit pu_check; do
    $PY benchmarks/subset_dataset.py "$DATA/$set" "$DATA/${set}_r30" --splits train val test --per-form 100000
    $CM render --dataset "$DATA/${set}_r30" --width 512 --height 384 --no-rgb --workers 2
    $CM extract --dataset "$DATA/${set}_r30" --extractor depth --noise --workers 2
done
