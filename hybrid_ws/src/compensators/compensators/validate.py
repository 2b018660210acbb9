"""ConfigError and the checks every configuration value passes (ranges from :mod:`.params`)."""

from .params import check_value, finite_number

__all__ = ['checked', 'ConfigError', 'finite']


class ConfigError(ValueError):
    """A configuration value is out of range; the message names it and what is allowed."""


def finite(name, value, lo=None, hi=None):
    """Return ``value`` as a finite float within ``[lo, hi]``; :class:`ConfigError` if not."""
    return finite_number(name, value, lo, hi, error=ConfigError)


def checked(name, value, label=None):
    """Return ``value`` checked against the range of parameter ``name`` in the table."""
    return check_value(name, value, label=label, error=ConfigError)
