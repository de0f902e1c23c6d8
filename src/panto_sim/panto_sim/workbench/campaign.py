"""``panto campaign SPEC.yaml``: a parameter study of :func:`run` cases on a Dask cluster.

A spec names a study, a ``base`` scenario, a ``grid`` (the full product of its lists, in the order
written) and optional explicit ``cases``; every key is a :class:`Scenario` field, nested settings
as mappings or dotted keys (``controller_settings.rho``). Every case is built (and so validated)
before anything runs. Each case is one ``run(Scenario)`` on a worker; a controlled case also needs
its *passive twin* (:func:`passive_twin`), run once and shared by every case with the same twin.

Results are stored per run under ``DIR/cases/<case_digest>.json`` as each finishes (written by the
client, so workers need no shared file system); the digest covers the scenario and the code
version (:func:`code_version`), so a rerun computes only what is missing and a code change
recomputes everything. ``DIR/results.parquet`` / ``results.csv`` and ``DIR/report.md`` are
assembled at the end. Floats are stored as JSON ``repr`` (exact), so a stored case equals an
in-process ``run()`` bit for bit.
"""
import dataclasses
import difflib
import functools
import hashlib
import importlib.metadata
import itertools
import json
import math
import os
import pathlib
import shutil
import socket
import sys
import time

import numpy as np
import yaml

import panto_controller
import panto_estimator
import panto_msgs_py
import panto_sim
from panto_msgs_py.config import config_dir
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.metrics import compare_runs
from panto_sim.workbench.design import scenario_line
from panto_sim.workbench.figures import pyplot, save_figure
from panto_sim.workbench.loop import run
from panto_sim.workbench.scenario import Scenario
from panto_sim.workbench.tables import markdown_table

SPEC_KEYS = ('name', 'base', 'grid', 'cases')
SETTINGS_FIELDS = ('sensor_settings', 'estimator_settings', 'controller_settings')
DEFAULT_ROOT = pathlib.Path('runs') / 'campaigns'
# A worker lost mid-task is rescheduled by the scheduler itself; ``retries`` covers a task that
# raised because its worker process went away under it (e.g. a broken pipe while it was killed).
TASK_RETRIES = 3
# Cases listed in report.md (a million-line Markdown table helps nobody; the Parquet file has them all).
REPORT_ROWS = 1000
# Cases in flight at once (submitted, not finished): enough to keep every worker busy.
IN_FLIGHT_MIN, IN_FLIGHT_PER_WORKER = 64, 4
# Packages whose version can change a run's numbers (the numerics under the plant and the design).
NUMERIC_PACKAGES = ('numpy', 'scipy', 'cvxpy', 'clarabel')
# Statistics that measure the machine, not the case: excluded from the bit-for-bit comparisons.
TIMING_KEYS = ('wall_s', 'real_time_factor')


class CampaignError(Exception):
    """A case that could not run (recorded with its one-line message; the others go on)."""


# ------------------------------------------------------------------------------------------ spec

@dataclasses.dataclass(frozen=True)
class Campaign:
    """A validated spec: its name and one :class:`Scenario` per case, in spec order."""

    name: str
    scenarios: tuple
    varied: tuple          # the (dotted) scenario keys whose value differs between cases


def _did_you_mean(key, known):
    close = difflib.get_close_matches(key, sorted(known), n=1)
    return f"; did you mean '{close[0]}'?" if close else f'; allowed: {", ".join(known)}'


def _nested(mapping, where):
    """``mapping`` with dotted settings keys folded into nested mappings; unknown keys refused."""
    fields = [field.name for field in dataclasses.fields(Scenario)]
    out = {}
    for key, value in dict(mapping).items():
        key = str(key)
        head, dot, tail = key.partition('.')
        if head not in fields:
            raise PantoInputError(f"{where}: unknown key '{key}'{_did_you_mean(head, fields)}")
        if dot and head not in SETTINGS_FIELDS:
            raise PantoInputError(f"{where}: '{key}': only {', '.join(SETTINGS_FIELDS)} take dotted keys")
        if dot or head in SETTINGS_FIELDS:
            settings = out.setdefault(head, {})
            if dot:
                settings[tail] = value
            elif isinstance(value, dict):
                settings.update(value)
            else:
                raise PantoInputError(f'{where}: {key} must be a mapping of its settings')
        else:
            out[head] = value
    return out


def _merge(base, case):
    merged = {key: dict(value) if isinstance(value, dict) else value for key, value in base.items()}
    for key, value in case.items():
        if isinstance(value, dict):
            merged[key] = {**merged.get(key, {}), **value}
        else:
            merged[key] = value
    return merged


def flat_record(scenario):
    """``{key: value}`` of a scenario with nested settings as dotted keys (the varied-key search, the report)."""
    flat = {}
    for key, value in scenario_record(scenario).items():
        if isinstance(value, dict):
            flat.update({f'{key}.{name}': item for name, item in value.items()})
        else:
            flat[key] = value
    return flat


def parse_spec(mapping, where='campaign'):
    """A :class:`Campaign` from a spec mapping; any bad key or value is one :class:`PantoInputError` line."""
    if not isinstance(mapping, dict):
        raise PantoInputError(f'{where}: a campaign spec is a mapping with keys {", ".join(SPEC_KEYS)}')
    for key in mapping:
        if key not in SPEC_KEYS:
            raise PantoInputError(f"{where}: unknown key '{key}'{_did_you_mean(str(key), SPEC_KEYS)}")
    name = mapping.get('name')
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in '-_.' for c in name):
        raise PantoInputError(f'{where}: name={name!r} must be a non-empty file name (letters, digits, - _ .)')
    base = _nested(mapping.get('base') or {}, f'{where}: base')
    grid = mapping.get('grid')
    points = []
    if grid is not None:
        if not isinstance(grid, dict):
            raise PantoInputError(f'{where}: grid must map scenario keys to lists of values')
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise PantoInputError(f"{where}: grid: '{key}' must be a non-empty list of values (an empty "
                                      'list would make the whole product empty)')
        _nested(dict.fromkeys(grid), f'{where}: grid')          # the key check, with did-you-mean
        keys = list(grid)
        points = [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))] if keys else []
    cases = mapping.get('cases') or []
    if not isinstance(cases, list) or not all(isinstance(case, dict) for case in cases):
        raise PantoInputError(f'{where}: cases must be a list of mappings of scenario keys')
    labelled = [(f'{where}: grid point {i + 1} {point}', point) for i, point in enumerate(points)]
    labelled += [(f'{where}: case {i + 1}', case) for i, case in enumerate(cases)]
    if not labelled:
        raise PantoInputError(f'{where}: empty grid and no cases: nothing to run')
    scenarios, seen = [], {}
    for label, case in labelled:
        scenario = Scenario.from_dict(_merge(base, _nested(case, label)), where=label)
        if scenario in seen:
            raise PantoInputError(f'{label} repeats {seen[scenario]}')
        seen[scenario] = label
        scenarios.append(scenario)
    _check_files(scenarios, where)
    records = [flat_record(s) for s in scenarios]
    varied = tuple(key for key in records[0] if any(r[key] != records[0][key] for r in records))
    return Campaign(name=name, scenarios=tuple(scenarios), varied=varied)


def _check_files(scenarios, where):
    """The line, pantograph and gain files every case names exist and load (before anything runs)."""
    for line, presag in {(s.line, s.presag_per_mille) for s in scenarios}:
        scenario_line(Scenario(line=line, presag_per_mille=presag))
    for name in {s.pantograph for s in scenarios} | {s.model_pantograph for s in scenarios if s.model_pantograph}:
        load_pantograph(name)
    for gain_file in {s.gain_file for s in scenarios if s.gain_file}:
        if not pathlib.Path(gain_file).is_file():
            raise PantoInputError(f'{where}: gain_file {gain_file!r} does not exist')


def load_spec_mapping(path):
    path = pathlib.Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise PantoInputError(f'{path}: not valid YAML ({" ".join(str(error).split())})') from None


def load_spec(path):
    return parse_spec(load_spec_mapping(path), where=str(path))


# ---------------------------------------------------------------------------------- digests, twins

def plain(value):
    """``value`` as plain JSON types (tuples as lists, numpy scalars as Python numbers); floats unchanged."""
    if isinstance(value, dict):
        return {str(key): plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain(dataclasses.asdict(value))
    return value


def scenario_record(scenario):
    return plain(dataclasses.asdict(scenario))


def canonical_json(value):
    return json.dumps(plain(value), sort_keys=True, separators=(',', ':'))


@functools.lru_cache(maxsize=None)
def code_version():
    """What the numbers of a run depend on besides its scenario: the panto sources, config/ and the numerics.

    A hash of every ``*.py`` of the four panto packages and every file under config/, plus the
    versions of Python and of :data:`NUMERIC_PACKAGES`. Computed once per process (client and
    each worker; a worker on different code refuses its cases).
    """
    digest = hashlib.sha256()
    roots = [pathlib.Path(module.__file__).parent for module in (panto_msgs_py, panto_estimator, panto_controller,
                                                                  panto_sim)]
    files = [(f'{root.name}/{path.relative_to(root)}', path) for root in roots for path in root.rglob('*.py')]
    config = pathlib.Path(config_dir())
    # config/campaigns/ holds specs, which choose cases but change no run: editing one keeps the cache
    files += [(f'config/{path.relative_to(config)}', path) for path in config.rglob('*')
              if path.is_file() and path.relative_to(config).parts[0] != 'campaigns']
    for name, path in sorted(files):
        digest.update(name.encode() + b'\0' + path.read_bytes() + b'\0')
    versions = {name: importlib.metadata.version(name) for name in NUMERIC_PACKAGES}
    versions['python'] = '.'.join(map(str, sys.version_info[:3]))
    return {'sources_sha256': digest.hexdigest(), 'versions': versions}


def case_digest(scenario, code=None):
    """sha256 of the canonical JSON of the scenario and the code version: the name of its stored result."""
    return hashlib.sha256(canonical_json({'scenario': scenario_record(scenario),
                                          'code': code or code_version()}).encode()).hexdigest()


def passive_twin(scenario):
    """The passive run a controlled case is compared with (None for a passive case).

    With control off the plant is deterministic and u = 0, so the plant quantities the reductions
    use (compare_runs: sigma(F), sigma(PCA), mean, max and min force) depend neither on the seed
    (the sensor noise only reaches the estimator) nor on the controller fields; the twin keeps
    everything else (plant, sensors, estimator, model pantograph, analysis section) and resets
    those, so every case differing only in seed or controller weights shares one passive run.
    """
    if not scenario.control:
        return None
    defaults = Scenario()
    return scenario.replace(control=False, seed=0, threshold=False, thresholds_N=None, gain_file='', gain_K=None,
                            controller_settings=defaults.controller_settings)


# --------------------------------------------------------------------------------------- the task

def _worker_name():
    try:
        from distributed import get_worker      # lazy: only a Dask worker has one
        return get_worker().address
    except (ImportError, ValueError):
        return f'{socket.gethostname()}:{os.getpid()}'


def compute_case(scenario, expected_code):
    """One case on a worker: ``run(scenario)`` and what its stored record holds (plain JSON types)."""
    code = code_version()
    if code != expected_code:
        raise CampaignError(f'worker {_worker_name()} runs other code ({code["sources_sha256"][:12]}, '
                            f'client {expected_code["sources_sha256"][:12]}): start it from the same checkout')
    started = time.perf_counter()
    result = run(scenario)
    return {'scenario': scenario_record(scenario), 'code': code, 'statistics': plain(result.statistics),
            'thresholds_N': plain(result.thresholds_N), 'case_wall_s': time.perf_counter() - started,
            'worker': _worker_name()}


def one_line(error):
    text = ' '.join(str(error).split()) or repr(error)
    return f'{type(error).__name__}: {text}'


# ----------------------------------------------------------------------------------------- engine

def _write_atomic(path, text):
    temporary = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    temporary.write_text(text)
    os.replace(temporary, path)


def _read_case(path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None        # absent or unreadable: computed again


class _Progress:
    """One updating stderr line: done/total, cached, failed, ETA."""

    def __init__(self, name, total, enabled):
        self.name, self.total, self.enabled = name, total, enabled
        self.started = time.perf_counter()
        self.done = self.cached = self.failed = self.ran = 0
        self.shown = 0.0

    def show(self, final=False):
        if not self.enabled or (not final and time.perf_counter() - self.shown < 0.25):
            return
        self.shown = time.perf_counter()
        elapsed = time.perf_counter() - self.started
        remaining = self.total - self.done
        eta = f'{elapsed / self.ran * remaining:.0f} s' if self.ran and remaining else ('0 s' if not remaining else '?')
        print(f'\rcampaign {self.name}: {self.done}/{self.total} done, {self.cached} cached, {self.failed} failed, '
              f'ETA {eta}, {elapsed:.0f} s\x1b[K', end='\n' if final else '', file=sys.stderr, flush=True)


def _client(scheduler, workers):
    """A Dask client: of the cluster at ``scheduler``, or of an embedded LocalCluster (and the cluster)."""
    import logging
    from distributed import Client, LocalCluster   # lazy: ~1 s of import a non-campaign command must not pay
    # CRITICAL: the embedded cluster's shutdown logs connection tracebacks of workers still heartbeating;
    # a case's own failure reaches the client as its future's exception, not through the logs.
    if scheduler:
        try:
            return Client(scheduler, timeout='20s'), None
        except (OSError, TimeoutError) as error:
            raise PantoInputError(f'--scheduler {scheduler}: cannot connect ({one_line(error)})') from None
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           dashboard_address=':0', silence_logs=logging.CRITICAL)
    return Client(cluster), cluster


@dataclasses.dataclass
class CampaignResult:
    summary: dict          # {"cases", "ran", "cached", "failed", "wall_s"}
    rows: list             # one flat dict per case, spec order
    records: dict          # case_digest -> stored record (cases and passive twins)
    out_dir: pathlib.Path


def run_campaign(campaign, out_dir=None, *, scheduler=None, workers=None, overwrite=False, progress=True,
                 report=True):
    """Run every missing case of ``campaign`` on Dask; store, assemble and report. Returns a :class:`CampaignResult`."""
    started = time.perf_counter()
    out_dir = pathlib.Path(out_dir) if out_dir else DEFAULT_ROOT / campaign.name
    cases_dir = out_dir / 'cases'
    if overwrite and cases_dir.exists():
        shutil.rmtree(cases_dir)
    cases_dir.mkdir(parents=True, exist_ok=True)
    code = code_version()
    plan = []                                  # (scenario, digest, twin digest or None)
    runs = {}                                  # digest -> scenario, cases and twins, first-seen order
    for scenario in campaign.scenarios:
        digest = case_digest(scenario, code)
        runs.setdefault(digest, scenario)
        twin = passive_twin(scenario)
        twin_digest = case_digest(twin, code) if twin is not None else None
        if twin is not None:
            runs.setdefault(twin_digest, twin)
        plan.append((scenario, digest, twin_digest))
    records, errors = {}, {}
    for digest in runs:
        record = _read_case(cases_dir / f'{digest}.json')
        if record is not None:
            records[digest] = record
    missing = [digest for digest in runs if digest not in records]
    needs = {i: {d for d in (digest, twin) if d is not None} for i, (_, digest, twin) in enumerate(plan)}
    line = _Progress(campaign.name, len(plan), progress)
    pending = {i: need - set(records) for i, need in needs.items()}
    line.cached = line.done = sum(1 for rest in pending.values() if not rest)

    waiting = {}                               # digest -> the cases that wait for it
    for i, rest in pending.items():
        for digest in rest:
            waiting.setdefault(digest, []).append(i)

    def settle(digest):
        for i in waiting.pop(digest, ()):
            rest = pending[i]
            rest.discard(digest)
            if not rest:
                line.done += 1
                if any(d in errors for d in needs[i]):
                    line.failed += 1
                else:
                    line.ran += 1
    client, cluster = _client(scheduler, workers) if missing else (None, None)   # a refused address: before the line
    line.show()
    if missing:
        try:
            from distributed import as_completed   # lazy, as in _client
            # A bounded window of submitted cases, topped up as they finish: the client and the scheduler hold
            # O(window) tasks, not O(cases), so a million-case campaign costs no more memory than a small one.
            window = max(IN_FLIGHT_MIN, IN_FLIGHT_PER_WORKER * max(1, len(client.scheduler_info()['workers'])))
            queue = iter(missing)
            futures = {}

            def submit(digest):
                future = client.submit(compute_case, runs[digest], code, key=f'panto-case-{digest}', pure=False,
                                       retries=TASK_RETRIES)
                futures[future] = digest
                return future
            flowing = as_completed([submit(digest) for digest in itertools.islice(queue, window)])
            for future in flowing:
                digest = futures.pop(future)
                try:
                    record = future.result()
                except Exception as error:     # a case's own failure: recorded, the others go on
                    errors[digest] = one_line(error)
                else:
                    _write_atomic(cases_dir / f'{digest}.json', json.dumps(record, indent=1) + '\n')
                    records[digest] = record
                finally:
                    future.release()
                following = next(queue, None)
                if following is not None:
                    flowing.add(submit(following))
                settle(digest)
                line.show()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    line.show(final=True)
    rows = [case_row(scenario, digest, twin, records, errors) for scenario, digest, twin in plan]
    write_tables(out_dir, rows)
    if report:
        write_report(out_dir, campaign, rows)
    summary = {'cases': len(plan), 'ran': line.ran, 'cached': line.cached, 'failed': line.failed,
               'wall_s': time.perf_counter() - started}
    return CampaignResult(summary=summary, rows=rows, records=records, out_dir=out_dir)


# ---------------------------------------------------------------------------------------- results

def case_row(scenario, digest, twin_digest, records, errors):
    """One flat row: every Scenario field, then every statistic (``panto simulate --json`` names),
    then for a controlled case the reductions against its passive twin (panto_sim.metrics.compare_runs).

    A statistic named like a scenario field (``line``, ``speed_kmh``, ...) keeps the scenario's value
    (for a line or pantograph given as a YAML path, the path rather than the name inside it).
    """
    row = scenario_record(scenario)
    record = records.get(digest)
    twin = records.get(twin_digest) if twin_digest else None
    error = errors.get(digest) or (errors.get(twin_digest) and f'passive twin: {errors[twin_digest]}')
    if record is not None:
        for key, value in record['statistics'].items():
            row.setdefault(key, value)
        if twin is not None:
            row.update(compare_runs(twin['statistics'], record['statistics']))
        row['thresholds_applied_N'] = record['thresholds_N']
        row['case_wall_s'] = record['case_wall_s']
        row['worker'] = record['worker']
    row['case_digest'] = digest
    row['passive_case_digest'] = twin_digest
    row['error'] = error or None
    return row


def _column(values):
    import pyarrow                                # lazy: only the end of a campaign writes tables
    try:
        return pyarrow.array(values)
    except (pyarrow.ArrowInvalid, pyarrow.ArrowTypeError):
        return pyarrow.array([None if v is None else json.dumps(v) for v in values])


def write_tables(out_dir, rows):
    """``results.parquet`` (nested values as Arrow lists / structs) and ``results.csv`` (nested as JSON)."""
    import pyarrow                                # lazy, as in _column
    import pyarrow.csv
    import pyarrow.parquet
    names = list(dict.fromkeys(key for row in rows for key in row))
    columns = {name: [row.get(name) for row in rows] for name in names}
    table = pyarrow.table({name: _column(values) for name, values in columns.items()})
    pyarrow.parquet.write_table(table, out_dir / 'results.parquet')
    flat = {name: [json.dumps(v) if isinstance(v, (list, dict)) else v for v in values]
            for name, values in columns.items()}
    pyarrow.csv.write_csv(pyarrow.table({name: _column(values) for name, values in flat.items()}),
                          out_dir / 'results.csv')


def _mean_spread(values):
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1)) if values.size > 1 else 0.0


def _short(value):
    if isinstance(value, (list, tuple)) and len(value) > 3:
        return 'given'                          # e.g. an explicit gain_K: its six numbers do not fit a legend
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        return '(' + ', '.join(_short(v) for v in value) + ')'
    return str(value)


def _variant_labels(rows, keys):
    """A legend label per row: only the keys on which it differs from the most common value."""
    common = {}
    for key in keys:
        values = [canonical_json(r[key]) for r in rows]
        common[key] = max(set(values), key=values.count)
    return [', '.join(f'{key}={_short(r[key])}' for key in keys if canonical_json(r[key]) != common[key]) or 'base'
            for r in rows]


def write_report(out_dir, campaign, rows):
    """``DIR/report.md``: the cases table, sigma(F) reduction against speed (spread over seeds, one line per
    variant) and, when controller weights vary, the Pareto plot (reduction against control-force RMS)."""
    flats = [{**flat_record(scenario), **row} for scenario, row in zip(campaign.scenarios, rows)]
    ok = [r for r in flats if r.get('contact_force_std_reduction_percent') is not None
          and math.isfinite(r['contact_force_std_reduction_percent'])]
    variant_keys = [k for k in campaign.varied if k not in ('speed_kmh', 'seed')]
    lines = [f'# Campaign {campaign.name}', '',
             f'{len(rows)} cases, {sum(1 for r in rows if r["error"])} failed; varied: '
             f'{", ".join(campaign.varied) or "nothing"}. Code {code_version()["sources_sha256"][:12]}.', '']
    figures = []
    if ok:
        plt = pyplot()
        figure, axis = plt.subplots(figsize=(11, 4.5))
        variants = {}
        for r, label in zip(ok, _variant_labels(ok, variant_keys)):
            variants.setdefault(label, []).append(r)
        for label, members in variants.items():
            speeds = sorted({r['speed_kmh'] for r in members})
            stats = [_mean_spread([r['contact_force_std_reduction_percent'] for r in members if r['speed_kmh'] == s])
                     for s in speeds]
            axis.errorbar(speeds, [m for m, _ in stats], yerr=[s for _, s in stats], marker='o', capsize=3,
                          label=label)
        axis.set_xlabel('speed [km/h]')
        axis.set_ylabel('σ(F) reduction [%] (mean ± spread over seeds)')
        axis.grid(True, linewidth=0.3)
        if len(variants) <= 20:
            axis.legend(fontsize=7, loc='center left', bbox_to_anchor=(1.02, 0.5))
        figure.subplots_adjust(left=0.08, right=0.6, bottom=0.12)
        figures.append(save_figure(figure, out_dir / 'reduction_vs_speed.png'))
        lines += ['![σ(F) reduction against speed](reduction_vs_speed.png)', '']
        if any(key.startswith('controller_settings.') for key in campaign.varied):
            figure, axis = plt.subplots(figsize=(7, 4.5))
            weights = [k for k in campaign.varied if k.startswith('controller_settings.')]
            axis.plot([r['control_force_rms_N'] for r in ok], [r['contact_force_std_reduction_percent'] for r in ok],
                      'o')
            for r in ok:
                axis.annotate(', '.join(f'{r[k]:g}' for k in weights),
                              (r['control_force_rms_N'], r['contact_force_std_reduction_percent']), fontsize=6)
            axis.set_xlabel('control force RMS [N]')
            axis.set_ylabel('σ(F) reduction [%]')
            axis.set_title(f'Pareto: {", ".join(k.split(".", 1)[1] for k in weights)}')
            axis.grid(True, linewidth=0.3)
            figure.tight_layout()
            figures.append(save_figure(figure, out_dir / 'pareto.png'))
            lines += ['![Pareto: σ(F) reduction against control-force RMS](pareto.png)', '']

    def number(value, digits=2):
        return f'{value:.{digits}f}' if isinstance(value, (int, float)) and value is not None else '—'
    shown = flats[:REPORT_ROWS]
    if len(flats) > len(shown):
        lines += [f'The first {len(shown)} of {len(flats)} cases; every case is a row of results.parquet.', '']
    table = [[_short(r[k]) for k in campaign.varied] + [number(r.get('std_N')),
                                                      number(r.get('contact_force_std_reduction_percent')),
                                                      number(r.get('control_force_rms_N')),
                                                      r['error'] or 'ok', r['case_digest'][:12]] for r in shown]
    lines += markdown_table(table, [*campaign.varied, 'σ(F) [N]', 'σ(F) reduction [%]', 'RMS u [N]', 'status',
                                    'case_digest'])
    _write_atomic(out_dir / 'report.md', '\n'.join(lines) + '\n')
    return figures
