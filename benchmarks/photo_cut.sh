#!/usr/bin/env bash
# Close-ups for fitting how far the photo model's σ widens when the frame cuts the colony
# (BENCHMARKS.md, "0.28.0"), tested on benchmarks/photo_closeup.sh's close-ups of other colonies.
#
#   bash benchmarks/photo_closeup.sh /work/data   # the test sets first: pz_m1.05, pz_m0.8, pz_m0.6
#   bash benchmarks/photo_cut.sh /work/data
#
# The fit set is benchmarks/photo_blur.sh's 28 fresh colonies (4 a form, seed 940000, DATA/photo_blurfit;
# in no training or calibration set of the photo model, and not among the test sets' colonies): half
# of each form photographed from nearer at margin 0.8 (DATA/pc_m0.8), the other half at 0.6
# (DATA/pc_m0.6), on the reef floor with the marker, reconstructed from the photos alone and extracted.
# Then the shipped photos.pt gets the widening fitted on their captures that warn colony_cut
# (DATA/photos_cut.pt), and benchmarks/generalisation.py compares the two on every set
# (DATA/gen_cut). Resumable. On 2 cores: ~8 min to render, ~15 min to reconstruct, ~3 min to calibrate.
source "$(dirname "$0")/photo_common.sh" "$@"
FORMS=(branching corymbose tabular massive columnar foliose fan)
MODEL=${MODEL:-src/coralmeter/weights/photos.pt}
[ -f "$DATA/photo_blurfit/corals.csv" ] || $CM generate --out "$DATA/photo_blurfit" --count 28 --seed 940000 \
    --morphologies "${FORMS[@]}" --workers 2
fit=()
for part in "0.8 0/2" "0.6 1/2"; do
    set -- $part
    out="$DATA/pc_m$1"
    $PY benchmarks/subset_dataset.py "$DATA/photo_blurfit" "$out" --splits train val test --part "$2"
    $CM render --dataset "$out" "${photo_like[@]}" --background reef --marker 0.25 --margin "$1"
    $CM reconstruct-dataset --source "$out" --out "${out}_rec" --stereo fast --sfm-share 1.0 --workers 2
    $CM extract --dataset "${out}_rec" --extractor depth --workers 2
    fit+=("${out}_rec")
done
[ -f "$DATA/photos_cut.pt" ] || $CM calibrate --checkpoint "$MODEL" --cut "${fit[@]}" --out "$DATA/photos_cut.pt"
$PY benchmarks/generalisation.py --out "$DATA/gen_cut" --width --model photos="$MODEL" cut="$DATA/photos_cut.pt" \
    --sets fit_m0.8="$DATA/pc_m0.8_rec" fit_m0.6="$DATA/pc_m0.6_rec" m1.05="$DATA/pz_m1.05_rec" \
    m0.8="$DATA/pz_m0.8_rec" m0.6="$DATA/pz_m0.6_rec"
