"""What a worker runs: a batch of rows -> one result entry per row, errors included.

:func:`run_batch` is the task every executor ships; it reads only the :class:`Plan` it was
given (shipped once per worker) and the rows. A run that fails, for any reason, is an entry
with its one-line error; a batch that the compiled batch loop cannot take (a variant that
goes non-finite, any error) runs again one row at a time.
"""

from __future__ import annotations

import os
import time
from typing import Any

from rastflow.errors import RastflowError, reraise_interrupt
from rastflow.runs.plan import Plan, fast_model, reload_model, row_values


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, RastflowError):
        text = f"{exc.loc}: {exc.message}" if exc.loc is not None else exc.message
    else:
        text = f"{type(exc).__name__}: {exc}"
    return " ".join(str(text).split())


def _measure(plan: Plan, result, model) -> dict[str, float]:
    from rastflow.runs.metrics import evaluate

    return {m.name: float(evaluate(m, result, model)) for m in plan.metrics}


def _mcap_path(plan: Plan, index: int) -> str | None:
    if plan.mcap_dir is None:
        return None
    return os.path.join(plan.mcap_dir, f"run-{index:05d}.mcap")


def _run_row(plan: Plan, row) -> dict[str, Any]:
    from rastflow.api import simulate

    wall0 = time.perf_counter()
    out: dict[str, Any] = {"run": row.index, "seed": row.seed, "metrics": {}, "error": "",
                           "mcap": ""}
    save = _mcap_path(plan, row.index) if plan.save_mcap == "all" else None
    try:
        model = (fast_model(plan, row) if plan.fast and save is None
                 else reload_model(plan.diagram, plan.sets, plan.scenario, row))
        result = simulate(model, seed=row.seed, log_signals=plan.signals or None,
                          backend=plan.backend, out=_safe_out(save))
        if result.status is not None and result.status.state != "completed":
            raise RastflowError(result.status.reason or f"run {result.status.state}")
        out["metrics"] = _measure(plan, result, model)
        out["mcap"] = save or ""
        out["failed"] = False
    except RastflowError as exc:
        out.update(failed=True, error=_one_line(exc), metrics={})
        out["mcap"] = save if save and os.path.isfile(save) else ""
    except Exception as exc:  # noqa: BLE001 - a run's bug is its row, not the sweep's end
        reraise_interrupt(exc)
        out.update(failed=True, error=_one_line(exc), metrics={})
    if out["failed"] and plan.save_mcap == "failed":
        out["mcap"] = _record_failure(plan, row)
    out["wall_s"] = time.perf_counter() - wall0
    return out


def _safe_out(path: str | None) -> str | None:
    """Refuse to write a run file over anything that is not a regular file."""
    if path is not None and (os.path.islink(path) or (os.path.exists(path)
                                                      and not os.path.isfile(path))):
        raise RastflowError(f"{path}: exists and is not a regular file; not overwritten")
    return path


def _record_failure(plan: Plan, row) -> str:
    """Run a failed row again, by reload, into its MCAP file (partial up to the failure)."""
    from rastflow.api import simulate

    path = _mcap_path(plan, row.index)
    try:
        model = reload_model(plan.diagram, plan.sets, plan.scenario, row)
        simulate(model, seed=row.seed, log_signals=plan.signals or None,
                 backend=plan.backend, out=_safe_out(path))
    except Exception as exc:  # noqa: BLE001 - the failure is expected; its file is the point
        reraise_interrupt(exc)
    return path if path and os.path.isfile(path) else ""


def run_batch(plan: Plan, rows: list) -> list[dict[str, Any]]:
    """The task a worker runs: several rows, in the compiled batch loop where possible."""
    if plan.batch and plan.fast and len(rows) > 1 and plan.save_mcap != "all":
        try:
            entries = _run_compiled_batch(plan, rows)
        except Exception as exc:  # noqa: BLE001 - a variant went non-finite, or any error: one by one
            reraise_interrupt(exc)
            entries = None
        if entries is not None and all(not e["failed"] for e in entries):
            return entries
        if entries is not None:
            # a metric failed on one row: that row alone, as a single run would fail it
            # (and, with save: failed, keeps its MCAP)
            return [_run_row(plan, row) if e["failed"] else e
                    for row, e in zip(rows, entries, strict=True)]
    return [_run_row(plan, row) for row in rows]


def _run_compiled_batch(plan: Plan, rows: list) -> list[dict[str, Any]]:
    from rastflow.engine.batch import simulate_batch, variant_result

    wall0 = time.perf_counter()
    batch = simulate_batch(plan.model, [row_values(r) for r in rows],
                           log_signals=plan.signals or None, backend=plan.backend)
    share = (time.perf_counter() - wall0) / len(rows)
    out = []
    for i, row in enumerate(rows):
        t0 = time.perf_counter()
        entry = {"run": row.index, "seed": row.seed, "error": "", "mcap": "",
                 "failed": False}
        model = fast_model(plan, row)
        try:
            entry["metrics"] = _measure(plan, variant_result(batch, plan.model, i), model)
        except Exception as exc:  # noqa: BLE001 - the row's error, rerun alone above
            entry.update(failed=True, error=_one_line(exc), metrics={})
        entry["wall_s"] = share + time.perf_counter() - t0
        out.append(entry)
    return out


