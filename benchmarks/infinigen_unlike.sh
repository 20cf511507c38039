#!/usr/bin/env bash
# More held-out Infinigen colonies for `calibrate --unlike`, then the shipped model's alarm widening
# refitted with them (resumable: run it again after an interruption; a result already written is kept).
#
#   bash benchmarks/infinigen_unlike.sh DATA_DIR
#
# Needs .venv-infinigen (make infinigen-env), DATA_DIR/ref_mix (benchmarks/recalibrate_shipped.sh),
# the calibration sets of benchmarks/trust_sets.sh and DATA_DIR/infn_r30 (benchmarks/tune_infinigen.sh).
#
#   DATA_DIR/inf_unlike  COUNT Infinigen corals (default 30) of FACTORIES (default: table tube),
#                        dataset seed SEED (default 17), so factory seeds >= 10 000 and none of
#                        inf_new's; MAX_MINUTES (default 40) stops starting new ones
#   DATA_DIR/infu_r30    all of them in a ring of 30, as the shipped model's training scenes
#   OUT (default DATA_DIR/unlike_calibrated.pt)  CHECKPOINT (default: the shipped default.pt) with
#                        its alarm widening fitted on infn_r30 and infu_r30 beside the --fit sets;
#                        every other σ, the alarm and μ kept
source "$(dirname "$0")/common.sh" "$@"
checkpoint=${CHECKPOINT:-$here/../src/coralmeter/weights/default.pt}
out=${OUT:-$data/unlike_calibrated.pt}
read -ra factories <<< "${FACTORIES:-table tube}"

"${coralmeter[@]}" generate --out "$data/inf_unlike" --count "${COUNT:-30}" --seed "${SEED:-17}" \
    --generator infinigen --morphologies "${factories[@]}" --workers "$workers" --max-minutes "${MAX_MINUTES:-40}"
scene inf_unlike infu_r30 "train val test" 0/1
if [ ! -f "$out" ]; then
    "${coralmeter[@]}" calibrate --checkpoint "$checkpoint" --reference "$data/ref_mix" --reference-split train \
        --fit "${calibration_sets[@]}" --unlike "$data/infn_r30" "$data/infu_r30" --keep-widening --out "$out"
fi
