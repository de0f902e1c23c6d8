"""``panto campaign`` on a real Dask LocalCluster (scheduler and 2 worker processes, no mocks).

One 4-case campaign on a 3-span line (60 m each, seconds): a worker process is SIGKILLed while it
runs a case, the campaign still completes with every row once; a rerun runs nothing; every stored
case equals an in-process ``run()`` of its scenario bit for bit; a bad spec is one line, exit 2.
"""
import json
import os
import signal
import threading
import time

import pyarrow.parquet
import pytest
import yaml

from panto_controller.hinf_lmi import paper_gain
from panto_msgs_py.errors import PantoInputError
from panto_sim.metrics import compare_runs
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.campaign import (TIMING_KEYS, canonical_json, case_digest, load_spec_mapping, parse_spec,
                                          passive_twin, plain, run_campaign)
from panto_sim.workbench.experiments import ExperimentOptions, paper_campaign
from panto_testing import REPO

SPEC = {'name': 'tiny', 'base': {'spans': 3, 'analysis_spans': 1, 'distance_m': 60.0, 'control': True},
        'grid': {'speed_kmh': [280.0, 320.0], 'seed': [0, 1]}}


def _kill_a_busy_worker(client, killed, stop):
    """SIGKILL the process of the first worker seen running a case (its PID asked of the worker itself)."""
    pids = client.run(os.getpid)                 # {worker address: PID of its process}
    assert len(set(pids.values()) - {os.getpid()}) == 2
    while not stop.is_set():
        busy = {worker: keys for worker, keys in client.processing().items() if keys}
        if busy:
            worker, keys = next(iter(busy.items()))
            pid = pids[worker]
            time.sleep(0.2)                      # inside the case's run, past its start
            os.kill(pid, signal.SIGKILL)
            killed.update(worker=worker, pid=pid, keys=list(keys))
            return
        time.sleep(0.02)


@pytest.fixture(scope='module')
def campaign_run(tmp_path_factory):
    from distributed import Client, LocalCluster      # lazy: the fixture owns the cluster it kills a worker of
    out = tmp_path_factory.mktemp('campaign')
    campaign = parse_spec(SPEC)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=':0') as cluster, \
            Client(cluster) as client:
        killed, stop = {}, threading.Event()
        killer = threading.Thread(target=_kill_a_busy_worker, args=(client, killed, stop), daemon=True)
        killer.start()
        try:
            first = run_campaign(campaign, out, scheduler=cluster.scheduler_address, progress=False)
        finally:
            stop.set()
            killer.join()
        rerun = run_campaign(campaign, out, scheduler=cluster.scheduler_address, progress=False)
    return campaign, out, first, rerun, killed


def test_a_worker_killed_mid_campaign_loses_and_duplicates_nothing(campaign_run):
    campaign, out, first, _, killed = campaign_run
    assert killed['keys'], 'no worker was killed while running a case'
    assert first.summary['cases'] == 4 and first.summary['failed'] == 0 and first.summary['ran'] == 4
    digests = [case_digest(s) for s in campaign.scenarios]
    table = pyarrow.parquet.read_table(out / 'results.parquet').to_pylist()
    assert [row['case_digest'] for row in table] == digests           # every case once, in spec order
    twins = {case_digest(passive_twin(s)) for s in campaign.scenarios}
    assert len(twins) == 2                                           # one passive twin per speed, shared by seeds
    assert sorted(p.name for p in (out / 'cases').iterdir()) == sorted(f'{d}.json' for d in [*digests, *twins])
    killed_digests = {key.removeprefix('panto-case-') for key in killed['keys']}
    assert killed_digests <= set(digests) | twins                    # the killed worker's case was run again
    assert (out / 'results.csv').read_text().count('\n') == 5
    report = (out / 'report.md').read_text()
    assert 'reduction_vs_speed.png' in report and (out / 'reduction_vs_speed.png').stat().st_size > 10_000


def test_a_rerun_runs_nothing(campaign_run):
    _, _, first, rerun, _ = campaign_run
    assert (rerun.summary['ran'], rerun.summary['cached'], rerun.summary['failed']) == (0, 4, 0)
    assert [r['case_digest'] for r in rerun.rows] == [r['case_digest'] for r in first.rows]


def test_distributed_cases_equal_serial_runs_bit_for_bit(campaign_run):
    campaign, out, first, _, _ = campaign_run
    rows = {row['case_digest']: row for row in pyarrow.parquet.read_table(out / 'results.parquet').to_pylist()}
    for scenario in campaign.scenarios:
        digest = case_digest(scenario)
        stored = json.loads((out / 'cases' / f'{digest}.json').read_text())['statistics']
        serial = plain(run(scenario).statistics)
        passive = plain(run(passive_twin(scenario)).statistics)
        assert canonical_json({k: v for k, v in stored.items() if k not in TIMING_KEYS}) == \
            canonical_json({k: v for k, v in serial.items() if k not in TIMING_KEYS})
        # the Parquet row: the same floats, and the reductions of compare_runs against the passive twin
        for key, value in compare_runs(passive, serial).items():
            assert rows[digest][key] == value, key
        assert rows[digest]['std_N'] == serial['std_N'] and rows[digest]['seed'] == scenario.seed


def test_bad_specs_are_one_line_before_anything_runs(tool, tmp_path):
    cases = {
        'unknown key': ({**SPEC, 'base': {'sped_kmh': 280.0}}, "unknown key 'sped_kmh'; did you mean 'speed_kmh'?"),
        'dotted unknown': ({**SPEC, 'grid': {'controller_settings.rhoo': [1.0]}}, "did you mean 'rho'?"),
        'out of range': ({**SPEC, 'grid': {'speed_kmh': [280.0, 9000.0]}}, 'speed'),
        'empty grid': ({'name': 'x', 'grid': {}}, 'empty grid'),
        'empty list': ({'name': 'x', 'grid': {'seed': []}}, 'non-empty list'),
        'repeated case': ({'name': 'x', 'grid': {'seed': [0, 0]}}, 'repeats'),
    }
    for label, (spec, expected) in cases.items():
        with pytest.raises(PantoInputError, match=expected.replace('?', r'\?')):
            parse_spec(spec)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump({**SPEC, 'base': {'sped_kmh': 280.0}}))
    completed = tool('panto', 'campaign', path, '--out', tmp_path / 'out')
    assert completed.returncode == 2
    assert completed.stderr.strip().count('\n') == 0 and "did you mean 'speed_kmh'" in completed.stderr
    assert not (tmp_path / 'out').exists()


def test_the_paper_campaign_is_the_experiment_s_cases():
    mapping = load_spec_mapping(REPO / 'config' / 'campaigns' / 'paper.yaml')
    gains = {tuple(case['gain_K']) for case in mapping['cases'] if 'gain_K' in case}
    assert gains == {tuple(float(v) for v in paper_gain())}          # the printed K, float for float
    campaign = paper_campaign(ExperimentOptions())
    assert campaign.name == 'paper' and len(campaign.scenarios) == 36
    assert len({passive_twin(s) for s in campaign.scenarios}) == 8   # 3 speeds, 2 variants, 3 unevenness
    assert Scenario(spans=12, control=True, speed_kmh=360.0, seed=2) in campaign.scenarios
    short = paper_campaign(ExperimentOptions(spans=4, seeds=2))
    assert len(short.scenarios) == 24 and {s.spans for s in short.scenarios} == {4}


def test_a_failing_case_is_recorded_and_the_others_run(tool, tmp_path):
    """The embedded cluster (--workers 1): a case whose gain file is not a gain fails on its worker, in one
    line in its row; the other case is stored; exit 1."""
    gain = tmp_path / 'not_a_gain.yaml'
    gain.write_text('K: [1.0, 2.0]\n')
    spec = tmp_path / 'mixed.yaml'
    spec.write_text(yaml.safe_dump({'name': 'mixed', 'base': {**SPEC['base'], 'distance_m': 30.0},
                                    'cases': [{'control': False}, {'gain_file': str(gain)}]}))
    completed = tool('panto', 'campaign', spec, '--workers', '1', '--out', tmp_path / 'out', '--json')
    assert completed.returncode == 1, completed.stderr[-2000:]
    summary = json.loads(completed.stdout)
    assert {key: summary[key] for key in ('cases', 'ran', 'cached', 'failed')} == {
        'cases': 2, 'ran': 1, 'cached': 0, 'failed': 1}
    rows = pyarrow.parquet.read_table(tmp_path / 'out' / 'results.parquet').to_pylist()
    assert rows[0]['error'] is None and rows[0]['std_N'] > 0.0
    assert rows[1]['error'] and '\n' not in rows[1]['error'] and rows[1]['std_N'] is None
    # the passive case is the failing case's passive twin: run once; the failure is not stored (a rerun retries it)
    assert rows[1]['passive_case_digest'] == rows[0]['case_digest']
    assert [p.stem for p in (tmp_path / 'out' / 'cases').iterdir()] == [rows[0]['case_digest']]
