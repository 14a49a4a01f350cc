#!/usr/bin/env python3
"""A screenshot of the `ftismc live` page in headless Chromium, sliders open and pushing (not CI).

    python scripts/live_screenshot.py [--out docs/figures/live.png] [--controller ftismc_bsp]

Starts a live session on the paper's scenario (not paced: it simulates as fast as it can),
runs `--before` s unpushed, then sets the sliders to `--force` N (within the default range of
the paper's scenario, +-6.5 N) and runs `--during` s more, so
the page shows the arm pushed off the desired circle, the reference and end-effector trails,
the force arrow and the sliders. Chromium loads the page from the session's own Meshcat server
(on localhost) while this process keeps serving it, with the network features of
scripts/check_animation.py turned off. It is driven over the DevTools protocol on a pipe
(--remote-debugging-pipe, standard library only): it opens the control panel (meshcat starts
it closed), waits for the scene and captures the page.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from check_animation import chromium

from ftismc_drake.station.scenario import load_scenario
from ftismc_drake.studies.live import LiveSession

OPEN_CONTROLS = "document.querySelectorAll('.close-button').forEach(b => b.click()); true"


class DevTools:
    """Chromium's DevTools protocol over --remote-debugging-pipe: JSON messages ended by NUL,
    commands on the child's fd 3, answers and events on its fd 4."""

    def __init__(self, profile: str, width: int, height: int):
        to_child, self._send = os.pipe()
        self._recv, from_child = os.pipe()
        # bash moves the pipe ends to fds 3 and 4 of the browser (no Python runs between fork
        # and exec, which matters with Meshcat's server threads running in this process).
        redirect = f'exec "$@" 3<&{to_child} 4>&{from_child} {to_child}<&- {from_child}>&-'
        self.process = subprocess.Popen(
            ["bash", "-c", redirect, "bash", chromium(), "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}", f"--window-size={width},{height}",
             "--remote-debugging-pipe", "about:blank"],
            pass_fds=(to_child, from_child), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_child)
        os.close(from_child)
        self._next, self._buffer = 0, b""

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self._next += 1
        message = {"id": self._next, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._send, json.dumps(message).encode() + b"\0")
        while True:
            while b"\0" not in self._buffer:
                chunk = os.read(self._recv, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium closed the pipe during {method}")
                self._buffer += chunk
            raw, self._buffer = self._buffer.split(b"\0", 1)
            answer = json.loads(raw)
            if answer.get("id") == self._next:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer["result"]

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except RuntimeError:
            pass
        self.process.wait(timeout=30)
        os.close(self._send)
        os.close(self._recv)


def capture(url: str, out: Path, *, width: int = 1280, height: int = 800, wait_s: float = 6.0) -> Path:
    with tempfile.TemporaryDirectory() as profile:
        tools = DevTools(profile, width, height)
        try:
            target = tools.call("Target.createTarget", url="about:blank")["targetId"]
            session = tools.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
            tools.call("Emulation.setDeviceMetricsOverride", session, width=width, height=height,
                       deviceScaleFactor=1, mobile=False)
            tools.call("Page.navigate", session, url=url)
            time.sleep(wait_s / 2)  # the page loads and meshcat's server sends it the scene
            tools.call("Runtime.evaluate", session, expression=OPEN_CONTROLS)
            time.sleep(wait_s / 2)
            data = tools.call("Page.captureScreenshot", session, format="png")["data"]
        finally:
            tools.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(base64.b64decode(data))
    return out.resolve()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/live.png"))
    parser.add_argument("--controller", default="ftismc_bsp")
    parser.add_argument("--force", type=float, nargs="+", default=[6.0, -6.0], help="slider values, N per task axis")
    parser.add_argument("--before", type=float, default=4.0, help="seconds simulated before the push")
    parser.add_argument("--during", type=float, default=3.0, help="seconds simulated while pushing")
    parser.add_argument("--wait", type=float, default=6.0, help="seconds the browser gets before the capture")
    args = parser.parse_args()
    session = LiveSession(load_scenario(), args.controller, realtime=False)
    session.advance_to(args.before)
    session.set_force(args.force)
    session.advance_to(args.before + args.during)
    out = capture(session.url, args.out, wait_s=args.wait)
    print(f"screenshot of {session.url} at t = {session.context.get_time():.2f} s: {out} ({out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
