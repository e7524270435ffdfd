"""A Foxglove WebSocket client that subscribes to every channel and then never reads again
(`websockets`, not our code, speaking foxglove.sdk.v1): a 4 KiB receive buffer and its transport's
reading paused, so the server's writes back up at once. Prints "subscribed N", then holds the
connection open for SECONDS.

  stuck_viewer.py PORT SECONDS
"""

from __future__ import annotations

import asyncio
import json
import socket
import sys

import websockets


async def main(port: int, hold: float) -> None:
    for _ in range(600):
        try:
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect(("127.0.0.1", port))
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_queue=1,
                                          sock=sock)
            break
        except OSError:
            sock.close()
            await asyncio.sleep(0.05)
    else:
        print("no server", flush=True)
        return
    channels: dict[int, dict] = {}
    loop = asyncio.get_running_loop()
    end = loop.time() + 5
    while loop.time() < end:
        try:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
        except (TimeoutError, UnicodeDecodeError, TypeError):
            if channels:
                break
            continue
        if isinstance(msg, dict) and msg.get("op") == "advertise":
            channels.update({c["id"]: c for c in msg["channels"]})
    subs = [{"id": i, "channelId": cid} for i, cid in enumerate(channels)]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    ws.transport.pause_reading()
    print(f"subscribed {len(subs)}", flush=True)
    await asyncio.sleep(hold)


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), float(sys.argv[2])))
