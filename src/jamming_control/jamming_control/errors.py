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
