"""CAN over TCP for the standalone simulator: a small socketcand server on loopback.

A python-can virtual bus only reaches its own process; a lab's CAN-to-Ethernet gateway speaks
socketcand, and python-can has its client (interface "socketcand"). This server speaks the part
of that protocol the client uses: greeting, open, rawmode, then "< frame ID SECS DATA >" lines.
"""

from __future__ import annotations

import socket
import threading
import time

from drivers.pycan import can

_GREETING_PAUSE_S = 0.05  # the client reads "< ok >" by itself: keep frames out of that read


class SocketcandServer:
    """Accepts clients on 127.0.0.1:port; `send(msg)` forwards a frame to every client in raw mode."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self._listener = socket.create_server((host, port))
        self.port = self._listener.getsockname()[1]
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._joined = threading.Condition(self._lock)
        self._closed = threading.Event()
        self._corked: list[bytes] | None = None   # frames held by cork() until flush()
        threading.Thread(target=self._accept, name="socketcand", daemon=True).start()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self._listener.accept()
            except OSError:
                return
            threading.Thread(target=self._handshake, args=(conn,), daemon=True).start()

    def _handshake(self, conn: socket.socket) -> None:
        try:
            conn.sendall(b"< hi >")
            for expected in (b"< open", b"< rawmode"):
                request = conn.recv(256)
                if not request.startswith(expected):
                    conn.close()
                    return
                conn.sendall(b"< ok >")
            time.sleep(_GREETING_PAUSE_S)
        except OSError:
            conn.close()
            return
        with self._lock:
            self._clients.append(conn)
            self._joined.notify_all()

    def wait_for_clients(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """True once ``count`` clients are in raw mode (frames sent before that reach nobody)."""
        with self._joined:
            return self._joined.wait_for(lambda: len(self._clients) >= count, timeout_s)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
        self._line(ident, bytes(msg.data), msg.timestamp)

    def send_payload(self, frame_id: int, data: bytes, timestamp: float = 0.0) -> None:
        """`send` of a standard (11-bit) frame from its id and data, without a can.Message."""
        self._line(f"{frame_id:03X}", data, timestamp)

    def _line(self, ident: str, data: bytes, stamp: float) -> None:
        stamp = stamp or time.time()   # the sender's stamp if it set one (a simulated clock's)
        line = f"< frame {ident} {stamp:.6f} {data.hex().upper()} >".encode()
        if self._corked is not None:
            self._corked.append(line)
        else:
            self._write(line)

    def cork(self) -> None:
        """Hold the frames sent from now on until `flush`, which sends them in one write: the
        simulator's scan loop sends a few scans' frames at once (a TCP send costs it ~5 µs, as
        much as a scan's frames take to encode)."""
        if self._corked is None:
            self._corked = []

    def flush(self) -> None:
        """Send the frames held since `cork`, in order, and stop holding them."""
        lines, self._corked = self._corked, None
        if lines:
            self._write(b"".join(lines))

    def _write(self, data: bytes) -> None:
        with self._lock:
            for conn in list(self._clients):
                try:
                    conn.sendall(data)
                except OSError:
                    self._clients.remove(conn)
                    conn.close()

    def shutdown(self) -> None:
        self._closed.set()
        self._listener.close()
        with self._lock:
            for conn in self._clients:
                conn.close()
            self._clients.clear()
