"""The layout search: Optuna (NSGA-II or multi-objective TPE) proposes
candidate layouts, the ones that pass the feasibility checks are tried
with the file's randomized operators on the studies' Dask engine, and
each candidate's objectives go back to Optuna. Everything lives in the
output folder: Optuna's journal (so a killed search resumes where it
was), each operator trial's row as it finishes, the candidates' table,
the Pareto front as scenarios and the report."""

import collections
import dataclasses
import json
import math
import os
from pathlib import Path
import re
import shutil
import time

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cell.assembly.scenario import dump_scenario
from cell.core.errors import CellInputError
from cell.experiments.layout import (
    OBJECTIVES,
    candidate_on_disk,
    write_candidate,
)
from cell.experiments.layout_feasibility import infeasibility
from cell.experiments.layout_figures import write_layouts, write_pareto
from cell.experiments.study import run_trial
from cell.experiments.study_runner import (
    clopper_pearson_upper,
    dask_engine,
    result_schema,
)

# The Optuna study of a search (one per out folder).
STUDY_NAME = "layout"
_MANIFEST = "search.json"
_JOURNAL = "search.journal"
_TRIALS = "trials"
_VALIDATION = "validation"
# The base layout's candidate is marked with this user attribute.
BASE = "base"


def objective_values(rows, duration):
    """{metric: value} of a candidate's operator trials (study rows)."""
    finished = np.array([r["cycles_completed"] > 0 for r in rows])
    cycle = np.where(finished, [r["mean_cycle_time"] for r in rows],
                     duration)
    return {
        "mean_cycle_time": float(np.mean(cycle)),
        "contacts_above_limits_rate": float(np.mean(
            [r["contacts_above_limits"] > 0 for r in rows])),
        "head_contact_rate": float(np.mean(
            [r["head_contacts"] > 0 for r in rows])),
        "clearance_p5": float(np.percentile(
            [r["min_clearance"] for r in rows], 5)),
        "unfinished_share": float(np.mean(~finished)),
        "moving_share": float(np.mean([r["moving_share"] for r in rows])),
        # nan where a trial run by an earlier version did not record it.
        "hands_tracked_share": float(np.mean(
            [r.get("hands_tracked_share", math.nan) for r in rows])),
    }


def evaluate_operator_trial(loaded, values, trial):
    """One operator trial of a candidate (run on a worker): its study row.
    The candidate's model directives go to a file of its own for the run."""
    with candidate_on_disk(loaded, values) as scenario:
        return run_trial(loaded.operators_study(dump_scenario(scenario)),
                         trial)


def candidate_infeasibility(loaded, values):
    """Why a candidate cannot work, or None (the checks of
    layout_feasibility, on its own directives file)."""
    with candidate_on_disk(loaded, values) as scenario:
        return infeasibility(scenario, scenario.model_directives,
                             loaded.search.joint_margin)


class SearchStore:
    """The search's output folder: search.json (the search's fingerprint
    and its operators per candidate), the layout file's copy, Optuna's
    journal and trials/cNNNN-tKKK.parquet (one operator trial each)."""

    def __init__(self, out, loaded, operators):
        self.out = Path(out)
        self.operators = operators
        fingerprint = f"{loaded.fingerprint}:{operators}"
        manifest = self.out / _MANIFEST
        if manifest.is_file():
            old = json.loads(manifest.read_text()).get("fingerprint")
            if old != fingerprint:
                raise CellInputError(
                    self.out, "holds a search of another layout file (or "
                    "of this one before it changed, or with another "
                    "--operators); use another --out")
        (self.out / _TRIALS).mkdir(parents=True, exist_ok=True)
        manifest.write_text(json.dumps(
            {"fingerprint": fingerprint, "layout": loaded.path,
             "operators": operators}, indent=2))
        shutil.copyfile(loaded.path, self.out / "layout.yaml")
        study = loaded.operators_study("")
        self._schema = result_schema(study).append(
            pa.field("candidate", pa.int64()))

    @property
    def journal(self):
        return str(self.out / _JOURNAL)

    def _file(self, candidate, trial, folder=_TRIALS):
        return self.out / folder / f"c{candidate:04d}-t{trial:03d}.parquet"

    def rows(self, candidate, trials=None, folder=_TRIALS):
        """{trial: row} of a candidate's finished operator trials (of
        `trials`, default the search's 0 .. operators-1) in `folder`."""
        rows = {}
        for trial in trials or range(self.operators):
            path = self._file(candidate, trial, folder)
            if path.is_file():
                rows[trial] = pq.read_table(path).to_pylist()[0]
        return rows

    def write(self, candidate, row, folder=_TRIALS):
        row = dict(row, candidate=candidate)
        final = self._file(candidate, row["trial"], folder)
        final.parent.mkdir(exist_ok=True)
        partial = final.with_suffix(".partial")
        pq.write_table(pa.Table.from_pylist([row], schema=self._schema),
                       partial)
        os.replace(partial, final)


@dataclasses.dataclass
class SearchRun:
    """What a search did this time: candidates evaluated and found
    infeasible now, the operator trials that finished, the simulations
    submitted per candidate number, the wall time [s] and the part of it
    the engine spent outside the simulations' results (Optuna, the
    checks, the bookkeeping)."""

    evaluated: int = 0
    infeasible: int = 0
    trials: int = 0
    submitted: collections.Counter = dataclasses.field(
        default_factory=collections.Counter)
    wall: float = 0.0
    engine: float = 0.0


def make_sampler(search):
    import optuna
    if search.sampler == "tpe":
        return optuna.samplers.TPESampler(
            seed=search.seed, multivariate=True,
            n_startup_trials=max(2, min(10, search.candidates // 3)))
    return optuna.samplers.NSGAIISampler(
        seed=search.seed,
        population_size=int(np.clip(search.candidates // 4, 4, 50)))


def open_search(loaded, out, operators=None):
    """(SearchStore, the Optuna study) of an output folder, created or
    loaded; the base layout is queued as the first candidate."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    store = SearchStore(out, loaded,
                        operators or loaded.search.operators.trials)
    study = optuna.create_study(
        study_name=STUDY_NAME,
        storage=JournalStorage(JournalFileBackend(store.journal)),
        sampler=make_sampler(loaded.search),
        directions=loaded.directions(), load_if_exists=True)
    if not study.trials:
        study.enqueue_trial(
            {v.name: loaded.base_values[v.name]
             for v in loaded.search.variables},
            user_attrs={BASE: True})
    return store, study


def serve_dashboard(out, host, port, serving=None):
    """Serves the search in OUT to a browser with optuna-dashboard at
    http://HOST:PORT/dashboard until interrupted (the journal is read,
    never written, so a running search can be watched); serving() is
    called once the journal is found, before the server starts."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from optuna_dashboard import run_server
    journal = Path(out) / _JOURNAL
    if not journal.is_file():
        raise CellInputError(out, "holds no layout search to show (no "
                             f"{_JOURNAL})")
    if serving:
        serving()
    run_server(JournalStorage(JournalFileBackend(str(journal))), host=host,
               port=port)


def search_space(search):
    """Optuna's distributions of the search's variables."""
    from optuna.distributions import FloatDistribution
    return {v.name: FloatDistribution(v.low, v.high)
            for v in search.variables}


def run_search(loaded, out, candidates=None, operators=None, workers=None,
               scheduler=None, progress=None):
    """Runs the search until `candidates` (default: the file's) have been
    proposed and decided, resuming what the folder holds. progress(total,
    done, infeasible) makes a callable handed (done, infeasible, operator
    trials run now) after every decided candidate and every finished
    operator trial (a candidate's trials take minutes). Returns (store,
    study, SearchRun)."""
    from distributed import wait
    from optuna.trial import TrialState
    store, study = open_search(loaded, out, operators)
    wanted = candidates or loaded.search.candidates
    search = loaded.search
    distributions = search_space(search)
    metrics = [o.metric for o in search.objectives]
    run = SearchRun()
    start = time.perf_counter()

    def decided():
        return [t for t in study.trials
                if t.state in (TrialState.COMPLETE, TrialState.FAIL)]

    def infeasible_count():
        return sum("infeasible" in t.user_attrs for t in decided())

    report = progress(wanted, len(decided()), infeasible_count()) \
        if progress else None
    with dask_engine(workers, scheduler, report) as client:
        n_workers = max(1, len(client.scheduler_info()["workers"]))
        # Enough candidates in flight to keep every worker busy.
        in_flight = max(1, math.ceil(n_workers / store.operators))
        active = {}           # candidate number -> (params, {trial: row})
        futures = {}          # future -> (candidate number, operator trial)

        def submit(number, params):
            rows = store.rows(number)
            active[number] = (params, rows)
            for trial in range(store.operators):
                if trial not in rows:
                    run.submitted[number] += 1
                    future = client.submit(
                        evaluate_operator_trial, loaded, params, trial,
                        pure=False, key=f"layout-{number}-{trial}-"
                                        f"{loaded.fingerprint[:8]}")
                    futures[future] = (number, trial)

        def tell_progress():
            if report:
                report(len(decided()), infeasible_count(), run.trials)

        def finish(number):
            _, rows = active.pop(number)
            rows = [rows[k] for k in sorted(rows)]
            if any(r["error"] is not None for r in rows):
                study.tell(number, state=TrialState.FAIL)
            else:
                values = objective_values(rows, search.operators.duration)
                study.tell(number, [values[m] for m in metrics])
            run.evaluated += 1
            tell_progress()

        engine = time.perf_counter()
        for trial in study.get_trials(states=(TrialState.RUNNING,)):
            submit(trial.number, trial.params)     # a killed search's
        while True:
            while len(active) < in_flight and \
                    len(decided()) + len(active) < wanted:
                trial = study.ask(distributions)
                reason = candidate_infeasibility(loaded, trial.params)
                if reason is None:
                    submit(trial.number, trial.params)
                    if not any(n == trial.number
                               for n, _ in futures.values()):
                        finish(trial.number)
                    continue
                trial.set_user_attr("infeasible", reason)
                study.tell(trial, state=TrialState.FAIL)
                run.infeasible += 1
                tell_progress()
            if not futures:
                break
            run.engine += time.perf_counter() - engine
            done, _ = wait(list(futures), return_when="FIRST_COMPLETED")
            engine = time.perf_counter()
            for future in done:
                number, _ = futures.pop(future)
                row = future.result()
                store.write(number, row)
                run.trials += 1
                active[number][1][row["trial"]] = row
                if len(active[number][1]) == store.operators:
                    finish(number)
                else:
                    tell_progress()
        run.engine += time.perf_counter() - engine
    run.wall = time.perf_counter() - start
    return store, study, run


def candidates_table(loaded, store, study):
    """One row per candidate: its number, its variables, whether it was
    the base layout, feasibility, why it was infeasible or failed, its
    state, every metric of OBJECTIVES from its operator trials, the
    trials behind them and whether it is on the Pareto front."""
    front = {t.number for t in study.best_trials}
    rows = []
    for t in study.trials:
        trials = list(store.rows(t.number).values())
        errors = [r["error"] for r in trials if r["error"] is not None]
        row = {"candidate": t.number, "base": bool(t.user_attrs.get(BASE)),
               "state": t.state.name.lower(),
               "feasible": "infeasible" not in t.user_attrs,
               "reason": t.user_attrs.get("infeasible",
                                          errors[0] if errors else None),
               "on_front": t.number in front, "trials": len(trials)}
        row.update({v.name: t.params.get(v.name, math.nan)
                    for v in loaded.search.variables})
        values = objective_values(trials, loaded.search.operators.duration) \
            if trials and not errors else {}
        row.update({m: values.get(m, math.nan) for m in OBJECTIVES})
        rows.append(row)
    return rows


def write_results(loaded, store, study):
    """OUT/candidates.parquet, OUT/front/layout-NNNN.yaml (each front
    layout as a scenario), the figures (layout_figures.py) and
    OUT/report.txt; returns the paths."""
    rows = candidates_table(loaded, store, study)
    paths = []
    table = store.out / "candidates.parquet"
    pq.write_table(pa.Table.from_pylist(rows), table)
    paths.append(table)
    front_folder = store.out / "front"
    shutil.rmtree(front_folder, ignore_errors=True)
    for t in study.best_trials:
        paths.append(write_candidate(loaded, t.params, front_folder,
                                     f"layout-{t.number:04d}"))
    paths += write_pareto(loaded, rows, store.out)
    paths.append(write_layouts(loaded, rows, store.out))
    report = store.out / "report.txt"
    report.write_text(format_report(loaded, rows, store.operators) + "\n")
    paths.append(report)
    return paths


def format_report(loaded, rows, operators):
    """The search in a few lines: how many candidates, how many
    infeasible and why, the base layout's figures and the front's."""
    search = loaded.search
    metrics = [o.metric for o in search.objectives]
    infeasible = [r for r in rows if not r["feasible"]]
    reasons = collections.Counter(
        re.sub(r"-?\d+\.\d+|\[[^]]*\]", "#", r["reason"])
        for r in infeasible)
    lines = [f"layout search {Path(loaded.path).name}: {len(rows)} "
             f"candidates, {len(infeasible)} infeasible (never simulated),"
             f" {operators} randomized operators each"]
    for reason, count in reasons.most_common():
        lines.append(f"  infeasible: {count} x {reason}")
    lines.append("objectives: " + ", ".join(
        f"{o.metric} ({o.direction})" for o in search.objectives))
    names = [v.name for v in search.variables]
    header = ["candidate"] + metrics + names
    lines.append("  ".join(f"{h:>14s}" for h in header))
    shown = [r for r in rows if r["base"]] + \
        [r for r in rows if r["on_front"] and not r["base"]]
    for r in shown:
        label = f"{r['candidate']}" + (" base" if r["base"] else "") + \
            (" *" if r["on_front"] else "")
        cells = [f"{label:>14s}"] + [f"{r[m]:14.3f}" for m in metrics] + \
            [f"{r[n]:14.3f}" for n in names]
        lines.append("  ".join(cells))
    lines.append("* on the Pareto front; the front's layouts are in "
                 "front/ as scenarios")
    return "\n".join(lines)


def run_validation(loaded, store, study, trials, workers=None,
                   scheduler=None, progress=None):
    """Re-runs the base layout and every layout of the front with
    `trials` new randomized operators each (operator trials after the
    search's own, so none of them chose the front), kept in
    OUT/validation; returns {candidate: [rows]}. progress(total) makes a
    callable handed each finished row."""
    from distributed import as_completed
    chosen = [t for t in study.trials if t.user_attrs.get(BASE)] + \
        [t for t in study.best_trials if not t.user_attrs.get(BASE)]
    wanted = range(store.operators, store.operators + trials)
    results = {t.number: store.rows(t.number, wanted, _VALIDATION)
               for t in chosen}
    todo = [(t, k) for t in chosen for k in wanted
            if k not in results[t.number]]
    report = progress(len(todo)) if progress and todo else None
    with dask_engine(workers, scheduler, report) as client:
        futures = {client.submit(evaluate_operator_trial, loaded, t.params,
                                 k, pure=False): t.number for t, k in todo}
        for future in as_completed(futures):
            row = future.result()
            store.write(futures[future], row, _VALIDATION)
            results[futures[future]][row["trial"]] = row
            if report:
                report(row)
    return {n: [rows[k] for k in sorted(rows)] for n, rows in results.items()}


def format_validation(loaded, study, results):
    """The validated layouts' figures with their 95 % bounds: the mean
    cycle with its confidence interval (a trial that finished no cycle
    at its duration), the trials that finished, and for contacts above
    the Annex A limits and head contacts the trials with one and the
    one-sided upper bound on the per-trial rate (Clopper-Pearson)."""
    from scipy import stats
    duration = loaded.search.operators.duration
    lines = ["validation: each layout with new randomized operators "
             "(95 % bounds)",
             f"{'layout':>12s} {'trials':>6s} {'mean cycle [s]':>22s} "
             f"{'finished':>8s} {'above Annex A (bound)':>22s} "
             f"{'head (bound)':>14s} {'p5 clearance [m]':>16s}"]
    bases = {t.number for t in study.trials if t.user_attrs.get(BASE)}
    for number, rows in results.items():
        ok = [r for r in rows if r["error"] is None]
        n = len(ok)
        if n == 0:
            lines.append(f"{number:>12d} no trial ran")
            continue
        values = objective_values(ok, duration)
        cycles = np.array([r["mean_cycle_time"] if r["cycles_completed"]
                           else duration for r in ok])
        half = stats.t.ppf(0.975, n - 1) * cycles.std(ddof=1) / \
            math.sqrt(n) if n > 1 else math.nan
        above = sum(r["contacts_above_limits"] > 0 for r in ok)
        head = sum(r["head_contacts"] > 0 for r in ok)
        finished = sum(r["cycles_completed"] > 0 for r in ok)
        label = f"{number} base" if number in bases else f"{number}"
        lines.append(
            f"{label:>12s} {n:>6d} {cycles.mean():>12.1f} +- {half:<7.1f} "
            f"{finished:>8d} {above:>10d} "
            f"({clopper_pearson_upper(above, n):.3f}){'':>3s} "
            f"{head:>5d} ({clopper_pearson_upper(head, n):.3f}) "
            f"{values['clearance_p5']:>16.3f}")
    return "\n".join(lines)
