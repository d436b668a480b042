"""The `learn` verb: interactive learning round after round (controller/jobs/learn.py). Its options
are read off `LearnPlan`'s fields (name, type, default, help), so each is written once."""

from __future__ import annotations

import argparse
import dataclasses
import typing

from controller.cli.options import config_options, resolve_config


def add_parser(sub) -> None:
    from controller.jobs.learn import LearnPlan

    p = sub.add_parser("learn", help="interactive learning: collect with the best model, train on all, "
                                     "evaluate, promote when better; resumable")
    config_options(p)
    hints = typing.get_type_hints(LearnPlan)
    for f in dataclasses.fields(LearnPlan):
        meta = dict(f.metadata)
        flag = "--" + meta.pop("flag", f.name).replace("_", "-")
        hint = hints[f.name]
        kind = typing.get_args(hint)[0] if typing.get_origin(hint) is tuple else hint
        default = f.default if f.default is not dataclasses.MISSING else None
        nargs = "+" if typing.get_origin(hint) is tuple and f.name != "data" else None
        action = "append" if f.name == "data" else None
        text = meta.pop("help") + ("" if default in (None, ()) else f" (default: {_shown(default)})")
        kwargs = {"type": kind, "dest": f.name, "help": text, "required": meta.pop("required", False), **meta}
        if action:
            kwargs["action"] = action
        elif nargs:
            kwargs["nargs"] = nargs
        p.add_argument(flag, **kwargs)
    p.add_argument("--out", required=True, metavar="DIR", help="datasets, models, evaluations, steps.json, report.md")
    p.add_argument("--resume", action="store_true", help="continue the run in --out where it stopped")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (one line per step only)")


def _shown(value) -> str:
    return " ".join(map(str, value)) if isinstance(value, tuple) else str(value)


def dispatch(args: argparse.Namespace) -> int:
    import dataclasses as dc

    from controller.jobs.learn import LearnPlan, learn

    cfg = resolve_config(args, {})
    if args.log_level is None:
        # the steps' own info lines (every attempt of every evaluation) would bury the progress bars,
        # as for `reproduce`: warnings and errors still show; --log-level info brings them back
        from controller.jobs import logs

        logs.configure(args.log_format or cfg.log.format, "warning")
    given = {f.name: getattr(args, f.name) for f in dc.fields(LearnPlan) if getattr(args, f.name) is not None}
    for name in ("data", "selection_seeds"):
        if name in given:
            given[name] = tuple(given[name])
    learn(cfg, LearnPlan(**given), args.out, resume=args.resume, progress=not args.no_progress)
    return 0
