"""The one exception type for bad input, shared by the model, the file readers and the nodes, and
the type tests its checks share (a bool is not a number: ``True`` would pass as 1)."""

import numpy as np


def is_integer(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def is_real(value) -> bool:
    """A Python int or float (numpy floats included: they are floats), not a bool; NaN and inf too."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class TugwarInputError(ValueError):
    """Invalid user input: a motor, a file, an argument or a parameter.

    The message is a single line that names what is wrong (file, motor, helix, field, value)
    and what is allowed, ready to be printed to a user as it is.
    """
