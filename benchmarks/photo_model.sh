#!/usr/bin/env bash
# The photo model's data and a photo model of 168 colonies, built from the shipped rendered-depth
# model and nothing but its training meshes: photo-like renders → the photo path → fine-tuning →
# σ calibrated on colonies captured as a user's are. The shipped photos.pt (0.23.0) is trained on
# these and photo_more.sh's two further batches (112 and 168 colonies).
#
#   bash benchmarks/photo_model.sh /work/data [PER_FORM]
#
# Every step is resumable (it skips corals that already have its output). With PER_FORM=24
# (168 corals of the train and val splits; 2 cores, other jobs beside): render ~23 min,
# reconstruct ~40 min, extract ~5 min, fine-tune ≤ 15 min, calibrate ~2 min. Needs
# /work/data/train1250 (benchmarks/shipped_test_split.sh generates it).
#
#   photo_train      PER_FORM corals a form of train + val, black / plain / reef backgrounds, no marker
#   photo_train_rec  their photos through the photo path: true cameras for 80 %, full SfM for 20 %
#   photo_cal        4 val corals a form not in photo_train, rendered as the test colonies are
#                    (reef floor, ArUco marker), reconstructed with full SfM: σ is fitted on these
source "$(dirname "$0")/photo_common.sh" "$@"
PER_FORM=${2:-24}

$PY benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/photo_train" --splits train val --per-form "$PER_FORM"
$PY benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/photo_cal" --splits val --per-form 4 --exclude "$DATA/photo_train"
# Dimmer lights keep pale colonies' polyps from saturating; backgrounds drawn per coral (black, plain, reef floor).
$CM render --dataset "$DATA/photo_train" "${photo_like[@]}" --background mixed
$CM render --dataset "$DATA/photo_cal" "${photo_like[@]}" --background reef --marker 0.25
$CM reconstruct-dataset --source "$DATA/photo_cal" --out "$DATA/photo_cal_rec" --stereo fast --sfm-share 1.0 --workers 2
$CM reconstruct-dataset --source "$DATA/photo_train" --out "$DATA/photo_train_rec" --stereo fast --sfm-share 0.2 --workers 2
$CM extract --dataset "$DATA/photo_train_rec" --extractor depth --workers 2
$CM extract --dataset "$DATA/photo_cal_rec" --extractor depth --workers 2
# Fine-tuned from the rendered-depth model (a few hundred photo-path colonies are too few to learn
# from scratch), calibrated on photo_cal_rec and validated: photo_finetune.sh, which holds the
# fine-tune's settings. The shipped photos.pt adds photo_more.sh's colonies (see README).
bash "$(dirname "$0")/photo_finetune.sh" "$DATA" 168
echo "the shipped model: bash benchmarks/photo_more.sh $DATA 16 && BATCH=photo_train_more2 ALL=photo_train_all2 bash benchmarks/photo_more.sh $DATA 24 && TRAIN_SET=photo_train_all2 bash benchmarks/photo_finetune.sh $DATA more2"
