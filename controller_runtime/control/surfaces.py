"""Sliding surfaces, eq. (12), and reaching laws, eq. (13), of the FxTSMC and of the two
baselines that share its structure: g(z) is the integrand of the surface and the right-hand side
of the reaching law dS/dt = -g(S).

- fixed time (the paper): g(z) = alpha sig^{m/n}(z) + beta sig^{p/q}(z), m/n > 1, 1/2 < p/q < 1;
- finite time: g(z) = beta sig^{p/q}(z), whose settling time grows with |S(0)|^{1-p/q};
- boundary layer: integrand lambda z, reaching eta sat(S/phi)."""

from __future__ import annotations

from controller_runtime.control.notation import sig


class FixedTimeLaw:
    """g(z) = alpha sig^{m/n}(z) + beta sig^{p/q}(z) on the surface and in the reaching law."""

    __slots__ = ("_a", "_b", "_g1", "_g2")

    def __init__(self, alpha: float, beta: float, m: int, n: int, p: int, q: int) -> None:
        self._a, self._b = float(alpha), float(beta)
        self._g1, self._g2 = m / n, p / q

    def integrand(self, e: float) -> float:
        """g(e), with one sign for both odd powers."""
        mag = abs(e)
        g = self._a * mag**self._g1 + self._b * mag**self._g2
        return g if e >= 0.0 else -g

    reaching = integrand  # eq. (13) uses the same g on S

    def native_terms(self) -> tuple[float, float, float, float]:
        """(a, b, g1, g2) of the C law (native/sliding_mode.c): alpha, beta, m/n, p/q."""
        return self._a, self._b, self._g1, self._g2


class FiniteTimeLaw:
    """g(z) = beta sig^{p/q}(z)."""

    __slots__ = ("_b", "_g2")

    def __init__(self, beta: float, p: int, q: int) -> None:
        self._b, self._g2 = float(beta), p / q

    def integrand(self, e: float) -> float:
        return self._b * sig(e, self._g2)

    reaching = integrand

    def native_terms(self) -> tuple[float, float, float, float]:
        """(a, b, g1, g2) of the C law: the fixed-time law without its alpha term (a = 0)."""
        return 0.0, self._b, 0.0, self._g2


class BoundaryLayerLaw:
    """Linear surface S = e + lambda int(e), reaching dS/dt = -eta sat(S/phi)."""

    __slots__ = ("_eta", "_lam", "_phi")

    def __init__(self, lam: float, eta: float, phi: float) -> None:
        self._lam, self._eta, self._phi = float(lam), float(eta), float(phi)

    def integrand(self, e: float) -> float:
        return self._lam * e

    def reaching(self, s: float) -> float:
        return self._eta * max(-1.0, min(1.0, s / self._phi))

    def native_terms(self) -> tuple[float, float, float, float]:
        """(a, b, g1, g2) of the C law: lambda, eta, phi (the fourth unused)."""
        return self._lam, self._eta, self._phi, 0.0
