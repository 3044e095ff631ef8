"""Exceptions raised by modalparts.

Every error a user can cause (a bad file, a bad parameter) is an
:class:`InputError`; the command line turns any :class:`ModalPartsError`
into one line on stderr and exit code 2.
"""

__all__ = ["ModalPartsError", "InputError", "SolverError", "check_int"]


class ModalPartsError(Exception):
    """Base class of every error modalparts raises on purpose."""


class InputError(ModalPartsError, ValueError):
    """The input (file, geometry or parameter) cannot be processed as given."""


class SolverError(ModalPartsError, RuntimeError):
    """A numerical stage (factorization, eigensolver) failed."""


def check_int(value, name: str, minimum: int, what: str | None = None) -> int:
    """`value` as an int if it is an integer >= `minimum`, else an InputError naming it."""
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        kind = what or ("a positive integer" if minimum == 1 else f"an integer >= {minimum}")
        raise InputError(f"`{name}` must be {kind}, got {value!r}")
    return int(value)
