"""The figures (defined in docs/eval.md#metrics): success rate with its Wilson interval, t_c, t_e, MPPH, declutter rate."""

from __future__ import annotations

from typing import Any, Iterable, Mapping

from adapters.core.stats import wilson


def mpph(successes: int, total_time_s: float) -> float:
    """Mean picks per hour: 3600 x successes / sum(t_c + t_e) over all attempts, pushes included.
    (The paper's table used 6400.)"""
    return 3600.0 * successes / total_time_s if total_time_s > 0 else 0.0


class Tally:
    """Running sums over attempts, so a summary after each attempt costs the same at any count. Fed
    by the cycle's `Attempt` and `PushAttempt` values (`add`) or by attempt records read back from
    JSON (`add_record`; a record with `kind: "push"` is a push). Pushes are counted apart: success
    rate and the means are over grasp attempts; MPPH divides by the time of both."""

    def __init__(self, records: Iterable[Mapping[str, Any]] = ()):
        self.n = self.k = 0
        self.t_c = self.t_e = 0.0
        self.outcomes: dict[str, int] = {}
        self.pushes = 0
        self.push_time = 0.0
        self.push_outcomes: dict[str, int] = {}
        for r in records:
            self.add_record(r)

    def add(self, attempt: Any) -> None:
        """An `Attempt` or a `PushAttempt` (controller/cycle/records.py)."""
        if attempt.kind == "push":
            self._count_push(attempt.outcome.value, attempt.t_c_s, attempt.t_e_s)
        else:
            self._count(attempt.success, attempt.outcome.value, attempt.t_c_s, attempt.t_e_s)

    def add_record(self, record: Mapping[str, Any]) -> None:
        """An attempt record (`graspcell.attempt/1` fields)."""
        if record.get("kind") == "push":
            self._count_push(record["outcome"], record["t_c_s"], record["t_e_s"])
        else:
            self._count(bool(record["success"]), record["outcome"], record["t_c_s"], record["t_e_s"])

    def _count_push(self, outcome: str, t_c_s: float | None, t_e_s: float | None) -> None:
        self.pushes += 1
        self.push_time += (t_c_s or 0.0) + (t_e_s or 0.0)
        self.push_outcomes[outcome] = self.push_outcomes.get(outcome, 0) + 1

    def _count(self, success: bool, outcome: str, t_c_s: float, t_e_s: float) -> None:
        self.n += 1
        self.k += success
        self.t_c += t_c_s
        self.t_e += t_e_s
        self.outcomes[outcome] = self.outcomes.get(outcome, 0) + 1

    def totals(self, placed: int | None = None, removed: int | None = None) -> dict[str, Any]:
        out = _totals(self.n, self.k, self.t_c, self.t_e, dict(self.outcomes), placed, removed, self.push_time)
        out["pushes"] = self.pushes
        out["push_outcomes"] = dict(self.push_outcomes)
        return out


def bin_clear_figures(cleared: int, trials: int) -> dict[str, Any]:
    """The trials that ended `bin_clear`: their count, share and the share's Wilson interval."""
    return {"trials_bin_clear": cleared, "bin_clear_rate": cleared / trials if trials else 0.0,
            "bin_clear_rate_ci95": list(wilson(cleared, trials))}


def totals(records: Iterable[Mapping[str, Any]], placed: int | None = None, removed: int | None = None) -> dict[str, Any]:
    """Totals over attempt records (dicts with `success`, `outcome`, `t_c_s`, `t_e_s`)."""
    return Tally(records).totals(placed, removed)


def _totals(n: int, k: int, t_c: float, t_e: float, outcomes: dict[str, int],
            placed: int | None, removed: int | None, push_time: float = 0.0) -> dict[str, Any]:
    lo, hi = wilson(k, n)
    out: dict[str, Any] = {
        "attempts": n,
        "successes": k,
        "failures": n - k,
        "success_rate": k / n if n else 0.0,
        "success_rate_ci95": [lo, hi],
        "mean_t_c_s": t_c / n if n else 0.0,
        "mean_t_e_s": t_e / n if n else 0.0,
        "mpph": mpph(k, t_c + t_e + push_time),
        "outcomes": outcomes,
    }
    if placed is not None:
        out["objects_placed"] = placed
        out["objects_removed"] = removed or 0
        out["declutter_rate"] = (removed or 0) / placed if placed else 0.0
    return out
