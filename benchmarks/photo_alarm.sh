#!/usr/bin/env bash
# The unfamiliar_shape alarm for the shipped photo model, and photo-path colonies of sources it
# never saw to try it on. Nothing is retrained and σ is kept but where the alarm is raised:
# photos.pt gets the embedding reference of photo-path training colonies, an alarm fitted on
# calibration colonies captured as a user's are, and the alarm's widening fitted on Infinigen
# colonies of factory seeds >= 10 000.
#
#   bash benchmarks/photo_alarm.sh /work/data [PER_FORM]
#
# Resumable (each step skips corals that have its output). With PER_FORM=12 (84 corals of the
# train and val splits of DATA/train1250; 2 cores): about two hours, most of it the photo
# path's structure from motion.
# Needs DATA/train1250 and DATA/test1250 (benchmarks/shipped_test_split.sh), DATA/inf_eval,
# DATA/infn_r30 and DATA/scans (BENCHMARKS.md names the commands that make them).
#
#   pa_train      PER_FORM corals a form, black / plain / reef backgrounds, as photos.pt's training colonies
#   pa_cal        4 val corals a form not in pa_train, reef floor and marker, full SfM: the alarm is fitted on these
#   pa_inf        the Infinigen tables and tubes of DATA/inf_eval (seeds 100–105), as pa_cal
#   pa_scans      the two real scans of DATA/scans, as pa_cal
#   pa_test       3 test corals a form of DATA/test1250 (never trained or calibrated on), as pa_cal
#   pa_infn       the Infinigen tables and tubes of factory seeds >= 10 000 of DATA/infn_r30, as pa_cal: with
#                 pa_cal's, those beyond the alarm fit how far σ widens when it is raised (calibrate --unlike)
#   pa_infu       where DATA/infu_r30 exists (benchmarks/infinigen_unlike.sh), its Infinigen colonies as pa_cal,
#                 unlike colonies beside pa_infn's
source "$(dirname "$0")/photo_common.sh" "$@"
PER_FORM=${2:-12}

[ -d "$DATA/pa_train" ] || $PY benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/pa_train" --splits train val --per-form "$PER_FORM"
[ -d "$DATA/pa_cal" ] || $PY benchmarks/subset_dataset.py "$DATA/train1250" "$DATA/pa_cal" --splits val --per-form 4 --exclude "$DATA/pa_train"
[ -d "$DATA/pa_inf" ] || $PY benchmarks/subset_dataset.py "$DATA/inf_eval" "$DATA/pa_inf" --splits train val test --per-form 12
[ -d "$DATA/pa_test" ] || $PY benchmarks/subset_dataset.py "$DATA/test1250" "$DATA/pa_test" --splits test --per-form 3
[ -d "$DATA/pa_infn" ] || $PY benchmarks/subset_dataset.py "$DATA/infn_r30" "$DATA/pa_infn" --splits train val test --per-form 12
[ -d "$DATA/pa_scans" ] || $PY benchmarks/subset_dataset.py "$DATA/scans" "$DATA/pa_scans" --splits train val test --per-form 10
photo_path() {  # photo_path SET SFM_SHARE BACKGROUND [render options...]
    local set=$1 share=$2 background=$3
    shift 3
    $CM render --dataset "$DATA/$set" "${photo_like[@]}" --background "$background" "$@"
    $CM reconstruct-dataset --source "$DATA/$set" --out "$DATA/${set}_rec" --stereo fast --sfm-share "$share" --workers 2
    $CM extract --dataset "$DATA/${set}_rec" --extractor depth --workers 2
}
photo_path pa_cal 1.0 reef --marker 0.25
photo_path pa_train 0.2 mixed
photo_path pa_inf 1.0 reef --marker 0.25
photo_path pa_scans 1.0 reef --marker 0.25
photo_path pa_test 1.0 reef --marker 0.25
photo_path pa_infn 1.0 reef --marker 0.25
unlike=("$DATA/pa_infn_rec")
if [ -f "$DATA/infu_r30/corals.csv" ]; then
    [ -d "$DATA/pa_infu" ] || $PY benchmarks/subset_dataset.py "$DATA/infu_r30" "$DATA/pa_infu" --splits train val test --per-form 100
    photo_path pa_infu 1.0 reef --marker 0.25
    unlike+=("$DATA/pa_infu_rec")
fi
$CM calibrate --checkpoint src/coralmeter/weights/photos.pt --reference "$DATA/pa_train_rec" --reference-split train \
    --fit "$DATA/pa_cal_rec" --unlike "${unlike[@]}" --keep-widening --out "$DATA/photos_alarm.pt"
echo "then: cp $DATA/photos_alarm.pt src/coralmeter/weights/photos.pt"
