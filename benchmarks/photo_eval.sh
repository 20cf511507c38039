#!/usr/bin/env bash
# A larger held-out set for the photo path: fresh corals of every form (none in any training
# set: a seed no training set uses), rendered as a user's capture would be photographed (reef
# floor, ArUco marker of side 0.25 colony extents said to be 3 cm, 30 photos), then through
# benchmarks/photos.py (structure from motion from the EXIF focal lengths, GrabCut masks, fast
# stereo, marker scale, the photo model; the rendered-depth model on the same colonies' renders).
#
#   bash benchmarks/photo_eval.sh /work/data [PER_FORM]
#
# Every step resumes where it stopped. With PER_FORM=20 (140 colonies) on 2 cores: generate
# ~2 min, render ~25 min, photos ~55 min.
source "$(dirname "$0")/photo_common.sh" "$@"
PER_FORM=${2:-20}
FORMS=(branching corymbose tabular massive columnar foliose fan)
set_dir="$DATA/photo_eval"
$CM generate --out "$set_dir" --count $((PER_FORM * ${#FORMS[@]})) --seed 920000 --morphologies "${FORMS[@]}" --workers 2
$CM render --dataset "$set_dir" "${photo_like[@]}" --background reef --marker 0.25
$PY benchmarks/photos.py "$set_dir" --out "$DATA/photo_eval_bench" --views 30 --stereo fast --workers 2
