"""One exception type for every user-facing input error.

Entry points catch :class:`PantoInputError`, print its one-line message and exit with status 2,
so a mistyped parameter never ends in a traceback.
"""

EXIT_BAD_INPUT = 2


class PantoInputError(ValueError):
    """Bad user input: the message names the parameter, the value and what is allowed."""


def require_finite(name, value):
    """Return ``float(value)`` or raise when it is not a finite number."""
    import math
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise PantoInputError(f'{name}={value!r} is not a number') from None
    if not math.isfinite(number):
        raise PantoInputError(f'{name}={value!r} must be a finite number')
    return number


def require_range(name, value, low=None, high=None, *, low_open=False, high_open=False, unit=''):
    """Return ``value`` as float if it lies in the given range, else raise one line naming it."""
    number = require_finite(name, value)
    unit_text = f' {unit}' if unit else ''
    too_low = low is not None and (number <= low if low_open else number < low)
    too_high = high is not None and (number >= high if high_open else number > high)
    if too_low or too_high:
        left = '(' if low_open else '['
        right = ')' if high_open else ']'
        low_text = '-inf' if low is None else f'{low:g}'
        high_text = 'inf' if high is None else f'{high:g}'
        raise PantoInputError(
            f'{name}={number:g}{unit_text} is outside the allowed range {left}{low_text}, {high_text}{right}{unit_text}')
    return number
