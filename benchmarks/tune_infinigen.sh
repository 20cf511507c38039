#!/usr/bin/env bash
# Fine-tune the shipped rendered-depth model on Infinigen factories it never trained on, beside a
# replay of the procedural mix, then calibrate σ (resumable: run it again after an interruption).
#
#   bash benchmarks/tune_infinigen.sh DATA_DIR
#
# Needs .venv-infinigen (make infinigen-env), DATA_DIR/train1250 (benchmarks/shipped_test_split.sh),
# the calibration sets of benchmarks/trust_sets.sh and a replay mix (e.g. PARTS="0 4 6 7" NEWFORMS=1
# NEWFORMS_COUNT=100 bash benchmarks/train_mix.sh DATA_DIR: DATA_DIR/mix).
#
#   DATA_DIR/inf_new     COUNT Infinigen corals (default 40) of FACTORIES (default: table tube),
#                        dataset seed SEED (default 3), so factory seeds >= 10 000; MAX_MINUTES
#                        (default 30) stops starting new ones
#   DATA_DIR/infn_*      their captures (benchmarks/common.sh: captures), the test split held out
#   DATA_DIR/mix_new     DATA_DIR/mix plus those, descriptors cached; mix_new/train_ids.txt lists its
#                        train corals, the Infinigen ones OVERSAMPLE times (default 3): drawn that often an epoch
#   DATA_DIR/run_new     INIT (default: the shipped default.pt) fine-tuned on mix_new, TUNE_MINUTES
#                        (default 25) at most, EPOCHS (default 12) epochs of a cosine schedule
#   DATA_DIR/new_calibrated.pt  σ calibrated on the sets default.pt's was, with inf_cal (Infinigen,
#                        factory seeds >= 10 000) where benchmarks/trust_sets.sh has made it
source "$(dirname "$0")/common.sh" "$@"
read -ra factories <<< "${FACTORIES:-table tube}"
init=${INIT:-$here/../src/coralmeter/weights/default.pt}

"${coralmeter[@]}" generate --out "$data/inf_new" --count "${COUNT:-40}" --seed "${SEED:-3}" --generator infinigen \
    --morphologies "${factories[@]}" --workers "$workers" --max-minutes "${MAX_MINUTES:-30}"
captures inf_new infn
"$python" "$here/merge_datasets.py" "$data/mix_new" "$data/mix" "$data"/infn_r30 "$data"/infn_v[0-3] "$data"/infn_w[01]
"$python" "$here/fill_descriptors.py" "$data/mix_new" --preset cpu --workers "$workers"
"$python" - "$data/mix_new" "${OVERSAMPLE:-3}" <<'PY'
import sys
from coralmeter.io.dataset import Dataset

dataset, times = Dataset(sys.argv[1]), int(sys.argv[2])
ids = [r.id for r in dataset.records("train") for _ in range(times if r.id.startswith("infn_") else 1)]
(dataset.root / "train_ids.txt").write_text("\n".join(ids) + "\n")
print(f"{len(ids)} training draws an epoch, {sum(i.startswith('infn_') for i in ids)} of them Infinigen")
PY
if [ ! -f "$data/run_new/weights.pt" ]; then
    "${coralmeter[@]}" train --dataset "$data/mix_new" --preset cpu --init-weights "$init" \
        --train-ids "$data/mix_new/train_ids.txt" --lr 0.0005 --t-max "${EPOCHS:-12}" --max-epochs "${EPOCHS:-12}" --patience 6 \
        --max-time-minutes "${TUNE_MINUTES:-25}" \
        --out "$data/run_new"
fi
fit=("${calibration_sets[@]}")
if [ -f "$data/inf_cal/corals.csv" ]; then fit+=("$data/inf_cal"); fi
if [ ! -f "$data/new_calibrated.pt" ]; then
    "${coralmeter[@]}" calibrate --checkpoint "$data/run_new/weights.pt" --reference "$data/mix_new" \
        --reference-split train --fit "${fit[@]}" --out "$data/new_calibrated.pt"
fi
