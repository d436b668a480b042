"""The `graspcell` command: thin verbs over the jobs.

    graspcell run --trials 1 --out runs/first
    graspcell config show config/default.toml --set policy.type=heuristic
    graspcell diagram --out docs/pick_cycle.svg

Exit status: 0 done, 2 bad input (one line on stderr naming what is wrong), 1 a failure while running.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from controller.errors import GraspcellError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: {message}; see `{self.prog} --help`\n")


def _config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="F", help="config file (default: config/default.toml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, e.g. --set task.attempts=20 (repeatable)")
    parser.add_argument("--log-format", choices=["auto", "console", "json"], help="log format (default: [log] format)")
    parser.add_argument("--log-level", choices=["debug", "info", "warning", "error"])


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="graspcell", description="A learning-based robotic picking cell, driven as a state machine.")
    sub = p.add_subparsers(dest="verb", required=True, parser_class=_Parser, metavar="VERB")

    run = sub.add_parser("run", help="the clutter-removal daemon")
    _config_options(run)
    run.add_argument("--trials", type=int, metavar="N", help="trials to run (default: [task] trials)")
    run.add_argument("--forever", action="store_true", help="start a new trial (new scene) after each one")
    run.add_argument("--objects", metavar="SET", help="shorthand for --set task.objects=SET")
    run.add_argument("--attempts", type=int, metavar="N", help="shorthand for --set task.attempts=N")
    run.add_argument("--out", metavar="DIR", help="write DIR/results.json and DIR/results.md")

    config = sub.add_parser("config", help="print the resolved config, or check it")
    config.add_argument("action", choices=["show", "validate"])
    config.add_argument("file", nargs="?", metavar="F", help="config file (default: config/default.toml)")
    config.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    diagram = sub.add_parser("diagram", help="draw the pick-cycle state machine")
    diagram.add_argument("--out", required=True, metavar="FILE", help=".svg/.png (Graphviz), .dot or .mmd")
    _eval_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except GraspcellError as exc:
        print(f"graspcell {args.verb}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"graspcell {args.verb}: interrupted", file=sys.stderr)
        return 130


def _dispatch(args: argparse.Namespace) -> int:
    if args.verb == "config":
        from controller.config import load_config

        cfg = load_config(args.file, args.overrides)
        if args.action == "show":
            sys.stdout.write(cfg.to_toml())
        else:
            print(f"{cfg.source}: ok")
        return 0
    if args.verb == "diagram":
        from controller.diagram import draw

        path = draw(args.out)
        print(path)
        return 0
    if args.verb == "run":
        return _run(args)
    if args.verb == "eval":
        return _eval(args)
    raise AssertionError(args.verb)


def _load(args: argparse.Namespace, shorthands: dict[str, object]):
    from controller import logs
    from controller.config import load_config

    overrides = list(args.overrides)
    for key, value in shorthands.items():
        if value is not None:
            overrides.append(f"{key}={value}" if not isinstance(value, str) else f"{key}={value}")
    cfg = load_config(args.config, overrides)
    logs.configure(args.log_format or cfg.log.format, args.log_level or cfg.log.level)
    return cfg


def _run(args: argparse.Namespace) -> int:
    from controller.errors import BadInput
    from controller.jobs.run import run_job

    if args.trials is not None and args.trials < 1:
        raise BadInput(f"--trials {args.trials}: must be at least 1")
    cfg = _load(args, {"task.objects": args.objects, "task.attempts": args.attempts})
    run_job(cfg, trials=args.trials, forever=args.forever, out=args.out)
    return 0


# eval: each protocol's shorthand flags, their config keys and the paper's values (used unless a flag
# or a --set of that key says otherwise)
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
        _config_options(k)
        k.add_argument("--objects", metavar="SET", help="shorthand for --set task.objects=SET")
        for flag, key, paper in _EVAL_FLAGS[kind]:
            k.add_argument("--" + flag.replace("_", "-"), dest=flag, type=int, metavar="N",
                           help=f"shorthand for --set {key}=N (default: the paper's {paper})")
        k.add_argument("--seeds", type=int, nargs="+", metavar="S", help="one repetition per seed (default: [cell] seed)")
        k.add_argument("--out", required=True, metavar="DIR", help="write DIR/results.json, results.md and a PNG plot")


def _eval(args: argparse.Namespace) -> int:
    from controller.errors import BadInput
    from controller.jobs.eval import eval_clutter, eval_single

    given = {text.partition("=")[0].strip() for text in args.overrides}
    shorthands: dict[str, object] = {"task.objects": args.objects}
    for flag, key, paper in _EVAL_FLAGS[args.kind]:
        value = getattr(args, flag)
        if value is not None and value < 1:
            raise BadInput(f"--{flag.replace('_', '-')} {value}: must be at least 1")
        shorthands[key] = value if value is not None or key in given else paper
    cfg = _load(args, shorthands)
    job = eval_single if args.kind == "single" else eval_clutter
    job(cfg, out=args.out, seeds=args.seeds)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
