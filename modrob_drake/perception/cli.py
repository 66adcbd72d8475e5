"""``modrob perception ...``: datasets, evaluation, calibration, segmentation net (SPEC §2).

``register(subparsers)`` adds the ``perception`` verb to the ``modrob``
parser (the entry point :mod:`modrob_drake.cli` calls it); its subcommands:

    modrob perception dataset   --surfaces N --seed S --out DIR [--width W --height H]
    modrob perception eval      --data DIR --json OUT [--model pinhole|report]
                                [--mask label|net] [--plots DIR] [--exact] [--rules FILE]
                                [--segnet FILE]
    modrob perception calibrate --data DIR [--out FILE]
    modrob perception train-seg --data DIR --out FILE [--epochs E] [--seed S]

The CLI holds no algorithm: it parses, calls :mod:`.dataset` / :mod:`.segnet`
and prints a summary. Bad input ends as ``CliError`` (one line, exit code 2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["register"]


def _cli_error():
    from modrob_drake.cli_common import CliError
    return CliError


def _int_at_least(lo: int):
    """An argparse type: an integer >= ``lo``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be ≥ {lo}, got {v}")
        return v
    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def _check_out(path, option: str = "--out", folder: bool = False, force: bool = False,
               own=()) -> None:
    """Refuse an output path before any rendering or training (one line naming ``option``)."""
    from modrob_drake.outdir import check_dir, check_file

    if path is None:
        return
    try:
        if folder:
            check_dir(path, own=own, force=force, option=option)
        else:
            check_file(path, option=option)
    except ValueError as e:
        raise _cli_error()(str(e)) from None


def _dataset_dir(path: str) -> Path:
    p = Path(path)
    if not (p / "manifest.json").is_file():
        raise _cli_error()(f"--data {path}: not a dataset folder (no manifest.json; make one "
                           "with `modrob perception dataset`)")
    return p


def _cmd_dataset(args: argparse.Namespace) -> int:
    from modrob_drake.perception.dataset import DATASET_OUTPUTS, make_dataset
    from modrob_drake.perception.family import make_family_dataset

    _check_out(args.out, folder=True, force=args.force, own=DATASET_OUTPUTS)
    make = make_dataset if args.family == "dataset" else make_family_dataset
    try:
        m = make(args.out, surfaces=args.surfaces, seed=args.seed,
                 resolution=(args.width, args.height), progress=not args.quiet,
                 force=args.force)
    except OSError as e:
        raise _cli_error()(f"--out {args.out}: cannot write ({e.strerror or e})") from None
    except ValueError as e:
        raise _cli_error()(str(e)) from None
    t = m["timing"]
    if args.family != "dataset":
        print(f"wrote {m['n_surfaces']} surfaces of the {args.family} family to {args.out} "
              f"in {t['total_s']:.1f} s")
        return 0
    print(f"wrote {m['n_surfaces']} surfaces to {args.out} in {t['total_s']:.1f} s "
          f"({t['per_surface_mean_s']:.3f} s per surface: course {t['write_course_mean_s']:.3f}"
          f" + diagram {t['build_diagram_mean_s']:.3f} + render {t['render_first_frame_mean_s']:.3f})")
    return 0


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def _cmd_eval(args: argparse.Namespace) -> int:
    from modrob_drake.perception.dataset_eval import evaluate_dataset

    data = _dataset_dir(args.data)
    _check_out(args.json, "--json")
    _check_out(args.plots, "--plots", folder=True, force=True)
    if args.rules is not None:  # a truncated rules file: one line naming it
        from modrob_drake._io import read_json_file

        try:
            read_json_file(args.rules, "--rules file")
        except ValueError as e:
            raise _cli_error()(str(e)) from None
    try:
        res = evaluate_dataset(data, model=args.model, mask=args.mask, noisy=not args.exact,
                               rules=args.rules, json_out=args.json, plots_dir=args.plots,
                               segnet=args.segnet, progress=not args.quiet,
                               method=args.method)
    except ValueError as e:
        raise _cli_error()(str(e)) from None
    s, h, e = res["slope"], res["height"], res["slope_error_deg"]
    print(f"{res['n_surfaces']} surfaces ({args.model}, mask {args.mask}, method {args.method}, "
          f"{'exact' if args.exact else 'noisy'} depth; {res['n_failed']} failed frames)")
    print(f"  both correct {_pct(res['both_correct'])}, slope only {_pct(res['slope_only'])}, "
          f"height only {_pct(res['height_only'])}, neither {_pct(res['neither'])}")
    print(f"  slope  (A, R, Pr) = ({s['accuracy']:.3f}, {s['recall']:.3f}, {s['precision']:.3f})")
    print(f"  height (A, R, Pr) = ({h['accuracy']:.3f}, {h['recall']:.3f}, {h['precision']:.3f})")
    if e and e["median"] is not None:
        print(f"  slope error median {e['median']:.2f}°, p95 {e['p95']:.2f}°")
    for name, b in res["by_range"].items():
        if b["n"]:
            med = b["slope_error_deg"]["median"] if b["slope_error_deg"] else None
            print(f"  range {name} m: n = {b['n']}, both correct {_pct(b['both_correct'])}"
                  + (f", slope error median {med:.2f}°" if med is not None else ""))
    if "segnet_iou" in res:
        print(f"  seg-net IoU mean {res['segnet_iou']['mean']:.3f}")
    print(f"  wrote {args.json}" + (f" and plots in {args.plots}" if args.plots else ""))
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from modrob_drake.perception.dataset_eval import calibrate

    data = _dataset_dir(args.data)
    _check_out(args.out)
    try:
        rules = calibrate(data, args.out, progress=not args.quiet, method=args.method)
    except ValueError as e:
        raise _cli_error()(str(e)) from None
    c = rules["calibration"]
    keys = ("horizontal_max_deg", "variable_min_tangent_change_deg", "variable_min_trend_r2",
            "small_min_m", "significant_min_m")
    print(json.dumps({k: round(rules[k], 5) for k in keys}))
    print(f"calibrated on {c['n_samples']} surfaces (seed {c['seed']}): slope accuracy "
          f"{c['slope_accuracy']:.3f}, height accuracy {c['height_accuracy']:.3f}; wrote "
          f"{args.out or 'modrob_drake/perception/rules_default.json'}")
    return 0


def _cmd_train_seg(args: argparse.Namespace) -> int:
    from modrob_drake.perception.segnet import train_segnet

    data = _dataset_dir(args.data)
    _check_out(args.out)
    try:
        net = train_segnet(data, args.out, epochs=args.epochs, seed=args.seed,
                           progress=not args.quiet)
    except ValueError as e:
        raise _cli_error()(str(e)) from None
    m = net.meta
    print(f"trained on {m['n_train']} renders in {m['train_s']:.0f} s; held-out IoU "
          f"(n = {m['n_heldout']}) mean {m['heldout_iou']['mean']:.3f}, pooled "
          f"{m['heldout_iou']['pooled']:.3f} (all-background {m['background_iou']:.3f}); "
          f"wrote {args.out}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``perception`` and its subcommands to a ``modrob`` subparsers object;
    every leaf sets ``func`` (called with the parsed namespace, returns the
    exit code)."""
    p = subparsers.add_parser("perception", help="surface classifier: datasets, evaluation, "
                                                 "calibration, segmentation net (SPEC §2)")
    sub = p.add_subparsers(dest="perception_command", required=True)

    d = sub.add_parser("dataset", help="render a seeded dataset of random surfaces")
    d.add_argument("--family", choices=("dataset", "independent"), default="dataset",
                   help="the generator's own surfaces rendered by Drake (default) or the "
                        "independent evaluation family (analytic height fields ray-cast in "
                        "numpy; modrob_drake.perception.family)")
    d.add_argument("--surfaces", type=_positive_int, required=True, help="number of surfaces")
    d.add_argument("--seed", type=_non_negative_int, required=True, help="random seed")
    d.add_argument("--out", required=True, help="output folder (replaced when complete)")
    d.add_argument("--width", type=_positive_int, default=424, help="image width (424)")
    d.add_argument("--height", type=_positive_int, default=240, help="image height (240)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("--force", action="store_true", help="write into a folder that holds files "
                   "modrob did not write (they are kept)")
    d.set_defaults(func=_cmd_dataset)

    e = sub.add_parser("eval", help="classify a dataset and score it (report Tables 1-2)")
    e.add_argument("--data", required=True, help="dataset folder")
    e.add_argument("--json", required=True, help="output JSON file")
    e.add_argument("--model", choices=("pinhole", "report"), default="pinhole",
                   help="back-projection: exact pinhole (default) or report eq. (1)-(2)")
    e.add_argument("--mask", choices=("label", "net"), default="label",
                   help="surface pixels from the label image (default) or the seg-net")
    e.add_argument("--plots", help="folder for the PNG plots")
    e.add_argument("--method", choices=("robust", "baseline"), default="robust",
                   help="plane fit: support plane by consensus (default) or the report's "
                        "eq. 4-9 L1 plane of all points")
    e.add_argument("--exact", action="store_true", help="use the noise-free depth")
    e.add_argument("--rules", help="rules JSON (default: the package's rules_default.json)")
    e.add_argument("--segnet", help="seg-net weights for --mask net "
                                    "(default out/perception/segnet.pt)")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_eval)

    c = sub.add_parser("calibrate", help="fit the decision thresholds on a calibration set")
    c.add_argument("--data", required=True, help="calibration dataset folder (a seed other "
                                                 "than the evaluation set's)")
    c.add_argument("--out", help="rules JSON to write (default: the package's "
                                 "rules_default.json)")
    c.add_argument("--method", choices=("robust", "baseline"), default="robust",
                   help="plane fit whose features are calibrated (default robust)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_calibrate)

    t = sub.add_parser("train-seg", help="train the segmentation net on a dataset's renders")
    t.add_argument("--data", required=True, help="dataset folder")
    t.add_argument("--out", required=True, help="weights file to write")
    t.add_argument("--epochs", type=_positive_int, default=50, help="epochs (50)")
    t.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (0)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train_seg)
    return p
