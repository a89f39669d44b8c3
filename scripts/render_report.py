"""Render a report's index.html to a PNG with headless Chromium, to look at it as a reader would.

    python scripts/render_report.py reports/demo/index.html [--out shot.png] [--height 6000]

Needs Debian's chromium (apt-get install chromium). Exit status 2 when it is missing.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars"]


def find_chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def render(html: Path, out: Path, width: int = 1200, height: int = 6000, timeout: float = 120) -> Path:
    exe = find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium not found (apt-get install chromium)")
    with tempfile.TemporaryDirectory() as profile:
        cmd = [exe, *FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
               f"--screenshot={out.resolve()}", html.resolve().as_uri()]
        subprocess.run(cmd, check=True, capture_output=True, timeout=timeout)
    return out


_PROBE = """<script>
window.addEventListener('load', () => {
  const bad = [...document.images].filter(i => !(i.complete && i.naturalWidth > 0))
    .map(i => i.alt || i.src.slice(0, 60));
  document.documentElement.setAttribute('data-probe', JSON.stringify({
    broken_images: bad, images: document.images.length,
    scroll_width: document.documentElement.scrollWidth, window_width: window.innerWidth}));
});
</script>"""


def probe(html: Path, width: int = 1200, timeout: float = 120) -> dict:
    """Load a page in headless Chromium at ``width`` px and report what a reader would see
    wrong: images that did not load, content wider than the window. The page is read from a
    copy with a script added and a <base> pointing at its folder (its relative links resolve;
    nothing is written beside it)."""
    import html as html_mod
    import json
    import re

    exe = find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium not found (apt-get install chromium)")
    text = html.read_text(encoding="utf-8")
    base = f'<base href="{html.resolve().parent.as_uri()}/">'
    text = re.sub(r"(<head[^>]*>)", r"\1" + base, text, count=1) if "<head" in text \
        else base + text
    text = text.replace("</body>", _PROBE + "</body>") if "</body>" in text else text + _PROBE
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "page.html"
        page.write_text(text, encoding="utf-8")
        cmd = [exe, *FLAGS, f"--user-data-dir={tmp}/profile", f"--window-size={width},900",
               "--virtual-time-budget=10000", "--dump-dom", page.as_uri()]
        out = subprocess.run(cmd, check=True, capture_output=True, timeout=timeout, text=True)
    m = re.search(r'data-probe="([^"]*)"', out.stdout)
    if m is None:
        raise RuntimeError(f"{html}: the page's load event never ran in Chromium")
    return json.loads(html_mod.unescape(m.group(1)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("html", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--width", type=int, default=1200)
    ap.add_argument("--height", type=int, default=6000)
    a = ap.parse_args(argv)
    out = a.out or a.html.with_name("screenshot.png")
    try:
        render(a.html, out, a.width, a.height)
    except FileNotFoundError as exc:
        print(f"render_report: {exc}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
