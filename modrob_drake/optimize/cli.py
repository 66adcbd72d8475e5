"""``modrob optimize``: optimise a scenario's CPG gait (SPEC §1). Parses, then calls :func:`optimize`.

``register(subparsers)`` adds the subcommand to ``modrob``'s parser
(:mod:`modrob_drake.cli` registers every area's subcommands).

Every user error is a :class:`modrob_drake.cli_common.CliError` (one line, exit
code 2) raised before anything is written: bad bounds or parameter names,
budget < 1, an objective the scenario cannot compute, an existing journal
without ``--resume``, or a journal of another scenario / other settings.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def _cli():
    from .. import cli_common

    return cli_common


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``optimize`` subcommand to ``subparsers`` (from ``add_subparsers``)."""
    from .executors import default_workers
    from .fidelity import FIDELITIES
    from .optimizers import OPTIMIZERS
    from .space import SPACES

    p = subparsers.add_parser(
        "optimize", help="optimise a scenario's CPG gait parameters (Powell, CMA-ES, GA)",
        description="Optimise the CPG gait of SCENARIO over closed-loop rollouts. Writes "
                    "DIR/best.yaml (a scenario `modrob run` accepts), journal.jsonl, "
                    "history.csv, convergence.png, best_recording.html and result.json.")
    p.add_argument("file", metavar="SCENARIO", help="scenario YAML file, or a name in systems/")
    p.add_argument("--name", help="which scenario of the file")
    p.add_argument("--optimizer", choices=OPTIMIZERS, default="cmaes",
                   help="powell (scipy), cmaes (pycma), ipop / bipop (pycma's CMA-ES with "
                        "IPOP / BIPOP restarts) or ga (scipy differential evolution); "
                        "default cmaes")
    p.add_argument("--fidelity", choices=FIDELITIES, default="full",
                   help="full: every evaluation on the whole horizon and all instances; "
                        "halving: each batch first on a short horizon and one instance, the "
                        "best share promoted to full fidelity (default full)")
    p.add_argument("--low-fraction", type=float, default=1.0 / 3.0,
                   help="halving: the low rung's share of --duration (default 1/3)")
    p.add_argument("--promote", type=float, default=1.0 / 3.0,
                   help="halving: the share of each batch promoted (default 1/3)")
    p.add_argument("--objective", choices=("speed", "val"), default="speed",
                   help="speed: mean forward speed along the route (maximised); val: the "
                        "report's score Val (minimised). Default speed")
    p.add_argument("--budget", type=int, help="evaluations (>= 1), the preset included")
    p.add_argument("--workers", type=int, default=None,
                   help=f"worker processes / Ray actors (default {default_workers()})")
    p.add_argument("--executor", choices=("serial", "process", "ray"), default="process",
                   help="where rollouts run (default process)")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--seed", type=int, default=0, help="optimiser seed (default 0)")
    p.add_argument("--duration", type=float, help="simulated seconds per rollout "
                   "(default: the scenario's)")
    p.add_argument("--instances", type=int, default=1,
                   help="K scenario seeds averaged per evaluation (default 1)")
    p.add_argument("--holdout", type=int, default=None,
                   help="held-out seeds to re-score the best gait on (default K)")
    p.add_argument("--params", help="comma-separated parameter names (default: the "
                   "controller's default set; see --list-params)")
    p.add_argument("--space", choices=SPACES, default=None,
                   help="a named gait space (default: 'default', 4 numbers); 'per_joint' "
                   "(every R_i, X_i), 'shape' (amplitude/offset profiles along a chain), "
                   "'gait_table' (a !GaitTable's period and keyframes)")
    p.add_argument("--bound", action="append", default=[], metavar="NAME=LO:HI",
                   help="bounds of one parameter (repeatable)")
    p.add_argument("--popsize", type=int, help="CMA-ES population / GA population multiplier")
    p.add_argument("--sigma0", type=float,
                   help="CMA-ES initial step size in unit coordinates (default 0.25; smaller "
                        "searches closer to the start gait)")
    p.add_argument("--incomplete-penalty", type=float, default=0.0, metavar="P",
                   help="with --objective val: add P to the Val of each training instance "
                   "whose route's end was not reached, so that courses crossed rank first "
                   "(default 0)")
    p.add_argument("--out", help="output folder")
    p.add_argument("--resume", action="store_true", help="continue the journal in --out")
    p.add_argument("--no-recording", action="store_true", help="skip best_recording.html")
    p.add_argument("--list-params", action="store_true",
                   help="list the scenario's parameter names and default bounds, then exit")
    p.add_argument("--no-early-stop", action="store_true",
                   help="run every rollout to the end (default: stop stuck, fallen or "
                   "flipped rollouts early and score them as run to the end)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true", help="write into a folder that holds files "
                   "modrob did not write (they are kept)")
    p.set_defaults(func=cmd_optimize)
    return p


def _load(args):
    cli = _cli()
    from .. import scenario as sc

    path = cli.resolve_scenario_file(args.file)
    try:
        scenario = sc.load_scenario(path, name=args.name)
    except ValueError as e:
        raise cli.CliError(str(e)) from None
    label = args.name or sc.scenario_names(path)[0]
    return scenario, label


def cmd_optimize(args: argparse.Namespace) -> int:
    """Handler of ``modrob optimize``."""
    cli = _cli()
    from .space import available_parameters, parse_bound, space_parameter_names

    scenario, label = _load(args)
    if args.list_params:
        try:
            info = available_parameters(scenario)
            defaults = space_parameter_names(scenario, args.space or "default")
        except ValueError as e:
            raise cli.CliError(str(e)) from None
        for k, p in info.items():
            mark = "*" if k in defaults else " "
            print(f"{mark} {k:18s} [{p.lower:g}, {p.upper:g}] {p.unit:4s} {p.description}")
        print(f"(* = the {args.space or 'default'} space)")
        return 0
    if args.budget is None:
        raise cli.CliError("--budget is required (evaluations, >= 1)")
    if args.budget < 1:
        raise cli.CliError(f"--budget must be >= 1; got {args.budget}")
    if args.out is None:
        raise cli.CliError("--out is required (output folder)")
    try:
        bounds = {}
        for text in args.bound:
            name, lo, hi = parse_bound(text)
            if name in bounds:
                raise ValueError(f"--bound {name} given twice")
            bounds[name] = (lo, hi)
        if args.params and args.space:
            raise ValueError("give either --space or --params, not both")
        params = None
        if args.params:
            params = [k.strip() for k in args.params.split(",") if k.strip()]
    except ValueError as e:
        raise cli.CliError(str(e)) from None

    from ..early_stop import EarlyStop
    from .run import OptimizeSettings, optimize

    settings = OptimizeSettings(
        optimizer=args.optimizer, objective=args.objective, budget=args.budget,
        workers=args.workers, executor=args.executor, seed=args.seed, out=args.out,
        resume=args.resume, duration=args.duration, instances=args.instances,
        progress=not args.quiet, params=params, bounds=bounds, address=args.address,
        popsize=args.popsize, sigma0=args.sigma0, gait_space=args.space, holdout_instances=args.holdout,
        record=not args.no_recording, label=f"{label}_optimized", force=args.force,
        fidelity=args.fidelity, low_fraction=args.low_fraction, promote=args.promote,
        early_stop=None if args.no_early_stop else EarlyStop(),
        incomplete_penalty=args.incomplete_penalty)
    try:
        result = optimize(scenario, settings)
    except ValueError as e:
        raise cli.CliError(str(e)) from None
    unit = " m/s" if result.objective == "speed" else ""
    print(f"{label}: {result.optimizer}, {result.evaluations} evaluations "
          f"({result.simulated} simulated, {result.replayed} replayed)")
    for w in result.warnings:
        print(f"  warning: {w}")
    print(f"  preset {result.objective} {result.start_value():.4g}{unit} -> best "
          f"{result.best_value():.4g}{unit} (evaluation {result.best_index}, "
          f"{result.best_status})")
    if result.holdout:
        h = result.holdout
        print(f"  held-out seeds {h['seeds']}: preset {h['start']['value']:.4g}, best "
              f"{h['best']['value']:.4g} ({h['best']['status']})")
    params_txt = ", ".join(f"{k}={v:.4g}" for k, v in result.best_parameters.items())
    print(f"  best parameters: {params_txt}")
    for p in result.files.values():
        print(f"  wrote {p}")
    return 0
