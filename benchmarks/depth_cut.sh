#!/usr/bin/env bash
# Close-ups for the rendered-depth model: how its answers move when the frame cuts the colony, and
# how far its σ must widen for it (BENCHMARKS.md, "0.28.0"). The photo model's are
# benchmarks/photo_closeup.sh and benchmarks/photo_cut.sh.
#
#   bash benchmarks/depth_cut.sh /work/data
#
# Rendered as default.pt's training scenes were (512×384, depth with the noise model), with the camera
# distance set by --margin (the bounding sphere, enlarged by the margin, fits the frame; 1.05 is the
# default, below 1 the colony overflows the frame):
#
#   fit    photo_blurfit's 28 colonies (seed 940000, 4 a form; in no training or calibration set of
#          either model), half of each form at margin 0.8 (dc_m0.8), the other half at 0.6 (dc_m0.6)
#   test   the first 3 colonies a form of photo_eval2 (seed 930000, the held-out 42 of
#          benchmarks/photo_eval.sh) at margins 1.05, 0.8 and 0.6 (dz_m1.05, dz_m0.8, dz_m0.6)
#
# Then default.pt gets the cut widening fitted on the fit sets' close-ups (DATA/default_cut.pt) and
# benchmarks/generalisation.py compares the two on every set (DATA/gen_depth_cut). Resumable. On 2
# cores: ~10 min to render and extract, ~3 min to calibrate.
source "$(dirname "$0")/common.sh" "$@"
FORMS=(branching corymbose tabular massive columnar foliose fan)
MODEL=${MODEL:-src/coralmeter/weights/default.pt}
[ -f "$data/photo_blurfit/corals.csv" ] || "${coralmeter[@]}" generate --out "$data/photo_blurfit" --count 28 \
    --seed 940000 --morphologies "${FORMS[@]}" --workers "$workers"
[ -f "$data/photo_eval2/corals.csv" ] || "${coralmeter[@]}" generate --out "$data/photo_eval2" --count 42 \
    --seed 930000 --morphologies "${FORMS[@]}" --workers "$workers"
close() {  # close SOURCE NAME MARGIN SUBSET...
    local source=$1 name=$2 margin=$3
    shift 3
    "$python" "$here/subset_dataset.py" "$data/$source" "$data/$name" --splits train val test "$@"
    "${coralmeter[@]}" render --dataset "$data/$name" "${as_trained[@]}" --margin "$margin" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/$name" --extractor depth --noise --workers "$workers"
}
close photo_blurfit dc_m0.8 0.8 --part 0/2
close photo_blurfit dc_m0.6 0.6 --part 1/2
for margin in 1.05 0.8 0.6; do
    close photo_eval2 "dz_m$margin" "$margin" --per-form 3
done
[ -f "$data/default_cut.pt" ] || "${coralmeter[@]}" calibrate --checkpoint "$MODEL" --cut "$data/dc_m0.8" \
    "$data/dc_m0.6" --out "$data/default_cut.pt"
"$python" "$here/generalisation.py" --out "$data/gen_depth_cut" --width --model default="$MODEL" \
    cut="$data/default_cut.pt" --sets fit_m0.8="$data/dc_m0.8" fit_m0.6="$data/dc_m0.6" m1.05="$data/dz_m1.05" \
    m0.8="$data/dz_m0.8" m0.6="$data/dz_m0.6"
