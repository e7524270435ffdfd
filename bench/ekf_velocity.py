"""How an `acv sitl` or `acv hil` log's autopilot estimate holds together and, on an `acv sitl` log,
how it compares with the plant's truth (`/sitl/plant`), over the second half of the run: the true
speed, the speed of the estimate's own positions (LOCAL_POSITION_NED x, y differenced), the
velocity it reports (vx, vy) and the angle between those two, GPS_RAW_INT's speed where it was
streamed (in whole cm/s, as ArduPilot sends it), its yaw (ATTITUDE) against the plant's heading,
and what the controller was given: its u, v, r against the plant's at each tick's log time (the
spread of the difference about its mean: the estimate's noise), and the rudder's share of the
ticks at a stop. Without /sitl/plant (a real craft's `acv hil` log) the lines against the truth
are left out.

    python bench/ekf_velocity.py LOG.mcap
"""

from __future__ import annotations

import os
import sys

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from controller_runtime.log import mavlink_frames, sitl_plant
from controller_runtime.log.reader import read_run


def _telemetry(record) -> tuple[np.ndarray, list[float], np.ndarray]:
    """LOCAL_POSITION_NED (boot s, x, y, vx, vy), GPS_RAW_INT's speeds, ATTITUDE (log ns, yaw)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    lpn, gps, yaw = [], [], []
    for log_ns, data in record.messages.get("/mavlink/rx", []):
        for m in parser.parse_buffer(mavlink_frames.decode(data)[1]) or []:
            if m.get_type() == "LOCAL_POSITION_NED":
                lpn.append((m.time_boot_ms / 1e3, m.x, m.y, m.vx, m.vy))
            elif m.get_type() == "GPS_RAW_INT":
                gps.append(m.vel / 100.0)
            elif m.get_type() == "ATTITUDE":
                yaw.append((log_ns, m.yaw))
    return np.array(lpn, dtype=float), gps, np.array(yaw, dtype=float)


def _against_truth(record, table: np.ndarray, yaw: np.ndarray) -> None:
    """The lines that need the plant's truth (/sitl/plant: log ns, then sitl_plant.FIELDS)."""
    if len(yaw):
        y = yaw[len(yaw) // 2:]  # log ns, NED yaw (clockwise from north)
        heading = np.interp(y[:, 0], table[:, 0], np.unwrap(table[:, 4]))  # counter-clockwise from east
        err = np.degrees(np.angle(np.exp(1j * (y[:, 1] - (np.pi / 2 - heading)))))
        print(f"  its yaw (ATTITUDE) less the plant's     {err.mean():+.2f} deg, spread {err.std():.2f} deg")
    ticks = record.ticks
    fresh = (ticks["t"] >= 0.5 * (ticks["t"][0] + ticks["t"][-1])) & (ticks["lateness_us"] >= 0)
    truth = sitl_plant.state_at(table, record.tick_log_ns)
    spread = {name: float(np.std((ticks[name] - truth[:, col])[fresh])) for name, col in (("u", 3), ("v", 4), ("r", 5))}
    print(f"  the controller's u, v, r less the plant's: spread {spread['u']:.4f}, {spread['v']:.4f} m/s, "
          f"{spread['r']:.4f} rad/s; the rudder at +-0.5 rad (the vehicle scenarios' stop) on "
          f"{np.mean(np.abs(ticks['delta'][fresh]) >= 0.5 - 1e-9):.1%} of the ticks")


def main(path: str) -> int:
    from controller_runtime.errors import UserError

    try:
        record = read_run(path)
    except UserError as exc:
        print(f"bench/ekf_velocity.py: {exc}", file=sys.stderr)
        return 2
    table = sitl_plant.table(record.messages.get(sitl_plant.TOPIC, []))  # empty where no SITL ran
    lpn, gps, yaw = _telemetry(record)
    if len(lpn) < 2:
        print(f"{path} has no LOCAL_POSITION_NED: a log of acv hil or acv sitl is needed", file=sys.stderr)
        return 2
    dt = np.diff(lpn[:, 0])
    ok = dt > 0
    v_pos = (np.diff(lpn[:, 1])[ok] + 1j * np.diff(lpn[:, 2])[ok]) / dt[ok]
    v_rep = lpn[1:, 3][ok] + 1j * lpn[1:, 4][ok]
    moving = np.abs(v_pos) > 0  # two reports of one position (a repeated sample) give no direction
    v_pos, v_rep = v_pos[moving], v_rep[moving]
    late = slice(len(v_pos) // 2, None)
    print(f"second half of {path}:")
    if len(table):
        print(f"  the plant's true speed                  "
              f"{np.median(np.hypot(table[len(table) // 2:, 5], table[len(table) // 2:, 6])):.4f} m/s")
    print(f"  the estimate's positions, differenced   {np.median(np.abs(v_pos[late])):.4f} m/s")
    print(f"  the velocity it reports (vx, vy)        {np.median(np.abs(v_rep[late])):.4f} m/s, "
          f"{np.median(np.abs(v_rep[late]) / np.abs(v_pos[late])):.4f} of its positions' and turned "
          f"{np.degrees(np.median(np.angle(v_rep[late] / v_pos[late]))):+.1f} deg from them")
    if gps:
        print(f"  GPS_RAW_INT's speed                     {np.median(gps[len(gps) // 2:]):.4f} m/s (whole cm/s: "
              "ArduPilot truncates, so up to 0.01 low)")
    if len(table):
        _against_truth(record, table, yaw)
    else:
        print("  (no /sitl/plant: the lines against the plant's truth need an acv sitl log)")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1].startswith("-"):
        print(__doc__.strip(), file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
