"""Why a file cannot become a demonstration: one exception type per kind of problem."""

from __future__ import annotations


class DemoFormatError(ValueError):
    """A file that cannot become a :class:`~app.demo.Demonstration`; the message says why."""


class NotMcapError(DemoFormatError):
    """The bytes are not an MCAP file at all (no MCAP magic)."""


class CorruptMcapError(DemoFormatError):
    """An MCAP file that is truncated or corrupt; the message says how much was readable."""


class UnusableDemoError(DemoFormatError):
    """A well-formed MCAP file whose content is no usable demonstration (no poses, NaN, ...)."""


class DecodeLimitError(DemoFormatError):
    """Decoding the file would take more memory or messages than its size allows."""


class UnknownFormatError(NotMcapError):
    """The bytes are no recording format the studio reads (MCAP, ROS bag, CSV, C3D)."""


class CorruptRecordingError(CorruptMcapError):
    """A bag, CSV or C3D file that is truncated or corrupt; the message says what was read."""
