#!/usr/bin/env bash
# Does the photo model read close-ups better when it also learns from them? (BENCHMARKS.md, "0.32.0".)
# The photo model's training colonies are all framed whole (margin 1.05); a diver's photos of a large colony
# are often taken nearer, so that the colony overflows some frames, and there the photo model reads ~1.5× worse
# ("0.28.0"–"0.31.0"). Two fine-tunes from default.pt on the same fresh colonies, with the same number of clouds
# and steps, differ only in how some of their clouds were photographed:
#
#   bash benchmarks/photo_closeup_train.sh DATA [EVAL_SETS...]
#
# DATA/prs_train_rec (benchmarks/photo_restandardise.sh: 168 colonies, seed 950000, framed whole) is needed.
# Every other colony of each form (`subset_dataset.py --part 0/2`) is photographed again from nearer, at
# MARGIN (default 0.6: the close-up benchmark's nearest), rendered as photo_restandardise.sh renders (mixed
# backgrounds), reconstructed and extracted into DATA/prs_c<MARGIN>_rec. The arms:
#   whole  DATA/prs_twice: prs_train_rec and its same colonies' clouds once more (DATA/prs_train_rec_b, links)
#   close  DATA/prs_close: prs_train_rec and prs_c<MARGIN>_rec (those colonies once whole, once near)
# each fine-tuned as photo_finetune.sh does (20 epochs from default.pt) into DATA/run_prs_whole and
# DATA/run_prs_close. EVAL_SETS (NAME=DATASET; default the close-up benchmark's DATA/pz_m*_rec) are
# predicted by both (uncalibrated σ: only μ is compared) into DATA/gen_prs_close, and each set's errors are
# paired. PATIENCE (default 6, photo_finetune.sh's) is the fine-tunes' early stopping, in epochs; TAG (default
# none) is added to the runs' and the predictions' folder names. Resumable. On 2 cores: render 84 colonies ~23 min, reconstruct ~35 min, extract ~2 min, each
# fine-tune ~10 min.
source "$(dirname "$0")/photo_common.sh" "$@"
shift
[ -f "$DATA/prs_train_rec/corals.csv" ] || { echo "no $DATA/prs_train_rec: run benchmarks/photo_restandardise.sh $DATA first" >&2; exit 2; }
MARGIN=${MARGIN:-0.6}
near="$DATA/prs_c$MARGIN"
[ -f "$near/corals.csv" ] || $PY benchmarks/subset_dataset.py "$DATA/prs_train" "$near" --splits train val test \
    --per-form 100000 --part 0/2
$CM render --dataset "$near" "${photo_like[@]}" --background mixed --margin "$MARGIN"
$CM reconstruct-dataset --source "$near" --out "${near}_rec" --stereo fast --sfm-share 0.2 --workers 2
$CM extract --dataset "${near}_rec" --extractor depth --workers 2
# The same colonies' whole clouds once more, linked, so that merge_datasets names them apart.
twin="$DATA/prs_train_rec_b"
if [ ! -f "$twin/corals.csv" ]; then
    rm -rf "$twin.tmp"
    $PY benchmarks/subset_dataset.py "$DATA/prs_train_rec" "$twin.tmp" --splits train val test --per-form 100000 \
        --part 0/2 --link-scenes
    for folder in "$twin.tmp"/corals/*/; do
        id=$(basename "$folder")
        for cached in points descriptors; do ln -s "$DATA/prs_train_rec/corals/$id/$cached" "$folder$cached"; done
    done
    mv "$twin.tmp" "$twin"
fi
$PY benchmarks/merge_datasets.py "$DATA/prs_twice" "$DATA/prs_train_rec" "$twin"
$PY benchmarks/merge_datasets.py "$DATA/prs_close" "$DATA/prs_train_rec" "${near}_rec"
finetune_from_default "$DATA/prs_twice" "$DATA/run_prs_whole${TAG:-}" 40
finetune_from_default "$DATA/prs_close" "$DATA/run_prs_close${TAG:-}" 40
compare_models "$DATA/gen_prs_close${TAG:-}" whole="$DATA/run_prs_whole${TAG:-}/weights.pt" \
    close="$DATA/run_prs_close${TAG:-}/weights.pt" "$@"
