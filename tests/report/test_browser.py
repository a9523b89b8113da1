"""The demo session's report in headless Chromium: every figure loads, tables hold the numbers."""

from __future__ import annotations

import json
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

CHECK = """<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  document.body.setAttribute('data-imgcheck', JSON.stringify({n: imgs.length, bad: bad}));
});
</script>"""


def chromium() -> str:
    exe = shutil.which("chromium")
    if exe is None:
        pytest.fail("chromium is not installed: `apt-get install chromium` (scripts/test does)")
    return exe


def run_chromium(tmp: Path, *args: str) -> str:
    argv = [
        chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp / 'profile'}",
        *args,
    ]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


class Cells(HTMLParser):
    """Collects data-value attributes, image sources and the body's data-imgcheck."""

    def __init__(self) -> None:
        super().__init__()
        self.values: list[float] = []
        self.imgs: list[str] = []
        self.imgcheck: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "data-value" in a:
            self.values.append(float(a["data-value"]))
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag == "body" and "data-imgcheck" in a:
            self.imgcheck = a["data-imgcheck"]


def test_report_renders_with_every_figure_and_the_numbers(demo_run, tmp_path):
    _, session, _, report = demo_run
    folder = report.parent
    check = folder / "check.html"
    check.write_text(report.read_text().replace("</body>", CHECK + "</body>"))
    dom = run_chromium(tmp_path, "--virtual-time-budget=20000", "--dump-dom", check.as_uri())
    cells = Cells()
    cells.feed(dom)
    assert cells.imgcheck is not None, "the page did not finish loading"
    state = json.loads(cells.imgcheck)
    assert state["n"] >= 9 and state["bad"] == [], state
    for src in cells.imgs:
        assert (folder / src).is_file() and not src.startswith(("http:", "https:", "/"))

    results = json.loads((folder / "results.json").read_text())
    values = set(cells.values)
    p = results["prony"]
    for v in [
        p["J0"],
        *p["J"],
        *p["tau"],
        results["instantaneous_modulus_Pa"],
        results["relaxed_modulus_Pa"],
    ]:
        assert v in values, f"{v} missing from the tables"
    assert len(results["table_I"]) == len(session["miic"]["iterations"]) >= 5
    for row in results["table_I"]:
        assert row["e2_percent"] in values and row["einf_percent"] in values
    # The report shows the same fit as the live session (re-analysis reproduces it).
    assert p["tau"] == session["prony"]["tau"]

    shot = tmp_path / "report.png"
    run_chromium(tmp_path, "--window-size=1280,6000", f"--screenshot={shot}", report.as_uri())
    assert shot.stat().st_size > 50_000
    keep = Path("/tmp/nbvs-report-screenshot.png")
    shutil.copy(shot, keep)  # for a person to look at
