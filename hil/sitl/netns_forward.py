"""A TCP port in the outer network namespace carried into `acv sitl`'s private one, for
`acv sitl --foxglove`: a client outside cannot reach an address inside, but a Unix socket's path
in the file system is seen by both. The outer process listens on 127.0.0.1:PORT and joins each
client to the path; inside, the path is joined to the Foxglove server of the log's writer."""

from __future__ import annotations

import contextlib
import os
import socket
import threading

ENV = "ACV_FOXGLOVE_UNIX"  # the path, from the outer process to its child in the namespace
INNER_PORT = 8765  # the writer's Foxglove server inside the namespace (nothing else binds there)


def _pump(a: socket.socket, b: socket.socket) -> None:
    try:
        while data := a.recv(65536):
            b.sendall(data)
    except OSError:
        pass
    finally:
        for s in (a, b):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)


def _serve(server: socket.socket, connect) -> None:
    while True:
        try:
            client, _ = server.accept()
        except OSError:
            return  # closed
        try:
            peer = connect()
        except OSError:
            client.close()
            continue
        for a, b in ((client, peer), (peer, client)):
            threading.Thread(target=_pump, args=(a, b), daemon=True).start()


def outer(port: int, path: str) -> socket.socket:
    """Listen on 127.0.0.1:port; each client is joined to the Unix socket `path`."""
    server = socket.create_server(("127.0.0.1", port))

    def connect() -> socket.socket:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(path)
        return s

    threading.Thread(target=_serve, args=(server, connect), daemon=True).start()
    return server


def inner(path: str, port: int = INNER_PORT) -> socket.socket:
    """Listen on the Unix socket `path`; each connection is joined to 127.0.0.1:port here."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(path)
    server.listen()
    threading.Thread(target=_serve, args=(server, lambda: socket.create_connection(("127.0.0.1", port))),
                     daemon=True).start()
    return server
