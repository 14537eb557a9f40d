"""``biofilm-jax bench``: speed of the colony step (prints figures; not a test)."""

from __future__ import annotations

import json


def _use_device(name: str) -> None:
    """Run JAX on "cpu" or "gpu" (before its first use); one clear line if there is none."""
    import os

    from ..errors import ConfigError

    platform = {"cpu": "cpu", "gpu": "cuda"}[name]
    import jax

    before = jax.config.jax_platforms
    try:
        jax.config.update("jax_platforms", platform)
        jax.devices()
    except Exception as e:  # jax raises RuntimeError or AssertionError, by version
        jax.config.update("jax_platforms", before)
        why = (str(e).splitlines() or [type(e).__name__])[0][:120]
        raise ConfigError(f"--device {name} is not available here ({why}): "
                          "for a GPU install the [cuda] extra (pip install -e \".[cuda]\") on a machine with "
                          "an NVIDIA GPU") from None
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def _cmd_bench(args) -> int:
    from ..errors import ConfigError

    if args.device:
        _use_device(args.device)
    from ..sim.bench import bench
    from ..sim.scenes import load_scene

    try:
        sizes = [int(x) for x in args.sizes.split(",")]
    except ValueError:
        raise ConfigError(f"--sizes {args.sizes!r} is not allowed: must be comma-separated cell counts") from None
    scene = load_scene(args.scene) if args.scene else None
    rows = bench(sizes=sizes, dtypes=args.dtypes.split(","), schemes=args.schemes.split(","), steps=args.steps,
                 repeats=args.repeats, mode=args.mode, scene=scene, dt=args.dt_s, warmup=args.warmup)
    if args.json:
        print(json.dumps(rows, indent=2))
    return 0


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmark the colony step (ms/step, cell-steps/s)")
    p.add_argument("--sizes", default="100,1000,5000", help="colony sizes (cells) of packed discs")
    p.add_argument("--scene", metavar="FILE.npz", help="time the step on these cells instead: arrays r, n, l (μm)")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--schemes", default="semi_implicit,euler")
    p.add_argument("--steps", type=int, default=150, help="steps per timed chunk (150: one frame of the default run)")
    p.add_argument("--warmup", type=int, default=100, help="untimed steps first, to relax the cells")
    p.add_argument("--repeats", type=int, default=5, help="timed chunks (median reported)")
    p.add_argument("--mode", default="quasi3d", choices=["quasi3d", "full3d"])
    p.add_argument("--dt-s", type=float, help="time step (s); default: the config's (2 s quasi-3D)")
    p.add_argument("--device", choices=["cpu", "gpu"], help="run on this device (default: JAX's default)")
    p.add_argument("--json", action="store_true", help="also print the rows as JSON")
    p.set_defaults(func=_cmd_bench)

