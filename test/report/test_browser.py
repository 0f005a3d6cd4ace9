"""The report page in a real browser: Debian's chromium, headless, renders it with every image
decoded and no script error, and its screenshot is not blank. Each check is shown to fail on a
broken page (a corrupt image, an external image, a script error, a blank page).

The page is copied alone into an empty directory, so a page that leaned on the PNGs next to it
would show broken images; the browser resolves no host name (``--host-resolver-rules``), so an
external resource cannot load either. The decode check is a small script injected into the copy's
``<head>`` (the report itself has no script): on ``load`` it counts the images whose
``naturalWidth`` is positive and the error events seen, and writes them into the DOM that
``--dump-dom`` prints.

chromium is a system package (``apt-get install -y --no-install-recommends chromium``, done by
``make test`` when run as root: ``PAR4_BROWSER=1 tools/bootstrap.sh``); without it these tests
fail and say so.
"""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from report_bags import write_run_bag

from par4_planner.report import load_run, write_report

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND",
)
CHECKER = """<script id="par4-checker">(function () {
  var errors = [];
  window.addEventListener('error', function (e) {
    errors.push(e.message ? String(e.message) : 'error event on <' + e.target.tagName + '>');
  }, true);
  window.addEventListener('load', function () {
    var imgs = Array.prototype.slice.call(document.images);
    var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
    var out = document.createElement('pre');
    out.id = 'par4-check';
    out.textContent = JSON.stringify({images: imgs.length, decoded: ok, errors: errors});
    document.body.appendChild(out);
  });
})();</script>"""
TINY_PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="
)


def chromium() -> Path:
    if not (CHROMIUM.is_file() and CHROMIUM.stat().st_mode & 0o111):
        pytest.fail(
            f"{CHROMIUM} is missing: the report's browser test needs Debian's chromium. Install "
            "it with 'apt-get install -y --no-install-recommends chromium' (make test "
            "does it when run as root with apt-get)."
        )
    return CHROMIUM


@dataclass(frozen=True)
class PageCheck:
    """What the browser saw: images, how many decoded, error events, console lines."""

    images: int
    decoded: int
    errors: list[str]
    console: list[str]

    @property
    def ok(self) -> bool:
        return self.images > 0 and self.decoded == self.images and not self.errors + self.console


def _run(args: list[str], tmp: Path) -> subprocess.CompletedProcess[str]:
    profile = tmp / f"profile{len(list(tmp.glob('profile*')))}"
    cmd = [str(chromium()), *FLAGS, f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)


def _alone(page: Path, tmp: Path, name: str, inject: bool) -> Path:
    """A copy of the page alone in an empty directory (with the checker when ``inject``)."""
    d = tmp / name
    d.mkdir()
    text = page.read_text(encoding="utf-8")
    if inject:
        text, n = re.subn(r"<head>", "<head>" + CHECKER, text, count=1)
        assert n == 1, "the page has no <head>"
    out = d / "index.html"
    out.write_text(text, encoding="utf-8")
    return out


def check_page(page: Path, tmp: Path) -> PageCheck:
    """Load ``page`` in headless chromium: decoded images, error events and console messages."""
    copy = _alone(page, tmp, f"check{len(list(tmp.glob('check*')))}", inject=True)
    res = _run(
        [
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=5000",
            "--dump-dom",
            copy.as_uri(),
        ],
        tmp,
    )
    m = re.search(r'<pre id="par4-check">([^<]*)</pre>', res.stdout)
    assert m, f"chromium printed no check result (rc {res.returncode}): {res.stderr[-2000:]}"
    data = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    console = [ln for ln in res.stderr.splitlines() if ":CONSOLE" in ln or "Uncaught" in ln]
    return PageCheck(data["images"], data["decoded"], data["errors"], console)


def screenshot(page: Path, tmp: Path) -> Path:
    """A 1280×2000 screenshot of the page (copied alone) taken by headless chromium."""
    copy = _alone(page, tmp, f"shot{len(list(tmp.glob('shot*')))}", inject=False)
    png = copy.parent / "screenshot.png"
    res = _run([f"--screenshot={png}", "--window-size=1280,2000", copy.as_uri()], tmp)
    assert png.is_file(), f"no screenshot (rc {res.returncode}): {res.stderr[-2000:]}"
    return png


def nontrivial(png: Path) -> bool:
    """Whether a screenshot shows something: > 3 % of its pixels not near-white, several tones."""
    img = np.asarray(Image.open(png).convert("L"), dtype=np.float64)
    return bool((img < 200).mean() > 0.03 and img.std() > 20 and len(np.unique(img)) > 16)


@pytest.fixture(scope="module")
def report_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("browser")
    write_report(load_run(write_run_bag(d / "bag")), d / "report")
    return d / "report" / "index.html"


def test_the_report_renders_in_chromium(report_page: Path, tmp_path: Path) -> None:
    check = check_page(report_page, tmp_path)
    assert check.images == 5
    assert check.ok, check
    shot = screenshot(report_page, tmp_path)
    assert shot.stat().st_size > 20_000
    assert Image.open(shot).size == (1280, 2000)
    assert nontrivial(shot)


def _broken(page: Path, tmp: Path, name: str, old: str, new: str) -> Path:
    text = page.read_text(encoding="utf-8")
    assert old in text
    out = tmp / name
    out.write_text(text.replace(old, new, 1), encoding="utf-8")
    return out


def test_the_browser_checks_fail_on_broken_pages(report_page: Path, tmp_path: Path) -> None:
    src = 'src="data:image/png;base64,'
    tiny = base64.b64encode(TINY_PNG).decode()
    # a corrupt image: the first PNG's data cut short after its signature
    m = re.search(r'src="data:image/png;base64,([^"]+)"', report_page.read_text())
    assert m
    corrupt = _broken(report_page, tmp_path, "corrupt.html", m.group(1), m.group(1)[:40])
    check = check_page(corrupt, tmp_path)
    assert (check.images, check.decoded) == (5, 4)
    assert not check.ok
    # an external image (the browser resolves no host, and the page may not use one anyway)
    external = _broken(report_page, tmp_path, "external.html", src, 'src="http://example.com/')
    assert not check_page(external, tmp_path).ok
    # a script error
    script = _broken(
        report_page, tmp_path, "script.html", "</body>", "<script>undefinedCall();</script></body>"
    )
    check = check_page(script, tmp_path)
    assert check.decoded == check.images == 5
    assert any("undefinedCall" in e for e in check.errors), check
    assert any("Uncaught" in ln for ln in check.console), check
    assert not check.ok
    # the checker itself works on a minimal good page
    good = tmp_path / "good.html"
    good.write_text(
        f'<!DOCTYPE html><html><head></head><body><img src="data:image/png;base64,'
        f'{tiny}"></body></html>'
    )
    assert check_page(good, tmp_path).ok
    # a blank page's screenshot is trivial
    blank = tmp_path / "blank.html"
    blank.write_text("<!DOCTYPE html><html><head></head><body></body></html>")
    assert not nontrivial(screenshot(blank, tmp_path))


def test_chromium_is_the_debian_package() -> None:
    res = subprocess.run(
        [str(chromium()), "--version"], capture_output=True, text=True, timeout=60, check=False
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("Chromium "), res.stdout


def test_a_missing_chromium_fails_saying_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", tmp_path / "no-chromium")
    with pytest.raises(pytest.fail.Exception, match="apt-get install -y --no-install-recommends"):
        chromium()
