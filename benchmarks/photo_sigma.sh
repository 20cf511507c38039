#!/usr/bin/env bash
# The photo model's σ on sources it never saw: three calibrations of it, held out by source.
#
#   bash benchmarks/photo_sigma.sh /work/data
#
# Needs DATA/run_photos_more2 (the fine-tune of photos.pt: benchmarks/photo_finetune.sh),
# DATA/photo_train_all2 and DATA/photo_cal_rec (benchmarks/photo_more.sh, photo_model.sh), the Infinigen
# colonies given as photos of benchmarks/photo_unlike.sh (pu_fit_rec, pu_check_rec), DATA/photos_023.pt
# (0.23.0's photos.pt: git show 8f5d16c:src/coralmeter/weights/photos.pt > DATA/photos_023.pt) and, to check on, DATA/pe_rec, DATA/pe2_rec and DATA/ps_rec: the scenes
# benchmarks/photos.py reconstructed for the 140, the 42 and the two real scans (photo_eval_bench,
# photo_eval2_bench, photo_scans_bench) as datasets:
#
#   python benchmarks/subset_dataset.py DATA/photo_eval DATA/pe_rec --splits train val test \
#       --per-form 100000 --scenes-from DATA/photo_eval_bench
#   coralmeter extract --dataset DATA/pe_rec --extractor depth --workers 2
#
# Writes
#   DATA/photos_fitinf.pt    σ's widening fitted on photo_cal_rec and pu_fit_rec (Infinigen, seeds >= 10 000)
#   DATA/photos_second.pt    the same with --second-opinion default.pt (the rendered-depth model's disagreement)
#   DATA/photos_alarm024.pt  0.23.0's widening kept, the shape alarm's own widening fitted with pu_fit_rec
#                            (--unlike): photos.pt of 0.24.0
# then benchmarks/generalisation.py's table into DATA/gen_second. Resumable: a calibrated file already
# written is kept, and so are generalisation.py's predictions. About 12 minutes a calibration on 2 cores.
source "$(dirname "$0")/photo_common.sh" "$@"
calibrated() {  # calibrated OUT CHECKPOINT [options...]
    local out=$1 checkpoint=$2
    shift 2
    [ -f "$out" ] || $CM calibrate --checkpoint "$checkpoint" --reference "$DATA/photo_train_all2" \
        --reference-split train --fit "$DATA/photo_cal_rec" "$@" --out "$out"
}
fine_tune=$DATA/run_photos_more2/weights.pt
calibrated "$DATA/photos_fitinf.pt" "$fine_tune" "$DATA/pu_fit_rec"
calibrated "$DATA/photos_second.pt" "$fine_tune" "$DATA/pu_fit_rec" --second-opinion src/coralmeter/weights/default.pt
calibrated "$DATA/photos_alarm024.pt" "$DATA/photos_023.pt" --keep-widening --unlike "$DATA/pu_fit_rec"
$PY benchmarks/generalisation.py --out "$DATA/gen_second" --width --by-form --warning unfamiliar_shape \
    --model photos023="$DATA/photos_023.pt" fitinf="$DATA/photos_fitinf.pt" second="$DATA/photos_second.pt" \
    alarm024="$DATA/photos_alarm024.pt" \
    --sets cal="$DATA/photo_cal_rec" inf_fit="$DATA/pu_fit_rec" the140="$DATA/pe_rec" the42="$DATA/pe2_rec" \
    scans="$DATA/ps_rec" inf_check="$DATA/pu_check_rec"
