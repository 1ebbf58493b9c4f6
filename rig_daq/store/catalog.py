"""SQL over every stored run, through DuckDB: a `runs` view (one row per run, `run.parquet`) and one
view per stream (`plc`, `thermocouples`, `loadcell`, `thermal`, `events`), each with `rig` and
`run_id`, over one or more stores or data folders (a run found in two of them is shown once), as
they stand when the catalog is opened.

The connection is locked down before any query of a user's: only the stores' folders are
readable (DuckDB's `allowed_directories`, then `enable_external_access = false`), extensions
neither install nor load, the configuration is locked, and a query must be one SELECT. A stream
row counts only when its run's row is in place (the folders the runs view shows), and no hidden
(half-copied) folder is read (the files are listed, not globbed), so a reader never sees a run
with some streams missing.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Any

import duckdb
import orjson
import pyarrow as pa

from rig_daq.schema import FILES

from .publish import run_folders
from .run_rows import run_rows
from .twins import _ARROW, RUN_ROW, RUN_SCHEMA, StoreError, twin_name

STREAMS = {name.removesuffix(".csv"): name for name in FILES}


class QueryError(ValueError):
    """A query refused or failed: the message says why (DuckDB's own words where it has them)."""


class AnswerTooLarge(QueryError):
    """The answer would be larger than its bound in bytes: page it, or ask for less."""


@dataclass(frozen=True)
class QueryLimits:
    """What one query may take: DuckDB's memory and threads, its spill folder (set explicitly, never
    in the working folder or a store) and the answer's size as JSON."""

    memory_mb: int | None = None
    threads: int | None = None
    temp_dir: str | None = None
    answer_bytes: int | None = None


@dataclass(frozen=True)
class Result:
    columns: list[str]
    rows: list[list[Any]]
    truncated: bool
    warnings: list[str] = field(default_factory=list)   # runs left out because a stored file of theirs is damaged


def _empty(file: str) -> pa.Table:
    if file == RUN_ROW:
        return RUN_SCHEMA.empty_table()
    columns = FILES[file.removesuffix(".parquet") + ".csv"].columns
    return pa.schema([("rig", pa.string()), ("run_id", pa.string()),
                      *((c.name, _ARROW[c.dtype]) for c in columns)]).empty_table()


def _sql_list(items: list[str]) -> str:
    return "[" + ", ".join("'" + i.replace("'", "''") + "'" for i in items) + "]"


class Catalog:
    """Read-only views over the stores ``roots``; ``query`` runs one SELECT of a user's. A run whose
    stored file DuckDB cannot read is left out and named in ``damaged`` (and each answer's warnings):
    it costs only its own run."""

    def __init__(self, roots: Sequence[str | Path], limits: QueryLimits | None = None) -> None:
        self.roots = [Path(r).resolve() for r in roots]
        for root in self.roots:
            if not root.is_dir():
                raise StoreError(f"the store {root} does not exist or is not a folder")
        self.limits = limits or QueryLimits()
        self.damaged: dict[Path, str] = {}
        # the runs with their run row in place as they stand now (a later one needs a new Catalog)
        self._folders = [f for root in self.roots for f in run_folders(root, RUN_ROW)]
        while not self._open():   # each damaged run found while the views are made is left out, then again
            pass

    def _open(self) -> bool:
        """The locked-down connection and the runs view; False when a damaged run was left out on the way."""
        self.con = duckdb.connect(config={"autoinstall_known_extensions": False, "autoload_known_extensions": False})
        self._made: set[str] = set()
        limits = self.limits
        # only the stores' data files are readable: not the audit log, the users file or anything else there
        readable = [str(f / name) for f in self._folders for name in (RUN_ROW, *map(twin_name, FILES))
                    if (f / name).is_file()]
        try:
            self.con.execute("SET enable_progress_bar = false")   # a service's stderr is its log
            self.con.execute("SET allowed_paths = ?", [readable])   # and no allowed_directories: no folder
            if limits.memory_mb is not None:
                self.con.execute(f"SET memory_limit = '{int(limits.memory_mb)}MB'")
                self.con.execute(f"SET max_temp_directory_size = '{int(limits.memory_mb)}MB'")
            if limits.threads is not None:
                self.con.execute(f"SET threads = {int(limits.threads)}")
            if limits.temp_dir is not None:
                self.con.execute("SET temp_directory = ?", [limits.temp_dir])
            self.con.execute("SET enable_external_access = false")
            self.con.execute("SET lock_configuration = true")
            self._views("runs")
        except duckdb.Error as exc:
            self.con.close()
            if self._leave_out(exc):
                return False
            raise StoreError(self._explain(exc)) from None
        return True

    def _leave_out(self, exc: Exception) -> bool:
        """The run whose file ``exc`` names, left out (True); False when it names none of ours."""
        text = str(exc)
        for folder in self._folders:
            if f"{folder}/" in text:
                root = next(r for r in self.roots if r in folder.parents)
                self.damaged[folder] = (f"run {folder.name} left out: a stored Parquet file of it cannot be read "
                                        f"(make its twins anew: rig-daq store rebuild {root})")
                self._folders.remove(folder)
                return True
        return False

    def _views(self, sql: str) -> None:
        """The views ``sql`` names, made when first named: each reads the footers of all its files
        (union_by_name), so a query of the runs' figures does not pay for every stream's."""
        for view, csv in STREAMS.items():
            if view not in self._made and re.search(rf"\b{view}\b", sql, re.IGNORECASE):
                self._view(view, twin_name(csv), "runs")
                self._made.add(view)
        if "runs" not in self._made:
            self._view("runs", RUN_ROW, None)
            self._made.add("runs")

    def _view(self, view: str, file: str, runs: str | None) -> None:
        # the files listed, not globbed: a glob would open a copy still being made under its hidden name
        files = [str(folder / file) for folder in self._folders if (folder / file).exists()]
        if runs is None and files:   # the runs' rows: held between queries, only new or changed files read
            self.con.register("_run_rows", run_rows(tuple(map(str, self.roots)), files))
            source = "_run_rows"
        if not files:
            self.con.register(f"_empty_{view}", _empty(file))
            self.con.execute(f"CREATE VIEW {view} AS SELECT * FROM _empty_{view}")
            return
        if runs is None:   # one row a run (a run both in a rig's data folder and in the store: once)
            once = " QUALIFY row_number() OVER (PARTITION BY rig, run_id ORDER BY folder) = 1" \
                if len(self.roots) > 1 else ""   # within one store a run's id is its folder's name: unique
            self.con.execute(f"CREATE VIEW {view} AS SELECT * EXCLUDE (filename), "
                             f"regexp_replace(filename, '/{RUN_ROW}$', '') AS folder FROM {source}{once}")
        else:              # the rows of the folders the runs view shows, and only of those
            source = f"read_parquet({_sql_list(files)}, union_by_name = true, filename = true, " \
                     "hive_partitioning = false)"
            self.con.execute(f"CREATE VIEW {view} AS SELECT s.* EXCLUDE (filename) FROM {source} s "
                             f"WHERE regexp_replace(filename, '/[^/]+$', '') IN (SELECT folder FROM {runs})")

    def _explain(self, exc: Exception) -> str:
        text = str(exc)
        if ".parquet" in text:
            rebuild = "; ".join(f"`rig-daq store rebuild {r}`" for r in self.roots)
            return f"{text}\nA stored Parquet file is damaged: make the twins anew with {rebuild}"
        return text

    def runs(self, query: RunsQuery) -> Result:
        """The runs ``query`` picks, in its order, its page (QueryError as `query`)."""
        sql, params = query.sql()
        return self.query(sql, params)

    def query(self, sql: str, params: Sequence[Any] | None = None, max_rows: int | None = None,
              timeout_s: float | None = None) -> Result:
        """One SELECT; QueryError for anything else, for DuckDB's refusals and past ``timeout_s``;
        AnswerTooLarge past the limits' answer bytes. A damaged run is left out and the query tried again."""
        try:
            statements = self.con.extract_statements(sql)
        except duckdb.Error as exc:
            raise QueryError(str(exc)) from None
        if len(statements) != 1:
            raise QueryError(f"one statement at a time, got {len(statements)}")
        kind = statements[0].type
        if kind != duckdb.StatementType.SELECT:
            raise QueryError(f"only SELECT queries are allowed here (got {kind.name}); the store is read-only")
        for _ in range(len(self._folders) + 1):
            try:
                self._views(sql)
                return self._run(sql, params, max_rows, timeout_s)
            except duckdb.Error as exc:
                if not self._leave_out(exc):
                    raise QueryError(self._explain(exc)) from None
                self.con.close()
                while not self._open():
                    pass
        raise StoreError("every stored run is damaged")

    def _run(self, sql: str, params: Sequence[Any] | None, max_rows: int | None, timeout_s: float | None) -> Result:
        box: dict[str, Any] = {}
        budget = self.limits.answer_bytes

        def work() -> None:
            try:
                cursor = self.con.execute(sql, params or [])
                columns = [d[0] for d in cursor.description]
                rows: list[Any] = []
                size = 0
                while max_rows is None or len(rows) <= max_rows:
                    chunk = cursor.fetchmany(1000 if max_rows is None else min(1000, max_rows + 1 - len(rows)))
                    if not chunk:
                        break
                    if budget is not None:
                        size += len(orjson.dumps([[_plain(v) for v in row] for row in chunk], default=str))
                        if size > budget:
                            box["too_large"] = (len(rows) + len(chunk), size)
                            return
                    rows += chunk
                box["result"] = (columns, rows)
            except duckdb.Error as exc:
                box["error"] = exc

        if timeout_s is None:   # bounded from outside (rig_daq.store.query_pool): no thread of its own
            work()
            worker = None
        else:
            worker = threading.Thread(target=work, name="catalog-query", daemon=True)
            worker.start()
            worker.join(timeout_s)
        if worker is not None and worker.is_alive():
            self.con.interrupt()
            worker.join(5.0)
            raise QueryError(f"the query ran past {timeout_s:g} s and was stopped")
        if "error" in box:
            raise box["error"]
        if "too_large" in box:
            rows, size = box["too_large"]
            raise AnswerTooLarge(f"the answer passed {budget / 1e6:g} MB (at {rows} rows, {size / 1e6:.1f} MB): "
                                 "ask for fewer rows or columns, or page it with LIMIT and OFFSET")
        columns, rows = box["result"]
        truncated = max_rows is not None and len(rows) > max_rows
        rows = rows[:max_rows] if truncated else rows
        return Result(columns, [[_plain(v) for v in row] for row in rows], truncated, list(self.damaged.values()))

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> Catalog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _plain(value: Any) -> Any:
    """A cell as JSON carries it: times in ISO 8601, NaN as null."""
    if isinstance(value, datetime | date):
        return value.isoformat()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


LISTED = ("rig", "run_id", "wheel", "braking_power_w", "source", "outcome", "reason", "shoe_max_c",
          "tyre_avg_max_c", "limit_tripped", "limit_trip_after_brake_on_s", "braking_power_drift_w")
"""The columns a list of runs shows in a terminal (`rig-daq runs`); the page and --json take every one."""


@dataclass(frozen=True)
class RunsQuery:
    """"The runs, newest first", built one way for the service, `rig-daq runs` and `analyze --store`:
    ``filters`` (`catalog_filters`' names) or ``where`` (a condition in SQL, the CLI's), the column sorted
    on and its direction, a page, and the columns (every one but the server's folder by default)."""

    filters: dict[str, Any] = field(default_factory=dict)
    where: str | None = None
    order_by: str = "started_utc"
    desc: bool = True
    offset: int = 0
    limit: int | None = None
    columns: tuple[str, ...] | None = None
    total: bool = False   # add a column "total": how many matched, before the page

    def sql(self) -> tuple[str, list[Any]]:
        """The SELECT and its parameters; QueryError for a bad filter or sort column."""
        if self.order_by not in RUN_SCHEMA.names:
            raise QueryError(f"cannot sort on {self.order_by!r}: one of {', '.join(RUN_SCHEMA.names)}")
        clause, params = self._where()
        columns = ", ".join(self.columns) if self.columns else "* EXCLUDE (folder)"
        total = ", count(*) OVER () AS total" if self.total else ""
        page = (f" LIMIT {int(self.limit)}" if self.limit is not None else "") + \
            (f" OFFSET {int(self.offset)}" if self.offset else "")
        return (f"SELECT {columns}{total} FROM runs {clause} ORDER BY {self.order_by} "
                f"{'DESC' if self.desc else 'ASC'} NULLS LAST, run_id{page}"), params

    def count_sql(self) -> tuple[str, list[Any]]:
        clause, params = self._where()
        return f"SELECT count(*) FROM runs {clause}", params

    def _where(self) -> tuple[str, list[Any]]:
        clause, params = catalog_filters(**self.filters)
        if self.where:
            clause = f"{clause} AND ({self.where})" if clause else f"WHERE ({self.where})"
        return clause, params


def catalog_filters(**given: Any) -> tuple[str, list[Any]]:
    """A WHERE clause on the runs view from named filters (None: not filtered), with its parameters:
    rig (a part of its name, any case), wheel, braking_power_w, outcome, source, drills (true: drill runs
    only) and since and until (ISO times on started_utc)."""
    clauses, params = [], []
    if given.get("rig") is not None:   # a part of the rig's name, any case ("rig-7" finds "Rig-7-north")
        clauses.append("contains(lower(rig), lower(?))")
        params.append(str(given["rig"]))
    for key in ("wheel", "braking_power_w", "outcome", "source", "drills"):
        if given.get(key) is not None:
            clauses.append(f"{key} = ?")
            params.append(given[key])
    for key, op in (("since", ">="), ("until", "<")):
        if given.get(key) is not None:
            try:
                moment = datetime.fromisoformat(str(given[key]).replace("Z", "+00:00"))
            except ValueError:
                raise QueryError(f"{key} must be an ISO time such as 2026-01-31 or 2026-01-31T08:00Z, "
                                 f"got {given[key]!r}") from None
            clauses.append(f"started_utc {op} ?")
            params.append(moment if moment.tzinfo else moment.replace(tzinfo=UTC))
    return ("WHERE " + " AND ".join(clauses)) if clauses else "", params
