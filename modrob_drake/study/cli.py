"""``modrob study``: which formation for which surface (SPEC §6)."""

from __future__ import annotations

import argparse
import json

from ..optimize.fidelity import FIDELITIES
from ..optimize.optimizers import OPTIMIZERS
from ..optimize.space import SPACES
from .settings import DEFAULT_BUDGET, DEFAULT_FORMATIONS, DEFAULT_TERRAINS


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``study`` subcommand to ``modrob``."""
    p = subparsers.add_parser("study", help="optimise and score every formation on every "
                              "terrain class; write the table and the policy")
    p.add_argument("--formations", default=",".join(DEFAULT_FORMATIONS),
                   help="comma-separated formation presets (default: the 9-module formations "
                   f"{','.join(DEFAULT_FORMATIONS)}; caterpillar-6, snake-8 ... are accepted)")
    p.add_argument("--terrains", default=",".join(DEFAULT_TERRAINS),
                   help="comma-separated courses: presets (flat, stairs_up_small, ...), ladder "
                   "levels LADDER@LEVEL (stairs_up@0.08, incline@20) or whole ladders "
                   "(stairs_up, incline, rough, arc_hump, or LADDER@all; the bare name "
                   "stairs_down is the preset, its ladder is stairs_down@all); see "
                   "`modrob terrain --list` (default: every level of every ladder)")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help=f"evaluations per cell (default {DEFAULT_BUDGET})")
    p.add_argument("--instances", type=int, default=3,
                   help="unseen terrain instances each best gait is re-scored on")
    p.add_argument("--cross-instances", type=int,
                   help="held-out instances per (gait, terrain) pair of the cross-evaluation "
                   "that picks each group's gait (default: --instances; 0: each terrain's "
                   "own gait)")
    p.add_argument("--cross-scope", choices=("all", "group", "chosen"), default="chosen",
                   help="cross-evaluate only the gaits that cross their own level (or, "
                   "where none of a formation's does in a group, its optimised ones), each "
                   "on the terrains of its own surface group (group: at most 205 instead of "
                   "841 pairs per formation over the ladders; a gait of another group is then "
                   "never chosen); chosen (the default): that, then each group's chosen gait "
                   "also on every other terrain, so a group may take another group's gait "
                   "(about 120 more pairs per formation); or every gait on every terrain (all)")
    p.add_argument("--warm-start", metavar="TERRAIN",
                   help="optimise this terrain's cells first and start every other terrain's "
                   "optimisation from their best gait (with the curriculum: the presets' and "
                   "each ladder's easiest level's; default: from the preset gait)")
    p.add_argument("--no-curriculum", action="store_true",
                   help="start every ladder level from the preset gait (or --warm-start) "
                   "instead of the next easier level's best gait")
    p.add_argument("--no-preset-start", action="store_true",
                   help="start a warm-started cell (curriculum or --warm-start) from the other "
                   "cell's gait even where the preset gait does better on its training courses "
                   "(the behaviour of studies made before this option)")
    p.add_argument("--validation-instances", type=int, default=3, metavar="V",
                   help="after each cell's search, run its best gait and its start gait on V "
                   "validation courses and keep the start gait where it does better there "
                   "(default 3; 0: keep the search's best, as studies made before this "
                   "option did)")
    p.add_argument("--ladder-stop", type=int, default=2, metavar="N",
                   help="after N consecutive levels of a ladder a formation did not cross, "
                   "measure its harder levels with the last optimised gait instead of "
                   "optimising them (default 2; 0: optimise every level)")
    p.add_argument("--train-instances", type=int, default=1,
                   help="terrain instances averaged per evaluation during optimisation")
    p.add_argument("--warm-sigma0", type=float, metavar="S",
                   help="CMA-ES initial step (unit coordinates) for a cell that starts from "
                   "another cell's gait (default: 0.25, as from the preset)")
    p.add_argument("--optimizer", choices=OPTIMIZERS, default="bipop",
                   help="bipop / ipop: pycma's CMA-ES with BIPOP / IPOP restarts (default "
                   "bipop); cmaes: one CMA-ES run restarted at random points; powell; ga")
    p.add_argument("--space", choices=("auto",) + SPACES, default="auto",
                   help="gait space searched (auto: shape for chains, per_joint otherwise; "
                   "recorded per cell)")
    p.add_argument("--fidelity", choices=FIDELITIES, default="halving",
                   help="halving: each batch on 1/3 of the horizon and one instance first, "
                   "the best 1/3 promoted to the full run (default); full: every candidate "
                   "on the full run")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds per rollout")
    p.add_argument("--workers", type=int, help="processes / Ray actors per cell")
    p.add_argument("--parallel-cells", type=int, default=1, metavar="K",
                   help="run up to K cells at once, each with --workers workers: different "
                   "formations and ladders in parallel, a ladder's levels in order; every "
                   "cell's numbers are those of one at a time (default 1). Within a cell a "
                   "batch of about 10 candidates bounds the busy workers, so on many CPUs "
                   "K > 1 uses them better")
    p.add_argument("--executor", choices=("serial", "process", "ray"), default="process")
    p.add_argument("--address", help="Ray cluster address (with --executor ray)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--status", action="store_true",
                   help="print how far the study in --out has got (cells optimised, carried, "
                   "started with their evaluations so far, not started; the outputs) and "
                   "exit; reads only, so it can run beside the study")
    p.add_argument("--export", metavar="DIR",
                   help="copy the results of the study in --out (study.json, each finished "
                   "cell's cell.json and best.yaml, the cross-evaluation's pairs, the tables, "
                   "policy and plots; a started cell's journal), without finished cells' "
                   "journals and the recordings, to the new folder DIR and exit; DIR is a "
                   "study folder that --resume continues")
    p.add_argument("--no-recording", action="store_true")
    p.add_argument("--no-early-stop", action="store_true",
                   help="run every optimisation rollout to the end (default: stop stuck, "
                   "fallen or flipped rollouts early; the table's re-scores always run to "
                   "the end)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--force", action="store_true", help="write into a folder that holds files "
                   "modrob did not write (they are kept)")
    p.set_defaults(func=_cmd_study)
    return p


def settings_from_args(args: argparse.Namespace):
    """The :class:`~.settings.StudySettings` that ``modrob study``'s options ask for."""
    from .settings import StudySettings

    return StudySettings(formations=tuple(s for s in args.formations.split(",") if s),
                       terrains=tuple(s for s in args.terrains.split(",") if s),
                       budget=args.budget, instances=args.instances,
                       train_instances=args.train_instances, optimizer=args.optimizer,
                       duration=args.duration, seed=args.seed,
                       cross_instances=args.cross_instances, warm_start=args.warm_start,
                       curriculum=not args.no_curriculum, cross_scope=args.cross_scope,
                       early_stop=not args.no_early_stop, space=args.space,
                       fidelity=args.fidelity, ladder_stop=args.ladder_stop,
                       warm_sigma0=args.warm_sigma0, preset_start=not args.no_preset_start,
                       validation_instances=args.validation_instances)


def _cmd_study(args: argparse.Namespace) -> int:
    from ..cli_common import CliError
    from .run import study

    if args.status:
        from .status import status_md, study_status

        try:
            print(status_md(study_status(args.out)), end="")
        except ValueError as e:
            raise CliError(str(e)) from None
        return 0
    if args.export:
        from .export import export_study

        try:
            got = export_study(args.out, args.export)
        except ValueError as e:
            raise CliError(str(e)) from None
        print(f"exported {got['cells']} finished cells, {got['started']} started (their "
              f"journals) and {got['cross']} cross-evaluation pairs to {got['dest']} "
              f"({got['bytes'] / 1e6:.2f} MB)")
        return 0
    st = settings_from_args(args)
    try:
        summary = study(st, args.out, workers=args.workers, executor=args.executor,
                        address=args.address, resume=args.resume, progress=not args.quiet,
                        record=not args.no_recording, force=args.force,
                        parallel_cells=args.parallel_cells)
    except ValueError as e:
        raise CliError(str(e)) from None
    print(json.dumps(summary, indent=2))
    print((__import__("pathlib").Path(args.out) / "table.md").read_text())
    return 0
