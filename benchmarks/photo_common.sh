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
