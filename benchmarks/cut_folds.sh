#!/usr/bin/env bash
# The close-up widening fitted on each half of the close-ups and tested on the other, then on both
# (BENCHMARKS.md, "0.28.0"): the fit set of benchmarks/photo_cut.sh (or depth_cut.sh) and the test set
# of benchmarks/photo_closeup.sh (or depth_cut.sh) are colonies of different seeds, 28 and 21 of them,
# so each fold's coverage on the other is held out, and the widening fitted on both is the one to ship.
#
#   bash benchmarks/photo_closeup.sh /work/data && bash benchmarks/photo_cut.sh /work/data
#   bash benchmarks/cut_folds.sh /work/data photos
#   bash benchmarks/depth_cut.sh /work/data
#   bash benchmarks/cut_folds.sh /work/data depth
#
# Writes DATA/<model>_cut_test.pt (fitted on the test colonies' close-ups), DATA/<model>_cut_both.pt
# (on both) and the table DATA/gen_<model>_folds; the fit colonies' fold is photo_cut.sh's
# DATA/photos_cut.pt (depth_cut.sh's DATA/default_cut.pt). Resumable. On 2 cores: ~3 min a calibration.
set -euo pipefail
DATA=${1:?give the data folder}
KIND=${2:?give photos or depth}
CM=${CM:-.venv/bin/coralmeter}
PY=${PY:-.venv/bin/python}
case "$KIND" in
    photos) name=photos fit=pc_m test=pz_m suffix=_rec ;;
    depth) name=default fit=dc_m test=dz_m suffix= ;;
    *) echo "cut_folds.sh: the second argument is photos or depth, not '$KIND'" >&2; exit 2 ;;
esac
MODEL=${MODEL:-src/coralmeter/weights/$name.pt}
fits=("$DATA/${fit}0.8$suffix" "$DATA/${fit}0.6$suffix")
tests=("$DATA/${test}0.8$suffix" "$DATA/${test}0.6$suffix")
for folder in "${fits[@]}" "${tests[@]}" "$DATA/${test}1.05$suffix" "$DATA/${name}_cut.pt"; do
    [ -e "$folder" ] || { echo "cut_folds.sh: $folder is missing: run the scripts named at the top first" >&2; exit 2; }
done
[ -f "$DATA/${name}_cut_test.pt" ] || $CM calibrate --checkpoint "$MODEL" --cut "${tests[@]}" \
    --out "$DATA/${name}_cut_test.pt"
[ -f "$DATA/${name}_cut_both.pt" ] || $CM calibrate --checkpoint "$MODEL" --cut "${fits[@]}" "${tests[@]}" \
    --out "$DATA/${name}_cut_both.pt"
$PY benchmarks/generalisation.py --out "$DATA/gen_${name}_folds" --width --model "$name=$MODEL" \
    "fit_on_fit=$DATA/${name}_cut.pt" "fit_on_test=$DATA/${name}_cut_test.pt" "fit_on_both=$DATA/${name}_cut_both.pt" \
    --sets "fit_m0.8=${fits[0]}" "fit_m0.6=${fits[1]}" "m1.05=$DATA/${test}1.05$suffix" "m0.8=${tests[0]}" \
    "m0.6=${tests[1]}"
