"""Where a person flies ``avoid fly``: the terminal (the camera drawn with half-block characters in 24
grey levels, keys read in raw mode; works over SSH) and PyBullet's GUI window (the world from just
behind the drone, held keys, a small top-down map). Each offers ``read()`` the keys since the last
tick, ``command_now``, ``pressed``, ``draw(frame, pose, status)`` and ``message``."""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

try:  # POSIX terminals only; the window front end works without them
    import select
    import termios
    import tty
except ImportError:  # pragma: no cover
    select = termios = tty = None

from avoidcli import LEFT, RIGHT, STRAIGHT
from avoidcli.errors import AvoidError
from avoidcli.sim.render import Renderer, pb

KEYMAP = {b"a": LEFT, b"h": LEFT, b"\x1b[D": LEFT, b"d": RIGHT, b"l": RIGHT, b"\x1b[C": RIGHT}


class FrontEnd:
    """What a front end offers ``run``: ``read()`` the keys since the last tick, ``pressed``,
    ``command_now``, ``draw(frame, pose, status)`` and ``message``."""

    def takeover_held(self) -> bool | None:
        """Whether the person holds a takeover control now; None for the keyboards, which have none
        (their takeover is a steering key, their hand-back the n key or idle time)."""
        return None

    def wait_for(self, choices: str, poll_s: float = 0.02) -> str:
        """Block until one of the keys in ``choices`` is pressed; return it."""
        while True:
            keys = self.read()
            for ch in choices:
                if self.pressed(keys, ch):
                    return ch
            time.sleep(poll_s)


class TerminalFrontEnd(FrontEnd):
    """Camera view and status line in the terminal; keys from the terminal in raw mode."""

    def __init__(self, hold_ms: float, cols: int = 64):
        self.hold_s = hold_ms / 1000.0
        self.cols = cols
        self.fd_in, self.out = sys.stdin.fileno(), sys.stdout
        self.saved = None
        self.last_press = -1e9
        self.command = STRAIGHT
        self.buffer = b""

    def __enter__(self):

        if os.isatty(self.fd_in):
            self.saved = termios.tcgetattr(self.fd_in)
            tty.setcbreak(self.fd_in)
        self.out.write("\x1b[2J\x1b[?25l")  # clear, hide the cursor
        return self

    def __exit__(self, *exc):

        if self.saved is not None:
            termios.tcsetattr(self.fd_in, termios.TCSADRAIN, self.saved)
        self.out.write("\x1b[0m\x1b[?25h\n")
        self.out.flush()

    def read(self) -> list[bytes]:
        """Key presses waiting on the terminal (arrow keys as their escape sequences)."""

        while select.select([self.fd_in], [], [], 0)[0]:
            chunk = os.read(self.fd_in, 64)
            if not chunk:
                break
            self.buffer += chunk
        keys = []
        while self.buffer:
            if self.buffer.startswith(b"\x1b"):
                if len(self.buffer) < 3:
                    break
                keys.append(self.buffer[:3])
                self.buffer = self.buffer[3:]
            else:
                keys.append(self.buffer[:1])
                self.buffer = self.buffer[1:]
        return keys

    def command_now(self, keys: list[bytes], now_s: float) -> int:
        for k in keys:
            if k in KEYMAP:
                self.command, self.last_press = KEYMAP[k], now_s
        if now_s - self.last_press > self.hold_s:
            self.command = STRAIGHT
        return self.command

    def pressed(self, keys: list[bytes], key: str) -> bool:
        return key.encode() in keys

    def draw(self, frame_rgb: np.ndarray, pose, status: str, t_s: float = 0.0) -> None:
        import cv2  # OpenCV loads only where pictures are made

        grey = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2GRAY)
        rows = self.cols // 2 * 2 * frame_rgb.shape[0] // frame_rgb.shape[1] // 2 * 2
        small = cv2.resize(grey, (self.cols, max(2, rows)), interpolation=cv2.INTER_AREA)
        levels = 232 + (small.astype(np.int32) * 23 // 255)  # the 24 grey levels of the 256-colour palette
        lines = []
        for top, bottom in zip(levels[0::2], levels[1::2]):
            lines.append("".join(f"\x1b[38;5;{t}m\x1b[48;5;{b}m\u2580" for t, b in zip(top, bottom)) + "\x1b[0m")
        self.out.write("\x1b[H" + "\n".join(lines) + f"\n\x1b[K{status}\n")
        self.out.flush()

    def message(self, text: str) -> None:
        self.out.write(f"\x1b[K{text}\n")
        self.out.flush()


class WindowFrontEnd(FrontEnd):
    """PyBullet's GUI window (needs a display): the world seen from just behind the drone,
    following it, a status line in the scene, and real key presses and releases (PyBullet
    reports both): left / right arrow or a / d held is the command, none is straight."""

    def __init__(self, world, sim):
        self.world, self.sim = world, sim
        self.renderer = None
        self.text_id = -1
        self.t_s = 0.0  # the flight clock of the last draw (message() redraws at it)

    def __enter__(self):

        if not os.environ.get("DISPLAY"):
            raise AvoidError("--front-end window needs a display (DISPLAY is not set); use --front-end terminal")
        self.pb = pb
        self.renderer = Renderer(self.world, self.sim, mode=pb.GUI)
        c = self.renderer.client
        pb.configureDebugVisualizer(pb.COV_ENABLE_SHADOWS, 0, physicsClientId=c)
        # The small top-down map: the GUI's RGB preview pane shows the last camera image
        # rendered in this client, so a view from above is rendered into it every few ticks;
        # the depth and segmentation panes stay off.
        pb.configureDebugVisualizer(pb.COV_ENABLE_RGB_BUFFER_PREVIEW, 1, physicsClientId=c)
        for flag in (pb.COV_ENABLE_DEPTH_BUFFER_PREVIEW, pb.COV_ENABLE_SEGMENTATION_MARK_PREVIEW):
            pb.configureDebugVisualizer(flag, 0, physicsClientId=c)
        marker = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.6, rgbaColor=[0.9, 0.1, 0.1, 1], physicsClientId=c)
        self.marker = pb.createMultiBody(0, -1, marker, basePosition=[0, 0, -5], physicsClientId=c)
        self.map_projection = pb.computeProjectionMatrixFOV(60, 2.0, 1.0, 60.0, physicsClientId=c)
        self.ticks = 0
        return self

    def __exit__(self, *exc):
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def read(self) -> dict:
        return self.pb.getKeyboardEvents(physicsClientId=self.renderer.client)

    def command_now(self, events: dict, now_s: float) -> int:
        pb = self.pb
        down = {k for k, state in events.items() if state & pb.KEY_IS_DOWN}
        if down & {pb.B3G_LEFT_ARROW, ord("a")}:
            return LEFT
        if down & {pb.B3G_RIGHT_ARROW, ord("d")}:
            return RIGHT
        return STRAIGHT

    def pressed(self, events: dict, key: str) -> bool:
        return any(k == ord(key) and state & self.pb.KEY_WAS_TRIGGERED for k, state in events.items())

    def draw(self, frame_rgb, pose, status: str, t_s: float = 0.0) -> None:
        self.pose, self.t_s = pose, t_s
        pb, c = self.pb, self.renderer.client
        self.renderer.place_panels(pose)
        self.renderer.move_obstacles(t_s)  # the window's scene is its own: it follows the clock too
        target = [
            pose.x_m + 2.0 * math.cos(pose.heading_rad),
            pose.y_m + 2.0 * math.sin(pose.heading_rad),
            self.sim.altitude_m,
        ]
        pb.resetDebugVisualizerCamera(2.3, math.degrees(pose.heading_rad) - 90.0, -8.0, target, physicsClientId=c)
        self.text_id = pb.addUserDebugText(
            status,
            [target[0], target[1], self.sim.altitude_m + 0.9],
            textSize=1.2,
            replaceItemUniqueId=self.text_id,
            physicsClientId=c,
        )
        # the drone on the map: a red marker high above it (the forward view never sees it)
        pb.resetBasePositionAndOrientation(self.marker, [pose.x_m, pose.y_m, 8.0], [0, 0, 0, 1], physicsClientId=c)
        if self.ticks % 3 == 0:
            view = pb.computeViewMatrix(
                [pose.x_m + 8.0, pose.y_m, 30.0], [pose.x_m + 8.0, pose.y_m, 0.0], [1, 0, 0], physicsClientId=c
            )
            pb.getCameraImage(
                160, 80, view, self.map_projection, renderer=pb.ER_BULLET_HARDWARE_OPENGL, physicsClientId=c
            )
        self.ticks += 1

    def message(self, text: str) -> None:
        self.draw(None, self.pose, text, self.t_s)
