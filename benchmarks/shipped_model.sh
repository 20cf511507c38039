#!/usr/bin/env bash
# The shipped models of 0.7.0, from the data to the two weights files.
#
#   bash benchmarks/shipped_model.sh DATA_DIR
#
# Needs the mixed training set (bash benchmarks/train_mix.sh DATA_DIR with NEWFORMS=1), the
# calibration sets of benchmarks/trust_sets.sh (val_ring, val_ring8, val_section80, val_sphere,
# val_carve, inf_cal) and, for the photo model, DATA_DIR/photo_train_rec
# (benchmarks/photo_model.sh builds it). Steps that have their output are skipped: delete
# DATA_DIR/run_mix, mix_calibrated.pt or run_photos_mix to redo one.
#
#   1. train the cpu preset on DATA_DIR/mix                      -> DATA_DIR/run_mix/weights.pt
#   2. calibrate σ for unlike inputs (reference: its train split) -> DATA_DIR/mix_calibrated.pt
#   3. fine-tune the photo model from it on photo-path clouds     -> DATA_DIR/run_photos_mix/weights.pt
#
# Then copy 2 to src/coralmeter/weights/default.pt and 3 to src/coralmeter/weights/photos.pt.
set -euo pipefail
data=${1:?give a data folder, e.g. /work/data}
read -ra coralmeter <<< "${CORALMETER:-coralmeter}"
minutes=${TRAIN_MINUTES:-50}

if [ ! -f "$data/run_mix/weights.pt" ]; then
    resume=()
    [ -f "$data/run_mix/checkpoints/last.ckpt" ] && resume=(--resume "$data/run_mix/checkpoints/last.ckpt")
    "${coralmeter[@]}" train --dataset "$data/mix" --preset cpu --max-time-minutes "$minutes" \
        --out "$data/run_mix" "${resume[@]}"
fi
if [ ! -f "$data/mix_calibrated.pt" ]; then
    "${coralmeter[@]}" calibrate --checkpoint "$data/run_mix/weights.pt" --reference "$data/mix" \
        --reference-split train --fit "$data/val_ring" "$data/val_ring8" "$data/val_section80" \
        "$data/val_sphere" "$data/inf_cal" "$data/val_carve@carve" --out "$data/mix_calibrated.pt"
fi
if [ -d "$data/photo_train_rec" ] && [ ! -f "$data/run_photos_mix/weights.pt" ]; then
    "${coralmeter[@]}" train --dataset "$data/photo_train_rec" --preset cpu --init-weights "$data/run_mix/weights.pt" \
        --lr 0.0005 --t-max 20 --max-epochs 20 --patience 6 --out "$data/run_photos_mix"
fi
