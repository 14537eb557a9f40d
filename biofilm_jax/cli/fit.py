"""``biofilm-jax fit``: fit one parameter to a measured verticalization onset (host side).

``register(subparsers)`` adds

* ``fit CONFIG --param Sigma0 --target-onset-h T [--seeds K] [--start X] [--sigma S]
  [--horizon-h H] [--capacity N] [--max-iter N] [--set SECTION.KEY=VALUE] [--json]
  [--plots DIR]`` — `biofilm_jax.fit.fit_onset` on an `Ensemble` of seeds 0..K−1
  (float64, contact lists pruned from all pairs): one progress line per iteration (loss, value, onset, slope,
  time), then the fitted value with its statistical uncertainty from the seed spread.

Bad options, an unknown ``--param``, an unreachable target and a run that outgrows its
capacity are `FitError`/`ConfigError`: one line by `cli.main`, exit status 2.
JAX and matplotlib are imported inside the handler.
"""

from __future__ import annotations

import json
import os
import sys

from ..errors import ConfigError
from ._common import compilation_cache

__all__ = ["register", "cmd_fit"]


def _progress(stream):
    def line(rec):
        print(f"iter {rec['iteration']:2d}  loss {rec['loss']:9.3e} h^2  value {rec['value']:.5g}  "
              f"onset {rec['onset_h']:.3f} +- {rec['onset_se_h']:.3f} h (target {rec['target_h']:.3f})  "
              f"d onset/d ln = {rec['grad_h']:+.3f} +- {rec['grad_se_h']:.3f} h  {rec['time_s']:.1f} s",
              file=stream, flush=True)
    return line


def _plots(res, out_dir):
    from ..viz import pyplot

    plt = pyplot()
    os.makedirs(out_dir, exist_ok=True)
    it = [h["iteration"] for h in res.history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    a.semilogy(it, [max(h["loss"], 1e-12) for h in res.history], "o-")
    a.set(xlabel="iteration", ylabel="loss ((onset - target)/1 h)^2")
    b.plot(it, [h["value"] for h in res.history], "o-")
    b.set(xlabel="iteration", ylabel=res.param)
    fig.tight_layout()
    path = os.path.join(out_dir, "fit_history.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _check_args(args):
    if args.seeds < 2:
        raise ConfigError(f"--seeds must be at least 2 (the uncertainty needs a spread), got {args.seeds}")
    if not args.target_onset_h > 0:
        raise ConfigError(f"--target-onset-h {args.target_onset_h} is not allowed: must be a positive number of hours")
    for name in ("sigma", "horizon_h", "start"):
        v = getattr(args, name)
        if v is not None and not v > 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {v}")
    if args.max_iter < 1 or args.capacity < 2:
        raise ConfigError("--max-iter must be >= 1 and --capacity >= 2")


def cmd_fit(args) -> int:
    """Handler of ``biofilm-jax fit``; returns the exit code."""
    _check_args(args)
    compilation_cache()
    from ..config import load_config
    from ..fit import Ensemble, check_target, fit_onset

    cfg = load_config(args.config, list(args.set or []) + ["run.dtype=float64"])
    horizon_h = args.horizon_h or args.target_onset_h + 1.0
    ens = Ensemble(cfg, range(args.seeds), param=args.param, horizon_s=horizon_h * 3600.0,
                   capacity=args.capacity)
    check_target(ens, args.target_onset_h * 3600.0)
    stream = sys.stderr if args.json else sys.stdout
    if not args.quiet:
        print(f"fitting {args.param} to an onset of {args.target_onset_h:g} h: {args.seeds} seeds, "
              f"horizon {horizon_h:g} h, smoothing sigma {args.sigma:g} (ln), config {cfg.source}", file=stream)
    res = fit_onset(ens, args.target_onset_h * 3600.0, start=args.start, sigma=args.sigma,
                    max_iter=args.max_iter, callback=None if args.quiet else _progress(stream))
    out = res.to_dict()
    if args.plots:
        out["plot"] = _plots(res, args.plots)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    lo, hi = res.value_interval
    print(f"{res.param} = {res.value:.5g} (1 sigma: {lo:.5g} .. {hi:.5g}, +-{100 * res.theta_se:.1f} %) "
          f"after {res.iterations} iterations, {res.wall_s:.0f} s")
    if res.param == "Sigma0":
        from ..params import delta0_from_sigma0

        p = cfg.params
        d0 = float(delta0_from_sigma0(res.value, float(p.R), float(p.E_surface)))
        print(f"  delta0 = {d0:.4g} um = {d0 / float(p.R):.4f} R (S13)")
    if args.plots:
        print(f"  plot written to {out['plot']}")
    return 0


def register(subparsers) -> None:
    """Add the ``fit`` subcommand (``func`` = `cmd_fit`)."""
    p = subparsers.add_parser(
        "fit", help="fit a parameter (Sigma0, E0, eta1, l0, ...) to a verticalization onset time",
        description="Gradient fit (optax Adam on ln P, smoothed ensemble gradient with common random "
        "numbers) of one model parameter so that the ensemble-mean smooth onset (5 %% soft vertical "
        "fraction of surface cells) equals a measured onset time. Runs are float64, each to its onset.")
    p.add_argument("config", help="TOML config (e.g. configs/default.toml)")
    p.add_argument("--param", default="Sigma0", help="Params leaf to fit (default Sigma0)")
    p.add_argument("--target-onset-h", type=float, required=True, help="measured onset time, hours")
    p.add_argument("--seeds", type=int, default=32, help="ensemble size (seeds 0..K-1; default 32)")
    p.add_argument("--start", type=float, help="starting value of the parameter (its units; default the config's)")
    p.add_argument("--sigma", type=float, default=0.2, help="smoothing scale in ln P (default 0.2)")
    p.add_argument("--horizon-h", type=float, help="simulated time per run, h (default target + 1 h)")
    p.add_argument("--capacity", type=int, default=256, help="cell slots of the last phase (default 256)")
    p.add_argument("--max-iter", type=int, default=25)
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a config value")
    p.add_argument("--json", action="store_true", help="print the result as JSON (progress to stderr)")
    p.add_argument("--plots", metavar="DIR", help="write the loss and value per iteration as a PNG")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_fit, error_prefix="biofilm-jax fit")
