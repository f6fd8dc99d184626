"""DIR/results.csv (one row per finished design, appended as each arrives), DIR/plans/KEY/ (its plan
folder) and DIR/results.parquet (a typed copy of the CSV when pyarrow is installed).

A row is appended only after its plan folder is complete (written under a temporary name, then
renamed), and each row is flushed to disk on its own: a sweep killed at any moment keeps every row
it wrote, and a row in the CSV always has its folder. A line cut short by a kill is dropped when the
file is opened again (that design is planned again). A row whose verification could not run on its
worker (``reason`` "verify unavailable: ...": no MuJoCo there) is not a finished design: a re-run plans
it again and its new row replaces the old one. Rows of designs the spec no longer has (its [plan], the
varies' values or the character changed) move to DIR/results-earlier.csv, so that results.csv holds this
spec's designs.
"""
from __future__ import annotations

import csv
import io
import math
import os
import shutil
from pathlib import Path

from gaitforge.sweep.errors import SweepResultsError

BOOL_COLUMNS = ("converged", "verified")
FLOAT_COLUMNS = ("solve_s", "cost_of_transport", "peak_torque_ratio", "peak_grf_bw", "mass_kg", "distance_m")
INT_COLUMNS = ("iterations",)
TEXT_COLUMNS = ("worker", "plan_dir", "design", "reason")


def format_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    return str(v)


def parse_row(row: dict, numeric_varies: set[str]) -> dict:
    """A CSV row (strings) with its values typed: booleans (blank = None), floats, ints, and the
    numeric vary columns as floats."""
    out = {}
    for k, v in row.items():
        if k in BOOL_COLUMNS:
            out[k] = None if v == "" else v == "true"
        elif k in FLOAT_COLUMNS or k in numeric_varies:
            out[k] = float(v) if v != "" else math.nan
        elif k in INT_COLUMNS:
            out[k] = int(v) if v != "" else 0
        else:
            out[k] = v
    return out


def check_header(out: str | Path, columns: list[str]) -> None:
    """Raise SweepResultsError when DIR/results.csv exists with other columns (another sweep's)."""
    path = Path(out) / "results.csv"
    if not path.is_file():
        return
    with open(path, newline="", encoding="utf-8") as f:
        header = next(csv.reader(f), None)
    if header is not None and header != list(columns):
        raise SweepResultsError(f"{path}: its columns ({', '.join(header)}) are another sweep's, "
                                f"this spec writes {', '.join(columns)}: use another --out")


RETRY_REASON = "verify unavailable:"   # a row verified on a worker without MuJoCo: planned again on a re-run


def finished(r: dict) -> bool:
    """Whether a results row is a finished design (not one to plan again)."""
    return not (r.get("reason") or "").startswith(RETRY_REASON)


def done_keys(out: str | Path) -> set[str]:
    """The designs DIR/results.csv holds finished (empty when there is none), read without opening the
    store."""
    path = Path(out) / "results.csv"
    if not path.is_file():
        return set()
    with open(path, newline="", encoding="utf-8") as f:
        return {r.get("design") for r in csv.DictReader(f) if None not in r.values() and finished(r)} - {None}


class ResultStore:
    """The output folder of one sweep. Holds an exclusive lock on DIR/.sweep.lock while open, so two
    sweeps cannot append to one results.csv."""

    def __init__(self, out: str | Path, columns: list[str]):
        import fcntl

        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        self.csv = self.out / "results.csv"
        self._lock = open(self.out / ".sweep.lock", "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            raise SweepResultsError(f"{self.out}: another sweep is writing to this folder") from None
        self._open_csv()
        self._unfinished = {r["design"] for r in self.rows() if not finished(r)}   # rows a run may replace

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()
        self._lock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _open_csv(self) -> None:
        if self.csv.exists() and self.csv.stat().st_size > 0:
            data = self.csv.read_bytes()
            if not data.endswith(b"\n"):          # a row cut short by a kill: not a finished design
                with open(self.csv, "r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)
            check_header(self.out, self.columns)
        new = not self.csv.exists() or self.csv.stat().st_size == 0
        self._f = open(self.csv, "a", newline="", encoding="utf-8")
        if new:
            self._write_line(self.columns)

    def _write_line(self, values: list[str]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        self._f.write(buf.getvalue())
        self._f.flush()
        os.fsync(self._f.fileno())

    def rows(self) -> list[dict]:
        """Every finished row, as strings by column."""
        with open(self.csv, newline="", encoding="utf-8") as f:
            return [r for r in csv.DictReader(f) if None not in r.values() and None not in r]

    def done_keys(self) -> set[str]:
        return {r["design"] for r in self.rows() if finished(r)}

    def set_aside(self, keep: set[str]) -> int:
        """Move every row whose design is not in ``keep`` to DIR/results-earlier.csv (appended; its
        plan folders stay); the number moved."""
        rows = self.rows()
        gone = [r for r in rows if r["design"] not in keep]
        if gone:
            earlier = self.out / "results-earlier.csv"
            self._write_rows(earlier, gone, "a", header=not earlier.exists() or earlier.stat().st_size == 0)
            self._rewrite([r for r in rows if r["design"] in keep])
        return len(gone)

    def _write_rows(self, path: Path, rows: list[dict], mode: str, header: bool) -> None:
        with open(path, mode, newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator="\n")
            if header:
                w.writerow(self.columns)
            w.writerows([[r.get(c, "") for c in self.columns] for r in rows])
            f.flush()
            os.fsync(f.fileno())

    def _rewrite(self, rows: list[dict]) -> None:
        """results.csv with just ``rows`` (written under a temporary name, then renamed)."""
        self._f.close()
        tmp = self.csv.with_name(self.csv.name + ".part")
        self._write_rows(tmp, rows, "w", header=True)
        tmp.replace(self.csv)
        self._f = open(self.csv, "a", newline="", encoding="utf-8")

    def add(self, key: str, row: dict, files) -> None:
        """Write a design's plan folder (``files``: (relative name, bytes)), then append its row."""
        final = self.out / row["plan_dir"]
        part = final.with_name(f".{final.name}.part")
        if part.exists():
            shutil.rmtree(part)
        for name, data in files:
            p = part / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        part.mkdir(parents=True, exist_ok=True)
        if final.exists():                     # an earlier run's folder whose row was never written
            shutil.rmtree(final)
        part.rename(final)
        if key in self._unfinished:             # a row planned again (its verification could not run)
            self._rewrite([r for r in self.rows() if r["design"] != key])
            self._unfinished.discard(key)
        self._write_line([format_value(row.get(c)) for c in self.columns])


def write_parquet(rows: list[dict], path: Path, columns: list[str], text_columns: set[str]) -> bool:
    """Typed rows to a Parquet file (written under a temporary name, then renamed): booleans (null when
    not checked), floats, ints, and strings for ``text_columns`` and the rest of the text columns. False
    when pyarrow is not installed."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False

    def typ(c):
        if c in BOOL_COLUMNS:
            return pa.bool_()
        if c in INT_COLUMNS:
            return pa.int64()
        if c in FLOAT_COLUMNS:
            return pa.float64()
        return pa.string() if c in text_columns or c in TEXT_COLUMNS else pa.float64()

    table = pa.Table.from_pylist(rows, schema=pa.schema([(c, typ(c)) for c in columns]))
    tmp = path.with_name(path.name + ".part")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return True
