#!/usr/bin/env bash
# A photo model variant, fine-tuned, calibrated and validated as photo_model.sh's is, on the data
# that script built (photo_train_rec, photo_cal_rec):
#
#   bash benchmarks/photo_finetune.sh /work/data TAG [EXTRACT OPTIONS...]
#
# With extract options (e.g. --smooth-radius 0.015) both sets are linked into photo_train_rec_TAG
# and photo_cal_rec_TAG (their scenes shared, benchmarks/subset_dataset.py --link-scenes) and
# extracted with them; without, the sets' own clouds are used. Writes run_photos_TAG (the
# fine-tune), photos_TAG.pt (calibrated), eval_cal_TAG (validation: choose on it) and
# eval_train_TAG (the fine-tune's own colonies: what it could fit). Resumable. Measure the chosen
# model on the test colonies afterwards: benchmarks/photos.py ... --photo-model DATA/photos_TAG.pt.
# TRAIN_SET names another training set under DATA (default photo_train_rec; see photo_more.sh), EPOCHS the
# fine-tune's length (default 20; the cosine schedule spans it) and TRAIN_ARGS further options of `coralmeter
# train` (e.g. "--volume-loss loss6").
source "$(dirname "$0")/photo_common.sh" "$@"
TAG=${2:?give a name for the variant}
shift 2
TRAIN=$DATA/${TRAIN_SET:-photo_train_rec}
CAL=$DATA/photo_cal_rec
if [ $# -gt 0 ]; then
    for set in "${TRAIN_SET:-photo_train_rec}" photo_cal_rec; do
        $PY benchmarks/subset_dataset.py "$DATA/$set" "$DATA/${set}_$TAG" --splits train val test --per-form 100000 \
            --link-scenes
        $CM extract --dataset "$DATA/${set}_$TAG" --extractor depth --workers 2 "$@"
    done
    TRAIN=$DATA/${TRAIN_SET:-photo_train_rec}_$TAG
    CAL=$DATA/photo_cal_rec_$TAG
fi
if [ ! -f "$DATA/run_photos_$TAG/weights.pt" ]; then
    $CM train --dataset "$TRAIN" --preset cpu --init-weights src/coralmeter/weights/default.pt \
        --lr 0.0005 --t-max "${EPOCHS:-20}" --max-epochs "${EPOCHS:-20}" --patience 6 --max-time-minutes 30 ${TRAIN_ARGS:-} --out "$DATA/run_photos_$TAG"
fi
$CM calibrate --checkpoint "$DATA/run_photos_$TAG/weights.pt" --reference "$TRAIN" --reference-split train \
    --fit "$CAL" --out "$DATA/photos_$TAG.pt"
$CM evaluate --dataset "$CAL" --split all --checkpoint "$DATA/photos_$TAG.pt" --out "$DATA/eval_cal_$TAG"
$CM evaluate --dataset "$TRAIN" --split all --checkpoint "$DATA/photos_$TAG.pt" --out "$DATA/eval_train_$TAG"
