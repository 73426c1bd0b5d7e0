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

__all__ = ["StateLayout"]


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
    def mechanical(self) -> slice:
        """phi and w: the part the linear system matrix A acts on."""
        return slice(0, 2 * self.n)
