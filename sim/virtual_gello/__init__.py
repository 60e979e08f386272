"""The virtual GELLO: a chain of emulated Dynamixels over simulated leader-arm physics.

:class:`VirtualGello` answers Protocol 2.0 instruction packets the way a bus of X-series
servos does (PING, READ, WRITE, REG_WRITE/ACTION, FACTORY_RESET, REBOOT, SYNC_READ,
FAST_SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE), and ``step`` advances the arm behind
them: the motors act on the joints according to what the host wrote into the control
tables, the simulated operator hand pulls on them, and Present Position / Velocity /
Current are written back for the host to read. Transports (``sim.transports``) carry the
bytes: a pty for the unmodified SDK in another thread or process, or an in-process port.

Nothing here sleeps or reads a clock: time advances only through ``step``, so a
simulation driven by the stepped clock is bit-for-bit reproducible (probabilistic faults
draw from a seeded RNG).

The package, one job per module:

- ``config``: :class:`VirtualGelloConfig`, the chain and the arm behind it;
- ``faults``: what a test can do to a servo's replies (:class:`FaultSpec`);
- ``registers``: the bridge between control tables and physics (goal registers in,
  Present * registers out);
- ``protocol``: the instruction handlers, one per Protocol 2.0 instruction;
- ``gello``: :class:`VirtualGello`, which ties them together and holds the lock.
"""

from gelloforce.sim.virtual_gello.config import (
    DEFAULT_INITIAL_Q_RAD,
    DEFAULT_MODELS,
    VirtualGelloConfig,
)
from gelloforce.sim.virtual_gello.faults import FaultKind, FaultSpec
from gelloforce.sim.virtual_gello.gello import VirtualGello

__all__ = [
    "DEFAULT_INITIAL_Q_RAD",
    "DEFAULT_MODELS",
    "FaultKind",
    "FaultSpec",
    "VirtualGello",
    "VirtualGelloConfig",
]
