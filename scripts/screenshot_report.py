#!/usr/bin/env python3
"""Screenshot a report in headless Chromium: ``screenshot_report.py REPORT.html OUT.png``.

Uses ``/usr/bin/chromium`` (Debian package ``chromium``; override with ``$CHROMIUM``),
a fresh temporary profile, no network services. Exit 0 and prints the PNG path on
success; exit 2 if Chromium is missing or fails.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def screenshot(report, out, width=1280, height=2400, timeout=120):
    chromium = os.environ.get("CHROMIUM") or "/usr/bin/chromium"
    if not Path(chromium).exists():
        found = shutil.which("chromium") or shutil.which("chromium-browser")
        if not found:
            raise FileNotFoundError("chromium not found (apt-get install -y chromium)")
        chromium = found
    report = Path(report).resolve()
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    profile = tempfile.mkdtemp(prefix="camkit-chromium-")
    try:
        cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--hide-scrollbars",
               f"--user-data-dir={profile}", f"--screenshot={out}",
               f"--window-size={width},{height}", report.as_uri()]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0 or not out.exists():
            raise RuntimeError(f"chromium failed ({proc.returncode}): {proc.stderr[-500:]}")
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: screenshot_report.py REPORT.html OUT.png", file=sys.stderr)
        return 2
    try:
        print(screenshot(argv[0], argv[1]))
    except (OSError, RuntimeError, subprocess.TimeoutExpired) as e:
        print(f"screenshot_report: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
