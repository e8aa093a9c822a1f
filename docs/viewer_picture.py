"""`make viewer-picture`: docs/images/viewer.png, a picture of Rerun's web viewer showing a real recording.

The recording is the example keystroke file replayed (`avoid view examples/keys/train_arena_000.keys
--checkpoint models/quick_dagger4.pt`: the flight, the map, the series and the default network's
class probabilities at every tick), served as a user on a remote machine would serve it
(`avoid view ... --serve --port PORT`), and captured with headless Chromium (Debian's `chromium`).

    python docs/viewer_picture.py [--out docs/images/viewer.png] [--port 9876] [--wait-ms 25000]
"""

from __future__ import annotations

import argparse
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
KEYS = REPO / "examples" / "keys" / "train_arena_000.keys"
CHECKPOINT = REPO / "models" / "quick_dagger4.pt"
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "viewer.png")
    ap.add_argument("--port", type=int, default=9876)
    ap.add_argument("--wait-ms", type=int, default=25000, help="how long the page runs before the picture")
    ap.add_argument("--size", default="1600,1000")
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
            shot = Path(profile) / "shot.png"
            subprocess.run(
                [
                    browser,
                    "--headless=new",
                    "--no-sandbox",
                    "--hide-scrollbars",
                    "--use-angle=swiftshader",  # WebGL in software: the machine has no GPU
                    "--enable-unsafe-swiftshader",
                    f"--user-data-dir={profile}",
                    f"--window-size={args.size}",
                    f"--virtual-time-budget={args.wait_ms}",
                    f"--screenshot={shot}",
                    f"http://localhost:{args.port}",
                ],
                check=True,
                timeout=args.wait_ms / 1000 + 120,
                capture_output=True,
            )
            args.out.parent.mkdir(parents=True, exist_ok=True)
            tmp = args.out.with_suffix(".tmp.png")
            shutil.copyfile(shot, tmp)
            tmp.replace(args.out)  # a picture already there is replaced only by a whole new one
    finally:
        server.terminate()
        server.wait(timeout=30)
    print(f"viewer-picture: {args.out} (Rerun's web viewer on {KEYS.name} replayed, from {browser})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
