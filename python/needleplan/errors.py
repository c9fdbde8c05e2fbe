"""The exceptions needleplan raises.

Every error the command line reports in one line is raised here with the same message
(the library's, without the CLI's ``error:`` prefix and command context). Each class
is a :class:`needleplan.Error` and also the built-in exception a Python user expects:
``except ValueError`` catches a bad scenario value, ``except FileNotFoundError`` a
missing input file. Ctrl-C during a long call raises :class:`KeyboardInterrupt`.
"""


class Error(Exception):
    """Base class of every needleplan error."""


class ScenarioError(Error, ValueError):
    """A scenario key or value is invalid (unknown key, out of range, NaN, wrong type)."""


class InputError(Error, ValueError):
    """The input cannot be planned on (bad array, singular affine, entry outside...)."""


class NiftiError(Error, ValueError):
    """A NIfTI file is malformed, truncated or unsupported."""


class NotFoundError(Error, FileNotFoundError):
    """An input file does not exist."""


class FileError(Error, OSError):
    """Reading or writing a file failed at the operating-system level."""


class GpuError(Error, RuntimeError):
    """No usable GPU adapter or device (with ``backend="gpu"``, or for figures)."""


class InternalError(Error, RuntimeError):
    """A bug in needleplan (a Rust panic, caught before it reached Python)."""


__all__ = [
    "Error",
    "ScenarioError",
    "InputError",
    "NiftiError",
    "NotFoundError",
    "FileError",
    "GpuError",
    "InternalError",
]
