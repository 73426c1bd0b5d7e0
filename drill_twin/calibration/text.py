"""Quantities in words, with the unit that suits their scale (N m for a lab rig, kN m for a field string)."""

from __future__ import annotations

__all__ = ["fmt_torque", "fmt_force"]


def fmt_torque(nm: float, digits: int = 3) -> str:
    """A torque with a unit that suits its scale: N m for a lab rig, kN m for a field string."""
    return f"{nm / 1e3:.{digits}g} kN m" if abs(nm) >= 1e4 else f"{nm:.{digits}g} N m"


def fmt_force(n: float, digits: int = 3) -> str:
    """A force in N below 10 kN, else kN."""
    return f"{n / 1e3:.{digits}g} kN" if abs(n) >= 1e4 else f"{n:.{digits}g} N"
