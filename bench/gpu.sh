#!/usr/bin/env bash
# Everything a GPU machine should run, in one go: the smoke test, then each benchmark on CUDA
# in bf16. Figures go to bench/figures/*-cuda.md; the CPU figures stay as they are. Copy the
# numbers, with the card's name, into BENCHMARKS.md. Meant to fit one 10-minute device call.
#
#     bash bench/gpu.sh            # PYTHON=... to choose the interpreter
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python}
FIG=bench/figures

"$PY" bench/gpu_smoke.py
"$PY" bench/head.py --device cuda --out "$FIG/head-cuda.md"
# a short window: a GPU model outruns single-stream decoding, so end-to-end runs are long
"$PY" bench/extract.py --device cuda --precision bf16 --repeats 3 --window 2 \
    --out "$FIG/extract-cuda.md"
# parallel decoding: the full-size encoders fed by 1, 4 and 8 decoder processes
"$PY" bench/extract.py --device cuda --precision bf16 --workers 1 4 8 --preset full \
    --repeats 3 --out "$FIG/extract-workers-cuda.md"
"$PY" bench/bridge_prompt.py --device cuda --vision full --amp bf16 --out "$FIG/bridge_prompt-cuda.md"
# this GPU's throughputs, for `gesturebench run SUITE --dry-run --estimate`: a measured GPU
# class file (every figure "basis": "measured", with the card's name), named after the card
CLASS=$("$PY" -c "import re, torch; n = torch.cuda.get_device_name(0).lower(); \
m = re.search(r'(h100|h200|a100|a40|a10|l40s|l40|l4|v100|t4)', n); \
print((m.group(1) if m else re.sub(r'[^a-z0-9]+', '-', n).strip('-')) + '-measured')")
"$PY" -m gesturebench calibrate suites/paper.yaml --device cuda --full --class-name "$CLASS" \
    --out "$FIG/$CLASS.json"
echo "figures: $FIG/*-cuda.md, $FIG/$CLASS.json (copy it to gesturebench/calibration/ for" \
     "run --dry-run --estimate $CLASS)"
