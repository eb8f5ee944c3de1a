# Source this file (`. scripts/env.sh`): creates, once, the cached Python environment that
# provides libtorch for tch (PyPI torch==2.15.0, ~5 GB with the NVIDIA wheels libtorch links
# against), outside the repository so every clone and CI reuse it, then exports what the
# build needs. `make env` prints the result.
#
# STEERLAB_CACHE overrides the cache folder (default ~/.cache/steerlab).

_steerlab_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." 2>/dev/null && pwd)
[ -f "$_steerlab_root/scripts/torch-constraints.txt" ] || _steerlab_root=$(pwd)
STEERLAB_CACHE=${STEERLAB_CACHE:-$HOME/.cache/steerlab}
STEERLAB_TORCH_ENV="$STEERLAB_CACHE/torch-2.15.0"

if ! "$STEERLAB_TORCH_ENV/bin/python" -c 'import torch, sys; sys.exit(torch.__version__.split("+")[0] != "2.15.0")' >/dev/null 2>&1; then
    echo "steerlab: creating the libtorch environment in $STEERLAB_TORCH_ENV (one time, ~5 GB)" >&2
    mkdir -p "$STEERLAB_CACHE"
    _py=$(command -v python3.11 || command -v python3)
    "$_py" -m venv "$STEERLAB_TORCH_ENV" || return 1 2>/dev/null || exit 1
    "$STEERLAB_TORCH_ENV/bin/pip" install -q --disable-pip-version-check \
        -c "$_steerlab_root/scripts/torch-constraints.txt" torch==2.15.0 || return 1 2>/dev/null || exit 1
fi

export STEERLAB_TORCH_ENV
export PATH="$STEERLAB_TORCH_ENV/bin:$PATH"
export LIBTORCH_USE_PYTORCH=1
export PIP_CONSTRAINT="$_steerlab_root/scripts/torch-constraints.txt"
unset _steerlab_root _py
