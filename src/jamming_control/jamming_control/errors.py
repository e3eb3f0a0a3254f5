"""The exception tree of ``jamming_control``.

Every error the package raises on purpose derives from :class:`JammingControlError`. Pure layers
(codecs, drivers, the mode state machine) raise these; node modules convert them once, at the ROS
boundary, into a failed service response, an aborted action or a diagnostic.
"""

from __future__ import annotations


class JammingControlError(Exception):
    """Base class of every error raised on purpose by ``jamming_control``."""


class ConfigError(JammingControlError, ValueError):
    """A parameter or configuration file holds a value the stack refuses (names the key)."""


class LimitError(JammingControlError, ValueError):
    """A command is outside its configured limits or not finite; nothing was sent."""


class DeviceError(JammingControlError):
    """A device could not be reached or misbehaved."""


class NotConnectedError(DeviceError):
    """The device is not connected; the command was rejected, not queued."""


class DeviceTimeoutError(DeviceError):
    """The device did not answer within the command timeout."""


class ProtocolError(DeviceError):
    """The device answered with bytes that do not parse as the protocol's reply."""


class CommandRejectedError(DeviceError):
    """The device understood the frame but refused it (e.g. an Alicat ``?`` reply)."""


class StateError(JammingControlError):
    """The command is not valid in the current state (e.g. an axis not armed); nothing was sent."""


class BagError(JammingControlError):
    """A bag could not be written, read, recovered or played back (names the file and why)."""


class BagWriteError(BagError):
    """Writing a bag failed (unwritable path, disk full, closed writer); what was written stays."""


class BagFormatError(BagError):
    """A file is not a readable bag: foreign, corrupt, truncated or of an unsupported layout."""


class MessageDefinitionError(BagError):
    """A message type's installed interface definition could not be found or understood."""


class BagUsageError(BagError, ValueError):
    """A bag API was called with an argument it refuses (unknown topic, bad rate, ...)."""


class StackUnreachableError(JammingControlError):
    """A node, service or action of the stack did not answer in time (is the stack up?)."""
