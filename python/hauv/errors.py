"""hauv's exceptions. Every invalid input raises a HauvError that is also either a
ValueError (a value of the right kind but not allowed) or a TypeError (a value of the wrong
kind), so callers can catch hauv's errors, Python's usual classes, or both. The Rust core
raises these same classes (its bindings look them up here)."""


class HauvError(Exception):
    """Invalid input to hauv: the message names the parameter and what is allowed.

    Examples
    --------
    >>> import hauv
    >>> try:
    ...     hauv.Scenario(dt=-1.0)
    ... except hauv.HauvError as exc:
    ...     print(type(exc).__name__, isinstance(exc, ValueError))
    ParameterError True
    """


class ParameterError(HauvError, ValueError):
    """A parameter outside its allowed range (or not finite)."""


class ShapeError(HauvError, ValueError):
    """An array of the wrong shape or length."""


class ModelError(HauvError, ValueError):
    """A vehicle or thruster layout that cannot be simulated."""


class ChoiceError(HauvError, ValueError):
    """A name that is not one of the allowed choices."""


class HauvTypeError(HauvError, TypeError):
    """A value of the wrong kind (a string, a boolean or a complex number where a real number
    belongs, a string where a layout belongs)."""


class ConfigError(HauvError, ValueError):
    """A scenario file that cannot be read as a Scenario (unknown key, wrong type, a path
    that is not a readable file)."""


class ControllerError(HauvError, ValueError):
    """A user's own control law (`hauv.Controller`, `hauv.NativeController`) failed: it
    raised, answered the wrong shape or a non-finite force, or returned a nonzero code. The
    message names the run and the control step."""
