"""The one root exception type of linegraph; the CLI maps it to a clean exit code."""


class LinegraphError(Exception):
    """Base class of every error linegraph raises on purpose (bad input, bad config)."""


class ConfigError(LinegraphError, ValueError):
    """A configuration value out of its valid range."""


class DataError(LinegraphError, ValueError):
    """Input data that cannot be used: corrupt, truncated, non-finite, out of order."""
