"""The zero-phase Butterworth low-pass of the figures of merit, in numpy alone.

EN 50318:2002 evaluates the contact force on its 0-20 Hz band; ``panto_sim.metrics`` low-passes it
(and the collector acceleration) with a 4th-order Butterworth run forward and backward. Written
with scipy.signal that costs its import, ~0.8 s (it loads scipy.optimize, scipy.stats, ... and
parses the docstrings of some 650 functions at import), more than a passive 12-span run's
statistics, plot and start-up together. This module computes the same numbers, bit for bit: it
follows scipy 1.17's ``butter(order, cutoff, fs=rate, output='sos')`` (``buttap``, ``lp2lp_zpk``,
``bilinear_zpk``, ``zpk2sos`` with the digital default pairing 'nearest') and
``sosfiltfilt(sos, x)`` (odd extension of 3 * ntaps samples, ``sosfilt_zi`` initial conditions,
the transposed direct form II of ``_sosfilt``) operation for operation, low-pass and 1-D only.
tests/test_butterworth.py holds it equal to scipy.signal over orders, cut-offs, rates and signals.
"""
import numpy as np


def butter_lowpass_sos(order, cutoff_hz, sample_rate_hz):
    """Second-order sections (n, 6) of the digital Butterworth low-pass = scipy.signal.butter(..., output='sos')."""
    wn = np.asarray(cutoff_hz, dtype=np.float64) / (float(sample_rate_hz) / 2)
    if wn <= 0 or wn >= 1:
        raise ValueError(f'cut-off {cutoff_hz} Hz must lie in (0, {sample_rate_hz / 2}) Hz')
    # the analog prototype (buttap): poles on the unit circle's left half, no zeros, gain 1
    z = np.asarray([], dtype=np.float64)
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * order))
    k = 1.0
    # pre-warped for the bilinear transform at fs = 2 (Wn is a fraction of Nyquist), then lp2lp_zpk
    fs = 2.0
    warped = float(2 * fs * np.tan(np.pi * wn / fs))
    degree = p.shape[0] - z.shape[0]
    z, p, k = warped * z, warped * p, k * warped ** degree
    # bilinear_zpk: s = 2 fs (z - 1) / (z + 1); the zeros at infinity go to z = -1
    fs2 = 2.0 * fs
    z_digital = np.concatenate((((fs2 + z) / (fs2 - z)), -np.ones(degree)))
    p_digital = (fs2 + p) / (fs2 - p)
    k_digital = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    return _zpk2sos(z_digital, p_digital, k_digital)


def sosfiltfilt(sos, signal):
    """Forward-backward filtering of the 1-D ``signal`` by ``sos`` = scipy.signal.sosfiltfilt(sos, signal)."""
    sos = np.asarray(sos, dtype=np.float64)
    x = np.asarray(signal)
    n_sections = sos.shape[0]
    ntaps = 2 * n_sections + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    edge = ntaps * 3
    if x.shape[0] <= edge:
        raise ValueError(f'The length of the input vector x must be greater than padlen, which is {edge}.')
    ext = np.concatenate((2 * x[0:1] - x[edge:0:-1], x, 2 * x[-1:] - x[-2:-(edge + 2):-1]))
    zi = _sosfilt_zi(sos)
    y = _sosfilt(sos, ext, zi * ext[0:1])
    y = _sosfilt(sos, y[::-1], zi * y[-1:])
    return y[::-1][edge:-edge]


def _sosfilt(sos, x, zi):
    """The cascade of transposed direct form II sections (scipy.signal._sosfilt) on a copy of ``x``.

    One section after the other over the whole signal: each output sample sees the same operations
    in the same order as scipy's sample-by-sample loop over the sections.
    """
    values = np.asarray(x, dtype=np.float64).tolist()
    for section in range(sos.shape[0]):
        b0, b1, b2, _, a1, a2 = (float(c) for c in sos[section])
        z0, z1 = float(zi[section, 0]), float(zi[section, 1])
        filtered = []
        for x_cur in values:
            x_new = b0 * x_cur + z0
            z0 = b1 * x_cur - a1 * x_new + z1
            z1 = b2 * x_cur - a2 * x_new
            filtered.append(x_new)
        values = filtered
    return np.array(values, dtype=np.float64)


def _sosfilt_zi(sos):
    """Initial states of the step response's steady state (scipy.signal.sosfilt_zi)."""
    zi = np.empty((sos.shape[0], 2), dtype=sos.dtype)
    scale = 1.0
    for section in range(sos.shape[0]):
        b = sos[section, :3]
        a = sos[section, 3:]
        zi[section, ...] = scale * _lfilter_zi(b, a)
        scale *= np.sum(b) / np.sum(a)
    return zi


def _lfilter_zi(b, a):
    """scipy.signal.lfilter_zi of one section (a[0] is 1 for zpk2sos's sections)."""
    if a[0] != 1.0:
        b = b / a[0]
        a = a / a[0]
    n = max(a.shape[0], b.shape[0])
    companion = np.zeros((n - 1, n - 1), dtype=(-a[1:] / (1.0 * a[0:1])).dtype)   # scipy.linalg.companion
    companion[0, :] = -a[1:] / (1.0 * a[0:1])
    companion[np.arange(1, n - 1), np.arange(0, n - 2)] = 1
    i_minus_a = np.eye(n - 1) - companion.T
    return np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0])


def _zpk2sos(z, p, k):
    """scipy.signal.zpk2sos(z, p, k) for a digital filter, pairing 'nearest'."""
    p = np.concatenate((p, np.zeros(max(len(z) - len(p), 0))))
    z = np.concatenate((z, np.zeros(max(len(p) - len(z), 0))))
    n_sections = (max(len(p), len(z)) + 1) // 2
    if len(p) % 2 == 1:
        p = np.concatenate((p, [0.0]))
        z = np.concatenate((z, [0.0]))
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    k = np.asarray(k).real

    def idx_worst(poles):          # the pole closest to the unit circle
        return np.argmin(np.abs(1 - np.abs(poles)))

    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):
        p1_idx = idx_worst(p)
        p1 = p[p1_idx]
        p = np.delete(p, p1_idx)
        if np.isreal(p1) and np.isreal(p).sum() == 0:
            z1_idx = _nearest_real_complex_idx(z, p1, 'real')
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_zpksos([z1, 0], [p1, 0])
        elif len(p) + 1 == len(z) and not np.isreal(p1) and np.isreal(p).sum() == 1 and np.isreal(z).sum() == 1:
            z1_idx = _nearest_real_complex_idx(z, p1, 'complex')
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_zpksos([z1, z1.conj()], [p1, p1.conj()])
        else:
            if np.isreal(p1):
                real_indices = np.flatnonzero(np.isreal(p))
                p2_idx = real_indices[idx_worst(p[real_indices])]
                p2 = p[p2_idx]
                p = np.delete(p, p2_idx)
            else:
                p2 = p1.conj()
            if len(z) > 0:
                z1_idx = _nearest_real_complex_idx(z, p1, 'any')
                z1 = z[z1_idx]
                z = np.delete(z, z1_idx)
                if not np.isreal(z1):
                    sos[si] = _single_zpksos([z1, z1.conj()], [p1, p2])
                elif len(z) > 0:
                    z2_idx = _nearest_real_complex_idx(z, p1, 'real')
                    z2 = z[z2_idx]
                    z = np.delete(z, z2_idx)
                    sos[si] = _single_zpksos([z1, z2], [p1, p2])
                else:
                    sos[si] = _single_zpksos([z1], [p1, p2])
            else:
                sos[si] = _single_zpksos([], [p1, p2])
    sos[0][:3] *= k
    return sos


def _cplxreal(z, tol=None):
    """Complex elements (one of each conjugate pair, averaged) and real elements, sorted (scipy's _cplxreal)."""
    z = np.atleast_1d(z)
    if z.size == 0:
        return z, z
    if tol is None:
        tol = 100 * np.finfo((1.0 * z).dtype).eps
    z = z[np.lexsort((abs(z.imag), z.real))]
    real_indices = abs(z.imag) <= tol * abs(z)
    zr = z[real_indices].real
    if len(zr) == len(z):
        return np.array([]), zr
    z = z[~real_indices]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    if len(zp) != len(zn):
        raise ValueError('Array contains complex value with no matching conjugate.')
    same_real = np.diff(zp.real) <= tol * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    run_starts = np.nonzero(diffs > 0)[0]
    run_stops = np.nonzero(diffs < 0)[0]
    for start, stop in zip(run_starts, run_stops + 1):
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    if any(abs(zp - zn.conj()) > tol * abs(zn)):
        raise ValueError('Array contains complex value with no matching conjugate.')
    return (zp + zn.conj()) / 2, zr


def _nearest_real_complex_idx(fro, to, which):
    order = np.argsort(np.abs(fro - to))
    if which == 'any':
        return order[0]
    mask = np.isreal(fro[order])
    if which == 'complex':
        mask = ~mask
    return order[np.nonzero(mask)[0][0]]


def _single_zpksos(z, p):
    """One section [b0 b1 b2 1 a1 a2] of unit gain from its zeros and poles (scipy's _single_zpksos, zpk2tf)."""
    sos = np.zeros(6)
    z = np.atleast_1d(np.asarray(z))
    p = np.atleast_1d(np.asarray(p))
    k = np.atleast_1d(np.asarray(1, dtype=np.result_type(np.real(z), np.real(p), 1)))
    if k.dtype.kind in 'iub':
        k = k.astype(np.float64)
    b = np.multiply(k, _poly(z))
    a = np.atleast_1d(np.asarray(_poly(p)))
    sos[3 - len(b):3] = b
    sos[6 - len(a):6] = a
    return sos


def _poly(zeros):
    """Polynomial coefficients from its roots (scipy.signal._polyutils.poly): real for conjugate roots."""
    zeros = np.atleast_1d(np.asarray(zeros))
    if zeros.shape[0] == 0:
        return np.asarray(1.0, dtype=np.real(zeros).dtype)
    a = np.ones((1,), dtype=zeros.dtype)
    one = np.ones_like(zeros[0])
    for zero in zeros:
        a = np.convolve(a, np.stack((one, -zero)), mode='full')
    if np.iscomplexobj(a):
        roots = np.asarray(zeros, dtype=np.complex128)
        if np.all(np.sort(np.imag(roots)) == np.sort(np.imag(np.conj(roots)))):
            a = np.array(np.real(a), copy=True)
    return a
