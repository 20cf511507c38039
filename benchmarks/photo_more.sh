#!/usr/bin/env bash
# More photo-path training colonies beside photo_model.sh's: PER_FORM further corals a form of
# train1250's train and val splits (none of photo_train or photo_cal), rendered, reconstructed and
# extracted as photo_train was, then linked with photo_train_rec into photo_train_all:
#
#   bash benchmarks/photo_more.sh /work/data [PER_FORM]
#   TRAIN_SET=photo_train_all bash benchmarks/photo_finetune.sh /work/data more
#
# Resumable. With PER_FORM=16 (112 corals; 2 cores): render ~11 min, reconstruct ~14 min.
source "$(dirname "$0")/photo_common.sh" "$@"
PER_FORM=${2:-16}

$PY benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/photo_train_more" --splits train val --per-form "$PER_FORM" \
    --exclude "$DATA/photo_train" "$DATA/photo_cal"
$CM render --dataset "$DATA/photo_train_more" "${photo_like[@]}" --background mixed
$CM reconstruct-dataset --source "$DATA/photo_train_more" --out "$DATA/photo_train_more_rec" --stereo fast --sfm-share 0.2 \
    --workers 2
$CM extract --dataset "$DATA/photo_train_more_rec" --extractor depth --workers 2
$PY benchmarks/merge_datasets.py "$DATA/photo_train_all" "$DATA/photo_train_rec" "$DATA/photo_train_more_rec"
