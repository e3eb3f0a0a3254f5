"""The mode manager's pure core: the mode state machine and the behaviour sequencers.

- :mod:`.observation`: the rig snapshot the core reads and the commands it emits.
- :mod:`.machine`: modes, events, the transition table, guards, :class:`~.machine.ModeMachine`.
- :mod:`.behaviours`: step-wise sequencers (jam, shape lock, pinch, wrap, release, stiffness),
  the command interlock, safe-state commands and the fault monitor.

Nothing here imports rclpy, starts threads, sleeps or does I/O; the mode manager node feeds
observations, applies events and executes commands.
"""
