"""Device layers without ROS: pure codecs, drivers over injected transports, unit conversions.

Modules: :mod:`.units`, :mod:`.transport`, :mod:`.alicat_codec` / :mod:`.alicat_driver`
(pressure regulator), :mod:`.numato_codec` / :mod:`.numato_driver` (valve manifold),
:mod:`.odrive_codec` / :mod:`.odrive_driver` (turnbuckle motors).
"""

from __future__ import annotations
