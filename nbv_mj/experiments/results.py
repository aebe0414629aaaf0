"""The JSONL results file: one line per finished trial, appended atomically, safe to resume.

Each line is written with a single ``write`` of the whole line followed by ``flush`` and
``fsync``, so a kill leaves at most a torn last line, which :func:`read_results` drops and
the next run overwrites. The first line of every file is a header with the run's config, so
a resume with a different config is refused, and with the versions of the software that
decides the outcomes (physics, kernels, network), so a resume under other versions warns.
"""

from __future__ import annotations

import json
import os
import platform
import warnings
from importlib import metadata
from pathlib import Path

from nbv_mj.errors import InputError

HEADER_KEY = "nbv_mj_results"
FORMAT_VERSION = 1
# The distributions whose version can change a trial's outcome or timing.
RECORDED_DISTRIBUTIONS = ("nbv_mj", "mujoco", "warp-lang", "torch", "numpy", "mink", "ruckig")


def software_versions() -> dict[str, str]:
    """Python's and the recorded distributions' versions (``"not installed"`` where absent)."""
    versions = {"python": platform.python_version()}
    for name in RECORDED_DISTRIBUTIONS:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def read_results(path: Path) -> tuple[dict | None, list[dict]]:
    """(header, trial records) of a results file; a torn last line is ignored."""
    if not path.exists():
        return None, []
    header, records = None, []
    lines = path.read_text().split("\n")
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if i >= len(lines) - 2:  # the torn line of a killed run
                break
            raise InputError(f"{path}: line {i + 1} is not valid JSON; the file is corrupt") from None
        if HEADER_KEY in row:
            header = row
        else:
            records.append(row)
    return header, records


class ResultsWriter:
    """Append trial records to ``path`` after checking the file belongs to the same run config."""

    def __init__(self, path: Path, run_config: dict, force: bool = False) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header, records = read_results(self.path)
        self.done = {int(r["trial"]) for r in records}
        run_config = json.loads(json.dumps(run_config))  # compare as stored (tuples become lists)
        software = software_versions()
        wanted = {HEADER_KEY: FORMAT_VERSION, "run": run_config, "software": software}
        if header is not None and header.get("run") != run_config and not force:
            raise InputError(f"{self.path} holds results of a different run config; "
                             "use another --out file, or --force to append anyway")
        recorded = header.get("software") if header is not None else None  # None: written before versions were kept
        if recorded is not None and recorded != software:
            changed = ", ".join(f"{k} {recorded.get(k, '?')} -> {v}" for k, v in software.items()
                                if recorded.get(k) != v)
            warnings.warn(f"{self.path} was started under other software versions ({changed}); the "
                          "trials added now may not match the earlier ones. Use another --out file "
                          "to keep one set of versions per file", stacklevel=2)
        self._truncate_torn_tail()
        if header is None:
            self._append(wanted)

    def _truncate_torn_tail(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            with open(self.path, "r+b") as f:
                f.truncate(keep)

    def _append(self, row: dict) -> None:
        line = (json.dumps(row, sort_keys=True) + "\n").encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)

    def write(self, record: dict) -> None:
        self._append(record)
        self.done.add(int(record["trial"]))
