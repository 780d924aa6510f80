"""The one exception type for bad input, shared by the model, the file readers and the nodes (the
rules a value must satisfy, and the one-line message, are in :mod:`tugwar_ros.validation`)."""


class TugwarInputError(ValueError):
    """Invalid user input: a motor, a file, an argument or a parameter.

    The message is a single line that names what is wrong (file, motor, helix, field, value)
    and what is allowed, ready to be printed to a user as it is.
    """
