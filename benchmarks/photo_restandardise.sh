#!/usr/bin/env bash
# Does the photo model lose by standardising its descriptors as the rendered-depth model does? (BENCHMARKS.md,
# "0.31.0".) A fine-tune from default.pt keeps default.pt's descriptor statistics, made on rendered-depth clouds; on
# the photo path's clouds a quarter of the photo model's own training colonies then lie beyond the ±5 σ at which the
# heads clamp them (massive colonies' local shape at −5 to −9 σ). Two fine-tunes on the same fresh photo-path
# colonies, one as photos.pt was made and one with `train --restandardise`, are measured on colonies neither saw:
#
#   bash benchmarks/photo_restandardise.sh DATA [COUNT] [EVAL_SETS...]
#
# COUNT (default 168) fresh colonies of the seven forms (`generate --seed 950000`: no other data set of these
# benchmarks uses it) are rendered as photo_model.sh renders photo_train (mixed backgrounds, no marker),
# reconstructed by the photo path (true cameras for 80 %, structure from motion for 20 %) and extracted into
# DATA/prs_train_rec; the two fine-tunes (photo_finetune.sh's settings: 20 epochs from default.pt) are
# DATA/run_prs_start and DATA/run_prs_own. EVAL_SETS (NAME=DATASET, extracted photo-path datasets; default: the
# close-up benchmark's DATA/pz_m*_rec) are predicted by both (uncalibrated σ: only μ is compared) into
# DATA/gen_prs, and each set's errors are paired. Resumable. On 2 cores beside the tests: generate ~3 min, render ~21 min,
# reconstruct ~20 min, extract ~4 min, the fine-tunes 10.5 and 3.5 min (the first computes the descriptors).
source "$(dirname "$0")/photo_common.sh" "$@"
COUNT=${2:-168}
shift $(( $# < 2 ? $# : 2 ))
FORMS=(branching corymbose tabular massive columnar foliose fan)
[ -f "$DATA/prs_train/corals.csv" ] || $CM generate --out "$DATA/prs_train" --count "$COUNT" --seed 950000 \
    --morphologies "${FORMS[@]}" --workers 2
$CM render --dataset "$DATA/prs_train" "${photo_like[@]}" --background mixed
$CM reconstruct-dataset --source "$DATA/prs_train" --out "$DATA/prs_train_rec" --stereo fast --sfm-share 0.2 --workers 2
$CM extract --dataset "$DATA/prs_train_rec" --extractor depth --workers 2
finetune_from_default "$DATA/prs_train_rec" "$DATA/run_prs_start" 30
finetune_from_default "$DATA/prs_train_rec" "$DATA/run_prs_own" 30 --restandardise
compare_models "$DATA/gen_prs" start="$DATA/run_prs_start/weights.pt" own="$DATA/run_prs_own/weights.pt" "$@"
