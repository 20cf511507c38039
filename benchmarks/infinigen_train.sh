#!/usr/bin/env bash
# Infinigen corals for training (the paper's data source) beside the mixed procedural set, and
# the training set that joins them (resumable: run it again after an interruption).
#
#   bash benchmarks/infinigen_train.sh DATA_DIR
#
# Needs .venv-infinigen (make infinigen-env) and the mixed training set of
# benchmarks/train_mix.sh (DATA_DIR/mix0_ring30 ... mix7_sphere, newforms, val_*).
#
#   DATA_DIR/inf_train   COUNT Infinigen corals (default 84: 12 of each of the 7 factories that
#                        the repair makes closed volumes of), dataset seed 1, so factory seeds
#                        >= 10 000 (the evaluation corals take lower ones); ~1 h with 2 workers
#   DATA_DIR/inf_r30     all of them, ring of 30 (its test split is a held-out Infinigen set,
#                        never trained on)
#   DATA_DIR/inf_v0..3   the train and val corals again, in 4 parts that share no coral:
#                        ring of 8, ring of 16, 16 views in an 80° section, 30 on a sphere
#   DATA_DIR/inf_w0, w1  all train and val corals twice more: a ring of 30 with the field of
#                        view drawn from 15-60°, and one with the cameras 1.6x further (so that
#                        each Infinigen coral comes in four captures: a tenth of the training scenes)
#   DATA_DIR/mix_inf     the mix of train_mix.sh plus these (validation: the four val sets
#                        and inf_r30's val split), descriptors cached
#
# All rendered 512x384 without RGB and extracted with depth and the noise model, as the
# shipped model's clouds are. inf_cal (benchmarks/trust_sets.sh) is not in it: it calibrates σ.
source "$(dirname "$0")/common.sh" "$@"
factories=(elkhorn brain cauliflower fan honeycomb leather star)

# MAX_MINUTES: start no new coral after that long (the rest follows the corals made so far; run
# the script again later to make more)
# RETRY_REFUSED=1: try again the corals refused.json lists (after a repair fix)
limit=()
[ -n "${MAX_MINUTES:-}" ] && limit=(--max-minutes "$MAX_MINUTES")
[ -n "${RETRY_REFUSED:-}" ] && limit+=(--retry-refused)
"${coralmeter[@]}" generate --out "$data/inf_train" --count "${COUNT:-84}" --seed 1 --generator infinigen \
    --morphologies "${factories[@]}" --workers "$workers" "${limit[@]}"

scene() {  # scene NAME SPLITS PART [render options...]
    local name=$1 splits=$2 part=$3
    shift 3
    # shellcheck disable=SC2086
    "$python" "$here/subset_dataset.py" "$data/inf_train" "$data/$name" --splits $splits --per-form 100000 \
        --part "$part"
    "${coralmeter[@]}" render --dataset "$data/$name" "${as_trained[@]}" "$@" --workers "$workers"
    "${coralmeter[@]}" extract --dataset "$data/$name" --extractor depth --noise --workers "$workers"
}

scene inf_r30 "train val test" 0/1
scene inf_v0 "train val" 0/4 --views 8
scene inf_v1 "train val" 1/4 --views 16
scene inf_v2 "train val" 2/4 --layout section80
scene inf_v3 "train val" 3/4 --layout sphere
scene inf_w0 "train val" 0/1 --fov-range-deg 15 60
scene inf_w1 "train val" 0/1 --margin 1.6

"$python" "$here/merge_datasets.py" "$data/mix_inf" "$data"/mix[0-7]_* "$data/newforms" \
    "$data/inf_r30" "$data"/inf_v[0-3] "$data"/inf_w[01] \
    "$data/val_ring:val" "$data/val_ring8:val" "$data/val_section80:val" "$data/val_sphere:val"
"$python" "$here/fill_descriptors.py" "$data/mix_inf" --preset cpu --workers "$workers"
