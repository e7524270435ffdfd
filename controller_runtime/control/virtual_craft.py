"""The reference as the craft can fly it (docs/vehicle_controller.md, the virtual craft): a virtual craft on
eq. (3) of the nominal model, without disturbance, flown along the reference by the NMPC
(control.nmpc) from the reference's own start (its position, its course as the heading, its
speed), sampled at the control period. What the underactuated FxTSMC feeds forward comes from
it: the heading, yaw rate and yaw acceleration a turn needs, and the position, velocity and
acceleration that go with them.

Why a planner: with the centre of mass as the output, eq. (3)'s sway-yaw dynamics are unstable
(on a straight leg at speed V, J theta'' ~ a d_v V theta: a time constant sqrt(J / (a d_v V)),
1.1 s at 0.3 m/s), so the heading a path needs cannot be integrated forward from the path; it has
to be solved with preview, which is what the NMPC's 8 s horizon does.

Computed once for each (reference, model, limits, period, duration) and this code: kept in the
process and on disk (cache_dir(), an .npz file named by the digest of all of them, the sources of
the planner and CasADi's version included), so a sweep's runs, a second flight and a second
process of one scenario pay for it once, and a changed input or a changed planner computes it anew.
Under only_kept() a craft that is not kept raises NotKept instead of being computed, so a caller
with other work to do meanwhile (the HIL bridge's checks) has it computed in a process of its own
(runtime.virtual_craft_process) and builds the controller once it is on disk.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_runtime.control.eq3_casadi import eq3, rk4_interval
from controller_runtime.control.nmpc import NMPC, import_casadi
from controller_runtime.control.nmpc_params import NMPCParams
from controller_runtime.control.references import REF_SIZE, Reference
from controller_runtime.control.vehicle_model import ActuatorLimits, VehicleModel

SIGN_SMOOTHING = 0.002  # the virtual craft's Coulomb friction: close to the plant's sign
MARGIN_S = 1.0  # flown past the run's end, so its last tick has a sample
_KEPT: dict[str, VirtualCraft] = {}
MAX_KEPT = 16
CACHE_ENV = "ACV_CACHE_DIR"  # where the virtual craft is kept on disk; "" keeps it in the process only
_ONLY_KEPT = contextvars.ContextVar("only_kept", default=False)
_SOURCES = ("virtual_craft.py", "nmpc.py", "nmpc_params.py", "eq3_casadi.py", "vehicle_model.py", "references.py")


@dataclass(frozen=True)
class VirtualCraft:
    """states[k] = (x, y, theta, u, v, r) at t = k * period, derivatives[k] their rates (eq. 3)."""

    period: float
    states: np.ndarray
    derivatives: np.ndarray

    def reference(self, t: float, out: list[float]) -> tuple[float, float, float]:
        """Fill `out` as a Reference sample (position, velocity, acceleration in the world frame)
        at t; return the heading, yaw rate and yaw acceleration there."""
        k = min(max(round(t / self.period), 0), len(self.states) - 1)
        _, _, th, u, v, r = self.states[k]
        du, dv, dr = self.derivatives[k, 3:]
        c, s = math.cos(th), math.sin(th)
        au, av = du - v * r, dv + u * r  # the body-frame acceleration of eq. (3)'s kinematics
        out[0], out[1] = self.states[k, 0], self.states[k, 1]
        out[2], out[3] = c * u - s * v, s * u + c * v
        out[4], out[5] = c * au - s * av, s * au + c * av
        return float(th), float(r), float(dr)


class NotKept(LookupError):
    """Raised under only_kept(): the virtual craft is neither in this process nor on disk."""


@contextlib.contextmanager
def only_kept():
    """Within it, virtual_craft() raises NotKept where it would compute (and a disk cache exists
    to hand the craft over through)."""
    token = _ONLY_KEPT.set(True)
    try:
        yield
    finally:
        _ONLY_KEPT.reset(token)


def cache_dir() -> Path | None:
    """$ACV_CACHE_DIR, else $XDG_CACHE_HOME/acv-cosim, else ~/.cache/acv-cosim; None where it is ""."""
    where = os.environ.get(CACHE_ENV)
    if where is not None:
        return Path(where) / "virtual_craft" if where else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "acv-cosim" / "virtual_craft"


@functools.cache  # the sources do not change under a running process
def _code() -> str:
    """What computes it: the planner's sources and CasADi's version."""
    from importlib.metadata import version

    h = hashlib.sha256(version("casadi").encode())
    here = Path(__file__).resolve().parent
    for name in _SOURCES:
        h.update(name.encode() + b"\0" + (here / name).read_bytes())
    return h.hexdigest()


def _key(reference: Reference, model: VehicleModel, limits: ActuatorLimits, period: float, duration: float) -> str:
    """The reference by its values (sampled every 0.1 s), not by its object; the code that flies it."""
    h, out = hashlib.sha256(_code().encode()), [0.0] * REF_SIZE
    for k in range(round(duration * 10) + 1):
        reference.sample(k * 0.1, out)
        h.update(np.array(out).tobytes())
    h.update(repr((model, limits, period, duration)).encode())
    return h.hexdigest()


def virtual_craft(reference: Reference, model: VehicleModel, limits: ActuatorLimits, period: float,
                  duration: float) -> VirtualCraft:
    """The virtual craft over [0, duration + MARGIN_S], computed or kept from before."""
    key = _key(reference, model, limits, period, duration)
    if key not in _KEPT:
        craft = _load(key, period)
        if craft is None and _ONLY_KEPT.get() and cache_dir() is not None:
            raise NotKept(key)
        if craft is None:
            craft = _fly(reference, model, limits, period, duration + MARGIN_S)
            _store(key, craft)
        if len(_KEPT) >= MAX_KEPT:  # evicted only for a craft that is kept
            _KEPT.pop(next(iter(_KEPT)))
        _KEPT[key] = craft
    return _KEPT[key]


def _load(key: str, period: float) -> VirtualCraft | None:
    """The craft kept on disk under `key`; None where there is none or it is not whole."""
    folder = cache_dir()
    path = folder / f"{key}.npz" if folder is not None else None
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path) as data:
            states, derivatives, kept_period = data["states"], data["derivatives"], float(data["period"])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # damaged (a full disk, a killed writer): computed again and written over
    whole = (states.ndim == 2 and states.shape[1] == 6 and states.shape == derivatives.shape and len(states) > 0
             and kept_period == period and np.isfinite(states).all() and np.isfinite(derivatives).all())
    return VirtualCraft(period, states, derivatives) if whole else None


def _store(key: str, craft: VirtualCraft) -> None:
    """Written whole or not at all (a temporary file renamed into place); a folder that cannot be
    written keeps it in the process only."""
    folder = cache_dir()
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{key}.", suffix=".npz")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, states=craft.states, derivatives=craft.derivatives, period=craft.period)
        os.replace(tmp, folder / f"{key}.npz")
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def _fly(reference: Reference, model: VehicleModel, limits: ActuatorLimits, period: float,
         duration: float) -> VirtualCraft:
    ca = import_casadi()
    planner = NMPC(NMPCParams(sign_smoothing=SIGN_SMOOTHING), dt=period, model=model, limits=limits,
                   reference=reference)
    per_plan = round(planner.plan_period / period)
    plans = math.ceil(duration / planner.plan_period)
    walk = rk4_interval(ca, model, period, 1, SIGN_SMOOTHING).mapaccum(per_plan)
    xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 2)
    rates = ca.Function("rates", [xs, us], [eq3(ca, model, xs, us, ca.DM.zeros(3), SIGN_SMOOTHING)]).map(per_plan)
    out = [0.0] * REF_SIZE
    reference.sample(0.0, out)
    x = np.array([out[0], out[1], math.atan2(out[3], out[2]), math.hypot(out[2], out[3]), 0.0, 0.0])
    states = np.zeros((plans * per_plan, 6))
    derivatives = np.zeros_like(states)
    for k in range(plans):
        planner.plan(k * planner.plan_period, x)
        u = np.tile(np.array(planner.command)[:, None], (1, per_plan))
        after = np.array(walk(x, u, np.zeros((3, per_plan))))  # 6 x per_plan: the state after each period
        before = np.hstack([x[:, None], after[:, :-1]])
        rows = slice(k * per_plan, (k + 1) * per_plan)
        states[rows] = before.T
        derivatives[rows] = np.array(rates(before, u)).T
        x = after[:, -1]
    return VirtualCraft(period, states, derivatives)
