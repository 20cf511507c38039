#!/usr/bin/env bash
# More photo-path training colonies beside photo_model.sh's: PER_FORM further corals a form of
# train1250's train and val splits (none of photo_train, photo_cal or an earlier batch), rendered,
# reconstructed and extracted as photo_train was, then linked with photo_train_rec and every batch
# into one training set:
#
#   bash benchmarks/photo_more.sh /work/data [PER_FORM]
#   TRAIN_SET=photo_train_all bash benchmarks/photo_finetune.sh /work/data more
#
# The shipped photos.pt (0.23.0) took two batches:
#
#   bash benchmarks/photo_more.sh /work/data 16
#   BATCH=photo_train_more2 ALL=photo_train_all2 bash benchmarks/photo_more.sh /work/data 24
#   TRAIN_SET=photo_train_all2 bash benchmarks/photo_finetune.sh /work/data more2
#
# BATCH names the batch (default photo_train_more; a second one e.g. photo_train_more2) and ALL
# the merged set (default photo_train_all): it holds photo_train_rec and every
# DATA/photo_train_more*_rec that exists.
# Resumable. With PER_FORM=16 (112 corals; 2 cores): render ~11 min, reconstruct ~14 min.
source "$(dirname "$0")/photo_common.sh" "$@"
PER_FORM=${2:-16}
BATCH=${BATCH:-photo_train_more}
ALL=${ALL:-photo_train_all}

if [ ! -d "$DATA/$BATCH" ]; then
    earlier=()
    for folder in "$DATA"/photo_train_more*; do
        case $folder in *_rec | *_rec_*) ;; *) [ -d "$folder" ] && earlier+=("$folder") ;; esac
    done
    $PY benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/$BATCH" --splits train val --per-form "$PER_FORM" \
        --exclude "$DATA/photo_train" "$DATA/photo_cal" "${earlier[@]}"
fi
$CM render --dataset "$DATA/$BATCH" "${photo_like[@]}" --background mixed
$CM reconstruct-dataset --source "$DATA/$BATCH" --out "$DATA/${BATCH}_rec" --stereo fast --sfm-share 0.2 --workers 2
$CM extract --dataset "$DATA/${BATCH}_rec" --extractor depth --workers 2
batches=()
for folder in "$DATA"/photo_train_more*_rec; do [ -d "$folder" ] && batches+=("$folder"); done
$PY benchmarks/merge_datasets.py "$DATA/$ALL" "$DATA/photo_train_rec" "${batches[@]}"
