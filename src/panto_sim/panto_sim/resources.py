"""Memory of a run, estimated from its size before anything is allocated.

A run holds (a) the plant's catenary matrices, which grow with the DOF count, and (b) the histories
the offline runner (``offline.simulate``) keeps per step, which grow with the step count. Every value
of ``PlantScenario`` may be in range while the product is not (``--speed 1 --spans 400 --dt 1e-5``:
6.9e9 steps), so the entry points call :func:`check_run_memory` with :func:`estimate_run_bytes`
and refuse in one line instead of failing inside numpy. The histories are not streamed: the
EN 50318 statistics and the plots need the whole trace, and a refused run costs nothing.
"""
import math
import os

from panto_msgs_py.errors import PantoInputError

#: Bytes per catenary DOF held by the plant: K and M (CSR), the sparse right-hand-side product with K
#: alone (newmark.CatenaryNewmark), the banded Cholesky factor and its unit-diagonal copy (half-bandwidth
#: 5: 6 rows each) and the state vectors. Measured with VmRSS (/proc/self/status) after building 12- and
#: 100-span Beijing-Tianjin plants and 50 steps (4608 and 38400 DOFs, +10.0 MB and +30.7 MB): the slope
#: is 613 B/DOF; 700 leaves a margin.
PLANT_BYTES_PER_DOF = 700
#: The rest of a plant build (droppers, mesh, element tables, contact caches) that does not scale with
#: the DOFs (the 12-span build's +10.0 MB less 4608 x 613 B = 7.1 MB), with margin.
PLANT_FIXED_BYTES = 8 * 1024 * 1024
#: float64 histories of ``offline.simulate`` per step: time, position, contact force, collector
#: acceleration, commanded and applied force, wire height (7) + displacement and velocity per mass
#: (2 n) + estimated state (2 n) and measured displacement (n) with a controller.
_SCALAR_HISTORIES = 7
#: Measured 214 B/step on a 12-span passive run (3 masses: 104 B of histories): numpy's allocation and
#: the result's copies double the arrays' own size.
HISTORY_OVERHEAD = 2.0


def estimate_run_bytes(steps, dofs, masses, supports, record_support_history=False):
    """Bytes a run of ``steps`` steps on ``dofs`` catenary DOFs needs beyond the interpreter itself."""
    per_step = 8 * (_SCALAR_HISTORIES + 2 * masses + 3 * masses)
    if record_support_history:
        per_step += 8 * supports
    histories = HISTORY_OVERHEAD * per_step * (int(steps) + 1)
    return int(histories + PLANT_BYTES_PER_DOF * int(dofs) + PLANT_FIXED_BYTES)


def run_size(line, scenario):
    """(steps, catenary DOFs, supports) of ``scenario`` on ``line`` by arithmetic, without building the plant.

    The numbers ``Plant`` computes (DOFs from above): beam elements of at most ``element_length_m`` on
    both wires between supports and droppers (at most one more element per gap than span/length), two
    DOFs (deflection, rotation) per node; the pantograph runs from mid first span to mid last span.
    """
    per_span = math.ceil(line.span_m / scenario.element_length_m - 1e-9) + len(line.dropper_positions_m)
    elements_per_wire = scenario.spans * per_span
    dofs = 4 * elements_per_wire
    travel_m = (scenario.spans - 1) * line.span_m
    steps = int(math.floor(travel_m / (scenario.speed_m_per_s * scenario.dt_s) + 1e-9))
    return steps, dofs, scenario.spans + 1


def machine_memory_bytes():
    """Memory available to a new allocation: MemAvailable of /proc/meminfo, else free physical pages."""
    try:
        with open('/proc/meminfo', encoding='ascii') as stream:
            for row in stream:
                if row.startswith('MemAvailable:'):
                    return int(row.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return os.sysconf('SC_AVPHYS_PAGES') * os.sysconf('SC_PAGE_SIZE')


def format_bytes(count):
    """``1.5 GiB``-style text."""
    value = float(count)
    for unit in ('B', 'KiB', 'MiB', 'GiB', 'TiB'):
        if value < 1024 or unit == 'TiB':
            return f'{value:.0f} {unit}' if unit == 'B' else f'{value:.1f} {unit}'
        value /= 1024


def check_run_memory(estimate, share=0.5, what='the run', available=None):
    """Refuse, in one line, a run whose ``estimate`` exceeds ``share`` of the machine's available memory."""
    available = machine_memory_bytes() if available is None else int(available)
    limit = share * available
    if estimate > limit:
        raise PantoInputError(
            f'{what} needs about {format_bytes(estimate)} of memory, more than {100 * share:.0f} % of the '
            f'{format_bytes(available)} available; use fewer spans, a larger dt or a higher speed')
    return estimate
