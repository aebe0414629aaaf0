"""Small shared helpers for the bench scripts: timing medians, result records, table or JSON output.

A result is a dict with ``name``, either ``median_ms`` or ``value``, a ``unit``, and any context
(sizes, device, versions). ``emit`` prints them as a table, or with ``as_json`` one JSON object
per line, the format the foundation issue asks every bench script for.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Iterable
from typing import Any


def time_ms(fn: Callable[[], object], repeats: int, warmup: int = 3,
            sync: Callable[[], object] | None = None, cpu: list[float] | None = None) -> list[float]:
    """Wall-clock samples of ``fn()`` in milliseconds, after ``warmup`` untimed calls.

    ``sync`` (e.g. ``warp.synchronize``) runs after each call inside the timed region, so
    asynchronous GPU work is included. If ``cpu`` is a list, the process CPU time of each
    sample is appended to it: on a shared machine it is less disturbed by other jobs.
    """
    for _ in range(warmup):
        fn()
        if sync is not None:
            sync()
    samples = []
    for _ in range(max(1, repeats)):
        t, c = time.perf_counter(), time.process_time()
        fn()
        if sync is not None:
            sync()
        samples.append((time.perf_counter() - t) * 1e3)
        if cpu is not None:
            cpu.append((time.process_time() - c) * 1e3)
    return samples


def timing(name: str, samples: list[float], cpu: list[float] | None = None, **context: Any) -> dict[str, Any]:
    """A result from millisecond samples: their median, count and spread (min, max), and the
    median process CPU time when ``cpu`` samples are given."""
    result = {"name": name, "median_ms": statistics.median(samples), "unit": "ms", "samples": len(samples),
              "min_ms": min(samples), "max_ms": max(samples), **context}
    if cpu:
        result["cpu_median_ms"] = statistics.median(cpu)
    return result


def value(name: str, amount: float, unit: str, **context: Any) -> dict[str, Any]:
    """A result that is not a time (a ratio, a rate, a count)."""
    return {"name": name, "value": amount, "unit": unit, **context}


def machine() -> dict[str, Any]:
    """Context that makes numbers comparable: CPU model, cores, Python."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cpus": os.cpu_count(), "python": platform.python_version()}


def emit(results: Iterable[dict[str, Any]], as_json: bool, note_keys: tuple[str, ...] = ()) -> None:
    """Print ``results`` as a table (name, median or value, unit, notes) or as JSON lines."""
    results = list(results)
    if as_json:
        for r in results:
            print(json.dumps(r, default=str))
        return
    width = max([len(r["name"]) for r in results] + [9])
    print(f"{'benchmark':{width}s} {'result':>12s}  {'unit':6s} notes")
    for r in results:
        amount = r.get("median_ms", r.get("value"))
        text = f"{amount:12.4g}" if isinstance(amount, (int, float)) else f"{amount!s:>12s}"
        notes = ", ".join(f"{k}={r[k]:.4g}" if isinstance(r[k], float) else f"{k}={r[k]}"
                          for k in note_keys if k in r)
        print(f"{r['name']:{width}s} {text}  {r['unit']:6s} {notes}")
