"""Exceptions that tell the user what to change. The CLI prints them without a traceback."""


class QuadformationError(Exception):
    """Base class for every error quadformation raises on purpose."""


class ParameterError(QuadformationError, ValueError):
    """A parameter is missing, of the wrong type, or not physical."""


class ScenarioError(QuadformationError, ValueError):
    """A scenario file is malformed or holds an unknown key or bad value."""


class UnregisteredLawError(ScenarioError):
    """A scenario names a control law that is not registered in this process (a plug-in
    not installed, or a law registered from Python in another process)."""


class DivergenceError(QuadformationError, RuntimeError):
    """The simulation left the physically meaningful range (NaN, runaway state)."""


class RenderError(QuadformationError, RuntimeError):
    """Off-screen rendering could not start or failed."""


class OutputError(QuadformationError, OSError):
    """An output folder or file cannot be written."""
