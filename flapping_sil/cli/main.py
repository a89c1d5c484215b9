"""``flapping-sil``: simulate, fly the node graph, record, replay, recover, import, compare, score, tune, identify, robustness, check the paper's claims and reproduce."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flapping_sil.config import ConfigError


def _scheduler_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """``--scheduler ADDRESS``: ``what`` on a Dask distributed scheduler instead of here."""
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help=f"{what} on this Dask distributed scheduler (tcp://HOST:PORT) instead of here; "
                             "the same results (docs/distributed.md)")


def _window(text: str) -> tuple[float, float]:
    """``START:END`` [s] for --window."""
    try:
        start, end = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not START:END in seconds") from None
    if not end > start:
        raise argparse.ArgumentTypeError(f"{text!r}: END must be after START")
    return start, end


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="flapping-sil", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="fly the nominal 30° step in the batch engine; write figure + metrics")
    demo.add_argument("--out", type=Path, default=Path("out/demo"))

    sim = sub.add_parser("simulate", help="fly a scenario file in the batch engine")
    sim.add_argument("scenario", type=Path, help="scenario YAML (e.g. config/scenarios/step_30_nominal.yaml)")
    sim.add_argument("--out", type=Path, default=None, help="output folder (default out/<scenario name>)")
    sim.add_argument("--repeats", type=int, default=None, help="override the scenario's repeat count")
    sim.add_argument("--seed", type=int, default=None, help="override the scenario's base seed")
    sim.add_argument("--bags", type=Path, default=None, metavar="DIR",
                     help="also write each run as a bag on the SIL's topics: DIR/<variant>_r<repeat>/")
    _scheduler_argument(sim, "fly the runs in chunks")

    smap = sub.add_parser("stability-map", help="closed-loop stability over forward speed x K_D (linearised)")
    smap.add_argument("--params", type=Path, default=None, help="plant parameter YAML (default: Table 2 CL)")
    smap.add_argument("--out", type=Path, default=Path("out/stability"))
    smap.add_argument("--max-speed", type=float, default=4.0, help="m/s")
    smap.add_argument("--max-kd", type=float, default=0.2, help="s")
    smap.add_argument("--kp", type=float, default=0.511)

    env = sub.add_parser("robobee-envelope", help="RoboBee set points over speed x climb angle, forward and "
                                                  "sideways: flight envelopes (55° stroke) and mode damping "
                                                  "(Clawson et al. 2020 Fig. 6, 9a, 10a)")
    env.add_argument("--params", type=Path, default=None, help="RoboBee parameter YAML (default config/robobee)")
    env.add_argument("--out", type=Path, default=Path("out/robobee_envelope"))
    env.add_argument("--speeds", type=float, nargs="+", default=[0.25 * k for k in range(1, 13)], metavar="M_PER_S",
                     help="commanded speeds V* (positive, increasing; default 0.25 ... 3)")
    env.add_argument("--climbs", type=float, nargs="+", default=[15.0 * k for k in range(-6, 7)], metavar="DEG",
                     help="commanded climb angles γ* in [-90, 90] (default every 15°)")
    env.add_argument("--no-modes", action="store_true", help="skip the wingbeat-map modes (envelope only)")
    env.add_argument("--directions", nargs="+", default=["longitudinal", "lateral"], metavar="DIR",
                     help="longitudinal (forward, Fig. 6a) and/or lateral (sideways, Fig. 6b); default both")

    fbh = sub.add_parser("fourbar-hover", help="four-bar robot: hovering limit cycle, once-per-wingbeat LQR and "
                                               "recovery from perturbations (Vejdani et al. §4-6, Figs. 7-9)")
    fbh.add_argument("--params", type=Path, default=None, help="four-bar parameter YAML (default config/fourbar)")
    fbh.add_argument("--out", type=Path, default=Path("out/fourbar"))
    fbh.add_argument("--case", action="append", default=[], metavar="KIND=SIZE",
                     help="a perturbation to fly (repeatable; default: every kind at several sizes); kinds: "
                          "nose_down, nose_up, roll, yaw (deg), pitch_rate, roll_rate (deg/s), lateral_gust, "
                          "vertical_gust, forward_gust (m/s)")
    fbh.add_argument("--wingbeats", type=int, default=60)
    fbh.add_argument("--figure", default="nose_down=10", metavar="KIND=SIZE",
                     help="the recovery drawn like Figs. 8-9 (default nose_down=10)")

    tun = sub.add_parser("tune", help="controller gains against requirements you write: the Nimble's pitch PD "
                                      "(stability over a speed range, the step, the 70° flight) or, for a file "
                                      "naming robot: fourbar / robobee, that robot's LQR weights (spectral radius, "
                                      "recovery from perturbations); a search in the batch engine, the winner "
                                      "verified and written as the controller's params or gains file")
    tun.add_argument("requirements", type=Path, help="requirements YAML (config/tuning/nimble_pd.yaml, "
                                                     "fourbar_lqr.yaml, robobee_lqr.yaml)")
    tun.add_argument("--out", type=Path, default=Path("out/tune"))
    tun.add_argument("--seed", type=int, default=0, help="the search's seed (the same seed, the same gains)")
    tun.add_argument("--generations", type=int, default=12)
    tun.add_argument("--population", type=int, default=8, help="candidates per generation, per gain")
    tun.add_argument("--schedule", action="store_true",
                     help="tune the scheduled_pd controller's K_D schedule (one K_D per schedule speed) instead")
    tun.add_argument("--verify-in-graph", action="store_true",
                     help="fly the winner through the ROS 2 node graph too (the Nimble: run 0 of both scenarios; "
                          "a wingbeat robot: its scenario; recorded)")
    tun.add_argument("--knots", type=int, default=3, help="with --schedule: speeds whose K_D is searched "
                                                          "(evenly spaced; linear between)")
    _scheduler_argument(tun, "fly each generation's candidates")

    idn = sub.add_parser("identify", help="model parameters from flight bags: the Nimble's (Kajak et al. 2019 §3.5: "
                                          "b_x, b_z by least squares from trimmed flights, then l_z, I_yy (or others) "
                                          "by global optimisation of the pitch over recorded manoeuvres) or, with "
                                          "--wingbeats, a wingbeat robot's (one-step prediction of each wingbeat)")
    idn.add_argument("--params", type=Path, default=None,
                     help="parameter set to start from (default config/nimble/closed_loop.yaml)")
    idn.add_argument("--trims", type=Path, nargs="+", default=[], metavar="BAG",
                     help="bags of trimmed flights: each closed-loop set point held --min-hold-s is one trim")
    idn.add_argument("--trim-table", type=Path, default=None, metavar="FILE",
                     help="trim points as CSV (u,w,theta_deg,frequency_hz) or YAML (points: [...])")
    idn.add_argument("--manoeuvres", type=Path, nargs="+", default=[], metavar="BAG",
                     help="bags of pitch manoeuvres (the recorded dihedral and frequency drive the model)")
    idn.add_argument("--window", type=_window, default=None, metavar="START:END",
                     help="the part of each manoeuvre bag to fit [s of its stamps] (default: all)")
    idn.add_argument("--free", action="append", default=None, metavar="NAME[:LO:HI]",
                     help="a parameter to identify, repeatable (default: the Nimble's l_z and I_yy; a wingbeat robot's pitch-plane pair)")
    idn.add_argument("--wingbeats", type=Path, nargs="+", default=[], metavar="BAG",
                     help="a wingbeat robot's recorded flights (section_state, actuator_controls): its parameters "
                          "by one-step prediction of each wingbeat (with --scenario)")
    idn.add_argument("--scenario", type=Path, default=None,
                     help="with --wingbeats: the scenario whose robot and parameter set to start from")
    idn.add_argument("--namespace", default="/", help="with --wingbeats: the robot's namespace in the bags")
    idn.add_argument("--trim-window-s", type=float, default=2.0, help="the end of each held set point averaged")
    idn.add_argument("--min-hold-s", type=float, default=4.0, help="shortest held set point that counts as a trim")
    idn.add_argument("--max-accel", type=float, default=0.3, help="m/s²: a window accelerating more is no trim")
    idn.add_argument("--seed", type=int, default=0)
    idn.add_argument("--generations", type=int, default=30)
    idn.add_argument("--population", type=int, default=10, help="candidates per generation, per free parameter")
    idn.add_argument("--out", type=Path, default=Path("out/identify"))
    _scheduler_argument(idn, "run each generation's candidates")

    rob = sub.add_parser("robustness", help="the shipped controller under faults and parameter uncertainty: a "
                                            "Monte-Carlo in the batch engine; success rate, worst cases as scenarios")
    rob.add_argument("spec", type=Path, help="robustness spec YAML (config/robustness/nimble_step.yaml, "
                                             "fourbar_hover.yaml, robobee_hover.yaml)")
    rob.add_argument("--samples", type=int, default=None, help="override the spec's sample count")
    rob.add_argument("--out", type=Path, default=Path("out/robustness"))
    rob.add_argument("--gains", type=Path, default=None,
                     help="a wingbeat robot's gains file (flapping-sil tune's) to judge instead of the scenario's design")
    _scheduler_argument(rob, "fly the samples in chunks")

    fbc = sub.add_parser("wingbeat-compare", help="a recorded bag of a wingbeat-resolved robot (four-bar, RoboBee) "
                                                  "against its scenario flown in the batch loop: sections, commands, metrics")
    fbc.add_argument("bag", type=Path)
    fbc.add_argument("--scenario", type=Path, required=True, help="the scenario the bag flew")
    fbc.add_argument("--namespace", default="/", help="the robot's namespace in the bag (default: the root)")

    graph = sub.add_parser("run", help="fly a scenario run through the ROS 2 node graph (separate processes)")
    graph.add_argument("scenario", type=Path)
    graph.add_argument("--run", type=int, default=0, help="index of the run (variant x repeat)")
    graph.add_argument("--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                       help="extra node parameter, e.g. autopilot:pd.kd:=0.05")
    graph.add_argument("--mode", choices=("lockstep", "realtime"), default=None,
                       help="lockstep: each tick waits for the controller, on sim time; realtime: the plant "
                            "ticks at 512 Hz of wall time; set on every node, QoS depends on it "
                            "(default: the params file's /** mode, else lockstep)")
    graph.add_argument("--params-file", type=Path, default=None, help="ROS params file (config/sil_params.yaml)")
    graph.add_argument("--bag", type=Path, default=None, help="record every topic to this rosbag2 (MCAP) folder")
    graph.add_argument("--controller", default=None, metavar="MODULE",
                       help="python module to run instead of the autopilot (same topic contract)")
    graph.add_argument("--keep-flying-unrecorded", action="store_true",
                       help="if the logger (--bag) dies, report it and fly on (default: stop the flight at once)")
    graph.add_argument("--namespace", default="/", metavar="NS",
                       help="run every node in this namespace (its topics and its /clock move there), "
                            "e.g. /nimble1: several runs can share a ROS domain")
    graph.add_argument("--robot", action="append", default=[], metavar="NAME[=SCENARIO][@RUN]",
                       help="fly this robot in one simulation with the others given (repeat it): its graph in "
                            "namespace NAME, flying SCENARIO (default: the positional one) run RUN (default "
                            "--run); one global /clock for all; --bag records every robot in one bag; "
                            "--param NAME/NODE:... sets one robot's node")

    play = sub.add_parser("replay", help="publish a bag's topics with their recorded timing (rosbag2 MCAP)")
    play.add_argument("bag", type=Path, help="bag folder (or .mcap file)")
    play.add_argument("--rate", type=float, default=1.0, help="speed factor (2 = twice as fast)")
    play.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    play.add_argument("--loop", action="store_true", help="start over after the last message (until Ctrl-C)")
    play.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="replay only these topics")
    play.add_argument("--regex", default="", help="also replay topics whose whole name matches this")
    play.add_argument("--exclude", nargs="+", default=[], metavar="TOPIC", help="topics to leave out")
    play.add_argument("--remap", nargs="+", default=[], metavar="OLD:=NEW", help="publish OLD on NEW")
    play.add_argument("--clock", nargs="?", type=float, const=100.0, default=0.0, metavar="HZ",
                      help="publish /clock with the bag's time (default 100 Hz) for sim-time viewers")
    play.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                      help="wait up to S seconds for every topic to have a subscriber before playing")
    play.add_argument("--no-crc-check", action="store_true",
                      help="skip checking the chunk and data CRCs (faster on huge bags; damage goes unnoticed)")

    cmp = sub.add_parser("compare", help="score simulated against measured flights (Kajak et al. 2019 Table 3)")
    cmp.add_argument("--measured", type=Path, nargs="+", required=True, metavar="BAG", help="measured bags (repeats)")
    cmp.add_argument("--simulated", type=Path, nargs="+", required=True, metavar="BAG", help="simulated bags (repeats)")
    cmp.add_argument("--out", type=Path, required=True, help="folder for metrics.md, metrics.csv, compare.png")
    cmp.add_argument("--open-loop", action="store_true", help="score du/dt, dw/dt, dq/dt, gamma, f (paper §3.6)")
    cmp.add_argument("--published", default=None, metavar="NAME", help="add the paper's row, e.g. nominal")
    cmp.add_argument("--name", default="this comparison", help="label of the experiment row")
    cmp.add_argument("--align", choices=("theta_ref", "start", "none"), default=None,
                     help="t = 0 where theta_ref reaches 10 deg (closed-loop default) or at the first sample")
    cmp.add_argument("--rate", type=float, default=None, metavar="HZ", help="common rate (default: coarsest state rate)")
    cmp.add_argument("--window", type=float, nargs=2, default=None, metavar=("T0", "T1"),
                     help="aligned time window [s] (default: the span all trials cover)")
    cmp.add_argument("--no-crc-check", action="store_true",
                     help="skip checking the bags' chunk and data CRCs (damage then goes unnoticed)")

    sc = sub.add_parser("score", help="fly a controller through the reference scenarios and compare it with "
                                      "the reference bags (bags/)")
    sc.add_argument("--controller", default=None, metavar="MODULE",
                    help="python module run instead of the autopilot (default: the autopilot itself)")
    sc.add_argument("--out", type=Path, required=True, help="folder for the recordings, metrics and score.md")
    sc.add_argument("--reference", type=Path, default=None, metavar="DIR",
                    help="reference bags <scenario>/<variant>/ (default: the repository's bags/)")
    sc.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                    help="only these scenarios (default: every closed-loop reference)")
    sc.add_argument("--name", default=None, help="label of the controller in the tables")
    sc.add_argument("--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                    help="extra node parameter, as for run")
    sc.add_argument("--params-file", type=Path, default=None, help="ROS params file (config/sil_params.yaml)")

    rec = sub.add_parser("record", help="record topics of a running graph to a rosbag2 (MCAP) bag until Ctrl-C")
    rec.add_argument("-o", "--output", type=Path, required=True, metavar="BAG", help="bag folder (must not exist)")
    rec.add_argument("topics", nargs="*", help="topics to record (none and no --regex: the SIL graph's)")
    rec.add_argument("--regex", default="", help="also record every topic whose name matches (re.search)")
    rec.add_argument("--exclude", default="", metavar="REGEX", help="leave out every topic whose name matches")
    rec.add_argument("--compression", choices=("none", "zstd", "lz4"), default="none")
    rec.add_argument("--max-bag-size", type=int, default=0, metavar="BYTES", help="split into files of this size")
    rec.add_argument("--max-bag-duration", type=float, default=0.0, metavar="S", help="split every S seconds")
    rec.add_argument("--namespace", default="/", metavar="NS",
                     help="record the SIL graph running in this namespace (relative topic names resolve in it)")

    imp = sub.add_parser("import-dataverse",
                         help="convert the published Nimble flight data (.mat) to one rosbag2 bag per run")
    imp.add_argument("files", type=Path, nargs="+", metavar="FILE.mat", help="MAVLab struct files (docs/published-data.md)")
    imp.add_argument("--out", type=Path, required=True, help="folder for the bags (<file>_<experiment>_run<k>/)")
    imp.add_argument("--angles", choices=("deg", "rad"), default="deg", help="unit of the angle fields (default deg)")
    imp.add_argument("--rates", choices=("deg", "rad"), default=None, help="unit of OM* per s (default: as --angles)")
    imp.add_argument("--axes", choices=("frd", "flu"), default="frd",
                     help="axes of the structs: frd = aerospace x fwd/y right/z down (default), flu = REP-103")
    imp.add_argument("--aligned", action="store_true", help="use POS*_aligned and YAW(_IMU)_aligned")
    imp.add_argument("--dihedral-sign", type=float, choices=(1.0, -1.0), default=1.0,
                     help="+1: DIHEDRAL > 0 = wings back (default), -1 to flip")
    imp.add_argument("--compression", choices=("none", "zstd", "lz4"), default="none")

    rcv = sub.add_parser("recover", help="rebuild a valid bag from a crashed recording (originals kept as *.crashed)")
    rcv.add_argument("bag", type=Path, help="bag folder")

    clm = sub.add_parser("claims", help="check the paper's claims about its model against a parameter set "
                                        "(exit 1 when one fails)")
    clm.add_argument("--params", type=Path, default=None,
                     help="closed-loop plant parameter YAML for the §4 scenarios (default: config/nimble/closed_loop.yaml; "
                          "Table 2's literal set: config/nimble/closed_loop_table2.yaml)")
    clm.add_argument("--json", action="store_true", help="one JSON object per claim (id, paper, value, tolerance, pass)")
    clm.add_argument("--only", nargs="+", default=None, metavar="ID", help="check only these claims")
    clm.add_argument("--repeats", type=int, default=None, help="repeats per variant (default: each scenario's)")

    repro = sub.add_parser("reproduce", help="every paper scenario with repeats, the c_corr sweep, reference bags, "
                                             "docs/reproduction.md")
    repro.add_argument("--out-bags", type=Path, default=Path("bags"), help="folder for the reference bags")
    repro.add_argument("--report", type=Path, default=Path("docs/reproduction.md"))
    repro.add_argument("--figures", type=Path, default=None, help="default: <report folder>/figures/reproduction")
    repro.add_argument("--out", type=Path, default=Path("out/reproduce"), help="every run's full bag + summary.json")
    repro.add_argument("--repeats", type=int, default=None, help="repeats per variant (default: each scenario's)")
    repro.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                       help="scenario names (config/scenarios/<name>.yaml) or files; default all")
    repro.add_argument("--c-corr", type=float, nargs="*", default=None, metavar="S_PER_M",
                       help="c_corr values of the sweep on step_30_nominal (none: skip the sweep)")

    args = parser.parse_args(argv)
    if args.command == "claims":
        from flapping_sil.cli.claims import run_claims

        return run_claims(args.params, args.json, args.only, args.repeats)
    if args.command == "reproduce":
        from flapping_sil.analysis.compare import INPUT_ERRORS
        from flapping_sil.analysis.reproduce import ReproduceError
        from flapping_sil.bags.export import ExportError
        from flapping_sil.cli.reproduce import C_CORR_VALUES, reproduce

        try:
            reproduce(args.out_bags, args.report, args.repeats, args.scenarios, args.out, args.figures,
                      C_CORR_VALUES if args.c_corr is None else args.c_corr)
        except (ConfigError, ReproduceError, ExportError, *INPUT_ERRORS) as exc:
            print(f"flapping-sil reproduce: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.command == "robobee-envelope":
        from flapping_sil.cli.robobee import envelope

        try:
            return envelope(args.out, args.params, args.speeds, args.climbs, not args.no_modes, args.directions)
        except (ConfigError, ValueError) as exc:
            print(f"flapping-sil robobee-envelope: {exc}", file=sys.stderr)
            return 2
    if args.command == "fourbar-hover":
        from flapping_sil.analysis.fourbar_trim import TrimError
        from flapping_sil.cli.fourbar import hover

        try:
            return hover(args.out, args.params, args.case, args.wingbeats, args.figure)
        except (ConfigError, ValueError, TrimError) as exc:
            print(f"flapping-sil fourbar-hover: {exc}", file=sys.stderr)
            return 2
    if args.command == "tune":
        from flapping_sil.analysis.compare import INPUT_ERRORS
        from flapping_sil.cli.tune import run_tune
        from flapping_sil.engine.distributed import SchedulerError

        try:
            return run_tune(args.requirements, args.out, args.seed, args.generations, args.population,
                            args.scheduler, args.schedule, args.knots, args.verify_in_graph)
        except (ConfigError, SchedulerError, ValueError, RuntimeError, *INPUT_ERRORS) as exc:
            print(f"flapping-sil tune: {exc}", file=sys.stderr)
            return 2
    if args.command == "identify":
        from flapping_sil.analysis.compare import INPUT_ERRORS
        from flapping_sil.analysis.identify import IdentifyError
        from flapping_sil.cli.identify import run_identify
        from flapping_sil.engine.distributed import SchedulerError

        try:
            if args.wingbeats or args.scenario:
                from flapping_sil.cli.identify import run_identify_wingbeats

                if not (args.wingbeats and args.scenario) or args.trims or args.trim_table or args.manoeuvres:
                    raise IdentifyError("a wingbeat robot is identified from --wingbeats BAG... with --scenario FILE "
                                        "(and no Nimble --trims / --trim-table / --manoeuvres)")
                return run_identify_wingbeats(args.scenario, args.wingbeats, args.namespace, args.free, args.out,
                                              seed=args.seed, generations=args.generations,
                                              population=args.population, scheduler=args.scheduler)
            return run_identify(args.params, args.trims, args.trim_table, args.manoeuvres, args.window, args.free,
                                args.out, seed=args.seed, generations=args.generations, population=args.population,
                                trim_window_s=args.trim_window_s, min_hold_s=args.min_hold_s,
                                max_accel=args.max_accel, scheduler=args.scheduler)
        except (ConfigError, IdentifyError, SchedulerError, *INPUT_ERRORS) as exc:
            print(f"flapping-sil identify: {exc}", file=sys.stderr)
            return 2
    if args.command == "robustness":
        from flapping_sil.cli.robustness import run_robustness_cli
        from flapping_sil.engine.distributed import SchedulerError

        try:
            return run_robustness_cli(args.spec, args.out, args.samples, args.scheduler, args.gains)
        except (ConfigError, SchedulerError, ValueError) as exc:
            print(f"flapping-sil robustness: {exc}", file=sys.stderr)
            return 2
    if args.command == "wingbeat-compare":
        from flapping_sil.bags.reader import BagError
        from flapping_sil.cli.wingbeat import compare_bag

        try:
            return compare_bag(args.bag, args.scenario, args.namespace)
        except (ConfigError, BagError, ValueError) as exc:
            print(f"flapping-sil wingbeat-compare: {exc}", file=sys.stderr)
            return 2
    if args.command == "recover":
        from flapping_sil.bags.reader import BagError
        from flapping_sil.bags.recover import recover
        from flapping_sil.bags.writer import BagWriteError

        try:
            print(recover(args.bag).summary())
        except (BagError, BagWriteError) as exc:
            print(f"flapping-sil recover: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.command == "import-dataverse":
        from flapping_sil.bags.dataverse import DataverseError, ImportOptions, import_dataverse

        try:
            options = ImportOptions(angles=args.angles, rates=args.rates, axes=args.axes, aligned=args.aligned,
                                    dihedral_sign=args.dihedral_sign)
            report = import_dataverse(args.files, args.out, options, compression=args.compression)
        except DataverseError as exc:
            print(f"flapping-sil import-dataverse: {exc}", file=sys.stderr)
            return 2
        print("\n".join(report.lines()))
        return 0
    if args.command == "record":
        from flapping_sil.cli.graph import NamespaceError, normalise_namespace
        from flapping_sil.cli.record import record

        try:
            namespace = normalise_namespace(args.namespace)
        except NamespaceError as exc:
            print(f"flapping-sil record: {exc}", file=sys.stderr)
            return 2
        return record(args.output, args.topics, args.regex, args.exclude, args.compression,
                      args.max_bag_size, args.max_bag_duration, namespace=namespace)
    if args.command == "compare":
        from flapping_sil.analysis import compare
        from flapping_sil.analysis.compare_figures import plot_comparison

        try:
            result = compare.compare_bags(args.measured, args.simulated, check_crc=not args.no_crc_check,
                                          open_loop=args.open_loop,
                                          align=args.align, rate_hz=args.rate, window=args.window,
                                          published=args.published, name=args.name)
        except compare.INPUT_ERRORS as exc:
            print(f"flapping-sil compare: {exc}", file=sys.stderr)
            return 2
        compare.write_tables(result, args.out)
        plot_comparison(result, args.out / "compare.png")
        print(compare.markdown_report(result), end="")
        print(f"wrote {args.out / 'metrics.md'}, {args.out / 'metrics.csv'}, {args.out / 'compare.png'}")
        return 0
    if args.command == "replay":
        from flapping_sil.bags.reader import BagError
        from flapping_sil.bags.replay import ReplayOptions, parse_remap, run_replay

        try:
            options = ReplayOptions(rate=args.rate, start_offset_s=args.start_offset, loop=args.loop,
                                    topics=tuple(args.topics), regex=args.regex, exclude=tuple(args.exclude),
                                    remap=parse_remap(args.remap), clock_hz=args.clock,
                                    check_crc=not args.no_crc_check)
            return run_replay(args.bag, options, args.wait_for_subscribers)
        except BagError as exc:
            print(f"flapping-sil replay: {exc}", file=sys.stderr)
            return 2
    params: dict[str, list[str]] = {}
    for item in getattr(args, "param", []):
        node, sep, assignment = item.partition(":")
        if not sep or ":=" not in assignment:
            parser.error(f"--param {item!r}: expected NODE:NAME:=VALUE")
        params.setdefault(node, []).append(assignment)
    if args.command == "score":
        from flapping_sil.cli.score import ScoreError, default_reference_dir, find_references, score

        try:
            refs = find_references(args.reference or default_reference_dir(), args.scenarios)
            return score(refs, args.out, args.controller, args.name, params, args.params_file)[0]
        except ScoreError as exc:
            print(f"flapping-sil score: {exc}", file=sys.stderr)
            return 2
    if args.command == "run":
        from flapping_sil.cli.graph import NamespaceError, run_graph, run_simulation
        from flapping_sil.cli.simulation import RobotSpecError, parse_robots

        try:
            from flapping_sil.engine.wingbeat_run import ROBOTS as WINGBEAT_ROBOTS, scenario_robot

            if scenario_robot(args.scenario) in WINGBEAT_ROBOTS:
                if args.robot or args.run or args.mode == "realtime" or args.params_file:
                    raise ValueError("a wingbeat robot's scenario flies one robot, one run, in lockstep: --robot, "
                                     "--run, --mode realtime and --params-file do not apply")
                from flapping_sil.cli.graph import run_wingbeat_graph

                return run_wingbeat_graph(args.scenario, params, controller=args.controller, bag=args.bag,
                                          namespace=args.namespace, keep_flying_unrecorded=args.keep_flying_unrecorded)
            if args.robot:
                if args.namespace != "/":
                    raise RobotSpecError("--namespace and --robot: each robot's namespace is its NAME; "
                                         "give --robot NAME for each")
                if args.mode == "realtime":
                    raise RobotSpecError("--robot: a multi-robot simulation runs in lockstep on one /clock; "
                                         "--mode realtime flies one robot (or one run per --namespace)")
                robots = parse_robots(args.robot, args.scenario, args.run)
                missing = [r.scenario for r in robots if not r.scenario.is_file()]
                if missing:
                    raise RobotSpecError(f"scenario file {missing[0]} does not exist")
                return run_simulation(robots, params, controller=args.controller, params_file=args.params_file,
                                      bag=args.bag, keep_flying_unrecorded=args.keep_flying_unrecorded)
            return run_graph(args.scenario, args.run, params, controller=args.controller,
                             params_file=args.params_file, bag=args.bag, namespace=args.namespace,
                             keep_flying_unrecorded=args.keep_flying_unrecorded, mode=args.mode)
        except (NamespaceError, RobotSpecError, ValueError) as exc:
            print(f"flapping-sil run: {exc}", file=sys.stderr)
            return 2
    from flapping_sil.bags.export import ExportError
    from flapping_sil.bags.writer import BagWriteError
    from flapping_sil.cli import fly  # heavy imports only after argument errors are out
    from flapping_sil.engine.distributed import SchedulerError, open_mapper

    try:
        if args.command == "demo":
            fly.demo(args.out)
        elif args.command == "stability-map":
            fly.stability(args.out, args.params, args.max_speed, args.max_kd, args.kp)
        else:
            from flapping_sil.engine.wingbeat_run import ROBOTS as WINGBEAT_ROBOTS, scenario_robot

            if scenario_robot(args.scenario) in WINGBEAT_ROBOTS:
                if args.repeats is not None or args.seed is not None:
                    raise ConfigError(str(args.scenario), "robot", "a wingbeat robot's scenario is one deterministic "
                                                                   "run: --repeats and --seed do not apply")
                from flapping_sil.cli.wingbeat import simulate_scenario

                return simulate_scenario(args.scenario, args.out, args.bags)
            with open_mapper(args.scheduler, "chunks of runs") as mapper:
                fly.fly_scenario(args.scenario, args.out, repeats=args.repeats, seed=args.seed, bags=args.bags,
                                 mapper=mapper)
    except ConfigError as exc:
        print(f"flapping-sil: configuration error: {exc}", file=sys.stderr)
        return 2
    except (ExportError, BagWriteError, SchedulerError) as exc:
        print(f"flapping-sil {args.command}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
