#!/usr/bin/env bash
# Blurred photos for fitting and testing how far the photo model's σ widens on them (BENCHMARKS.md,
# "0.27.0"). Two sets of colonies none of the photo model's training or calibration sets holds:
#
#   photo_blurfit   28 fresh colonies (4 a form, seed 940000): the widening is fitted on their
#                   blurred photos (pb_blur_rec, pb_all_rec; pb_clean_rec the same photos unspoilt)
#   photo_eval2     the held-out 42 (seed 930000, benchmarks/photo_eval.sh's); the first 3 a form,
#                   blurred, test it (pd_blur_rec, pd_all_rec; pd_clean_rec unspoilt; pd_noise_rec, under
#                   sensor noise, tests the masks' floor rule)
#
#   bash benchmarks/photo_blur.sh /work/data
#
# Each set is rendered as the photo model's colonies were photographed (reef floor, marker, 30
# photos), spoilt by benchmarks/photo_degrade.py, reconstructed from the photos alone and extracted
# (benchmarks/photo_degrade.sh). Then 0.26.0's photos.pt (DATA/photos_026.pt, from git) gets the blur
# widening fitted on the fit set's blurred captures (DATA/photos_blur.pt: photos.pt of 0.27.0), and
# benchmarks/generalisation.py compares the two on every set (DATA/gen_blur). Resumable. On 2 cores:
# ~10 min to generate and render, ~5 min a set of 21 to reconstruct, ~4 min to calibrate.
source "$(dirname "$0")/photo_common.sh" "$@"
FORMS=(branching corymbose tabular massive columnar foliose fan)
here=$(dirname "$0")
$CM generate --out "$DATA/photo_blurfit" --count 28 --seed 940000 --morphologies "${FORMS[@]}" --workers 2
$CM render --dataset "$DATA/photo_blurfit" "${photo_like[@]}" --background reef --marker 0.25
SOURCE=photo_blurfit PREFIX=pb PER_FORM=4 bash "$here/photo_degrade.sh" "$DATA" blur all clean
$CM generate --out "$DATA/photo_eval2" --count 42 --seed 930000 --morphologies "${FORMS[@]}" --workers 2
$CM render --dataset "$DATA/photo_eval2" "${photo_like[@]}" --background reef --marker 0.25
bash "$here/photo_degrade.sh" "$DATA" blur all clean noise
[ -f "$DATA/photos_026.pt" ] || git -C "$here/.." show 9e0425f:src/coralmeter/weights/photos.pt > "$DATA/photos_026.pt"
[ -f "$DATA/photos_blur.pt" ] || $CM calibrate --checkpoint "$DATA/photos_026.pt" \
    --blurred "$DATA/pb_blur_rec" "$DATA/pb_all_rec" --out "$DATA/photos_blur.pt"
$PY benchmarks/generalisation.py --out "$DATA/gen_blur" --width --model photos026="$DATA/photos_026.pt" \
    blur="$DATA/photos_blur.pt" --sets fit_clean="$DATA/pb_clean_rec" fit_blur="$DATA/pb_blur_rec" \
    fit_all="$DATA/pb_all_rec" clean="$DATA/pd_clean_rec" blur="$DATA/pd_blur_rec" all="$DATA/pd_all_rec" \
    noise="$DATA/pd_noise_rec"
