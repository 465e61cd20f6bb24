#!/usr/bin/env bash
# Creates tools/train/.venv (git-ignored) and installs the pinned requirements into it (idempotent).
# Usage: bash tools/train/setup.sh   (from anywhere; PYTHON=python3.11 overrides the interpreter)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
python="${PYTHON:-python3.11}"
if ! command -v "$python" >/dev/null 2>&1; then
    python=python3
fi
if [ ! -x "$here/.venv/bin/python" ]; then
    "$python" -m venv "$here/.venv"
fi
"$here/.venv/bin/python" -m pip install --quiet --upgrade pip
"$here/.venv/bin/python" -m pip install --quiet --prefer-binary -r "$here/requirements.txt"
"$here/.venv/bin/python" -c "import torch, numpy, onnx, onnxruntime; print('train venv ready: torch', torch.__version__, 'numpy', numpy.__version__, 'onnxruntime', onnxruntime.__version__)"
