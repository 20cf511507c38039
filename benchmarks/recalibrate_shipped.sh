#!/usr/bin/env bash
# Refit the σ widening of a trained model (default: the shipped default.pt) with this version's
# novelty features, on the calibration sets of benchmarks/trust_sets.sh (resumable: a result
# already written is kept).
#
#   bash benchmarks/recalibrate_shipped.sh DATA_DIR
#
#   DATA_DIR/ref_mix      the reference: the train corals of the sets the model learnt from
#                         (REFERENCE, default: the eight parts of benchmarks/train_mix.sh and newforms)
#   OUT (default DATA_DIR/recalibrated.pt)  the model with its widening fitted on val_ring,
#                         val_ring8, val_ring4, val_section80, val_sphere, val_carve (carve clouds
#                         forced) and, where they exist, INF_CAL (default: inf_cal, Infinigen corals
#                         of factory seeds >= 10 000 of every factory, never the evaluation seeds)
#
# Then compare it with the model it came from on the held-out sets, e.g.
#   python benchmarks/generalisation.py --out DATA_DIR/gen --model before=default.pt after=OUT \
#       --sets DATA_DIR/test1250 DATA_DIR/test_ring8 DATA_DIR/test_ring4 DATA_DIR/test_section80 \
#       DATA_DIR/test_sphere DATA_DIR/inf_eval DATA_DIR/scans
source "$(dirname "$0")/common.sh" "$@"
checkpoint=${CHECKPOINT:-$here/../src/coralmeter/weights/default.pt}
out=${OUT:-$data/recalibrated.pt}
read -ra reference <<< "${REFERENCE:-mix0_ring30 mix1_ring30 mix2_fov mix3_far mix4_ring8 mix5_ring16 mix6_section80 mix7_sphere newforms}"
read -ra inf_cal <<< "${INF_CAL:-inf_cal}"

sources=()
for name in "${reference[@]}"; do sources+=("$data/$name"); done
"$python" "$here/merge_datasets.py" "$data/ref_mix" "${sources[@]}"
fit=("${calibration_sets[@]}")
for name in "${inf_cal[@]}"; do
    if [ -f "$data/$name/corals.csv" ]; then fit+=("$data/$name"); fi
done
if [ ! -f "$out" ]; then
    "${coralmeter[@]}" calibrate --checkpoint "$checkpoint" --reference "$data/ref_mix" --reference-split train \
        --fit "${fit[@]}" --out "$out"
fi
