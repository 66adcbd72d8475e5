"""``modrob <verb>``: parse arguments, load a scenario, call the builder or a core.

The CLI holds no algorithm. Every error a user can cause ends with one line
``modrob: error: ...`` on stderr and exit code 2 (bad input) or 1 (a failed
simulation), and no partial output files.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from pathlib import Path

from .cli_common import (EXIT_BAD_INPUT, EXIT_FAILED, CliError, repo_root,  # noqa: F401
                         resolve_scenario_file, systems_dir)

#: Modules adding subcommands with ``register(subparsers)``.
_EXTENSIONS = ("modrob_drake.perception.cli", "modrob_drake.kinematics.cli",
               "modrob_drake.optimize.cli", "modrob_drake.study.cli")


# ---------------------------------------------------------------- run
def _cmd_run(args: argparse.Namespace) -> int:
    from . import scenario as sc

    if args.list:
        for path in sorted(systems_dir().glob("*.yaml")):
            for name in sc.scenario_names(path):
                print(f"{path.stem}\t{name}")
        return 0
    try:
        if args.file is None:
            if args.name is not None:
                raise CliError("--name needs a scenario FILE")
            scenario = sc.default_scenario()
            label = "default"
        else:
            path = resolve_scenario_file(args.file)
            scenario = sc.load_scenario(path, name=args.name)
            label = args.name or sc.scenario_names(path)[0]
        if args.duration is not None:
            if not args.duration > 0:
                raise CliError(f"--duration must be positive; got {args.duration}")
            scenario.duration = args.duration
        if not args.realtime_rate > 0:
            raise CliError(f"--realtime-rate must be positive; got {args.realtime_rate}")
    except ValueError as e:
        raise CliError(str(e)) from None
    for w in sc.joint_limit_warnings(scenario):
        print(f"modrob: warning: {w}", file=sys.stderr)
    from .builder import build
    from .outdir import check_dir
    from .simulate import RUN_OUTPUTS, SimulationDiverged, simulate, write_outputs

    try:  # before the simulation: never simulate for a folder that will be refused
        check_dir(args.out, own=RUN_OUTPUTS, force=args.force)
    except ValueError as e:
        raise CliError(str(e)) from None

    record = scenario.visualization.recording and not args.no_recording
    meshcat = None
    if record or args.meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()  # a server, as pydrake's StartMeshcat() starts
    try:
        _say_building(scenario, quiet=args.quiet)
        built = build(scenario, meshcat=meshcat)
        simulator = _live_simulator(built, args.realtime_rate) if args.meshcat else None
        if simulator is not None:
            print(f"Meshcat: {meshcat.web_url()} (live at {args.realtime_rate:g}x realtime)",
                  flush=True)
        result = simulate(built, progress=not args.quiet, record=record, simulator=simulator)
    except SimulationDiverged as e:
        raise CliError(str(e), EXIT_FAILED) from None
    except ValueError as e:
        raise CliError(str(e)) from None
    out = Path(args.out)
    try:
        written = write_outputs(result, out, extra={"scenario": label,
                                                    "formation": built.formation.name},
                                force=args.force)
    except OSError as e:
        raise CliError(f"--out {out}: cannot write ({e.strerror or e})") from None
    except ValueError as e:
        raise CliError(str(e)) from None
    s = result.summary()
    print(f"{label}: {built.formation.name}, {s['sim_time']:.1f} s simulated in "
          f"{s['wall_time']:.1f} s ({s['realtime_factor']:.1f}x realtime)")
    print(f"  progress along the route {s['progress']:.3f} m, "
          f"path length {s['distance']:.3f} m, mean speed {s['mean_speed']:.3f} m/s, "
          f"Val {s['val']:.3f} (Tr {s['tr']:.3f} + V_tr {s['v_tr']:.3f} + "
          f"A_tr {s['a_tr']:.3f} + T {s['total_time']:.1f})")
    if s["route_completed"]:
        print(f"  route completed at t = {s['completion_time']:.2f} s (the score stops there)")
    else:
        print(f"  route not completed; Val with T extrapolated to the route's end at the target "
              f"speed: {s['val_to_route_end']:.3f}")
    if "retry_backs_off" in s:
        print(f"  retry reflex: backed off {s['retry_backs_off']} times, "
              f"{s['retry_back_time']:.1f} s in all")
    if "tracking_error_mean_m" in s:
        print(f"  IK tracking error: mean {1000 * s['tracking_error_mean_m']:.2f} mm, "
              f"max {1000 * s['tracking_error_max_m']:.2f} mm (second half mean "
              f"{1000 * s['tracking_error_final_half_mean_m']:.2f} mm)")
    for p in written:
        print(f"  wrote {p}")
    return 0


def _live_simulator(built, realtime_rate: float):
    """A simulator paced at ``realtime_rate`` (``modrob run --meshcat``: watch it in the browser)."""
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(built.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    return simulator


#: From this many modules on, ``modrob run`` says what it builds before it builds it.
BUILD_NOTICE_MODULES = 16


def _say_building(scenario, *, quiet: bool) -> None:
    """One line on stderr before a large formation is built (a build takes seconds then)."""
    from .builder import make_formation

    formation = make_formation(scenario.formation)
    if formation.num_modules >= BUILD_NOTICE_MODULES and not quiet:
        print(f"modrob: building {formation.name}: {formation.num_modules} modules, "
              f"{formation.num_joints} joints (a few seconds) ...", file=sys.stderr, flush=True)


# ---------------------------------------------------------------- models
def _cmd_models(args: argparse.Namespace) -> int:
    from ._io import atomic_write_text
    from .formation import DEFAULT_PRESETS, from_name
    from .outdir import check_dir, staged_dir

    out = Path(args.out)
    own = tuple(f"{name}/" for name in DEFAULT_PRESETS)
    if args.check:
        stale = []
        for name in DEFAULT_PRESETS:
            path = out / name / "model.sdf"
            if not path.is_file() or path.read_text(encoding="utf-8") != from_name(name).to_sdf():
                stale.append(str(path))
        if stale:
            raise CliError("out of date (run `modrob models`): " + ", ".join(stale), EXIT_FAILED)
        return 0
    try:
        check_dir(out, own=own, force=args.force)
        with staged_dir(out, own=own, force=args.force, command="models") as tmp:
            for name in DEFAULT_PRESETS:
                atomic_write_text(tmp / name / "model.sdf", from_name(name).to_sdf())
    except OSError as e:
        raise CliError(f"--out {out}: cannot write ({e.strerror or e})") from None
    except ValueError as e:
        raise CliError(str(e)) from None
    for name in DEFAULT_PRESETS:
        print(f"wrote {out / name / 'model.sdf'}")
    return 0


# ---------------------------------------------------------------- terrain
def _cmd_terrain(args: argparse.Namespace) -> int:
    from .terrain import PRESETS, preset
    from .terrain.ladders import LADDERS, is_ladder_name, ladder_levels
    from .terrain.spec import load_course_spec

    if args.list:
        for name in PRESETS:
            print(name)
        print("\nladders (a level is LADDER@LEVEL, e.g. stairs_up@0.08):")
        for name, ladder in LADDERS.items():
            levels = ", ".join(f"{ladder.format_level(lv.level)} ({lv.group[0]};{lv.group[1]})"
                               for lv in ladder_levels(name))
            print(f"{name} [{ladder.unit}]: {levels} — {ladder.description}")
        return 0
    if not args.source or not args.out:
        raise CliError("modrob terrain needs PRESET|LADDER@LEVEL|FILE and --out DIR (or --list)")
    from .outdir import check_dir
    from .terrain.course import COURSE_OUTPUTS

    try:
        check_dir(args.out, own=COURSE_OUTPUTS, force=args.force)
        if args.source in PRESETS or is_ladder_name(args.source):
            course = preset(args.source, seed=args.seed)
        elif not Path(args.source).is_file():
            raise CliError(f"{args.source}: neither a terrain preset (see `modrob terrain "
                           "--list`) nor a course spec file")
        else:
            course = load_course_spec(args.source)
        sdf = course.write(args.out, force=args.force, preview=args.preview)
    except OSError as e:
        raise CliError(f"--out {args.out}: cannot write ({e.strerror or e})") from None
    except ValueError as e:
        raise CliError(str(e)) from None
    print(f"wrote {sdf} ({len(course.patches)} patches; sidecar {sdf.with_name('course.json')})")
    if args.preview:
        print(f"wrote {sdf.with_name('preview.png')}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    """The argument parser of ``modrob``."""
    parser = argparse.ArgumentParser(
        prog="modrob", description="Modular robots on Drake: simulate, generate, evaluate.")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario (default: the embedded one)")
    run.add_argument("file", nargs="?", help="scenario YAML file, or a name in systems/")
    run.add_argument("--name", help="which scenario of the file")
    run.add_argument("--out", default="out", help="output folder (default: ./out)")
    run.add_argument("--duration", type=float, help="simulated seconds (overrides the scenario)")
    run.add_argument("--no-recording", action="store_true", help="skip the Meshcat recording")
    run.add_argument("--meshcat", action="store_true",
                     help="watch the run live: start a Meshcat server, print its URL and run "
                          "at --realtime-rate (the recording is still written)")
    run.add_argument("--realtime-rate", type=float, default=1.0, metavar="R",
                     help="with --meshcat: simulated seconds per wall-clock second (default 1)")
    run.add_argument("--list", action="store_true", help="list the scenarios in systems/")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--force", action="store_true", help="write into a folder that holds files modrob did not write (they are kept)")
    run.set_defaults(func=_cmd_run)

    models = sub.add_parser("models", help="write every formation preset as SDFormat")
    models.add_argument("--out", default=str(repo_root() / "models" / "sdf"),
                        help="folder (default: the project's models/sdf)")
    models.add_argument("--check", action="store_true",
                        help="only check that the files equal the generator's output")
    models.add_argument("--force", action="store_true", help="write into a folder that holds files modrob did not write (they are kept)")
    models.set_defaults(func=_cmd_models)

    terrain = sub.add_parser("terrain", help="generate a terrain course (SDFormat + meshes)")
    terrain.add_argument("source", nargs="?",
                         help="a preset name, a ladder level (stairs_up@0.08) or a course "
                              "spec YAML file")
    terrain.add_argument("--out", help="output folder")
    terrain.add_argument("--seed", type=int, default=0, help="seed of the height variation")
    terrain.add_argument("--preview", action="store_true", help="also write preview.png")
    terrain.add_argument("--list", action="store_true",
                         help="list the presets and the difficulty ladders")
    terrain.add_argument("--force", action="store_true", help="write into a folder that holds files modrob did not write (they are kept)")
    terrain.set_defaults(func=_cmd_terrain)

    for module in _EXTENSIONS:
        try:
            present = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:  # its parent package is absent
            present = False
        if not present:
            continue  # an area not present in this checkout
        importlib.import_module(module).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``modrob`` console script.

    A :class:`CliError` prints one line ``modrob: error: ...`` and returns its
    code; an I/O error a user can cause (a read-only or missing path) one line
    naming the file (exit 2); Ctrl-C returns 130 and SIGTERM 143, each after one
    line, the workers stopped and the journals closed by the commands'
    ``finally`` blocks.
    """
    from .cli_common import EXIT_SIGINT, EXIT_SIGTERM, Terminated, sigterm_raises

    parser = make_parser()
    args = parser.parse_args(argv)
    with sigterm_raises():
        try:
            return int(args.func(args) or 0)
        except CliError as e:  # one line, whatever the message held
            print("modrob: error: " + "; ".join(ln.strip() for ln in str(e).splitlines()
                                                if ln.strip()), file=sys.stderr)
            return e.code
        except KeyboardInterrupt:
            print("modrob: interrupted (SIGINT); workers stopped", file=sys.stderr)
            return EXIT_SIGINT
        except Terminated:
            print("modrob: terminated (SIGTERM); workers stopped", file=sys.stderr)
            return EXIT_SIGTERM
        except OSError as e:
            if e.filename is None:
                raise
            print(f"modrob: error: {e.filename}: {e.strerror or e}", file=sys.stderr)
            return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
