#!/usr/bin/env python3
"""Loads an `ftismc run --animate` page in headless Chromium and saves a screenshot (not CI).

    python scripts/check_animation.py results/paper/ftismc_bsp/animation.html [--out shot.png]

Installs nothing: it needs a `chromium` (or `chromium-browser`, `google-chrome`) binary on PATH
(on Debian: `apt-get install chromium`). The browser gets no network features at all
(--disable-background-networking, no QUIC, no sync, a throwaway profile), so the screenshot
also shows that the page renders offline, from its inline JavaScript alone. The virtual-time
budget lets meshcat's animation play for a few seconds before the capture. Look at the PNG:
the arm, the two paths and (while the human pushes) the force arrow should be visible.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def chromium() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    sys.exit(f"no headless browser found (tried {', '.join(BROWSERS)}); on Debian: apt-get install chromium")


def screenshot(page: Path, out: Path, *, budget_ms: int = 10000, size: str = "1280,800") -> Path:
    out = out.resolve()
    with tempfile.TemporaryDirectory() as profile:
        command = [
            chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", f"--user-data-dir={profile}", f"--screenshot={out}",
            f"--window-size={size}", f"--virtual-time-budget={budget_ms}",
            page.resolve().as_uri(),
        ]
        done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if done.returncode != 0 or not out.is_file():
        sys.exit(f"chromium failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("page", type=Path, help="the HTML page written by --animate")
    parser.add_argument("--out", type=Path, default=None, help="PNG to write (default: beside the page)")
    parser.add_argument("--budget-ms", type=int, default=10000, help="virtual time before the capture, ms")
    args = parser.parse_args()
    if not args.page.is_file():
        sys.exit(f"no such page: {args.page}")
    out = screenshot(args.page, args.out or args.page.with_suffix(".png"), budget_ms=args.budget_ms)
    print(f"screenshot: {out} ({out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
