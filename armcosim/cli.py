"""The one command line: ``armcosim design | build | run | ssp | check | report | campaign | scenarios``.

Bad input ends with one line ``armcosim: error: ...`` and exit code 2; a failed check or a run that
stopped early exits 1; success exits 0.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import time
from pathlib import Path

from .display.progress import CampaignDisplay, Progress
from .errors import ArmcosimError
from .filesystem.writes import write_text
from .runtime import paper

# ranges of the design inputs: within them the synthesis is numerically sound (or says which step failed)
DESIGN_RANGES = {"m": (1e-6, 1e6), "b": (1e-6, 1e6), "k": (1e-6, 1e6), "ratios": (1e-3, 1e3),
                 "desired": (1e-9, 1e9), "gamma2": (1e-6, 1e6), "nf": (1, 12), "seed": (0, 2**32 - 1),
                 "timeout": (0.1, 86400.0)}


def _in_range(option: str, value, key: str | None = None) -> None:
    lo, hi = DESIGN_RANGES[key or option.lstrip("-")]
    if not (value == value and lo <= value <= hi):  # value == value is False for NaN
        raise ArmcosimError(f"{option} = {value!r}: allowed range is {lo:g} .. {hi:g}")


def _check_design_args(args) -> None:
    for name in ("m", "b", "k", "gamma2", "nf", "seed", "timeout"):
        _in_range(f"--{name}", getattr(args, name))
    for option in ("ratios", "desired"):
        for value in getattr(args, option) or []:
            _in_range(f"--{option}", value)
    if args.plots and Path(args.plots).exists() and not Path(args.plots).is_dir():
        raise ArmcosimError(f"--plots {args.plots!r}: is a file; give a folder for the PNG and CSV files")
    if args.output and Path(args.output).is_dir():
        raise ArmcosimError(f"-o {args.output!r}: is a folder; give the JSON file's name")


def _design(args) -> int:
    _check_design_args(args)
    from .design.analysis import frequency_data, write_plots
    from .design.model import DesiredAdmittance, Plant, Weights
    from .design.pipeline import design_controller, gains_from_json
    from .runtime.design_file import law_parameters

    plant = Plant(args.m, args.b, args.k).validate()
    if args.desired:
        desired = DesiredAdmittance(*args.desired)
    else:
        desired = DesiredAdmittance.from_ratios(plant, *args.ratios)
    desired.validate()
    lqg = args.lqg or ("paper" if (args.m, args.b, args.k) == (paper.M, paper.B, paper.K) else "optimal")
    regulator = args.regulator or ("paper" if lqg == "paper" else "synthesize")
    d = design_controller(plant, Weights(), desired, lqg=lqg, feedforward=args.feedforward, regulator=regulator,
                          nf=args.nf, gamma2=args.gamma2, seed=args.seed, timeout=args.timeout)
    a = d["analysis"]
    print(f"plant m={plant.m:g} b={plant.b:g} k={plant.k:g}; desired md={desired.md:.4g} bd={desired.bd:.4g} "
          f"kd={desired.kd:.4g}; lqg={lqg} feedforward={args.feedforward} regulator={regulator}")
    flat = law_parameters(d)
    rows = [
        ("K1", flat["K1"]), ("L", flat["L"]), ("K2", flat["K2"]), ("K3", flat["K3"]),
        ("mu1 = ||T_z1w0||2 (LQG)", a["mu1"]), ("gamma1 = ||T_z1w2||inf", a["gamma1"]),
        ("mu2 = ||T~_z1w0||2 (with regulator)", a["mu2"]), ("||T_z1w1||inf with regulator", a["hinf_z1w1"]),
        ("||T_z1w1||inf without regulator", a["hinf_z1w1_without_regulator"]),
        ("||T_z1w1||inf open loop", a["hinf_z1w1_open_loop"]),
        ("||Z2 - Z2d||inf", a["hinf_Z2_minus_Z2d"]), ("passive (exact PR test)", a["passive"]),
        ("internally stable (eq. 22)", a["stable"]), ("regulator Af Hurwitz", a["regulator_stable"]),
    ]
    for name, value in rows:
        if isinstance(value, list):
            value = "[" + " ".join(f"{v:.6g}" for v in value) + "]"
        elif isinstance(value, float):
            value = f"{value:.6g}"
        print(f"  {name:38s} {value}")
    print("  timings (s): " + ", ".join(f"{k} {v:.3f}" for k, v in d["seconds"].items()))
    for note in d["notes"]:
        print(f"  note: {note}")
    if args.plots:
        files = write_plots(frequency_data(plant, Weights(), desired, gains_from_json(d)), Path(args.plots))
        print("  plots: " + ", ".join(str(f) for f in files))
    if args.output:
        write_text(args.output, json.dumps(d, indent=1, default=float))
        print(f"  wrote {args.output}")
    return 0


def _build(args) -> int:
    from .builder import folder as fmu_folder
    from .builder.native import build_natives
    from .builder.pythonfmu import build_all, validate

    with fmu_folder.locked(args.dest):
        built = build_all(args.dest, only_stale=not args.force)
        if args.kind == "all":  # after the pythonfmu kind they are made from: without a compiler those stay
            built += build_natives(args.dest, only_stale=not args.force, fmi=args.fmi)
    for path in built:
        print(f"{path}: valid ({len(validate(path))} problems)")
    if not built:
        print(f"FMUs in {args.dest} are up to date")
    return 0


def _reference(args) -> int:
    from .builder import folder as fmu_folder
    from .builder.pythonfmu import FMUS, build_all, fmu_path
    from .fmus.reference import write_references

    fmus = fmu_folder.chosen(args.fmus)
    with fmu_folder.locked(fmus):
        build_all(fmus, only_stale=True, progress=print)
    for path in write_references({spec.model: fmu_path(fmus, spec) for spec in FMUS}, Path(args.dest)):
        print(path)
    return 0


def _parse_sets(items: list[str]) -> dict:
    from .fmus.catalogue import parse_value, split_assignment

    out = {}
    for item in items or []:
        key, value = split_assignment("--set", item, "fmu.parameter=value (true/false for Booleans)")
        if key in out:
            raise ArmcosimError(f"--set {item!r}: {key} is set twice")
        out[key] = parse_value(value)
    return out


def _run_scenario(args):
    """The scenario of ``armcosim run``: a scenario file or name, or an SSP archive."""
    from dataclasses import replace

    from . import scenario

    if str(args.scenario).endswith(".ssp"):
        from .exchange.ssp_import import load_ssp
        from .filesystem import scratch

        for option, given in (("--fmu-kind", args.fmu_kind), ("--seed", args.seed is not None),
                              ("--duration", args.duration is not None),
                              ("--backend local", args.backend == "local")):
            if given:
                raise ArmcosimError(f"{option}: an SSP archive runs its own FMUs with the noise it carries")
        import tempfile

        return load_ssp(args.scenario, tempfile.mkdtemp(prefix="ssp-", dir=scratch.folder()), args.algorithm)
    sc = scenario.with_duration(scenario.with_kind(scenario.load(args.scenario), args.fmu_kind), args.duration)
    return replace(sc, algorithm=args.algorithm) if args.algorithm else sc


def _run(args) -> int:
    if args.no_report:
        return _run_with(args, None)
    from .display.plotting import FigureHelper

    with FigureHelper() as figures:  # started first: it imports matplotlib while the run goes on
        return _run_with(args, figures)


def _speed(args) -> float | None:
    """The pacing speed asked (--realtime, --speed X), or None: as fast as it goes."""
    import math

    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0):
        raise ArmcosimError(f"--speed {args.speed:g}: must be a finite number > 0 (1 is real time)")
    return args.speed if args.speed is not None else (1.0 if args.realtime or args.live else None)


def realtime_line(summary: dict[str, str]) -> str:
    """A paced run's summary in one line (what the log's ``realtime`` metadata holds)."""
    ms = {k: 1e3 * float(summary[f"lateness_{k}_s"]) for k in ("p50", "p99", "max")}
    return (f"  paced at {summary['speed']}x real time: {summary['overruns']} of {summary['steps']} steps overran; "
            f"step start lateness p50 {ms['p50']:.3f} ms, p99 {ms['p99']:.3f} ms, max {ms['max']:.3f} ms; "
            f"wall {float(summary['wall_seconds']):.3f} s for {float(summary['sim_seconds']):g} s simulated")


def _run_with(args, figures) -> int:
    from .cosim import master

    speed = _speed(args)
    sc = _run_scenario(args)
    if args.live:
        from .cosim.live import address

        host, port = address(args.live)
        print(f"live: ws://{host}:{port} (Foxglove: Open connection, Foxglove WebSocket), at {speed:g}x real time")
    progress = Progress(f"run {sc.name}")
    result = master.run(sc, args.output, args.fmus, progress=progress, seed=args.seed,
                        parameters=_parse_sets(args.set), backend=args.backend, realtime=speed,
                        step_times=not args.no_step_times, live=args.live)
    print(f"{result.log_path}: {result.steps} steps, {result.sim_seconds:g} s simulated in "
          f"{result.wall_seconds:.2f} s ({result.real_time_factor:.1f}x real time)")
    if speed is not None and result.realtime:
        print(realtime_line(result.realtime))
    if not args.no_report and result.steps > 0 and not result.interrupted:
        from .evaluation.report import write_run_report
        from .mcaplog import read_log

        part = write_run_report(read_log(result.log_path), Path(args.output), figures)
        if part["png"] is None:  # nothing to draw: a log of no samples, or of no time series
            print(f"  no figure: {part['status']}")
            return 0 if result.completed else 1
        print(f"{Path(args.output) / part['png']}")
        widths = [max(len(r[i]) for r in part["table"]) for i in range(len(part["table"][0]))]
        for row in part["table"]:
            print("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))
        for row in part["compare"]:
            print(f"  {row[0]}: simulated {row[1]}, paper {row[2]}")
    if not result.completed:
        print(f"armcosim: run stopped: {result.diagnosis} (log kept: {result.log_path})", file=sys.stderr)
        return 130 if result.interrupted else 1
    return 0


def _ssp(args) -> int:
    from . import scenario
    from .exchange.ssp_export import PARAMETER_SET, write_ssp

    sc = scenario.with_duration(scenario.with_kind(scenario.load(args.scenario), args.fmu_kind), args.duration)
    export = write_ssp(sc, args.output or f"{sc.name}.ssp", args.fmus, parameters=_parse_sets(args.set),
                       seed=args.seed)
    print(f"{export.path}: {sc.name} as a system of FMUs (its signals, noise, events and operators included), "
          f"every connection and start value (parameter set '{PARAMETER_SET}'), step {sc.step:g} s")
    if export.left_out:
        print("not in the archive:")
        for line in export.left_out:
            print(f"  - {line}")
    return 0


def _readable_log(path: str):
    """The log at ``path``; one line when it is missing or no MCAP log (before any other work)."""
    from .mcaplog import read_log

    if not Path(path).is_file():
        raise ArmcosimError(f"log {path!r} not found")
    log = read_log(path)  # an ArmcosimError naming the file when it is not an MCAP log
    if log.problems:  # damaged: the data may still be worth having, so say so and go on
        print(f"armcosim: warning: {path}: {'; '.join(log.problems)[:300]}", file=sys.stderr)
    return log


def _is_a_log(path: Path) -> None:
    """An error naming ``path`` when it is missing or does not begin as an MCAP file does."""
    from .mcaplog import check_magic

    if not path.is_file():
        raise ArmcosimError(f"log {str(path)!r} not found")
    check_magic(path)


def _export(args) -> int:
    from .evaluation.export import write_table

    path = write_table(_readable_log(args.log), args.output, args.channels, args.every)
    print(f"wrote {path}")
    return 0


def _plot(args) -> int:
    from .evaluation.fieldplot import plot_fields

    path = plot_fields(_readable_log(args.log), args.fields, args.output, args.every)
    print(f"wrote {path}")
    return 0


def _check(args) -> int:
    from .evaluation.check import limit_problems, log_properties, now_iso, run_checks, unreadable, write_junit
    from .mcaplog import read_log

    limits = {key: getattr(args, key) for key in ("max_error", "max_torque", "theta_bound", "settle",
                                                  "passivity_tolerance", "admittance_gap_db", "max_step_time",
                                                  "step_time_quantile")}
    if problems := limit_problems(limits, spell=lambda key: "--" + key.replace("_", "-")):
        raise ArmcosimError("; ".join(problems))
    if not Path(args.log).is_file():
        raise ArmcosimError(f"log {args.log!r} not found")
    started, clock = now_iso(), time.perf_counter()
    try:
        log = read_log(args.log)
    except ArmcosimError as exc:  # not a log at all: a failed check (a JUnit error), so CI sees it too
        log, results = None, unreadable(str(exc))
    else:
        results = run_checks(log, max_error=args.max_error, max_torque=args.max_torque,
                             theta_bound=args.theta_bound, settle=args.settle,
                             passivity_tolerance=args.passivity_tolerance, admittance_gap_db=args.admittance_gap_db,
                             max_step_time=args.max_step_time, step_time_quantile=args.step_time_quantile)
    for r in results:
        print(f"{'PASS' if r.passed else 'FAIL'}  {r.name}: {r.message}")
    if args.junit:  # the suite's time includes reading the log
        write_junit(results, Path(args.junit), Path(args.log).stem, log_properties(Path(args.log), log),
                    started, time.perf_counter() - clock)
    failed = sum(not r.passed for r in results)
    print(f"{len(results) - failed} passed, {failed} failed")
    return 1 if failed else 0


def _report(args) -> int:
    from . import scenario
    from .cosim import master
    from .evaluation.report import write_report

    out = Path(args.output)
    campaigns = [Path(p) for p in args.logs if Path(p).is_dir()]
    logs = [Path(p) for p in args.logs if not Path(p).is_dir()]
    for p in logs:  # before any work (a design, a run): a file that is no log is one line at once
        _is_a_log(p)
    if campaigns:  # a campaign folder: the distributions of its results
        from .evaluation.campaign_report import write_campaign_report

        for folder in campaigns:
            target = out if len(campaigns) == 1 else out / folder.name
            print(f"wrote {write_campaign_report(folder, target)} and {target / 'campaign.md'}")
        if not logs and not args.scenarios:
            return 0
    if args.scenarios:
        names = scenario.builtin_scenarios() if args.scenarios == ["all"] else args.scenarios
        for name in names:
            sc = scenario.with_kind(scenario.load(name), args.fmu_kind)
            res = master.run(sc, out, args.fmus, progress=Progress(f"run {sc.name}"))
            if not res.completed:
                print(f"{sc.name}: stopped: {res.diagnosis}", file=sys.stderr)
            logs.append(res.log_path)
            for variant in sc.report.get("variants", []):  # the probes its [report] asks for beside it
                slug = re.sub(r"\W+", "_", variant["label"]).strip("_")
                res = master.run(sc, out, args.fmus, progress=Progress(f"run {sc.name}: {variant['label']}"),
                                 parameters=dict(variant["set"]), log_name=f"{sc.name}-{slug}.mcap")
                logs.append(res.log_path)
    for p in logs:
        if not p.is_file():
            raise ArmcosimError(f"log {str(p)!r} not found")
    if not logs:
        raise ArmcosimError("give one or more logs, or --scenarios NAME... (or 'all')")
    path = write_report(logs, out, progress=print)
    print(f"wrote {path} and {out / 'index.html'}")
    return 0


def _log_option(args) -> dict | None:
    """--log-channels / --log-every as a [log] selection over the scenario's, or None."""
    log = {}
    if args.log_channels is not None:
        log["channels"] = list(args.log_channels)
    if args.log_every is not None:
        log["every"] = args.log_every
    return log or None


def _campaign(args) -> int:
    from .campaign.runner import CampaignInterrupted, parse_sweep, run_campaign

    engine = args.engine or ("dask" if args.scheduler else "local")
    if args.scheduler and engine != "dask":
        raise ArmcosimError("--scheduler needs --engine dask (or no --engine: a scheduler implies Dask)")
    if args.scheduler and args.workers is not None:
        raise ArmcosimError("--workers does not apply with --scheduler: the cluster's workers run the campaign")
    display = CampaignDisplay(sys.stdout)
    try:
        result = run_campaign(args.scenario, Path(args.output), sweep=parse_sweep(args.sweep),
                              monte_carlo=args.monte_carlo, engine=engine,
                              workers=2 if args.workers is None else args.workers,
                              fmu_dir=args.fmus, scheduler=args.scheduler, progress=display, backend=args.backend,
                              fresh=args.fresh, fmu_kind=args.fmu_kind, store=args.store,
                              duration=args.duration, worker_timeout=args.worker_timeout, log=_log_option(args))
    except CampaignInterrupted as exc:
        display.close()
        print(f"armcosim: {exc}", file=sys.stderr)
        return 130
    finally:
        display.close()
    rows = json.loads((result.parent / "results.json").read_text(encoding="utf-8"))
    bad = [r for r in rows if not (r.get("completed") and r.get("checks_passed"))]
    print(f"{len(rows)} runs: {len(rows) - len(bad)} completed and passed their checks, {len(bad)} did not")
    print(f"wrote {result}")
    return 1 if bad and not args.allow_failures else 0


def _scenarios(args) -> int:
    from . import scenario

    for name in scenario.builtin_scenarios():
        sc = scenario.load(name)
        print(f"{name:20s} {sc.duration:6g} s  {sc.description}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors (argparse prints the whole usage first)."""

    def error(self, message: str):
        self.exit(2, f"armcosim: error: {message} (see '{self.prog} --help')\n")


def _fmu_kind_option(command) -> None:
    command.add_argument("--fmu-kind", choices=("native", "python", "fmi3"),
                         help="run every FMU as this kind: native (C, FMI 2.0), python (pythonfmu) or fmi3 (the same "
                              "C as FMI 3.0) (default: each FMU's 'kind' in the scenario, else native)")
    command.add_argument("--fmi", type=int, choices=(2, 3),
                         help="3: run the native FMUs as FMI 3.0 (the same as --fmu-kind fmi3); 2: as FMI 2.0")


def _kind_from_fmi(args) -> None:
    """--fmi N as the FMU kind it stands for, refused beside a --fmu-kind that says otherwise."""
    fmi = getattr(args, "fmi", None)
    if fmi is None or getattr(args, "fmu_kind", "absent") == "absent":
        return
    kind = "fmi3" if fmi == 3 else "native"
    if args.fmu_kind not in (None, kind):
        raise ArmcosimError(f"--fmi {fmi} runs the native FMUs as FMI {fmi}.0 (--fmu-kind {kind}); "
                            f"--fmu-kind {args.fmu_kind} says otherwise: give one of the two")
    args.fmu_kind = kind


def _duration_option(command) -> None:
    command.add_argument("--duration", type=float, metavar="S",
                         help="s: run this long instead of the scenario's duration; phases, events and per-phase "
                              "limits from then on are dropped")


def _fmus_option(command) -> None:
    command.add_argument("--fmus", metavar="DIR",
                         help="FMU folder; missing or stale FMUs are built there (default: $ARMCOSIM_FMUS, else "
                              "fmus-<version> in the user cache folder, shared by every folder you run in)")


class _Version(argparse.Action):
    """--version: the version line (and commit) read when asked, not on every command's start."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from .provenance import version_line

        print(version_line())  # on stdout, as argparse's own version action prints
        parser.exit()


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="armcosim", description=__doc__.splitlines()[0].replace("``", "'"))
    p.add_argument("--version", action=_Version,
                   help="print armcosim's version (and commit, where installed from git) and exit")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p.set_defaults(commands=sub.choices)
    d = sub.add_parser("design", help="synthesise and analyse the controller gains")
    d.add_argument("--m", type=float, default=paper.M, help=f"plant inertia (Table I: {paper.M:g})")
    d.add_argument("--b", type=float, default=paper.B, help=f"plant damping ({paper.B:g})")
    d.add_argument("--k", type=float, default=paper.K, help=f"plant stiffness ({paper.K:g})")
    g = d.add_mutually_exclusive_group()
    g.add_argument("--ratios", type=float, nargs=3, default=list(paper.DESIRED_RATIOS), metavar=("RM", "RB", "RK"),
                   help="desired md, bd, kd as fractions of m, b, k (default 0.2 0.2 0.2)")
    g.add_argument("--desired", type=float, nargs=3, metavar=("MD", "BD", "KD"), help="absolute md, bd, kd")
    d.add_argument("--lqg", choices=["paper", "optimal"], help="published or exact Riccati K1, L")
    d.add_argument("--feedforward", choices=["pac", "optimal"], default="pac", help="eq. (13) or eq. (19)")
    d.add_argument("--regulator", choices=["paper", "synthesize", "youla", "none"],
                   help="eq. (24), own order-nf synthesis, convex Youla design, or none")
    d.add_argument("--nf", type=int, default=3, help="regulator order for --regulator synthesize (1..12)")
    d.add_argument("--gamma2", type=float, default=1.2, help="H-infinity bound on T_z1w1 (eq. 20)")
    d.add_argument("--seed", type=int, default=0, help="seed of the synthesis' random restarts")
    d.add_argument("--timeout", type=float, default=120.0,
                   help="s, time budget of --regulator synthesize (default 120)")
    d.add_argument("--plots", metavar="DIR", help="write Fig. 9 / Fig. 11 PNGs and CSV data here")
    d.add_argument("-o", "--output", metavar="JSON", help="write the design here")
    d.set_defaults(func=_design)
    b = sub.add_parser("build", help="build and validate the FMUs")
    b.add_argument("--dest", default="fmus",
                   help="output folder (default fmus/): the native kind at DEST/<Model>.fmu, the pythonfmu kind in "
                        "DEST/python/")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.add_argument("--kind", choices=["all", "python"], default="all",
                   help="all (default): both kinds; python: only the pythonfmu kind (no C compiler needed)")
    b.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="the FMI version of the native kind: 2 (default, DEST/<Model>.fmu) or 3 (FMI 3.0 from the "
                        "same C sources, DEST/fmi3/<Model>.fmu)")
    b.set_defaults(func=_build)
    f = sub.add_parser("reference", help="write each FMU's standard run: <dest>/<Model>/input.csv, reference.csv")
    f.add_argument("--dest", default="references",
                   help="output folder (default references/; the committed ones: armcosim/fmus)")
    _fmus_option(f)
    f.set_defaults(func=_reference)
    r = sub.add_parser("run", help="co-simulate a scenario, write MCAP, a plot and a table")
    r.add_argument("scenario", help="scenario file or built-in name (see 'armcosim scenarios'), or an SSP "
                                    "archive (.ssp)")
    r.add_argument("--algorithm", choices=["gauss-seidel", "jacobi", "jacobi-feedthrough"],
                   help="the master's algorithm (default: the scenario's; an SSP archive's: its armcosim annotation, "
                        "else jacobi)")
    r.add_argument("-o", "--output", default="out", help="output folder (default out/)")
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--set", action="append", metavar="FMU.PARAM=VALUE", help="override an FMU parameter")
    _fmus_option(r)
    r.add_argument("--no-report", action="store_true", help="skip the PNG and table")
    _fmu_kind_option(r)
    _duration_option(r)
    r.add_argument("--backend", choices=["fmu", "local"], default="fmu",
                   help="fmu: the built FMUs through fmpy; local: the same slaves in this process (bit-identical)")
    r.add_argument("--realtime", action="store_true",
                   help="pace the steps to the wall clock (absolute deadlines); lateness and overruns are logged")
    r.add_argument("--speed", type=float, metavar="X",
                   help="with --realtime: X times real time (default 1; implies --realtime)")
    r.add_argument("--live", nargs="?", const="127.0.0.1:8765", metavar="[HOST:]PORT",
                   help="serve the run to Foxglove live (WebSocket, default 127.0.0.1:8765; a bare port binds to "
                        "localhost only); paced at 1x real time, or at --speed X")
    r.add_argument("--no-step-times", action="store_true",
                   help="do not log each FMU's doStep time (the /step_time channel; a paced run keeps it)")
    r.set_defaults(func=_run)
    x = sub.add_parser("ssp", help="export a whole scenario (FMUs, signals, noise, events, operators) as an SSP "
                                   "archive")
    x.add_argument("scenario", help="scenario file or built-in name")
    x.add_argument("-o", "--output", help="the .ssp file (default SCENARIO.ssp)")
    x.add_argument("--set", action="append", metavar="FMU.PARAM=VALUE", help="override an FMU parameter")
    x.add_argument("--seed", type=int, help="seed of the noise the archive carries (default: the scenario's)")
    _fmus_option(x)
    _fmu_kind_option(x)
    _duration_option(x)
    x.set_defaults(func=_ssp)
    e = sub.add_parser("export", help="write a log's fields as a table: CSV (a units row) or Parquet (units in "
                                      "the schema)")
    e.add_argument("log", help="an MCAP log written by 'armcosim run'")
    e.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="FILE.csv or FILE.parquet (Parquet needs pyarrow: pip install 'armcosim[data]')")
    e.add_argument("--channels", nargs="+", metavar="NAME",
                   help="topics or topic.field names, '*' patterns allowed (default: every field)")
    e.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th sample (default 1: all)")
    e.set_defaults(func=_export)
    pl = sub.add_parser("plot", help="plot any fields of a log against time, one panel per unit, phases shaded")
    pl.add_argument("log", help="an MCAP log written by 'armcosim run'")
    pl.add_argument("fields", nargs="+", metavar="FIELD", help="topic.field names, topics or '*' patterns")
    pl.add_argument("-o", "--output", required=True, metavar="FILE.png", help="the figure")
    pl.add_argument("--every", type=int, default=1, metavar="N", help="plot every N-th sample (default 1: all)")
    pl.set_defaults(func=_plot)
    c = sub.add_parser("check", help="gate on a log: error per phase, stability, saturation, passivity")
    c.add_argument("log", help="an MCAP log written by 'armcosim run' (or a campaign)")
    c.add_argument("--max-error", type=float, nargs="+", help="rad; one value, or one per phase")
    c.add_argument("--max-torque", type=float,
                   help="N·m, > 0: bound on every FMU output in N.m (or the scenario's torque_outputs), every sample")
    c.add_argument("--theta-bound", type=float,
                   help="rad, > 0: bound on every FMU output in rad (or the scenario's angle_outputs); default 10")
    c.add_argument("--settle", type=float, help="s ignored at the start of each phase")
    c.add_argument("--passivity-tolerance", type=float, help="J; run the passivity observer")
    c.add_argument("--admittance-gap-db", type=float, help="dB; identify τ→θ̇ and compare with the design's Z̄2")
    c.add_argument("--max-step-time", type=float, metavar="SECONDS",
                   help="limit on every FMU's doStep wall time (the log's /step_time; 0.001 is the 1 kHz period)")
    c.add_argument("--step-time-quantile", type=float, metavar="Q",
                   help="the quantile of the doStep times judged by --max-step-time (default 0.99; 1: the maximum)")
    c.add_argument("--junit", metavar="FILE", help="write JUnit XML")
    c.set_defaults(func=_check)
    rp = sub.add_parser("report", help="figures and tables beside the paper's, for logs or scenarios; "
                                       "for a campaign folder, the distributions of its results")
    rp.add_argument("logs", nargs="*", help="MCAP logs, or campaign folders (holding results.json)")
    rp.add_argument("--scenarios", nargs="+", metavar="NAME", help="run these built-in scenarios first ('all')")
    rp.add_argument("-o", "--output", default="report", help="output folder (default report/)")
    _fmus_option(rp)
    _fmu_kind_option(rp)
    rp.set_defaults(func=_report)
    cp = sub.add_parser("campaign", help="sweeps and Monte Carlo over a scenario")
    cp.add_argument("scenario", help="scenario file or built-in name (see 'armcosim scenarios')")
    cp.add_argument("--sweep", action="append", metavar="FMU.PARAM=V1,V2,...", help="a swept parameter")
    cp.add_argument("--monte-carlo", type=int, default=1, metavar="N", help="seeds per point")
    cp.add_argument("--engine", choices=["local", "dask"], help="local process pool (default) or Dask")
    cp.add_argument("--workers", type=int, help="local workers or LocalCluster workers (default 2)")
    cp.add_argument("--scheduler", help="address of a running Dask scheduler (implies --engine dask)")
    cp.add_argument("--log-channels", nargs="*", metavar="NAME",
                    help="what each log file keeps: topics or topic.field names, '*' patterns (none: no time "
                         "series); the rows are judged from every step anyway")
    cp.add_argument("--log-every", type=int, metavar="N", help="each log file keeps every N-th step (default 1)")
    cp.add_argument("--worker-timeout", type=float, default=60.0, metavar="S",
                    help="s to wait for a first worker on a scheduler that has none yet (default 60)")
    cp.add_argument("--allow-failures", action="store_true",
                    help="exit 0 even when runs failed or their checks failed")
    cp.add_argument("--fresh", action="store_true",
                    help="start over in an -o that holds this campaign (default: resume, keeping the runs done)")
    cp.add_argument("-o", "--output", default="campaign",
                    help="campaign folder: results.csv/.json/.jsonl, results.png, the logs (default campaign/)")
    _fmus_option(cp)
    cp.add_argument("--backend", choices=["fmu", "local"], default="fmu", help="as for 'run'")
    cp.add_argument("--store", metavar="URL", help="the workers write the logs here themselves (an fsspec URL such "
                    "as s3://bucket/runs, or a folder); default: back to the client, into -o")
    _fmu_kind_option(cp)
    _duration_option(cp)
    cp.set_defaults(func=_campaign)
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_scenarios)
    return p


def main(argv: list[str] | None = None) -> int:
    args, extra = parser().parse_known_args(argv)
    if extra:  # named by the subcommand, whose help lists what it takes
        args.commands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        _kind_from_fmi(args)
        return args.func(args)
    except KeyboardInterrupt:  # outside a run's loop (a run stops cleanly by itself, see master.run)
        print("armcosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`armcosim scenarios | head`): not an error
        _stdout_to_nowhere()
        return 0
    except ArmcosimError as exc:
        print(f"armcosim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the user's environment: a missing folder, a full or read-only disk
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"armcosim: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: say so in one line; ARMCOSIM_DEBUG=1 shows the traceback
        if os.environ.get("ARMCOSIM_DEBUG"):
            raise
        print(f"armcosim: internal error: {type(exc).__name__}: {exc} (rerun with ARMCOSIM_DEBUG=1 for the "
              "traceback and please report it)", file=sys.stderr)
        return 3


def _stdout_to_nowhere() -> None:
    """stdout onto /dev/null once its reader is gone, so that no later flush (ours, or the
    interpreter's at exit, which would make the exit status 120) meets the broken pipe again."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def exit_now(code: int) -> None:
    """End the process with ``code``. Once a pythonfmu FMU has been loaded here, skip the
    interpreter's finalisation: pythonfmu's libraries can corrupt the heap while Python shuts down
    (glibc aborts, exit 134, after the result was printed: 4 in 10 runs of a test module here, 0 in
    12 with this exit). Everything is written and closed before: logs, tables, the streams."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:  # the reader went away before the output still buffered: not an error
        _stdout_to_nowhere()
    sys.stderr.flush()
    if "armcosim.cosim.fmu_instance" in sys.modules and os.environ.get("ARMCOSIM_FULL_EXIT") != "1":
        sys.modules["armcosim.filesystem.scratch"].remove()  # what this process unpacked: atexit will not run
        os._exit(code)
    sys.exit(code)


def _terminate(number, frame):
    raise KeyboardInterrupt  # SIGTERM as Ctrl-C: one line and exit 130, outputs closed on the way


def run() -> None:
    """The console entry point: ``main`` and then :func:`exit_now`; SIGTERM ends it as SIGINT does
    (a run in progress stops between two steps and keeps its log, see ``master.run``)."""
    signal.signal(signal.SIGTERM, _terminate)
    exit_now(main())


if __name__ == "__main__":
    run()
