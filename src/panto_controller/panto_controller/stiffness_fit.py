"""Span-periodic sum-of-Gaussians fit of the static catenary stiffness (Zhang et al. 2019, Eq. 9).

Eq. (9) writes k(t) = sum_i a_i exp(-((v t - b_i) / c_i)^2) with eight terms. We fit the same
sum against the position s within a span, s = (v t) mod L, because the stiffness is a property of
the line, not of the speed. Eq. (9) is not periodic: a Gaussian near a support would be cut at
s = 0 and s = L, and k would jump there. We therefore sum each Gaussian over its periodic images
(s - b_i + j L for j = -2..2), which keeps k smooth across supports; with c_i <= L/2 the images
beyond |j| = 2 weigh less than e^-25.

The fit is deterministic: b_i start evenly spread over the span, c_i at the spacing L/terms, and
a_i from a linear least-squares solve at those b_i, c_i (the sum is linear in a_i); then
:func:`scipy.optimize.least_squares` (the engine of ``curve_fit``; Levenberg-Marquardt, analytic
Jacobian, widths kept in (L/1000, L/2) by a sigmoid) refines all 3*terms parameters. A second start with half the width guards against a local minimum;
the better of the two is kept.

``write_stiffness_yaml``/``load_stiffness_yaml`` store a fit under ``config/stiffness/`` for the
``panto design stiffness`` CLI (wired by the plant side).
"""
import dataclasses
import datetime
import math
import pathlib

import numpy as np
import yaml

from panto_msgs_py.config import load_yaml_mapping, reject_unknown_keys
from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.output_files import atomic_output
from panto_msgs_py.strict_yaml import refuse_bool

_IMAGES = np.arange(-2, 3)


def _periodic_gaussians(positions, a, b, c, span):
    """k(s) = sum_i a_i sum_j exp(-((s mod L - b_i + j L) / c_i)^2), vectorised over s."""
    s = np.mod(np.asarray(positions, dtype=float), span)
    offsets = s[..., None, None] - np.asarray(b)[:, None] + _IMAGES * span      # (..., terms, images)
    return np.sum(np.asarray(a)[:, None] * np.exp(-(offsets / np.asarray(c)[:, None]) ** 2), axis=(-1, -2))


@dataclasses.dataclass(frozen=True)
class StiffnessFit:
    """Fitted coefficients a_i (N/m), b_i (m, in [0, L)), c_i (m) of Eq. (9) over one span L (m)."""

    a: tuple
    b: tuple
    c: tuple
    span_m: float
    rms_error: float = float('nan')
    max_relative_error: float = float('nan')

    def __post_init__(self):
        span = require_range('stiffness.span_m', self.span_m, 0.0, low_open=True, unit='m')
        if not (len(self.a) == len(self.b) == len(self.c)) or len(self.a) == 0:
            raise PantoInputError(
                f'stiffness: a, b, c must have the same non-zero length, got {len(self.a)}, {len(self.b)}, {len(self.c)}')
        a = tuple(require_range(f'stiffness.a[{i}]', value, unit='N/m') for i, value in enumerate(self.a))
        b = tuple(float(np.mod(require_range(f'stiffness.b[{i}]', value, unit='m'), span)) for i, value in enumerate(self.b))
        c = tuple(require_range(f'stiffness.c[{i}]', value, 0.0, span / 2.0, low_open=True, unit='m')
                  for i, value in enumerate(self.c))
        object.__setattr__(self, 'span_m', span)
        object.__setattr__(self, 'a', a)
        object.__setattr__(self, 'b', b)
        object.__setattr__(self, 'c', c)
        object.__setattr__(self, 'rms_error', float(self.rms_error))
        object.__setattr__(self, 'max_relative_error', float(self.max_relative_error))

    @property
    def terms(self):
        return len(self.a)

    def evaluate(self, position_m):
        """k at the position(s) along the line in m (periodic over spans), in N/m."""
        values = _periodic_gaussians(position_m, self.a, self.b, self.c, self.span_m)
        return float(values) if np.ndim(position_m) == 0 else values

    @property
    def mean_stiffness(self):
        """Span mean (1/L) int_0^L k(s) ds = sum_i a_i c_i sqrt(pi) / L in N/m (exact for the periodic sum)."""
        return float(sum(a * c for a, c in zip(self.a, self.c)) * math.sqrt(math.pi) / self.span_m)

    def to_dict(self):
        return {
            'span_m': float(self.span_m),
            'terms': [{'a_N_per_m': float(a), 'b_m': float(b), 'c_m': float(c)} for a, b, c in zip(self.a, self.b, self.c)],
            'mean_stiffness_N_per_m': self.mean_stiffness,
            'rms_error_N_per_m': float(self.rms_error),
            'max_relative_error': float(self.max_relative_error),
        }


def fit_gaussian_stiffness(positions_m, stiffness_N_per_m, span_m, terms=8, *, max_evaluations=400):
    """Fit Eq. (9) (periodic over spans) to static stiffness samples k(s).

    Parameters
    ----------
    positions_m : array_like
        Positions along the line in m (any number of spans; reduced modulo ``span_m``).
    stiffness_N_per_m : array_like
        Static stiffness at those positions in N/m (> 0).
    span_m : float
        Span length L in m.
    terms : int
        Number of Gaussians (Eq. 9 uses 8).
    max_evaluations : int
        Residual evaluations per start; the fit of a smooth profile creeps on in a flat valley long
        after it is good to 1e-4 (measured: 3e-5 of a 1/(1 - 0.5 cos) profile after 400).

    Returns
    -------
    StiffnessFit
        Coefficients with ``rms_error`` (N/m) and ``max_relative_error`` on the samples.

    """
    span = require_range('stiffness.span_m', span_m, 0.0, low_open=True, unit='m')
    if isinstance(terms, bool) or not isinstance(terms, (int, np.integer)) or not 1 <= terms <= 32:
        raise PantoInputError(f'stiffness.terms={terms!r} must be an integer in [1, 32]')
    s = np.asarray(positions_m, dtype=float).ravel()
    k = np.asarray(stiffness_N_per_m, dtype=float).ravel()
    if s.shape != k.shape:
        raise PantoInputError(f'stiffness: {s.size} positions but {k.size} stiffness values; they must match')
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(k))):
        raise PantoInputError('stiffness: positions_m and stiffness_N_per_m must be finite numbers')
    if np.any(k <= 0.0):
        raise PantoInputError(f'stiffness: stiffness_N_per_m must be > 0 N/m everywhere (min {k.min():g})')
    if s.size < 3 * terms:
        raise PantoInputError(f'stiffness: {s.size} samples cannot fit {terms} terms ({3 * terms} coefficients); give more samples')
    s_mod = np.mod(s, span)
    scale = float(np.mean(k))

    width_min, width_max = span / 1000.0, span / 2.0

    def widths(theta):
        # c = c_min + (c_max - c_min) sigmoid(theta) keeps L/1000 < c < L/2 without bounds, so that MINPACK's
        # Levenberg-Marquardt ('lm') applies: it needs no threaded BLAS, which made 'trf' 10x slower on a busy
        # 2-core machine. b needs no bound (the sum is periodic in b).
        sigmoid = 0.5 * (1.0 + np.tanh(0.5 * theta))
        return width_min + (width_max - width_min) * sigmoid, (width_max - width_min) * sigmoid * (1.0 - sigmoid)

    def unpack(p):
        c, dc_dtheta = widths(p[2 * terms:])
        return p[:terms], p[terms:2 * terms], c, dc_dtheta

    def residual(p):
        a, b, c, _ = unpack(p)
        return _periodic_gaussians(s_mod, a, b, c, span) - k / scale

    def jacobian(p):
        # d/da_i, d/db_i, d/dc_i of sum_j a_i g_ij with g_ij = exp(-(r_ij/c_i)^2), r_ij = s - b_i + j L.
        a, b, c, dc_dtheta = unpack(p)
        r = s_mod[:, None, None] - b[:, None] + _IMAGES * span                  # (samples, terms, images)
        g = np.exp(-(r / c[:, None]) ** 2)
        d_a = g.sum(axis=2)
        d_b = a * (g * 2.0 * r / c[:, None] ** 2).sum(axis=2)
        d_c = a * (g * 2.0 * r ** 2 / c[:, None] ** 3).sum(axis=2)
        return np.concatenate([d_a, d_b, d_c * dc_dtheta], axis=1)

    import scipy.optimize        # lazy: ~0.3 s of import that a run reading the stored fit must not pay
    best = None
    # Deterministic starts: centres spread evenly over the span, widths at the spacing and at half of it
    # (two starts because a sum of Gaussians has local minima), amplitudes by linear least squares.
    for width_factor in (1.0, 0.5):
        b0 = (np.arange(terms) + 0.5) * span / terms
        c0 = np.clip(np.full(terms, width_factor * span / terms), 1.01 * width_min, 0.99 * width_max)
        basis = np.stack([_periodic_gaussians(s_mod, np.eye(terms)[i], b0, c0, span) for i in range(terms)], axis=1)
        a0 = np.linalg.lstsq(basis, k, rcond=None)[0]
        fraction = (c0 - width_min) / (width_max - width_min)
        theta0 = np.log(fraction / (1.0 - fraction))
        # least_squares is the engine of curve_fit; called directly so that an evaluation limit returns the
        # best fit so far (judged by rms/max error below) instead of raising.
        result = scipy.optimize.least_squares(residual, np.concatenate([a0 / scale, b0, theta0]), jac=jacobian,
                                              method='lm', x_scale='jac', max_nfev=max_evaluations,
                                              ftol=1e-12, xtol=1e-12, gtol=1e-12)
        if np.all(np.isfinite(result.x)) and (best is None or result.cost < best.cost):
            best = result
    if best is None:
        raise PantoInputError('stiffness: the Gaussian fit diverged (non-finite coefficients)')
    a, b, c, _ = unpack(best.x)
    a = a * scale
    residual = _periodic_gaussians(s_mod, a, b, c, span) - k
    return StiffnessFit(a=tuple(a), b=tuple(b), c=tuple(c), span_m=span,
                        rms_error=float(np.sqrt(np.mean(residual ** 2))),
                        max_relative_error=float(np.max(np.abs(residual) / k)))


_FILE_KEYS = {'line', 'span_m', 'terms', 'mean_stiffness_N_per_m', 'rms_error_N_per_m', 'max_relative_error', 'meta'}
_TERM_KEYS = {'a_N_per_m', 'b_m', 'c_m'}


@dataclasses.dataclass(frozen=True)
class StiffnessFile:
    """A stiffness fit as stored in ``config/stiffness/LINE.yaml``."""

    line_name: str
    fit: StiffnessFit
    meta: dict


def stiffness_fit_from_dict(data, where='stiffness'):
    """Build a :class:`StiffnessFit` from the mapping written by :meth:`StiffnessFit.to_dict`."""
    reject_unknown_keys(where, data, _FILE_KEYS)
    for key in ('span_m', 'terms'):
        if key not in data:
            raise PantoInputError(f'{where}: missing key {key!r}')
    rows = data['terms']
    if not isinstance(rows, list) or not rows:
        raise PantoInputError(f'{where}: terms must be a non-empty list of {{a_N_per_m, b_m, c_m}}')
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            raise PantoInputError(f'{where}: terms[{i}] must be a mapping with a_N_per_m, b_m, c_m')
        reject_unknown_keys(f'{where}: terms[{i}]', row, _TERM_KEYS)
        missing = sorted(_TERM_KEYS - set(row))
        if missing:
            raise PantoInputError(f'{where}: terms[{i}] misses key {missing[0]!r}')
    for i, row in enumerate(rows):
        for key in _TERM_KEYS:
            refuse_bool(f'{where}: terms[{i}].{key}', row[key])
    for key in ('span_m', 'rms_error_N_per_m', 'max_relative_error', 'mean_stiffness_N_per_m'):
        refuse_bool(f'{where}: {key}', data.get(key))
    fit = StiffnessFit(a=tuple(r['a_N_per_m'] for r in rows), b=tuple(r['b_m'] for r in rows),
                       c=tuple(r['c_m'] for r in rows), span_m=data['span_m'],
                       rms_error=data.get('rms_error_N_per_m', float('nan')),
                       max_relative_error=data.get('max_relative_error', float('nan')))
    if 'mean_stiffness_N_per_m' in data:
        stored = require_range(f'{where}: mean_stiffness_N_per_m', data['mean_stiffness_N_per_m'])
        if not math.isclose(stored, fit.mean_stiffness, rel_tol=1e-6):
            raise PantoInputError(
                f'{where}: mean_stiffness_N_per_m={stored:g} does not match the terms ({fit.mean_stiffness:g}); the file was edited by hand')
    return fit


def write_stiffness_yaml(path, fit, line_name, meta=None, *, overwrite=True):
    """Write ``fit`` for line ``line_name`` to ``path`` (YAML, floats as floats); returns the path.

    Written to ``NAME.partial.yaml`` and renamed on success (:func:`~panto_msgs_py.output_files.atomic_output`);
    ``overwrite=False`` refuses an existing file.
    """
    if not isinstance(fit, StiffnessFit):
        raise PantoInputError(f'write_stiffness_yaml: fit must be a StiffnessFit, got {type(fit).__name__}')
    meta = dict(meta or {})
    meta.setdefault('written_utc', datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ'))
    data = {'line': str(line_name)}
    data.update(fit.to_dict())
    data['meta'] = meta
    path = pathlib.Path(path)
    header = (f'# Static catenary stiffness of line {line_name}: Zhang et al. 2019, Eq. 9, fitted against the position\n'
              f'# s within a span (periodic: each Gaussian is summed over its images s - b + j*span_m).\n'
              f'# k(s) = sum_i a_i exp(-((s - b_i)/c_i)^2); written by panto_controller.stiffness_fit.\n')
    with atomic_output(path, overwrite=overwrite, what='stiffness file') as temporary:
        with open(temporary, 'w', encoding='utf-8') as stream:
            stream.write(header)
            yaml.safe_dump(data, stream, sort_keys=False, default_flow_style=None)
    return path


def load_stiffness_yaml(path):
    """Read a file written by :func:`write_stiffness_yaml`; returns a :class:`StiffnessFile`."""
    data = load_yaml_mapping(path)
    fit = stiffness_fit_from_dict(data, where=str(path))
    meta = data.get('meta') or {}
    if not isinstance(meta, dict):
        raise PantoInputError(f'{path}: meta must be a mapping')
    return StiffnessFile(line_name=str(data.get('line', pathlib.Path(path).stem)), fit=fit, meta=meta)
