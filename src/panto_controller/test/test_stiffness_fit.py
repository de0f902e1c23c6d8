"""Span-periodic Gaussian stiffness fit (Zhang et al. 2019, Eq. 9)."""
import math

import numpy as np
import pytest
import yaml

from panto_controller.stiffness_fit import (StiffnessFit, fit_gaussian_stiffness, load_stiffness_yaml,
                                            write_stiffness_yaml)
from panto_msgs_py.errors import PantoInputError

SPAN = 48.0


@pytest.fixture(scope='module')
def known_profile():
    # Eight well-separated Gaussians (centres within 2.5 m of an even spread, as the start assumes).
    a = (1800.0, 1200.0, 1500.0, 1000.0, 1600.0, 1100.0, 1400.0, 2000.0)
    b = tuple((np.arange(8) + 0.5) * 6.0 + np.array([-2.5, -0.3, 0.2, 0.8, -0.6, 0.1, 0.4, -0.2]))
    c = (2.5, 3.0, 3.2, 2.7, 3.4, 2.6, 3.1, 2.9)
    return StiffnessFit(a=a, b=b, c=c, span_m=SPAN)


def test_recovers_known_gaussians(known_profile):
    s = np.linspace(0.0, SPAN, 481)[:-1]
    fit = fit_gaussian_stiffness(s, known_profile.evaluate(s), SPAN, terms=8)
    order = np.argsort(fit.b)
    # Exact data, exact model: the fit reaches rounding level (measured 1e-13); 1e-8 leaves room for BLAS.
    assert fit.max_relative_error < 1e-8
    assert np.allclose(np.array(fit.a)[order], known_profile.a, rtol=1e-6)
    assert np.allclose(np.array(fit.b)[order], np.sort(known_profile.b), atol=1e-6)
    assert np.allclose(np.array(fit.c)[order], known_profile.c, rtol=1e-6)


def test_catenary_like_profile_within_two_percent():
    k_mid = 2000.0
    s = np.linspace(0.0, 2 * SPAN, 481)            # two spans: positions are reduced modulo the span
    k = k_mid / (1.0 - 0.5 * np.cos(2.0 * np.pi * s / SPAN))
    fit = fit_gaussian_stiffness(s, k, SPAN)
    assert fit.max_relative_error < 0.02           # the brief's bound; measured 3e-5
    check = np.linspace(0.0, SPAN, 1001)
    exact = k_mid / (1.0 - 0.5 * np.cos(2.0 * np.pi * check / SPAN))
    assert np.max(np.abs(fit.evaluate(check) - exact) / exact) < 0.02      # between the samples too
    # Span mean of k_mid/(1 - e cos) is k_mid/sqrt(1 - e^2) (a standard integral).
    assert math.isclose(fit.mean_stiffness, k_mid / math.sqrt(0.75), rel_tol=1e-3)


def test_periodic_and_mean(known_profile):
    s = np.array([0.3, 17.0, 47.9])
    assert np.allclose(known_profile.evaluate(s + 3 * SPAN), known_profile.evaluate(s), rtol=1e-12)
    # Continuity across a support: k(L - eps) ~ k(0 + eps).
    assert math.isclose(known_profile.evaluate(SPAN - 1e-9), known_profile.evaluate(1e-9), rel_tol=1e-8)
    grid = np.linspace(0.0, SPAN, 20001)[:-1]
    assert math.isclose(known_profile.mean_stiffness, float(np.mean(known_profile.evaluate(grid))), rel_tol=1e-9)
    assert isinstance(known_profile.evaluate(1.0), float)


def test_yaml_round_trip(tmp_path, known_profile):
    s = np.linspace(0.0, SPAN, 241)[:-1]
    fit = fit_gaussian_stiffness(s, known_profile.evaluate(s), SPAN)
    path = write_stiffness_yaml(tmp_path / 'stiffness' / 'beijing_tianjin.yaml', fit, 'beijing_tianjin',
                                {'source': 'unit test', 'speed_kmh': 360.0})
    raw = yaml.safe_load(path.read_text())
    assert raw['line'] == 'beijing_tianjin' and len(raw['terms']) == 8 and isinstance(raw['span_m'], float)
    loaded = load_stiffness_yaml(path)
    assert loaded.line_name == 'beijing_tianjin' and loaded.meta['source'] == 'unit test'
    assert np.allclose(loaded.fit.evaluate(s), fit.evaluate(s), rtol=1e-14)
    assert loaded.fit.mean_stiffness == pytest.approx(fit.mean_stiffness, rel=1e-14)


def test_yaml_rejects_unknown_and_edited_keys(tmp_path, known_profile):
    path = write_stiffness_yaml(tmp_path / 'k.yaml', known_profile, 'x')
    data = yaml.safe_load(path.read_text())
    data['terms'][0]['amplitude'] = 1.0
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(PantoInputError, match="unknown key 'amplitude'"):
        load_stiffness_yaml(path)
    del data['terms'][0]['amplitude']
    data['mean_stiffness_N_per_m'] = 1.0
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(PantoInputError, match='does not match the terms'):
        load_stiffness_yaml(path)


@pytest.mark.parametrize('args, match', [
    (([0.0, 1.0], [1.0], SPAN), '2 positions but 1 stiffness'),
    ((np.arange(30.0), -np.ones(30), SPAN), 'must be > 0'),
    ((np.arange(30.0), np.ones(30), 0.0), 'stiffness.span_m=0'),
    ((np.arange(10.0), np.ones(10), SPAN), 'cannot fit 8 terms'),
])
def test_bad_input_one_line(args, match):
    with pytest.raises(PantoInputError, match=match) as error:
        fit_gaussian_stiffness(*args)
    assert '\n' not in str(error.value)


def test_bad_terms():
    with pytest.raises(PantoInputError, match='stiffness.terms'):
        fit_gaussian_stiffness(np.arange(30.0), np.ones(30), SPAN, terms=0)
