"""A campaign's results tables: ``results.csv``, ``results.json`` and ``results.parquet``."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from ..errors import ArmcosimError
from ..filesystem.writes import replacing, write_text


def tables_written(rows: list[dict], out_dir: Path, identity: dict | None, progress) -> None:
    """The tables written, and what kept the Parquet one from it said."""
    if note := write_tables(rows, out_dir, identity):
        progress(note)


def write_tables(rows: list[dict], out_dir: Path, identity: dict | None = None) -> str | None:
    """results.csv, results.json and results.parquet, one row per run in task order; what kept
    the Parquet table from being written (no pyarrow), if anything."""
    from ..evaluation.export import write_results_parquet

    rows = sorted(rows, key=lambda r: r["index"])
    table = out_dir / "results.csv"
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with replacing(table) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) and math.isfinite(v) else v) for k, v in r.items()})
    write_text(out_dir / "results.json", json.dumps(rows, indent=1, default=str))
    try:
        write_results_parquet(rows, out_dir / "results.parquet",
                              {k: json.dumps(v, default=str) for k, v in (identity or {}).items() if k != "tasks"})
    except ArmcosimError as exc:  # no pyarrow here: the CSV and JSON tables hold the same rows
        (out_dir / "results.parquet").unlink(missing_ok=True)  # never an earlier campaign's
        return f"{out_dir / 'results.parquet'} not written: {exc}"
    return None
