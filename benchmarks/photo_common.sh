# Settings shared by the photo-path scripts (photo_model.sh, photo_alarm.sh, photo_eval.sh),
# sourced with the script's arguments:
#
#   source "$(dirname "$0")/photo_common.sh" "$@"
#
# DATA is the first argument; CM (default .venv/bin/coralmeter) and PY (default .venv/bin/python)
# name the commands. photo_like renders colonies as the photo model's training colonies were
# photographed: texture, dimmer lights (pale colonies' polyps do not saturate), no anti-aliasing.
set -euo pipefail
DATA=${1:?give the data folder}
CM=${CM:-.venv/bin/coralmeter}
PY=${PY:-.venv/bin/python}
export PYVISTA_OFF_SCREEN=true
photo_like=(--width 512 --height 384 --texture 1 --light-intensity 0.1 --no-anti-aliasing --workers 2)

# A photo model fine-tuned from default.pt as photo_finetune.sh fine-tunes one (20 epochs, a cosine schedule over
# them, early stopping after ${PATIENCE:-6} epochs without gain), unless OUT holds one already:
#   finetune_from_default DATASET OUT MAX_MINUTES [TRAIN OPTIONS...]
finetune_from_default() {
    local dataset=$1 out=$2 minutes=$3
    shift 3
    [ -f "$out/weights.pt" ] || $CM train --dataset "$dataset" --preset cpu \
        --init-weights src/coralmeter/weights/default.pt --lr 0.0005 --t-max 20 --max-epochs 20 \
        --patience "${PATIENCE:-6}" --max-time-minutes "$minutes" "$@" --out "$out"
}

# Two models' predictions of the same sets (uncalibrated σ: only μ is compared) into OUT, and each set's errors
# paired (photo_resolution.py --compare); SETS default to the close-up benchmark's DATA/pz_m*_rec:
#   compare_models OUT NAME_A=MODEL_A NAME_B=MODEL_B [SETS...]
compare_models() {
    local out=$1 first=$2 second=$3
    shift 3
    local sets=("$@") margin spec name
    if [ ${#sets[@]} -eq 0 ]; then
        for margin in 1.05 0.8 0.6; do
            [ -d "$DATA/pz_m${margin}_rec" ] && sets+=("m$margin=$DATA/pz_m${margin}_rec")
        done
    fi
    [ ${#sets[@]} -gt 0 ] || { echo "no evaluation sets: run benchmarks/photo_closeup.sh $DATA first, or name some" >&2; exit 2; }
    $PY benchmarks/generalisation.py --out "$out" --model "$first" "$second" --sets "${sets[@]}"
    for spec in "${sets[@]}"; do
        name=${spec%%=*}
        echo "## $name"
        $PY benchmarks/photo_resolution.py --compare "${first%%=*}=$out/${first%%=*}/$name" \
            "${second%%=*}=$out/${second%%=*}/$name"
    done
}
