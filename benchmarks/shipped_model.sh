#!/usr/bin/env bash
# The shipped rendered-depth model (src/coralmeter/weights/default.pt), from the data to its
# weights file; the photo model (photos.pt) is fine-tuned from it by benchmarks/photo_model.sh.
#
#   bash benchmarks/shipped_model.sh DATA_DIR
#
# Needs the mixed training set (bash benchmarks/train_mix.sh DATA_DIR with NEWFORMS=1), the
# Infinigen training set joined to it (bash benchmarks/infinigen_train.sh DATA_DIR: DATA_DIR/mix_inf)
# and the calibration sets of benchmarks/trust_sets.sh (val_ring, val_ring8, val_ring4,
# val_section80, val_sphere, val_carve, inf_cal). Steps that have their output are skipped:
# delete DATA_DIR/run_mix, run_mix_inf or mix_inf_calibrated.pt to redo one.
#
#   1. train the cpu preset on DATA_DIR/mix                        -> DATA_DIR/run_mix/weights.pt
#   2. fine-tune it on DATA_DIR/mix_inf (the mix + Infinigen)       -> DATA_DIR/run_mix_inf/weights.pt
#   3. calibrate σ for unlike inputs (reference: mix_inf's train)   -> DATA_DIR/mix_inf_calibrated.pt
#
# Then copy 3 to src/coralmeter/weights/default.pt. (default.pt of 0.8.0–0.9.0 is this script's
# output with the 45 Infinigen corals of 0.8.0 in mix_inf; infinigen_train.sh now makes 95.)
set -euo pipefail
data=${1:?give a data folder, e.g. /work/data}
read -ra coralmeter <<< "${CORALMETER:-coralmeter}"
minutes=${TRAIN_MINUTES:-50}
tune_minutes=${TUNE_MINUTES:-25}

if [ ! -f "$data/run_mix/weights.pt" ]; then
    resume=()
    [ -f "$data/run_mix/checkpoints/last.ckpt" ] && resume=(--resume "$data/run_mix/checkpoints/last.ckpt")
    "${coralmeter[@]}" train --dataset "$data/mix" --preset cpu --max-time-minutes "$minutes" \
        --out "$data/run_mix" "${resume[@]}"
fi
if [ ! -f "$data/run_mix_inf/weights.pt" ]; then
    "${coralmeter[@]}" train --dataset "$data/mix_inf" --preset cpu --init-weights "$data/run_mix/weights.pt" \
        --lr 0.0005 --t-max 12 --max-epochs 12 --patience 6 --max-time-minutes "$tune_minutes" \
        --out "$data/run_mix_inf"
fi
if [ ! -f "$data/mix_inf_calibrated.pt" ]; then
    "${coralmeter[@]}" calibrate --checkpoint "$data/run_mix_inf/weights.pt" --reference "$data/mix_inf" \
        --reference-split train --fit "$data/val_ring" "$data/val_ring8" "$data/val_ring4" "$data/val_section80" \
        "$data/val_sphere" "$data/inf_cal" "$data/val_carve@carve" --out "$data/mix_inf_calibrated.pt"
fi
