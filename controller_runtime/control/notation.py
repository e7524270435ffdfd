"""The notation of docs/spec.md: the real odd power sig^g(z) = sign(z)|z|^g, sign(z) with sign(0) = 0, and the
bounded sigmoid sgm(S) of eq. (21) that stands in for sign in the reaching terms (19)-(20)."""

from __future__ import annotations

import math


def sig(z: float, power: float) -> float:
    """sig^g(z) = sign(z)*|z|^g, the real odd power (never z**g on z < 0)."""
    return math.copysign(abs(z) ** power, z) if z != 0.0 else 0.0


def sign(z: float) -> float:
    return 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)


def sgm(s: float, gamma: float, sigma: float) -> float:
    """Eq. (21): sigma*(2/(1 + exp(-gamma*s)) - 1), evaluated as sigma*tanh(gamma*s/2) (the same
    function, without overflow for large |s|)."""
    return sigma * math.tanh(0.5 * gamma * s)
