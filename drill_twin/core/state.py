"""The state layout of the twin, named once.

``x`` (length ``2 n + 3``; ``(2 n + 3, R)`` for R realizations) holds, in order:

- ``phi`` [rad]: the n node angles (node 0 = top drive, node n-1 = bit),
- ``w`` [rad/s]: the n node speeds,
- ``H`` [-]: the coupled-process state of the stochastic bit-rock law,
- ``z`` [rad]: the speed controller's integral,
- ``lp`` [N m]: ZTorque's low-passed string-torque estimate.

z and lp are integrated with the plant for the paper's continuous controller; under a held
(sampled) torque they stay constant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["StateLayout", "StateRows"]


class StateRows(NamedTuple):
    """:class:`StateLayout`'s rows as plain ints (what the compiled kernels read: :attr:`StateLayout.rows`)."""

    n: int  # nodes
    size: int  # rows of the state
    top_w: int  # node 0's speed
    bit_w: int  # the bit's speed
    h: int  # the coupled process
    z: int  # the PI integral
    lp: int  # ZTorque's low-pass


@dataclass(frozen=True)
class StateLayout:
    """Indices into the state vector of an ``n``-node string."""

    n: int

    @property
    def size(self) -> int:
        return 2 * self.n + 3

    @property
    def phi(self) -> slice:
        return slice(0, self.n)

    @property
    def w(self) -> slice:
        return slice(self.n, 2 * self.n)

    @property
    def top_w(self) -> int:
        return self.n

    @property
    def bit_w(self) -> int:
        return 2 * self.n - 1

    @property
    def h(self) -> int:
        return 2 * self.n

    @property
    def z(self) -> int:
        return 2 * self.n + 1

    @property
    def lp(self) -> int:
        return 2 * self.n + 2

    @property
    def rows(self) -> StateRows:
        """The single rows as one named tuple of ints, for the compiled kernels."""
        return StateRows(self.n, self.size, self.top_w, self.bit_w, self.h, self.z, self.lp)

    @property
    def mechanical(self) -> slice:
        """phi and w: the part the linear system matrix A acts on."""
        return slice(0, 2 * self.n)
