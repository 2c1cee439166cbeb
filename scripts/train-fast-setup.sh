#!/bin/sh
# Sets up the trainer's LibTorch backend (cargo feature `train-tch`,
# docs/trainer-speed.md): a Python venv with the PyPI torch whose libtorch
# burn-tch 0.21 / tch 0.22 / torch-sys 0.22 are written against (2.9.0; the C++
# API of torch 2.15 no longer has functions tch wraps, so it does not build),
# then prints the environment the build and the trainer need.
#
#   scripts/train-fast-setup.sh [VENV]        # default ../torch29-venv
#   eval "$(scripts/train-fast-setup.sh --env [VENV])"
set -eu
ENV_ONLY=0
if [ "${1:-}" = "--env" ]; then ENV_ONLY=1; shift; fi
VENV=${1:-../torch29-venv}
if [ "$ENV_ONLY" = 0 ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install torch==2.9.0 >&2
fi
VENV=$(cd "$VENV" && pwd)
SP=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
# libtorch itself, and the CUDA runtime libraries the PyPI wheel's libtorch_cuda.so
# links (loaded, never used: training runs on the CPU).
LIBS="$SP/torch/lib"
for d in "$SP"/nvidia/*/lib; do [ -d "$d" ] && LIBS="$LIBS:$d"; done
cat <<EOT
export PATH="$VENV/bin:\$PATH"
export LIBTORCH_USE_PYTORCH=1
export LD_LIBRARY_PATH="$LIBS\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
EOT
if [ "$ENV_ONLY" = 0 ]; then
    echo "# then: cargo build --release --features train-tch && EGONAV_TRAIN_BACKEND=tch target/release/egonav-train train ..." >&2
fi
