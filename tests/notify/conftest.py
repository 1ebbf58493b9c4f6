"""The word's receivers on loopback: an SMTP inbox (aiosmtpd's handler) and a chat tool's webhook
(the notify tests' and the plan service's)."""

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class Inbox:
    """aiosmtpd's handler: every mail it accepts."""

    def __init__(self):
        self.mails = []

    async def handle_DATA(self, server, session, envelope):  # noqa: N802 (aiosmtpd's name)
        self.mails.append(envelope)
        return "250 OK"


class Hooks(ThreadingHTTPServer):
    """A chat tool's webhook on loopback: keeps each JSON body; answers ``status`` after ``delay_s``."""

    daemon_threads = True

    def __init__(self, port, delay_s=0.0, status=200):
        self.bodies, self.delay_s, self.status = [], delay_s, status
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 (http.server's name)
                body = self.rfile.read(int(self.headers["Content-Length"]))
                time.sleep(outer.delay_s)   # a slow chat server: the sender's timeout, not the test's
                if outer.status < 300:
                    outer.bodies.append(json.loads(body))
                self.send_response(outer.status)
                self.end_headers()

            def log_message(self, *args):
                pass

        super().__init__(("127.0.0.1", port), Handler)
        threading.Thread(target=self.serve_forever, daemon=True).start()

    def close(self):
        self.shutdown()
        self.server_close()
