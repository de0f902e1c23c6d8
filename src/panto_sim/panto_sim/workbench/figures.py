"""Matplotlib set-up and the figures the offline commands share (PNG, headless).

matplotlib is imported on first use: a run that writes no figure does not pay its import.
"""
import pathlib

from panto_sim.metrics import lowpass


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib            # lazy: ~0.5 s of import that a --no-plot run must not pay
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def save_figure(figure, path, dpi=110):
    """Write ``figure`` to ``path`` (directories created), close it, return the path as a string."""
    plt = pyplot()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    plt.close(figure)
    return str(path)


def plot_contact_force(path, series, labels, title):
    """Contact force (0-20 Hz) against position, one curve per run (RunResult), the section shaded."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(10, 4))
    for result, label in zip(series, labels):
        axis.plot(result.position_m, lowpass(result.contact_force_N, 1.0 / result.dt_s), label=label, linewidth=0.8)
    section = series[0].section_m
    axis.axvspan(section[0], section[1], color='0.9', label='analysis section')
    axis.set_xlabel('position along the line [m]')
    axis.set_ylabel('contact force, 0-20 Hz [N]')
    axis.set_title(title)
    axis.legend(loc='upper right')
    axis.grid(True, linewidth=0.3)
    figure.tight_layout()
    return save_figure(figure, path, dpi=120)


def plot_design_sweep(path, rows, title):
    """sigma(F) reduction against RMS control force, one point per feasible (u_max, rho)."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(6, 4))
    ok = [r for r in rows if 'infeasible' not in r]
    axis.plot([r['control_force_rms_N'] for r in ok], [r['contact_force_std_reduction_percent'] for r in ok], 'o')
    for r in ok:
        axis.annotate(f"{r['u_max_N']:g} N, {r['rho_N2s']:g}",
                      (r['control_force_rms_N'], r['contact_force_std_reduction_percent']), fontsize=7)
    axis.set_xlabel('RMS control force [N]')
    axis.set_ylabel('σ(F) reduction [%]')
    axis.set_title(title)
    axis.grid(True, linewidth=0.3)
    figure.tight_layout()
    return save_figure(figure, path)
