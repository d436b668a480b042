"""Hostile probe (issues 13 and 26) on the scripted world: kill -9 of collection and of the daemon,
`seq` gaps on the status streams over a long run, malformed bus commands to a live cell, hostile files
in a dataset, concurrent writers, a full disk, numbers from outside, and rogue publishers.

    .venv/bin/python benchmarks/hostile.py [--seed 0] [--quick]
        [--parts collect daemon seq commands files writers disk numbers rogue commanders]

1. collect: `graspcell collect` (config/scripted.toml, paced to <= ~250 attempts/s, a shard every 20
   attempts) killed with SIGKILL at seeded random moments, each kill followed by `--resume`; after each
   kill the dataset must validate, and every attempt it held must survive unchanged; at the end one
   `--resume` to the target, `graspcell dataset validate`, and exact counts (ids 0..target-1, once each).
2. daemon: `graspcell run --forever --out DIR --set bus.enabled=true` killed with SIGKILL at seeded random
   moments and started again into the same DIR, as a supervisor would; after each kill DIR/attempts.jsonl
   must parse line by line (a torn last line at most, which the reader skips) and hold every attempt the
   cell announced on the bus before the kill (the journal listener runs before the bus publisher); at
   the end every killed run's attempts must still be in DIR.
3. seq: a Zenoh client (loopback, scouting off) on a scripted daemon's status streams for a fixed time:
   messages and gaps in `seq` per key; the daemon's RSS.
4. commands: malformed commands (benchmarks/hostile_commands.py, seeded) to a live scripted cell, one
   query each: replies by kind and error class, no-replies, and whether the cell kept cycling; its RSS.

5. files (benchmarks/hostile_files.py): a journal row with id 2^63-1, one with a changed byte, rows a
   shard holds (identical and different); journal.jsonl, info.json or a shard as a directory, a FIFO,
   /dev/zero, or 65 MiB; a crop whose PNG claims 20000 x 20000 pixels: info, validate, train and
   collect --resume on each, with a time bound (a hang), RSS, tracebacks and what was kept aside.
6. writers: two `collect --resume` into one dataset at once, two `run --forever --out DIR` at once,
   a symlink in place of each file run writes.
7. disk: `run --forever --out` and `collect` on a full disk (a 256 KiB tmpfs when it can be mounted,
   as root; else RLIMIT_FSIZE in the child, said so in the results), then validate what was kept.
8. numbers: non-finite, huge and negative values for config keys through `config validate` and `run`
   (they must agree), and non-finite numbers in a dataset's rows.
9. rogue (benchmarks/hostile_rogue.py): a rogue Zenoh peer publishing malformed status messages on a
   live cell's bus, a `watch --format json` and a dashboard reading it; then clients resetting early;
   then malformed dataset-attempt messages on a `collect --workers 1` recorder's key.
10. commanders (benchmarks/hostile_commanders.py; issue 26 item 19): a cell on tls/ with `[bus] commanders`
   gets commands from certificates with two CNs (operator first, visitor first, both in one RDN),
   unsigned, tampered, replayed, stale, expired, of another CA and signed for another cell: each must be
   refused with its reason (or dropped by Zenoh's ACL), the cell still cycling, the operator's stop taken.
   A few seconds; `--parts commanders --results benchmarks/results/hostile_commanders.json` runs it alone.

Deterministic given --seed: the kill moments and the payloads (the timings they land on are the
machine's). Full size about 7 minutes on 2 busy cores (issue 26's parts included). Writes
benchmarks/results/hostile.json (hostile_quick.json with --quick; or --results) and prints a table.
"""

from __future__ import annotations

import argparse
import platform
import random
import sys
import tempfile
import time
from pathlib import Path

from support import ROOT, write_json  # noqa: E402

from hostile_bus import probe_commands, probe_seq  # noqa: E402
from hostile_commanders import probe_commanders  # noqa: E402
from hostile_files import probe_disk, probe_files, probe_numbers, probe_writers  # noqa: E402
from hostile_kills import probe_collect, probe_daemon  # noqa: E402
from hostile_rogue import probe_rogue  # noqa: E402

SIZES = {   # full, quick
    "collect_kills": (30, 5), "collect_target": (4000, 800), "daemon_kills": (20, 4),
    "seq_s": (90.0, 10.0), "commands": (1000, 200), "rogue": (2000, 300), "resets": (500, 100),
}
PARTS = ("collect", "daemon", "seq", "commands", "files", "writers", "disk", "numbers", "rogue", "commanders")


def _collect_row(c: dict) -> str:
    return (f"{c['kills']} kills ({c['kills_during_startup']} in start-up, {c['kills_mid_write']} mid-write), "
            f"{c['validated_after_each_kill']} validated after the kill; final {c['info_counts']['attempts']}/"
            f"{c['target']} attempts, {c['rows_in_shards']} rows in {c['info_counts']['shards']} shards, "
            f"lost {c['lost_count']}, doubled {c['doubled_count']}")


def _daemon_row(d: dict) -> str:
    return (f"{d['kills']} kills; {d['attempts_announced']} attempts announced on the bus, "
            f"{d['announced_not_in_journal']} missing from attempts.jsonl ({d['attempts_in_journals']} kept); "
            f"{d['torn_last_lines']} torn last lines, {d['broken_lines']} broken lines; restarts into the same "
            f"DIR: {d['runs_kept_at_end']} of {d['runs_with_attempts']} killed runs' files kept")


def _seq_row(s: dict) -> str:
    return (f"{s['messages']} messages in {s['duration_s']:g} s on {len(s['keys'])} keys: {s['gaps']} gaps, "
            f"{s['repeated_or_reordered']} repeats/reorders; daemon RSS {s['rss_after_tenth_mib']} -> "
            f"{s['rss_end_mib']} MiB ({s['rss_growth_pct']:+}%)")


def _commands_row(m: dict) -> str:
    classes = ", ".join(f"{k} {v}" for k, v in m["by_class"].items())
    return (f"{m['commands']} in {m['wall_s']:g} s: {classes}; accepted {len(m['accepted'])}, no reply "
            f"{m['no_reply']}; attempts on the bus during them {m['attempts_seen_before']} -> "
            f"{m['attempts_seen_after']}; RSS {m['rss_before_mib']} -> {m['rss_after_mib']} MiB "
            f"({m['rss_idle_after_mib']} after as long idle)")


def _cases_row(c: dict) -> str:
    return (f"{c['ok_cases']}/{c['cases']} cases ok; {c['tracebacks']} tracebacks, {c['hangs']} hangs "
            f"(bound 30 s), {c['not_one_line']} errors not in one line; slowest {c['max_wall_s']} s, peak RSS "
            f"{c['max_peak_rss_mib']} MiB" + (f"; {c['how']}" if "how" in c else "")
            + (f"; failed: {', '.join(c['failed'])}" if c["failed"] else ""))


def _rogue_row(r: dict) -> str:
    w, d = r["watch"], r["dashboard"]
    return (f"{r['rogue_messages']} rogue messages ({len(r['by_kind'])} kinds); watch rc {w['rc']}, "
            f"{w['live_cell_lines']} live-cell lines, {w['printed_refused_by_the_contract']} refused ones printed, "
            f"{w['tracebacks']} tracebacks; dashboard {d['polls'] - d['failed_polls']}/{d['polls']} polls answered, "
            f"{d['resets']} resets, {d['tracebacks']} tracebacks, rc {d['rc_after_sigterm']} after SIGTERM; fleet "
            f"recorder: {r['fleet']['rogue_messages']} rogue rows, {r['fleet']['rogue_rows_written']} written, "
            f"collect rc {r['fleet']['collect_rc']}, {r['fleet']['attempts']}/{r['fleet']['target']} attempts")


def _commanders_row(c: dict) -> str:
    failed = [r["case"] for r in c["cases"] if not r["ok"]]
    return (f"{len(c['cases'])} cases: {c['refused_with_reason']} refused with their reason, {c['dropped_by_acl']} "
            f"dropped by the ACL, accepted {len(c['accepted'])}; attempts {c['attempt_before_after'][0]} -> "
            f"{c['attempt_before_after'][1]}; operator's stop {'taken' if c['operator_stop_ok'] else 'NOT taken'}, "
            f"rc {c['cell_rc']}" + (f"; failed: {', '.join(failed)}" if failed else ""))


ROWS = {"collect": ("collect kill -9", _collect_row), "daemon": ("daemon kill -9", _daemon_row),
        "seq": ("seq gaps", _seq_row), "commands": ("malformed commands", _commands_row),
        "files": ("hostile files", _cases_row), "writers": ("concurrent writers", _cases_row),
        "disk": ("full disk", _cases_row), "numbers": ("numbers from outside", _cases_row),
        "rogue": ("rogue publishers", _rogue_row), "commanders": ("commanders that are not", _commanders_row)}


def _table(doc: dict) -> str:
    lines = ["| part | figure | ok |", "|---|---|---|"]
    for part, (title, row) in ROWS.items():
        if part in doc:
            lines.append(f"| {title} | {row(doc[part])} | {doc[part]['ok']} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="small sizes: about a minute")
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    ap.add_argument("--work", type=Path, default=None, help="keep the datasets, runs and logs here (default: a temporary directory)")
    ap.add_argument("--results", type=Path, default=None,
                    help="default benchmarks/results/hostile.json (hostile_quick.json with --quick)")
    for name, (full, _quick) in SIZES.items():
        ap.add_argument(f"--{name.replace('_', '-')}", type=type(full), default=None, help=f"default {full}")
    args = ap.parse_args()
    args.results = args.results or ROOT / "benchmarks" / "results" / f"hostile{'_quick' if args.quick else ''}.json"
    size = {k: getattr(args, k) if getattr(args, k) is not None else v[1 if args.quick else 0] for k, v in SIZES.items()}
    doc = {"benchmark": "hostile", "command": "python benchmarks/hostile.py " + " ".join(sys.argv[1:]),
           "python": platform.python_version(), "seed": args.seed, "sizes": size}
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="hostile-") as tmp:
        work = (args.work or Path(tmp)).resolve()
        work.mkdir(parents=True, exist_ok=True)
        # one generator per part, so each part's plan depends on the seed alone
        rng = {p: random.Random(f"{args.seed}/{p}") for p in PARTS}
        if "collect" in args.parts:
            doc["collect"] = probe_collect(work, rng["collect"], size["collect_kills"], size["collect_target"])
        if "daemon" in args.parts:
            doc["daemon"] = probe_daemon(work, rng["daemon"], size["daemon_kills"])
        if "seq" in args.parts:
            doc["seq"] = probe_seq(work, size["seq_s"])
        if "commands" in args.parts:
            doc["commands"] = probe_commands(work, rng["commands"], size["commands"])
        if "files" in args.parts:
            doc["files"] = probe_files(work)
        if "writers" in args.parts:
            doc["writers"] = probe_writers(work)
        if "disk" in args.parts:
            doc["disk"] = probe_disk(work)
        if "numbers" in args.parts:
            doc["numbers"] = probe_numbers(work)
        if "rogue" in args.parts:
            doc["rogue"] = probe_rogue(work, rng["rogue"], size["rogue"], size["resets"])
        if "commanders" in args.parts:
            doc["commanders"] = probe_commanders(work)
    doc["wall_s"] = round(time.monotonic() - t0, 1)
    doc["ok"] = all(doc[p]["ok"] for p in args.parts)
    write_json(args.results, doc, default=str)
    print(_table(doc))
    print(f"hostile: {'ok' if doc['ok'] else 'FOUND SOMETHING'} in {doc['wall_s']} s; {args.results}")


if __name__ == "__main__":
    main()
