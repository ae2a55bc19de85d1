"""Regenerate the README screenshot of the leaderboard page with Debian's Chromium.

    python scripts/site_screenshot.py [--out results/leaderboard] [--png docs/img/leaderboard.png]
        [--width 1280] [--height 800] [--full-page] [--quick]

Builds ``<out>/index.html`` (:func:`eval.site.write_site`) from an existing results folder
(``--quick`` first runs ``smc-eval leaderboard --quick --out <out>``), opens it from
``file://`` in headless Chromium driven by Playwright (``pip install playwright``; the browser
is the system one, ``/usr/bin/chromium`` or ``$CHROMIUM``: never ``playwright install``) and
saves a PNG of the first screen (or of the whole page with ``--full-page``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path() -> str | None:
    """The system Chromium: ``$CHROMIUM``, else /usr/bin/chromium, else one on PATH."""
    for cand in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser")):
        if cand and os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    return None


def screenshot(html: Path, png: Path, width: int = 1280, height: int = 800, full_page: bool = False,
               scale: float = 1.0) -> Path:
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    if exe is None:
        raise SystemExit("no Chromium found (apt-get install chromium, or set $CHROMIUM)")
    png.parent.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": width, "height": height}, device_scale_factor=scale)
            page.goto(html.resolve().as_uri())
            page.wait_for_load_state("load")
            page.screenshot(path=str(png), full_page=full_page)
        finally:
            browser.close()
    return png


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "leaderboard"), help="results folder (default %(default)s)")
    ap.add_argument("--png", default=str(ROOT / "docs" / "img" / "leaderboard.png"), help="output PNG (default %(default)s)")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=800)
    ap.add_argument("--scale", type=float, default=1.0, help="device scale factor (2 for a sharper image)")
    ap.add_argument("--full-page", action="store_true", help="the whole page, not only the first screen")
    ap.add_argument("--quick", action="store_true", help="first run `smc-eval leaderboard --quick --out OUT`")
    ns = ap.parse_args(argv)
    out = Path(ns.out)
    if ns.quick:
        subprocess.run([sys.executable, "-m", "eval", "leaderboard", "--quick", "--out", str(out)], check=True, cwd=ROOT)
    from eval.site import write_site

    html = write_site(out)
    png = screenshot(html, Path(ns.png), ns.width, ns.height, ns.full_page, ns.scale)
    print(png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
