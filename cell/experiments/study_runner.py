"""Runs a study's trials on dask.distributed (a LocalCluster of
single-threaded worker processes by default, or a running cluster) and
keeps their results as a Parquet dataset, one file per trial written as
it finishes: a killed study loses only the trials in flight, and a rerun
skips the finished ones."""

import contextlib
import json
import logging
import math
import os
from pathlib import Path
import shutil
import time

import pyarrow as pa
import pyarrow.parquet as pq

from cell.core.errors import CellInputError
from cell.experiments.study import CONTACT_FIELDS, METRICS, run_trial

_TRIALS = "trials"
_MANIFEST = "study.json"


def result_schema(loaded):
    """The results' Arrow schema: trial, seed, one column per drawn or
    grid field (floats for normal and uniform draws, text otherwise),
    the metrics, then the list of the trial's contacts (null where the
    trial failed)."""
    numeric = {d.field for d in loaded.study.randomize
               if d.distribution != "choice"}
    fields = [pa.field("trial", pa.int64()), pa.field("seed", pa.int64())]
    fields += [pa.field(c, pa.float64() if c in numeric else pa.string())
               for c in loaded.columns()]
    fields += [pa.field(name, getattr(pa, kind)())
               for name, kind in METRICS.items()]
    fields.append(pa.field("contacts", pa.list_(pa.struct(
        [pa.field(name, getattr(pa, kind)())
         for name, kind in CONTACT_FIELDS.items()]))))
    return pa.schema(fields)


class ResultStore:
    """The study's output folder: study.json (the study's fingerprint),
    the study file's copy, and trials/trial-NNNNNN.parquet."""

    def __init__(self, out, loaded, force=False):
        self.out = Path(out)
        self._loaded = loaded
        self._schema = result_schema(loaded)
        # The grid cells whose stored trials were dropped because the cell
        # changed: {cell index: trials dropped}.
        self.dropped = {}
        manifest = self.out / _MANIFEST
        cells = loaded.cell_fingerprints()
        if manifest.is_file():
            old = json.loads(manifest.read_text())
            if old.get("fingerprint") != loaded.fingerprint:
                self._study_changed(old.get("cells"), cells, force)
        (self.out / _TRIALS).mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps(
            {"fingerprint": loaded.fingerprint, "cells": cells,
             "study": loaded.path, "scenario": loaded.scenario_source},
            indent=2))
        shutil.copyfile(loaded.path, self.out / "study.yaml")
        # The finished trials a resumed run re-ran and found unchanged.
        self.checked = []

    def _study_changed(self, old_cells, cells, force):
        """The study file changed since the folder's trials ran: where
        only some grid cells changed, their trials are dropped (to run
        again) and the others' kept; otherwise it is another study, which
        only --force starts over."""
        changed = [i for i, (a, b) in enumerate(zip(old_cells or [], cells))
                   if a != b]
        if force or not old_cells or len(old_cells) != len(cells) or \
                len(changed) == len(cells):
            if not force:
                raise CellInputError(
                    self.out, "holds the results of a different study (or "
                    "of this one before it changed); use another --out, "
                    "or --force to start over")
            shutil.rmtree(self.out / _TRIALS, ignore_errors=True)
            return
        for trial in sorted(self.finished()):
            if trial % len(cells) in changed:
                self._file(trial).unlink()
                self.dropped[trial % len(cells)] = \
                    self.dropped.get(trial % len(cells), 0) + 1
        grid = self._loaded.cells()
        for i, count in self.dropped.items():
            logging.getLogger(__name__).warning(
                "%s: the grid cell %s changed; its %d stored trials are "
                "dropped and run again, the other cells' kept", self.out,
                " ".join(f"{f}={v}" for f, v in grid[i]), count)

    def _file(self, trial):
        return self.out / _TRIALS / f"trial-{trial:06d}.parquet"

    def row(self, trial):
        """The stored row of a finished trial (a dict)."""
        return pq.read_table(self._file(trial)).to_pylist()[0]

    def finished(self):
        """The trial numbers with a result on disk."""
        return {int(p.stem.split("-")[1])
                for p in (self.out / _TRIALS).glob("trial-*.parquet")}

    def write(self, row):
        """Writes one trial's row (to a temporary file, then renamed, so
        that a kill never leaves half a file)."""
        table = pa.Table.from_pylist([row], schema=self._schema)
        final = self._file(row["trial"])
        partial = final.with_suffix(".partial")
        pq.write_table(table, partial)
        os.replace(partial, final)

    def table(self):
        """Every finished trial, ordered by trial number."""
        return read_results(self.out)


def read_results(out):
    """The results of a study folder as one Arrow table (by trial); a
    metric that trials run by an earlier version did not record is null
    in their rows."""
    files = sorted((Path(out) / _TRIALS).glob("trial-*.parquet"))
    if not files:
        raise CellInputError(out, "holds no finished trial")
    table = pa.concat_tables([pq.read_table(f) for f in files],
                             promote_options="default")
    return table.sort_by("trial")


@contextlib.contextmanager
def dask_engine(workers=None, scheduler=None, report=None):
    """A Client of the running scheduler at `scheduler`, or of a new
    LocalCluster of `workers` single-threaded processes (default: one per
    core); on leaving, the progress `report`, the client and its cluster
    are closed."""
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.WARNING)
    if scheduler:
        client, cluster = Client(scheduler), None
    else:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                               threads_per_worker=1, processes=True,
                               dashboard_address=None,
                               silence_logs=logging.WARNING)
        client = Client(cluster)
    try:
        yield client
    finally:
        if report:
            report.close()
        client.close()
        if cluster is not None:
            cluster.close()


def row_differences(old, new):
    """{column: (old, new)} where two rows of the same trial differ (NaN
    equal to NaN, in the contacts' lists too; the wall time is not a
    result)."""
    def same(a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a == b or (math.isnan(a) and math.isnan(b))
        if isinstance(a, list) and isinstance(b, list):
            return len(a) == len(b) and all(map(same, a, b))
        if isinstance(a, dict) and isinstance(b, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        return a == b
    return {k: (old[k], new.get(k)) for k in old
            if k != "wall_time" and not same(old[k], new.get(k))}


def _check_trials(loaded, finished, cells):
    """The finished trials a resumed study re-runs first: the first of
    each grid cell in `cells` (a change of the code that alters one cell's
    results shows in its first trial as in any)."""
    count = len(loaded.cells())
    chosen = {}
    for trial in sorted(finished):
        if trial % count in cells:
            chosen.setdefault(trial % count, trial)
    return sorted(chosen.values())


def run_study(loaded, out, trials=None, workers=None, scheduler=None,
              force=False, progress=None, check=True, cells=()):
    """Runs the study's unfinished trials (all of 0 .. trials-1 that have
    no result in `out`; with `cells`, "field=value" texts, only those of
    the grid cells that match them). workers: processes of the default
    LocalCluster (default: one per core); scheduler: the address of a
    running Dask scheduler instead; progress(total) makes a callable that
    is handed each finished trial's row. check: when `out` already holds
    trials, re-run the first finished trial of each grid cell that runs
    beside the new ones
    and refuse to go on (CellInputError) if its row is not the stored one
    (the code changed what a trial measures: the folder's trials and the
    new ones would be two different studies); the trials re-run are kept
    in store.checked. Returns (store, trials run now, wall time [s])."""
    from distributed import as_completed
    store = ResultStore(out, loaded, force)
    wanted = trials or loaded.study.trials
    finished = store.finished()
    chosen = set(loaded.select_cells(cells))
    count = len(loaded.cells())
    todo = sorted(t for t in set(range(wanted)) - finished
                  if t % count in chosen)
    if not todo:
        return store, 0, 0.0
    checks = _check_trials(loaded, finished, chosen) if check else []
    report = progress(len(todo)) if progress else None
    start = time.perf_counter()
    key = f"trial-{loaded.fingerprint[:12]}"
    with dask_engine(workers, scheduler, report) as client:
        futures = {client.submit(run_trial, loaded, trial, pure=False,
                                 key=f"{key}-{trial}-check"): trial
                   for trial in checks}
        futures.update({client.submit(run_trial, loaded, trial, pure=False,
                                      key=f"{key}-{trial}"): None
                        for trial in todo})
        # New rows wait until every check has passed: none is kept if the
        # code turns out to have changed.
        waiting = []
        for future in as_completed(futures):
            row = future.result()
            if futures[future] is not None:
                differences = row_differences(store.row(row["trial"]), row)
                if differences:
                    client.cancel(list(futures))
                    raise CellInputError(
                        store.out, f"trial {row['trial']} re-run gives "
                        "another row than the one stored ("
                        + ", ".join(f"{k}: {a} -> {b}" for k, (a, b) in
                                    list(differences.items())[:3])
                        + "): the code changed what a trial measures, so "
                        "the folder's trials and new ones would not be one "
                        "study; use another --out, or --force to start "
                        "over")
                store.checked.append(row["trial"])
            else:
                waiting.append(row)
            if len(store.checked) < len(checks):
                continue
            for row in waiting:
                store.write(row)
                if report:
                    report(row)
            waiting.clear()
    store.checked.sort()
    return store, len(todo), time.perf_counter() - start


def clopper_pearson_upper(events, trials, confidence=0.95):
    """The one-sided upper confidence bound on a rate from `events` in
    `trials` (exact binomial, Clopper-Pearson)."""
    from scipy.stats import beta
    if trials == 0:
        return math.nan
    if events >= trials:
        return 1.0
    return float(beta.ppf(confidence, events + 1, trials - events))
