#!/usr/bin/env bash
# One prepared GPU session for sgdn: GPU tests and the speed benchmarks the issues ask for,
# writing every result under $OUT (default ./gpu_results). Run from the repository root on a
# machine with a CUDA GPU and PyTorch already installed; sgdn runs from src/ (no install, so
# the machine's own torch/torchvision are used). Packages the machine lacks (shapely, say) can be
# installed into /tmp/site beforehand; it is put on PYTHONPATH when present.
#
#   bash benchmarks/gpu_check.sh            # about 6-8 minutes on one H100
set -uo pipefail
OUT=${OUT:-gpu_results}
mkdir -p "$OUT"
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
[ -d /tmp/site ] && export PYTHONPATH="$PYTHONPATH:/tmp/site"
export PYTHONUNBUFFERED=1
PY=${PYTHON:-python3}
PAPER=configs/sgdn_resnet101_k120.yaml

{ nvidia-smi; $PY -c "import torch, torchvision; print(torch.__version__, torchvision.__version__, torch.cuda.get_device_name(0))"; nproc; } \
  > "$OUT/env.txt" 2>&1

# GPU-only tests (bf16 training step, CUDA paths); the CPU suite runs in CI.
timeout 240 $PY -m pytest tests -q -m gpu -x > "$OUT/gpu_tests.txt" 2>&1

# Inference: the network alone and end to end, fp32 and bf16, batch 1 / 8 / 32 (paper config).
for dtype in fp32 bf16; do
  timeout 300 $PY -m sgdn bench --config $PAPER --device cuda --dtype $dtype --channels-last \
    --batch-sizes 1,8,32 --json "$OUT/bench_${dtype}.json" > "$OUT/bench_${dtype}.txt" 2>&1
done

# torch.compile (inductor) on the GPU, bf16: the first call's compilation is reported apart.
timeout 420 $PY -m sgdn bench --config $PAPER --device cuda --dtype bf16 --channels-last --compile \
  --batch-sizes 1,32 --json "$OUT/bench_bf16_compiled.json" > "$OUT/bench_bf16_compiled.txt" 2>&1

# Training: samples/s at batch 12 with and without bf16, and whether a step waits on data
# (the real pipeline on synthetic 480 px scenes cropped to 320, 16 workers).
for amp in off bf16; do
  timeout 300 $PY -m sgdn.train.benchmark --config $PAPER --data synth:600:0:480 --steps 30 \
    train.device=cuda train.amp=$amp train.num_workers=16 train.batch_size=12 \
    --json "$OUT/train_${amp}.json" > "$OUT/train_${amp}.txt" 2>&1
done

# The data pipeline per worker on this machine's cores.
timeout 240 $PY -m sgdn bench-data --json "$OUT/bench_data.json" > "$OUT/bench_data.txt" 2>&1
tail -n 3 "$OUT"/*.txt
