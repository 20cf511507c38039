#!/usr/bin/env bash
# Infinigen corals for training (the paper's data source) beside the mixed procedural set, and
# the training set that joins them (resumable: run it again after an interruption).
#
#   bash benchmarks/infinigen_train.sh DATA_DIR
#
# Needs .venv-infinigen (make infinigen-env) and the mixed training set of
# benchmarks/train_mix.sh (DATA_DIR/mix0_ring30 ... mix7_sphere, newforms, val_*).
#
#   DATA_DIR/inf_train   COUNT Infinigen corals (default 120) of the 7 factories whose corals the
#                        repair made closed volumes of first, dataset seed 1, so factory seeds
#                        >= 10 000 (the evaluation corals take lower ones); ~37 corals an hour
#                        with 2 workers
#   DATA_DIR/inf_train_b COUNT_B bush and twig corals (default 24), dataset seed 2: branching
#                        colonies, made since their loose polyps may be left out (README)
#   DATA_DIR/inf_r30     all of inf_train, ring of 30 (its test split is a held-out Infinigen set,
#                        never trained on); infb_r30 the same of inf_train_b
#   DATA_DIR/inf_v0..3   the train and val corals again, in 4 parts that share no coral:
#                        ring of 8, ring of 16, 16 views in an 80° section, 30 on a sphere
#   DATA_DIR/inf_w0, w1  all train and val corals twice more: a ring of 30 with the field of
#                        view drawn from 15-60°, and one with the cameras 1.6x further (so that
#                        each Infinigen coral comes in four captures); infb_v0..3, infb_w0..1 the same
#   DATA_DIR/mix_inf     the mix of train_mix.sh plus these (validation: the four val sets
#                        and the val splits of inf_r30 and infb_r30), descriptors cached
#
# All rendered 512x384 without RGB and extracted with depth and the noise model, as the
# shipped model's clouds are. inf_cal (benchmarks/trust_sets.sh) is not in it: it calibrates σ.
#
# MAX_MINUTES: each generate starts no new coral after that long (the rest follows the corals
# made so far; run the script again later to make more; 0 = only those made). RETRY_REFUSED=1:
# try again the corals refused.json lists (after a repair fix).
source "$(dirname "$0")/common.sh" "$@"

limit=()
[ -n "${MAX_MINUTES:-}" ] && limit=(--max-minutes "$MAX_MINUTES")
[ -n "${RETRY_REFUSED:-}" ] && limit+=(--retry-refused)

corals() {  # corals NAME DATASET_SEED COUNT FACTORY...
    local name=$1 seed=$2 count=$3
    shift 3
    "${coralmeter[@]}" generate --out "$data/$name" --count "$count" --seed "$seed" --generator infinigen \
        --morphologies "$@" --workers "$workers" "${limit[@]}"
}

corals inf_train 1 "${COUNT:-120}" elkhorn brain cauliflower fan honeycomb leather star
corals inf_train_b 2 "${COUNT_B:-24}" bush twig
captures inf_train inf
captures inf_train_b infb

"$python" "$here/merge_datasets.py" "$data/mix_inf" "$data"/mix[0-7]_* "$data/newforms" \
    "$data"/inf_r30 "$data"/inf_v[0-3] "$data"/inf_w[01] "$data"/infb_r30 "$data"/infb_v[0-3] "$data"/infb_w[01] \
    "$data/val_ring:val" "$data/val_ring8:val" "$data/val_section80:val" "$data/val_sphere:val"
"$python" "$here/fill_descriptors.py" "$data/mix_inf" --preset cpu --workers "$workers"
