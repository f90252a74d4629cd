"""Screenshots of a report page at 900, 1400 and 1920 px, and a check that nothing overflows.

Usage::

    python benchmarks/report_screenshots.py [REPORT.html] [--make] [--out DIR] [--widths 900,1400,1920]

``--make`` first writes ``reports/samples`` from the shipped samples (``wormtrack report
datasets/samples/manifest.csv --out reports/samples --paper``; cached videos are not
analysed again). The page is opened in headless Chromium at each width: once, from a
temporary copy with a measuring script added, to dump the DOM with the page's width, its
height and every element that sticks out of the window outside a horizontal scroll box;
then once without the script for ``DIR/report_<width>.png`` (the full height of the page).
Exit status 1 when something overflows, 0 otherwise, and 0 with "chromium not installed"
when there is no Chromium (CI has none).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
_MARK = "wormtrack-layout-check"
# Runs after layout; writes its findings into a <pre> that --dump-dom prints.
_PROBE = """
<script>
window.addEventListener("load", function () {
  var width = window.innerWidth, offenders = [];
  function scrolls(element) {
    for (var e = element; e && e !== document.body; e = e.parentElement) {
      var style = getComputedStyle(e);
      if (style.overflowX === "auto" || style.overflowX === "scroll") return true;
    }
    return false;
  }
  document.querySelectorAll("body *").forEach(function (element) {
    var box = element.getBoundingClientRect();
    if (box.width > 0 && box.right > width + 0.5 && !scrolls(element.parentElement)) {
      offenders.push(element.tagName.toLowerCase() + (element.className ? "." + element.className : "") +
                     " right=" + Math.round(box.right));
    }
  });
  var root = document.documentElement, result = document.createElement("pre");
  result.id = "MARK";
  result.textContent = JSON.stringify({inner_width: width, scroll_width: root.scrollWidth,
                                       scroll_height: root.scrollHeight, offenders: offenders.slice(0, 20)});
  document.body.appendChild(result);
});
</script>
""".replace("MARK", _MARK)


def _chromium() -> str | None:
    return next((path for name in ("chromium", "chromium-browser", "google-chrome") if (path := shutil.which(name))), None)


def _run(browser: str, page: Path, width: int, height: int, *extra: str) -> str:
    with tempfile.TemporaryDirectory(prefix="wt-chromium-") as profile:
        command = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                   "--disable-background-networking", "--disable-component-update", "--disable-sync",
                   "--hide-scrollbars", f"--user-data-dir={profile}", f"--window-size={width},{height}", *extra,
                   page.resolve().as_uri()]
        done = subprocess.run(command, capture_output=True, text=True, timeout=180)
    if done.returncode != 0:
        raise RuntimeError(f"chromium failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    return done.stdout


def measure(browser: str, page: Path, width: int) -> dict:
    """Page width, height and the elements that overflow the window at ``width`` px."""
    with tempfile.TemporaryDirectory(prefix="wt-page-") as folder:
        probe = Path(folder) / page.name
        text = page.read_text(encoding="utf-8")
        probe.write_text(text.replace("</body>", _PROBE + "</body>") if "</body>" in text else text + _PROBE, encoding="utf-8")
        dom = _run(browser, probe, width, 1000, "--dump-dom", "--virtual-time-budget=5000")
    found = re.search(rf'<pre id="{_MARK}">(.*?)</pre>', dom, re.DOTALL)
    if not found:
        raise RuntimeError("the measuring script left no result (did the page load?)")
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("page", nargs="?", type=Path, default=REPO_ROOT / "reports" / "samples" / "report.html")
    parser.add_argument("--make", action="store_true", help="write reports/samples from the shipped samples first")
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "reports" / "screenshots", help="folder of the PNGs")
    parser.add_argument("--widths", default="900,1400,1920", help="window widths in px, comma-separated")
    args = parser.parse_args(argv)
    browser = _chromium()
    if browser is None:
        print("chromium not installed: no screenshots (apt-get install chromium)")
        return 0
    if args.make:
        from wormtrack.cli import main as wormtrack_main

        status = wormtrack_main(["report", str(REPO_ROOT / "datasets" / "samples" / "manifest.csv"),
                                 "--out", str(args.page.parent), "--paper"])
        if status:
            return status
    if not args.page.is_file():
        print(f"report_screenshots: no page at {args.page} (give one, or --make)", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    failed = False
    for width in (int(w) for w in args.widths.split(",")):
        layout = measure(browser, args.page, width)
        shot = args.out / f"report_{width}.png"
        _run(browser, args.page, width, min(max(layout["scroll_height"], 600), 16000), f"--screenshot={shot}")
        fits = layout["scroll_width"] <= layout["inner_width"] and not layout["offenders"]
        failed |= not fits
        print(f"{width:5d} px: page {layout['scroll_width']} x {layout['scroll_height']} px, "
              f"{'fits' if fits else 'OVERFLOWS: ' + '; '.join(layout['offenders'] or ['page wider than window'])} -> {shot}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
