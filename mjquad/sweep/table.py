"""The sweep's table: one row per run, in Parquet (pyarrow), written as the runs finish.

Layout of a sweep directory::

    DIR/sweep.json          the swept keys and their column types (a resumed sweep must match)
    DIR/parts/*.parquet     one small file per finished batch of runs, each renamed into place
    DIR/runs.parquet        every row, compacted from the parts when the sweep ends
    DIR/runs/<hash16>/      each run's result directory (``--keep-trajectories``)

Every file is written to a temporary name and renamed (``os.replace``), so a reader, or a sweep
interrupted at any instant, sees whole files only. Rows are keyed by the scenario hash: reading
the table drops a repeated hash (a batch counted twice after a crash between a compaction and
the removal of its parts), and a resumed sweep skips every hash it finds.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from mjquad.core.errors import ConfigError

TABLE = "runs.parquet"
PARTS = "parts"
META = "sweep.json"
SCHEMA_TAG = "mjquad.sweep/1"
_TYPES = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string(), "json": pa.string()}
# The measured columns after the swept keys: name -> type (summary keys of mjquad.core.result.Result).
RESULT_COLUMNS = {
    "status": pa.string(),  # completed, diverged, or error (the run raised: see error)
    "t_c": pa.float64(),  # consensus time [s] (null: never settled below the cutoff)
    "l2_norm": pa.float64(),  # sqrt(int e_c^2 dt) [m s^0.5]
    "final_error": pa.float64(),  # e_c at the last finite sample [m]
    "max_tilt_deg": pa.float64(),  # peak roll/pitch of any vehicle [deg]
    "min_separation": pa.float64(),  # smallest distance between two vehicles [m]
    "status_time": pa.float64(),  # when a run diverged [s]
    "sim_time": pa.float64(),  # simulated time reached [s]
    "wall_time": pa.float64(),  # seconds the run took on its worker
    "seed": pa.int64(),
    "scenario_hash": pa.string(),  # sha256 of the resolved scenario (mjquad.sweep.grid.scenario_hash)
    "error": pa.string(),  # the exception of a run that raised, one line (null otherwise)
}
DETERMINISTIC = tuple(c for c in RESULT_COLUMNS if c != "wall_time")  # equal bit for bit on any executor


def schema(kinds: dict[str, str]) -> pa.Schema:
    """``index`` (the point's place in the grid), the swept keys, then :data:`RESULT_COLUMNS` (a
    swept ``seed`` is the key's column)."""
    rest = [(k, t) for k, t in RESULT_COLUMNS.items() if k not in kinds]
    return pa.schema([("index", pa.int64()), *[(k, _TYPES[v]) for k, v in kinds.items()], *rest])


def _write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


class SweepTable:
    """The table of one sweep directory: prepare, append finished rows, read, compact."""

    def __init__(self, out_dir: str | Path, kinds: dict[str, str]):
        self.dir = Path(out_dir)
        self.kinds = dict(kinds)
        self.schema = schema(self.kinds)

    def prepare(self, base_label: str) -> None:
        """Create the folders; refuse a directory holding a sweep of other keys (one line)."""
        (self.dir / PARTS).mkdir(parents=True, exist_ok=True)
        meta_path = self.dir / META
        meta = {"schema": SCHEMA_TAG, "base": base_label, "columns": self.kinds}
        if meta_path.exists():
            try:
                old = json.loads(meta_path.read_text())
            except (OSError, ValueError):
                raise ConfigError(f"--out {str(self.dir)!r}: {META} is unreadable; choose a new directory") from None
            if old.get("columns") != self.kinds:
                raise ConfigError(f"--out {str(self.dir)!r}: holds a sweep of keys {old.get('columns')}; this one sweeps "
                                  f"{self.kinds} (choose another directory to keep both)")
            return
        tmp = meta_path.with_name(f".{META}.tmp")
        tmp.write_text(json.dumps(meta, indent=1) + "\n")
        os.replace(tmp, meta_path)

    def append(self, rows: list[dict]) -> Path:
        """Write ``rows`` as one new part (a whole file or none)."""
        table = pa.Table.from_pylist(rows, schema=self.schema)
        path = self.dir / PARTS / f"part-{uuid.uuid4().hex}.parquet"
        _write_atomic(table, path)
        return path

    def _files(self) -> list[Path]:
        main = self.dir / TABLE
        return ([main] if main.exists() else []) + sorted((self.dir / PARTS).glob("part-*.parquet"))

    def read(self) -> pa.Table:
        """Every row found (the compacted table and the parts), a repeated hash once, by index."""
        tables = [pq.read_table(f, schema=self.schema) for f in self._files()]
        if not tables:
            return self.schema.empty_table()
        t = pa.concat_tables(tables)
        keep, seen = [], set()
        for i, h in enumerate(t.column("scenario_hash").to_pylist()):
            if h not in seen:
                seen.add(h)
                keep.append(i)
        t = t.take(keep) if len(keep) < t.num_rows else t
        return t.sort_by("index")

    def done_hashes(self) -> set[str]:
        """The scenario hashes of every recorded run (a resumed sweep skips them)."""
        out: set[str] = set()
        for f in self._files():
            out.update(pq.read_table(f, columns=["scenario_hash"]).column(0).to_pylist())
        return out

    def compact(self) -> Path:
        """Fold the parts into ``runs.parquet`` (renamed into place), then remove them."""
        parts = sorted((self.dir / PARTS).glob("part-*.parquet"))
        main = self.dir / TABLE
        if parts or not main.exists():
            _write_atomic(self.read(), main)
        for p in parts:  # after the rename: a crash here leaves rows twice, which read() drops
            p.unlink(missing_ok=True)
        return main


def is_sweep_dir(path: Path) -> bool:
    """An earlier sweep's directory (``--out`` may be reused: the sweep resumes there)."""
    try:
        return json.loads((Path(path) / META).read_text()).get("schema") == SCHEMA_TAG
    except (OSError, ValueError, AttributeError):
        return False
