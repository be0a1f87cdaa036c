"""The one error type of the bag layer: input that is not a usable ROS bag, named by file."""

from __future__ import annotations

from linegraph.errors import DataError


class BagError(DataError):
    """A bag that cannot be read or used: missing, not a bag, truncated or corrupt, a topic it
    lacks, a message type the role does not take, or header stamps that are zero or go back;
    also bad input to the writer. The message is one line; a reading error starts with the
    bag's path."""
