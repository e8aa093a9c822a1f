"""`make viewer-picture`: docs/images/viewer.png, a picture of Rerun's web viewer showing a real recording.

The recording is the example keystroke file replayed (`avoid view examples/keys/train_arena_000.keys
--checkpoint models/quick_dagger4.pt`: the flight, the map, the series and the default network's
class probabilities at every tick), served as a user on a remote machine would serve it
(`avoid view ... --serve --port PORT`), and captured with headless Chromium (Debian's `chromium`).

    python docs/viewer_picture.py [--out docs/images/viewer.png] [--port 9090] [--wait-ms 25000]
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

from avoidcli.viz.rrd import viewer_url  # the page `avoid view --serve` tells its user to open

REPO = Path(__file__).resolve().parent.parent
KEYS = REPO / "examples" / "keys" / "train_arena_000.keys"
CHECKPOINT = REPO / "models" / "quick_dagger4.pt"
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def capture(browser: str, url: str, profile: str, size: str, wait_s: float) -> bytes:
    """The page at ``url`` as PNG bytes, ``wait_s`` seconds after it opened in headless Chromium.
    Chromium's own --screenshot fires at the page's load event, before the viewer's WebAssembly has
    started, so the picture is asked for over the DevTools protocol once the viewer has drawn."""
    port = free_port()
    chrome = subprocess.Popen(
        [
            browser,
            "--headless=new",
            "--no-sandbox",
            "--hide-scrollbars",
            "--use-angle=swiftshader",  # WebGL in software: the machine has no GPU
            "--enable-unsafe-swiftshader",
            f"--user-data-dir={profile}",
            f"--window-size={size}",
            f"--remote-debugging-port={port}",
            url,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.time() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2) as r:
                    pages = [t for t in json.load(r) if t.get("type") == "page"]
                if pages:
                    break
            except OSError:
                pass
            if time.time() > deadline:
                raise RuntimeError("headless Chromium did not open its DevTools port")
            time.sleep(0.5)
        time.sleep(wait_s)  # the viewer loads, connects to the recording and draws it
        ws = WebSocket(pages[0]["webSocketDebuggerUrl"])
        ws.send(json.dumps({"id": 1, "method": "Page.captureScreenshot", "params": {"format": "png"}}))
        while True:
            reply = json.loads(ws.receive())
            if reply.get("id") == 1:
                return base64.b64decode(reply["result"]["data"])
    finally:
        chrome.terminate()
        chrome.wait(timeout=30)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class WebSocket:
    """The few lines of RFC 6455 the DevTools protocol needs (text frames, masked from the client):
    the standard library has no WebSocket client, and this script should need nothing installed."""

    def __init__(self, url: str):
        u = urllib.parse.urlparse(url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=60)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if b" 101 " not in head.split(b"\r\n")[0]:
            raise RuntimeError(f"DevTools refused the WebSocket: {head[:80]!r}")

    def send(self, text: str) -> None:
        data, mask = text.encode(), os.urandom(4)
        n = len(data)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _exact(self, n: int) -> bytes:
        out = b""
        while len(out) < n:
            chunk = self.sock.recv(n - len(out))
            if not chunk:
                raise RuntimeError("DevTools closed the WebSocket")
            out += chunk
        return out

    def receive(self) -> str:
        message = b""
        while True:
            b0, b1 = self._exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._exact(8))[0]
            message += self._exact(n)
            if b0 & 0x80:  # the last fragment
                return message.decode()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "viewer.png")
    ap.add_argument("--port", type=int, default=9090)
    ap.add_argument("--wait-ms", type=int, default=40000, help="how long the page runs before the picture")
    ap.add_argument("--size", default="1600,1100")
    args = ap.parse_args()
    browser = next((b for b in BROWSERS if shutil.which(b)), None)
    if browser is None:
        print("viewer-picture: no Chromium found; install it (Debian: apt-get install chromium)", file=sys.stderr)
        return 1
    avoid = Path(sys.executable).parent / "avoid"
    cmd = [str(avoid), "view", str(KEYS), "--checkpoint", str(CHECKPOINT), "--serve", "--port", str(args.port)]
    server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 120
        while not port_open(args.port):  # the replay first, then the web viewer comes up
            if server.poll() is not None or time.time() > deadline:
                print(f"viewer-picture: avoid view did not serve: {server.stdout.read()}", file=sys.stderr)
                return 1
            time.sleep(0.5)
        time.sleep(2.0)  # the recording's last chunks reach the server
        with tempfile.TemporaryDirectory() as profile:
            png = capture(browser, viewer_url(args.port), profile, args.size, args.wait_ms / 1000)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_suffix(".tmp.png")
        tmp.write_bytes(png)
        tmp.replace(args.out)  # a picture already there is replaced only by a whole new one
    finally:
        server.terminate()
        server.wait(timeout=30)
    print(f"viewer-picture: {args.out} (Rerun's web viewer on {KEYS.name} replayed, from {browser})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
