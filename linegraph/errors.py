"""The one root exception type of linegraph (the CLI maps it to a clean exit code), and the one
way a message is put on one line."""

import re

_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|bool_?)\d*\(([^()]*)\)")


def one_line(exc: BaseException | str, limit: int = 400) -> str:
    """An exception's (or any) text on one line for a message: whitespace runs folded, numpy
    scalar reprs (``np.float64(0.5)``) shown as plain numbers, cut to ``limit`` characters."""
    text = _NUMPY_SCALAR.sub(r"\1", " ".join(str(exc).split())) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


class LinegraphError(Exception):
    """Base class of every error linegraph raises on purpose (bad input, bad config)."""


class ConfigError(LinegraphError, ValueError):
    """A configuration value out of its valid range."""


class DataError(LinegraphError, ValueError):
    """Input data that cannot be used: corrupt, truncated, non-finite, out of order."""


class CoverageWarning(UserWarning):
    """Part of a run has no data behind it: a truth that covers only part of the estimate, a
    sensor that ends early or stalls. The run goes on and says which part and how much."""
