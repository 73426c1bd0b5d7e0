"""Lumped torsional drill-string model (Eq. 1-4): element inertias, stiffnesses, M, K, C.

Node 0 is the top rotary system (inertia Ir). Element e = 1..n carries its spring between
nodes e-1 and e and, with ``lumping: node`` (the paper's Eq. 2, the default), its inertia
at node e; ``lumping: half`` puts half of it at each end (a better lumped approximation of
the continuous shaft, and what model-notes' reference modal figures were computed with).
The bit inertia is added to the last node.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ..config import StringConfig

__all__ = ["StringModel", "build_model", "modal_analysis"]


@dataclass(frozen=True, eq=False)
class StringModel:
    """Assembled matrices of the torsional chain.

    Attributes: ``inertia`` [kg m^2] per node (node 0 = Ir), ``stiffness`` [N m/rad] per
    spring (spring e joins nodes e-1 and e), Rayleigh ``alpha`` [1/s] and ``beta`` [s],
    ``bit_radius_m``, and ``cfg`` the source config.
    """

    cfg: StringConfig
    inertia: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    element_inertia: NDArray[np.float64]

    @property
    def n(self) -> int:
        return self.inertia.size

    @property
    def alpha(self) -> float:
        return self.cfg.rayleigh_alpha_per_s

    @property
    def beta(self) -> float:
        return self.cfg.rayleigh_beta_s

    @property
    def bit_radius_m(self) -> float:
        return self.cfg.bit_radius_m

    @property
    def ir(self) -> float:
        return float(self.inertia[0])

    @cached_property
    def M(self) -> NDArray[np.float64]:
        return np.diag(self.inertia)

    @cached_property
    def K(self) -> NDArray[np.float64]:
        n, k = self.n, self.stiffness
        K = np.zeros((n, n))
        for e in range(1, n):
            ke = k[e - 1]
            K[e - 1, e - 1] += ke
            K[e, e] += ke
            K[e - 1, e] -= ke
            K[e, e - 1] -= ke
        return K

    @cached_property
    def C(self) -> NDArray[np.float64]:
        return self.alpha * self.M + self.beta * self.K

    @cached_property
    def A(self) -> NDArray[np.float64]:
        """First-order system matrix for x = [phi, omega]: x' = A x + input terms."""
        n = self.n
        minv = 1.0 / self.inertia
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -minv[:, None] * self.K
        A[n:, n:] = -minv[:, None] * self.C
        return A


def build_model(cfg: StringConfig) -> StringModel:
    """Assemble the chain: I = rho L J (Eq. 3) and k = G J / L (Eq. 4) per element."""
    inert, stiff = [], []
    for s in cfg.sections:
        le = s.length_m / s.elements
        J = s.polar_moment_m4
        inert += [cfg.density_kg_m3 * le * J] * s.elements
        stiff += [cfg.shear_modulus_pa * J / le] * s.elements
    elem = np.array(inert)
    if cfg.lumping == "node":  # the paper's Eq. 2: element e's inertia at node e
        nodes = np.concatenate([[cfg.ir_kg_m2], elem])
    else:  # half of each element's inertia at either end
        nodes = np.concatenate([[cfg.ir_kg_m2], np.zeros(elem.size)])
        nodes[:-1] += 0.5 * elem
        nodes[1:] += 0.5 * elem
    nodes[-1] += cfg.density_kg_m3 * cfg.bit.length_m * cfg.bit.polar_moment_m4
    return StringModel(cfg=cfg, inertia=nodes, stiffness=np.array(stiff), element_inertia=elem)


def modal_analysis(model: StringModel, top_fixed: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Undamped natural frequencies [rad/s] and Rayleigh damping ratios [-], ascending.

    ``top_fixed=True`` clamps node 0 (the classic stick-slip mode of the string). The rigid
    body mode of the free system (0 rad/s) is dropped.
    """
    M, K = model.M, model.K
    if top_fixed:
        M, K = M[1:, 1:], K[1:, 1:]
    minv_sqrt = 1.0 / np.sqrt(np.diag(M))
    w2 = np.linalg.eigvalsh(minv_sqrt[:, None] * K * minv_sqrt[None, :])
    w2 = np.sort(w2[w2 > 1e-9 * w2.max()])
    w = np.sqrt(w2)
    zeta = 0.5 * (model.alpha / w + model.beta * w)
    return w, zeta
