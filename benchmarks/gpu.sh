#!/usr/bin/env bash
# The colony step on one GPU (issue 11, item 6): cell-steps/s at 10^4, 10^5 and 10^6 cells,
# float32 and float64, compile time apart (packed discs; the default semi-implicit scheme).
# Needs the [cuda] extra:  pip install -e ".[cuda]".  Budget: < 5 minutes on one H100.
# Usage (from the project's root):  bash benchmarks/gpu.sh [SIZES] [OUT.json]
set -euo pipefail
sizes=${1:-10000,100000,1000000}; out=${2:-gpu_bench.json}
export XLA_PYTHON_CLIENT_PREALLOCATE=false
python=${PYTHON:-$(dirname "$0")/../.venv/bin/python}
command -v "$python" >/dev/null 2>&1 || python=python
"$python" -c "import jax; d = jax.devices()[0]; assert d.platform == 'gpu', f'no GPU: {d}'; print(d.device_kind)"
"$python" -c "import sys; from biofilm_jax.cli import main; sys.exit(main())" bench --device gpu --sizes "$sizes" --dtypes float32,float64 \
  --schemes semi_implicit --steps 50 --repeats 3 --warmup 20 --json | tee "$out.txt"
"$python" - "$out.txt" "$out" <<'PY'
import json, sys
txt = open(sys.argv[1]).read()
rows = json.loads(txt[txt.rfind("\n[") + 1:txt.rindex("]") + 1])
json.dump(rows, open(sys.argv[2], "w"), indent=1)
for r in rows:
    print(f"{r['cells']:>8} {r['dtype']:>8}: {r['cell_steps_per_s']:.3g} cell-steps/s, "
          f"{r['ms_per_step']:.3f} ms/step, compile {r['compile_s']:.1f} s")
PY
