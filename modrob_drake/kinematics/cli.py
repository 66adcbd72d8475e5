"""``modrob ik train|eval|export|samples``: the learned IK from the command line (SPEC §3)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``ik`` subcommand to ``modrob``."""
    ik = subparsers.add_parser("ik", help="learned inverse kinematics (train, evaluate)")
    sub = ik.add_subparsers(dest="ik_command", required=True)

    train = sub.add_parser("train", help="sample FK, 5-fold CV, train and save an IK network")
    train.add_argument("--formation", required=True, help="chain preset, e.g. manipulator-3")
    train.add_argument("--samples", type=int, default=5000, help="joint tuples drawn")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--epochs-max", type=int, default=200)
    train.add_argument("--targets", choices=("canonical", "drawn"), default="canonical",
                       help="training targets: the canonical IK solution of each sample "
                            "(default: single-valued p -> q) or the drawn tuples (the report's "
                            "baseline, averages IK branches)")
    train.add_argument("--threads", type=int, default=None,
                       help="torch.set_num_threads for the training (default: torch's)")
    train.add_argument("--out", required=True, help="weights file (.pt)")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.set_defaults(func=_cmd_train)

    ev = sub.add_parser("eval", help="re-measure the report's Table 3 for a weights file")
    ev.add_argument("--formation", required=True)
    ev.add_argument("--model", required=True, help="weights file from `modrob ik train`")
    ev.add_argument("--tuples", type=int, default=1000)
    ev.add_argument("--seed", type=int, default=1)
    ev.add_argument("--json", help="also write the figures to this file")
    ev.set_defaults(func=_cmd_eval)

    export = sub.add_parser("export", help="write the numpy copy (.npz) of a .pt weights file, "
                            "read at run time without torch")
    export.add_argument("--model", required=True, help="weights file (.pt) from `modrob ik train`")
    export.set_defaults(func=_cmd_export)

    samples = sub.add_parser("samples", help="write FK samples of a parent and its children")
    samples.add_argument("--formation", required=True)
    samples.add_argument("--tuples", type=int, default=5000)
    samples.add_argument("--seed", type=int, default=0)
    samples.add_argument("--method", choices=("dh", "drake"), default="dh")
    samples.add_argument("--targets", choices=("drawn", "canonical"), default="drawn",
                         help="store the drawn tuples (report) or their canonical IK solutions")
    samples.add_argument("--out", required=True, help="folder")
    samples.set_defaults(func=_cmd_samples)
    return ik


def _error(e: Exception):
    from ..cli_common import CliError

    return CliError(str(e))


def _needs_torch(what: str) -> None:
    from .._learn import NeedsLearnExtra, import_torch

    try:
        import_torch(what)
    except NeedsLearnExtra as e:
        raise _error(e) from None


def _cmd_train(args: argparse.Namespace) -> int:
    _needs_torch("modrob ik train")
    from ..outdir import check_file
    from . import train_ik

    out = Path(args.out)
    try:  # before the training
        check_file(out, option="--out")
        check_file(out.with_suffix(".cv.png"), option="--out (its learning curve)")
        check_file(out.with_suffix(".npz"), option="--out (its numpy copy)")
        report = train_ik(args.formation, samples=args.samples, seed=args.seed, out=out,
                          epochs_max=args.epochs_max, progress=not args.quiet,
                          learning_curve_png=out.with_suffix(".cv.png"), targets=args.targets,
                          num_threads=args.threads)
    except ValueError as e:
        raise _error(e) from None
    print(json.dumps({"model": str(report.path), "numpy_copy": str(report.path.with_suffix(".npz")),
                      "formation": report.formation,
                      "targets": args.targets, "num_samples": report.num_samples,
                      "chosen_epochs": report.chosen_epochs,
                      "training_mae_deg": report.training_mae_deg,
                      "training_time_s": report.training_time_s,
                      "learning_curve_png": str(report.learning_curve_png)}, indent=2))
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from .._io import atomic_write_json
    from ..outdir import check_file
    from . import evaluate_ik

    if not Path(args.model).is_file():
        raise _error(ValueError(f"weights file not found: {args.model}"))
    try:
        if args.json:
            check_file(args.json, option="--json")
        figures = evaluate_ik(args.formation, args.model, tuples=args.tuples, seed=args.seed)
    except ValueError as e:
        raise _error(e) from None
    text = json.dumps(figures, indent=2, default=float)
    if args.json:
        atomic_write_json(args.json, json.loads(text))
    print(text)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    _needs_torch("modrob ik export")
    from .model import load_model_file, model_layers
    from .weights import write_numpy_weights

    if not Path(args.model).is_file():
        raise _error(ValueError(f"weights file not found: {args.model}"))
    try:
        model, meta = load_model_file(args.model)
    except ValueError as e:
        raise _error(e) from None
    print(f"wrote {write_numpy_weights(args.model, model_layers(model), meta)}")
    return 0


def _cmd_samples(args: argparse.Namespace) -> int:
    from . import make_samples

    try:
        written = make_samples(args.formation, args.out, tuples=args.tuples, seed=args.seed,
                               method=args.method, targets=args.targets)
    except ValueError as e:
        raise _error(e) from None
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0
