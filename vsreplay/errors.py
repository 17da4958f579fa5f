"""The project's exception types.

Every error caused by bad input (a spec, a dataset, a CLI argument) is a
:class:`VsreplayError`; its message names the file, field or frame, what was
expected and what was found. The CLI prints it on one line and exits with 2.
"""


class VsreplayError(Exception):
    """Bad input: the message says where, what was expected and what was found."""


class SpecError(VsreplayError):
    """A scenario spec (TOML file or ``--set`` override) is invalid."""


class DatasetError(VsreplayError):
    """A dataset folder is incomplete, altered or of an unknown format."""


class InputError(VsreplayError):
    """Any other bad input: an argument, an image folder, a trajectory file."""
