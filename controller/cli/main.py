"""The `graspcell` command: thin verbs over the jobs.

    graspcell run --trials 1 --out runs/first
    graspcell config show config/default.toml --set policy.type=heuristic
    graspcell diagram --out docs/pick_cycle.svg

Exit status: 0 done, 2 bad input (one line on stderr naming what is wrong), 1 a failure while running
(for `run`, also any trial ended by faults in a row: its results are written, the line names the last fault).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from adapters.core.errors import GraspcellError
from adapters.core.profiles import finger_configs
from controller.cli.options import config_options, resolve_config


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: {message}; see `{self.prog} --help`\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="graspcell", description="A learning-based robotic picking cell, driven as a state machine.")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=_Parser, metavar="VERB")

    run = sub.add_parser("run", help="the clutter-removal daemon")
    config_options(run)
    run.add_argument("--trials", type=int, metavar="N", help="trials to run (default: [task] trials)")
    run.add_argument("--forever", action="store_true", help="start a new trial (new scene) after each one")
    run.add_argument("--objects", metavar="SET", help="shorthand for --set task.objects=SET")
    run.add_argument("--attempts", type=int, metavar="N", help="shorthand for --set task.attempts=N")
    run.add_argument("--out", metavar="DIR", help="write DIR/results.json and DIR/results.md")
    run.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only on a terminal)")
    run.add_argument("--record", metavar="FILE", help="record the cell's bus streams into FILE (.mcap); "
                     "frames and maps only as [bus] publishes them")

    replay = sub.add_parser("replay", help="play a recording (graspcell run --record) back onto the bus")
    config_options(replay)
    replay.add_argument("file", metavar="FILE", help="an .mcap file written by graspcell run --record")
    replay.add_argument("--speed", type=float, default=1.0, metavar="X",
                        help="X times as fast as recorded (default: 1)")
    replay.add_argument("--wait", type=float, default=5.0, metavar="S",
                        help="wait up to S seconds for a subscriber (watch, a dashboard) before playing (default: 5)")

    config = sub.add_parser("config", help="print the resolved config, or check it")
    config.add_argument("action", choices=["show", "validate"])
    config.add_argument("file", nargs="?", metavar="F", help="config file (default: config/default.toml)")
    config.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    diagram = sub.add_parser("diagram", help="draw the pick-cycle state machine")
    diagram.add_argument("--out", required=True, metavar="FILE", help=".svg/.png (Graphviz), .dot or .mmd")
    _bus_client_parsers(sub)
    _eval_parser(sub)
    _train_parser(sub)
    from controller.cli import calibrate as cli_calibrate, collect as cli_collect, learn as cli_learn
    from controller.cli import reproduce as cli_reproduce

    cli_collect.add_parsers(sub)
    cli_learn.add_parser(sub)
    cli_reproduce.add_parser(sub)
    cli_calibrate.add_parsers(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    if (list(argv) if argv is not None else sys.argv[1:])[:1] in (["run"], ["collect"]) and argv is None:
        # before the imports that take most of a second: a SIGTERM then asks for the job's stop
        # (results written, exit 0) instead of killing the process with nothing written
        from controller.cycle.early import catch_early

        catch_early()
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except GraspcellError as exc:
        print(f"graspcell {args.verb}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"graspcell {args.verb}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:   # the last resort: a file the verb could not read or write, in one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"graspcell {args.verb}: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


def _dispatch(args: argparse.Namespace) -> int:
    if args.verb == "config":
        from controller.config.compose import load_config
        from controller.config.preflight import preflight

        cfg = load_config(args.file, args.overrides)
        if args.action == "validate":
            preflight(cfg)   # what run would refuse once it builds the cell
        if args.action == "show":
            from controller.config.show import commented_toml

            sys.stdout.write(commented_toml(cfg))
        else:
            print(f"{cfg.source}: ok")
        return 0
    if args.verb == "diagram":
        from controller.jobs.diagram import draw

        path = draw(args.out)
        print(path)
        return 0
    if args.verb == "run":
        return _run(args)
    if args.verb == "replay":
        return _replay(args)
    if args.verb in ("collect", "dataset"):
        from controller.cli import collect as cli_collect

        return cli_collect.dispatch(args)
    if args.verb == "train":
        return _train(args)
    if args.verb == "learn":
        from controller.cli import learn as cli_learn

        return cli_learn.dispatch(args)
    if args.verb == "reproduce":
        from controller.cli import reproduce as cli_reproduce

        return cli_reproduce.dispatch(args)
    if args.verb == "calibrate":
        from controller.cli import calibrate as cli_calibrate

        return cli_calibrate.dispatch(args)
    if args.verb == "eval":
        return _eval(args)
    if args.verb in ("watch", "send", "dashboard"):
        return _bus_client(args)
    raise AssertionError(args.verb)


def _run(args: argparse.Namespace) -> int:
    from adapters.core.errors import BadInput
    from controller.jobs.run import run_job

    if args.trials is not None and args.trials < 1:
        raise BadInput(f"--trials {args.trials}: must be at least 1")
    cfg = resolve_config(args, {"task.objects": args.objects, "task.attempts": args.attempts})
    if args.record is not None:
        from controller.listeners.mcap_record import check_record_path

        check_record_path(args.record)
        if not cfg.bus.enabled:
            raise BadInput(f"--record {args.record}: records the cell's bus streams, but [bus] enabled = false; "
                           "--set bus.enabled=true")
    # the handlers stay installed to the process's end: a second signal after the run's results are
    # written is counted (exit 130), then ignored while the process exits, never the default SIGTERM
    # death (143) in the middle of exiting
    from controller.cycle.commands import CommandQueue
    from controller.cycle.signals import stop_on_signals

    from controller.jobs.progress import TrialProgress, WorkProgress, bar_wanted

    commands = CommandQueue()
    guard = stop_on_signals(commands.stop, commands.abort)
    bar = WorkProgress("run", args.trials or cfg.task.trials, unit="trials",
                       enabled=bar_wanted(not args.forever and not args.no_progress))
    try:
        with bar:
            run_job(cfg, trials=args.trials, forever=args.forever, out=args.out, commands=commands, signals=guard,
                    record=args.record, listeners=[TrialProgress(bar)], print_table=bar.then_print)
    finally:
        interrupted = guard.ignore_from_now() if guard is not None else False
    if interrupted:
        raise KeyboardInterrupt   # main(): "interrupted", exit 130
    return 0


def _replay(args: argparse.Namespace) -> int:
    from adapters.core.errors import BadInput
    from controller.jobs.replay import replay

    if not args.speed > 0:
        raise BadInput(f"--speed {args.speed}: must be positive (2: twice as fast)")
    if args.wait < 0:
        raise BadInput(f"--wait {args.wait}: must be >= 0")
    cfg = resolve_config(args, {})
    played = replay(args.file, cfg, speed=args.speed, wait_s=args.wait)
    print(f"replayed {played['messages']} messages of {', '.join(played['cells']) or 'no cell'} "
          f"from {args.file} in {played['seconds']:.1f} s")
    return 0


# eval: each protocol's shorthand flags, their config keys and the paper's values: the flags' defaults,
# used unless the flag or a --set of that key gives another (a config file's [task] is a run's, not the protocol's)
_EVAL_FLAGS = {
    "single": [("attempts_per_object", "task.attempts", 10)],
    "clutter": [("trials", "task.trials", 5), ("attempts", "task.attempts", 20)],
}


def _eval_parser(sub) -> None:
    ev = sub.add_parser("eval", help="benchmarks: single-object tests or clutter removal")
    kinds = ev.add_subparsers(dest="kind", required=True, parser_class=_Parser, metavar="KIND")
    for kind, help_text in (("single", "each object alone in the bin, N attempts each"),
                            ("clutter", "clutter-removal trials")):
        k = kinds.add_parser(kind, help=help_text)
        config_options(k)
        k.add_argument("--objects", metavar="SET", help="shorthand for --set task.objects=SET")
        for flag, key, paper in _EVAL_FLAGS[kind]:
            k.add_argument("--" + flag.replace("_", "-"), dest=flag, type=int, metavar="N",
                           help=f"shorthand for --set {key}=N (default: the paper's {paper})")
        k.add_argument("--seeds", type=int, nargs="+", metavar="S", help="one repetition per seed (default: [cell] seed)")
        k.add_argument("--out", required=True, metavar="DIR", help="write DIR/results.json, results.md and a PNG plot")
        k.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only on a terminal)")


def _eval(args: argparse.Namespace) -> int:
    from adapters.core.errors import BadInput
    from controller.jobs.eval import eval_clutter, eval_single

    given = {text.partition("=")[0].strip() for text in args.overrides}
    shorthands: dict[str, object] = {"task.objects": args.objects}
    for flag, key, paper in _EVAL_FLAGS[args.kind]:
        value = getattr(args, flag)
        if value is not None and value < 1:
            raise BadInput(f"--{flag.replace('_', '-')} {value}: must be at least 1")
        # the flag's default is the paper's count (the protocol), whatever a run config's [task] says
        shorthands[key] = value if value is not None or key in given else paper
    cfg = resolve_config(args, shorthands)
    from controller.jobs.progress import eval_progress

    job = eval_single if args.kind == "single" else eval_clutter
    progress = eval_progress(cfg, args.kind, args.seeds, enabled=not args.no_progress)
    with progress as listener:
        # a trial that faults in a row ended fails the job itself once the results are written (exit 1)
        job(cfg, out=args.out, seeds=args.seeds, listeners=[listener], print_table=progress.bar.then_print)
    return 0


# watch / send: bus clients; they find the cells through the local hub port unless told otherwise
def _bus_client_parsers(sub) -> None:
    from controller.bus.endpoints import DEFAULT_HUB

    def bus_options(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                            help=f"a Zenoh endpoint to reach the cells through (repeatable; default: {DEFAULT_HUB}, "
                                 "the port the first cell on this host listens on; a router elsewhere: tcp/HOST:7447)")
        parser.add_argument("--mode", choices=["client", "peer"], default="client",
                            help="zenoh mode of this tool (default: client, so the hub forwards every cell to it)")
        parser.add_argument("--log-level", choices=["debug", "info", "warning", "error"], default="warning")
        from controller.bus.security import add_tls_options

        add_tls_options(parser)

    watch = sub.add_parser("watch", help="show the status streams of one or all cells")
    watch.add_argument("--cell", metavar="ID", help="only this cell (default: every cell seen)")
    watch.add_argument("--format", choices=["table", "json"], default="table",
                       help="table: a live terminal table; json: one JSON object a line (default: table)")
    watch.add_argument("--for", dest="duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    watch.add_argument("--count", type=int, metavar="N", help="stop after N messages")
    bus_options(watch)

    send = sub.add_parser("send", help="send a command to a cell and print its reply (exit 0 only if ok)",
                          description=f"Commands: pause, resume, stop, reset, gripper name={'|'.join(finger_configs())}, "
                                      "policy name=TYPE [model=PATH], status, info. ARGS are key=value words "
                                      "or one JSON object, e.g. '{\"name\": \"omni2\"}'.")
    send.add_argument("cell", metavar="CELL", help="the cell id ([cell] id)")
    send.add_argument("command", metavar="COMMAND")
    send.add_argument("args", nargs="*", metavar="ARGS")
    send.add_argument("--timeout", type=float, default=5.0, metavar="S", help="wait at most S seconds (default: 5)")
    bus_options(send)
    from controller.cli import dashboard as cli_dashboard

    cli_dashboard.add_parser(sub, bus_options)


def _bus_client(args: argparse.Namespace) -> int:
    import json

    from controller.jobs import logs
    from controller.bus.endpoints import DEFAULT_HUB, check_endpoint
    from adapters.core.errors import BadInput
    from controller.bus.security import client_tls

    logs.configure("console", args.log_level)
    connect = args.connect or [DEFAULT_HUB]
    for endpoint in connect:
        try:
            check_endpoint(endpoint)
        except ValueError as exc:
            raise BadInput(f"--connect: {exc}") from None
    if args.verb == "dashboard":
        from controller.cli import dashboard as cli_dashboard

        return cli_dashboard.run(args, connect)
    tls = client_tls(connect, args.tls_ca, args.tls_cert, args.tls_key)
    if args.verb == "watch":
        from controller.jobs.watch import watch

        if args.count is not None and args.count < 1:
            raise BadInput(f"--count {args.count}: must be at least 1")
        watch(connect=connect, cell=args.cell, fmt=args.format, mode=args.mode,
              duration_s=args.duration, count=args.count, tls=tls)
        return 0
    from controller.jobs.send import parse_args, send

    if args.timeout <= 0:
        raise BadInput(f"--timeout {args.timeout}: must be positive")
    reply = send(args.cell, args.command, parse_args(args.args), connect=connect, mode=args.mode,
                 timeout_s=args.timeout, tls=tls)
    print(json.dumps(reply, indent=2))
    if reply.get("ok", reply.get("schema") == "graspcell.info/1"):
        return 0
    # the cell refused the command: bad input, exit 2, with the reason on one line where errors go
    print(f"graspcell send: {args.cell} refused {args.command}: {reply.get('error')}", file=sys.stderr)
    return 2


# train: the grasp network on one dataset or a mix (controller/jobs/train.py)
def _train_parser(sub) -> None:
    # every default is TrainRequest's (controller/jobs/train.py), whose training defaults are
    # TrainSettings' (policies/fcn/config.py): each option's default is written once
    from controller.jobs.train import TRAIN_DEFAULTS as d

    t = sub.add_parser("train", help="train the grasp network on one or a mix of datasets")
    t.add_argument("--data", action="append", required=True, metavar="DIR[:FRACTION]",
                   help="a dataset, optionally with the fraction of its attempts to use (0.5 or 50%%); repeatable")
    t.add_argument("--out", required=True, metavar="MODEL", help="writes MODEL.safetensors, MODEL.json, MODEL.curves.png")
    t.add_argument("--val-split", type=float, default=d["val_split"], metavar="F",
                   help=f"held-out validation fraction (default: {d['val_split']})")
    t.add_argument("--epochs", type=int, default=d["epochs"], metavar="N", help=f"at most N epochs; early stop (default: {d['epochs']})")
    t.add_argument("--seed", type=int, default=d["seed"], metavar="S",
                   help=f"initialisation, split and augmentation seed (default: {d['seed']})")
    t.add_argument("--arch", dest="architecture", choices=["fast", "paper", "tiny"], default=d["architecture"],
                   help=f"fast: the small half-scale network; paper: AlexNet conv1-5 + the paper's head; tiny: for quick "
                        f"checks (default: {d['architecture']})")
    t.add_argument("--batch-size", type=int, default=d["batch_size"], metavar="N", help=f"default: {d['batch_size']} (the paper's)")
    t.add_argument("--lr", type=float, default=d["lr"], metavar="LR",
                   help="a constant rate (default: the paper's 1e-4 + 9e-4 exp(-step/1000))")
    t.add_argument("--patience", type=int, default=d["patience"], metavar="N",
                   help=f"stop after N epochs without a lower val loss (default: {d['patience']})")
    t.add_argument("--no-augment", dest="augment", action="store_false", default=d["augment"],
                   help="no rotation/mirror augmentation")
    t.add_argument("--class-weight", choices=["none", "balanced"], default=d["class_weight"],
                   help=f"balanced: successes and failures weigh half the loss each (default: {d['class_weight']}, the paper's)")
    t.add_argument("--alexnet", dest="alexnet_weights", metavar="FILE", default=d["alexnet_weights"],
                   help="torchvision AlexNet weights for --arch paper (frozen)")
    t.add_argument("--threads", type=int, default=d["threads"], metavar="N", help="torch threads (default: all cores)")
    t.add_argument("--no-progress", dest="progress", action="store_false", default=d["progress"],
                   help="no progress bar (one line per epoch only)")
    t.add_argument("--nproc", type=int, default=d["nproc"], metavar="N", help="N processes on this host, DDP over gloo "
                   f"(nccl with cuda, one GPU each; default: {d['nproc']}; several hosts: torchrun, see docs/learning.md)")
    t.add_argument("--device", choices=["auto", "cpu", "cuda"], default=d["device"],
                   help=f"where the network trains: auto (cuda when torch sees a GPU), cpu or cuda (default: {d['device']})")
    t.set_defaults(train_parser=t)   # its defaults decide what the sidecar's command line names


#: the train options the parser gives the job, under TrainRequest's names
_TRAIN_OPTIONS = ("val_split", "epochs", "seed", "architecture", "batch_size", "lr", "patience", "augment",
                  "alexnet_weights", "threads", "class_weight", "nproc", "device", "progress")


def _train(args: argparse.Namespace) -> int:
    from controller.jobs import logs
    from controller.jobs.train import train_job

    logs.configure("auto", "warning")   # the options are checked in one place: controller/jobs/train._check
    train_job(args.data, args.out, command=_command_line(args), **{k: getattr(args, k) for k in _TRAIN_OPTIONS})
    return 0


def _command_line(args: argparse.Namespace) -> str:
    """The train command as the sidecar records it: every option that changes the training and
    differs from the parser's own default, in the parser's order, paths portable
    (controller.jobs.train.portable_path)."""
    import shlex

    from controller.jobs.train import portable_path
    from policies.fcn.data import parse_data_arg

    words = ["graspcell", "train"]
    for action in args.train_parser._actions:
        value = getattr(args, action.dest, None)
        if not action.option_strings or action.dest in ("help", "progress") or value == action.default:
            continue
        flag = action.option_strings[0]
        if action.dest == "data":
            for spec in value:
                path, _ = parse_data_arg(spec)
                fraction = "" if path == Path(spec) else ":" + spec.rpartition(":")[2]
                words += [flag, portable_path(path) + fraction]
        elif action.nargs == 0:   # a store_true flag that is set
            words.append(flag)
        else:
            words += [flag, portable_path(value) if action.dest in ("out", "alexnet_weights") else str(value)]
    return " ".join(shlex.quote(w) for w in words)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
