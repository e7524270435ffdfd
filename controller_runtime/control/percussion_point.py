"""The point the translation tracks (docs/vehicle_controller.md, the centre of percussion): P, l ahead of the centre of
mass on the nose's line. At the centre of percussion of the rudder, l = J / (m a), the rudder's
side force and the torque it comes with cancel in P's lateral acceleration: from eq. (3),

    body rows of P'' = ((b_f T cos delta - D_u + F_wu) / m - l r^2,
                        b_f T sin delta (1/m - l a/J) + (F_wv - D_v) / m + l (M_wr - D_r) / J)

so the rudder moves P across only by turning the thrust (the rudder -> P path has no zeros), where
the centre of mass first moves the wrong way (a right-half-plane zero). The reference P
tracks is the reference's own, carried l ahead along its course turned by the craft's mean
sideslip: the sideslip through a first-order lag of sideslip_time, slow, since P's reference
turning with the heading would turn the heading further (positive feedback). m and J scale
together with a heavier craft, so l does not depend on the mass."""

from __future__ import annotations

import math

from controller_runtime.control.vehicle_model import VehicleModel


def percussion_distance(model: VehicleModel) -> float:
    """J / (m a) [m]: where the rudder's side force leaves the lateral acceleration unchanged."""
    return model.J / (model.m * model.a)


class PercussionPoint:
    """P = (x, y) + l (cos theta, sin theta), l = `lead` [m], and its reference, preallocated."""

    __slots__ = ("_sideslip", "dt", "lead", "model", "ref", "tau")

    def __init__(self, share: float, sideslip_time: float, model: VehicleModel, dt: float) -> None:
        self.model, self.dt, self.tau = model, dt, sideslip_time
        self.lead = share * percussion_distance(model)
        self.ref = [0.0] * 6
        self.reset()

    def reset(self) -> None:
        self._sideslip = math.nan

    def reference(self, theta: float, track: list[float]) -> list[float]:
        """P's reference (position, velocity, acceleration in the world frame) for the reference
        sample `track`: track + l h(chi + beta_s), chi the track's course, beta_s the sideslip
        theta - chi through the lag; its rate exact, its acceleration without psi's own (slow) one."""
        vx, vy, ax, ay = track[2], track[3], track[4], track[5]
        speed2 = vx * vx + vy * vy
        chi = math.atan2(vy, vx) if speed2 > 1e-12 else theta
        chi_dot = (vx * ay - vy * ax) / speed2 if speed2 > 1e-12 else 0.0
        beta = math.remainder(theta - chi, 2.0 * math.pi)
        if self._sideslip != self._sideslip:
            self._sideslip = beta
        beta_dot = (beta - self._sideslip) / self.tau
        psi, psi_dot = chi + self._sideslip, chi_dot + beta_dot
        self._sideslip += self.dt * beta_dot
        c, s, lead, out = math.cos(psi), math.sin(psi), self.lead, self.ref
        turn = lead * psi_dot * psi_dot
        out[0], out[1] = track[0] + lead * c, track[1] + lead * s
        out[2], out[3] = vx - lead * psi_dot * s, vy + lead * psi_dot * c
        out[4], out[5] = ax - turn * c, ay - turn * s
        return out

    def body_force(self, r: float, yaw_drag: float) -> tuple[float, float]:
        """What P's rows add to the body force the translation asks for: m l r^2 along the nose,
        (m l / J) (D_r - M^) across it (yaw_drag = D_r - M^, the yaw's drag less its estimate)."""
        md = self.model
        return md.m * self.lead * r * r, md.m * self.lead / md.J * yaw_drag
