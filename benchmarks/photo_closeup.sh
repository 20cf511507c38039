#!/usr/bin/env bash
# Close-ups: the held-out colonies photographed from nearer than the photo model's training
# captures, so that the colony overflows some of the frames, as a diver's photos of a large colony
# often do (BENCHMARKS.md, "0.28.0").
#
#   bash benchmarks/photo_closeup.sh /work/data [MARGINS...]
#
# The first 3 colonies of each growth form of benchmarks/photo_eval.sh's held-out 42 (seed 930000,
# DATA/photo_eval2; the same 21 as benchmarks/photo_degrade.sh's pd_clean) are rendered as the photo
# model's colonies were photographed (reef floor, marker, 30 photos) with the camera distance set by
# each MARGIN (default 1.05 0.8 0.6: the bounding sphere, enlarged by MARGIN, fits the frame; 1.05 is
# the renderer's default) into DATA/pz_m<MARGIN>, reconstructed from the photos alone (full structure
# from motion, fast stereo) into DATA/pz_m<MARGIN>_rec and extracted. Then the shipped photos.pt
# predicts every set (DATA/gen_closeup) and photo_resolution.py pairs each set's errors with the
# first's. Resumable: every step skips what it has written. On 2 cores: ~3 min to generate, ~3 min a
# set to render, ~6 min to reconstruct.
source "$(dirname "$0")/photo_common.sh" "$@"
shift
margins=("${@:-1.05 0.8 0.6}")
margins=(${margins[*]})
FORMS=(branching corymbose tabular massive columnar foliose fan)
MODEL=${MODEL:-src/coralmeter/weights/photos.pt}
[ -f "$DATA/photo_eval2/corals.csv" ] || $CM generate --out "$DATA/photo_eval2" --count 42 --seed 930000 \
    --morphologies "${FORMS[@]}" --workers 2
sets=()
pairs=()
for margin in "${margins[@]}"; do
    out="$DATA/pz_m$margin"
    $PY benchmarks/subset_dataset.py "$DATA/photo_eval2" "$out" --splits train val test --per-form 3
    $CM render --dataset "$out" "${photo_like[@]}" --background reef --marker 0.25 --margin "$margin"
    $CM reconstruct-dataset --source "$out" --out "${out}_rec" --stereo fast --sfm-share 1.0 --workers 2
    $CM extract --dataset "${out}_rec" --extractor depth --workers 2
    sets+=("m$margin=${out}_rec")
    pairs+=("m$margin=$DATA/gen_closeup/photos/m$margin")
done
$PY benchmarks/generalisation.py --out "$DATA/gen_closeup" --width --model photos="$MODEL" --sets "${sets[@]}"
$PY benchmarks/photo_resolution.py --compare "${pairs[@]}"
