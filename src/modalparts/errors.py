"""Exceptions raised by modalparts.

Every error a user can cause (a bad file, a bad parameter) is an
:class:`InputError`; the command line turns any :class:`ModalPartsError`
into one line on stderr and exit code 2.
"""

__all__ = ["ModalPartsError", "InputError", "SolverError"]


class ModalPartsError(Exception):
    """Base class of every error modalparts raises on purpose."""


class InputError(ModalPartsError, ValueError):
    """The input (file, geometry or parameter) cannot be processed as given."""


class SolverError(ModalPartsError, RuntimeError):
    """A numerical stage (factorization, eigensolver) failed."""
