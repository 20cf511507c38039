# Settings shared by the data-building scripts, sourced with the script's arguments:
#
#   source "$(dirname "$0")/common.sh" "$@"
#
# DATA_DIR is the first argument; CORALMETER (default: coralmeter) and PYTHON (default: python)
# name the commands, WORKERS the processes (default: the script's own). Renders are made as the
# shipped model's training scenes were (as_trained).
set -euo pipefail
data=${1:?give a data folder, e.g. /work/data}
read -ra coralmeter <<< "${CORALMETER:-coralmeter}"
python=${PYTHON:-python}
workers=${WORKERS:-${default_workers:-2}}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
as_trained=(--width 512 --height 384 --no-rgb)
