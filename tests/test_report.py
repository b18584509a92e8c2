"""The Snakemake HTML report of a quick run, opened in a real headless Chromium.

Builds the report with the user's one command, ``make report DATASET=quick RAW_DIR=...``
(absolute folders of a copy of the shared quick run), then drives Debian's ``chromium``
over the DevTools protocol (``--remote-debugging-pipe``, so no websocket library and no
port) at 1400 x 900: the page must render with no console errors or JavaScript
exceptions and load nothing but ``file:``/``data:`` URLs (self-contained); the front page
must show the gap verdict, the model fit and the headline table; nothing may scroll
sideways, also with a caption opened; printing gives several pages; every figure is opened
the way a reader opens it (category in the menu, then the eye button of each result) and
must be displayed with its PNG's natural width; the HTML holds no machine path. A
screenshot of the front page goes to a temporary file. The README's screenshot is of the
demo: ``.venv/bin/python tests/test_report.py results/demo/report.html docs/img/report.png``.

Chromium is installed with ``apt-get install -y chromium`` when missing (CI runs as root);
the test skips only when apt itself is unavailable.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from threep_analysis.reporting import PAPER

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = Path(sys.executable).with_name("snakemake")
CHROMIUM = Path("/usr/bin/chromium")
VIEWPORT = {"width": 1400, "height": 900, "deviceScaleFactor": 1, "mobile": False}
MACHINE_PATHS = ("/work/", "/tmp/", "/root/", "/home/")


def _ensure_chromium() -> Path:
    if CHROMIUM.exists():
        return CHROMIUM
    apt = shutil.which("apt-get")
    if apt is None:
        pytest.skip("chromium is not installed and apt-get is unavailable to install it")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    res = subprocess.run([apt, "install", "-y", "chromium"], capture_output=True, text=True,
                         env=env)
    if res.returncode != 0:  # stale package lists: refresh once
        subprocess.run([apt, "update"], capture_output=True, text=True, env=env)
        res = subprocess.run([apt, "install", "-y", "chromium"], capture_output=True,
                             text=True, env=env)
    assert res.returncode == 0 and CHROMIUM.exists(), f"apt-get install chromium failed:\n{res.stderr}"
    return CHROMIUM


def _high_fd(fd: int) -> int:
    """A close-on-exec duplicate of ``fd`` numbered 10 or above; ``fd`` is closed."""
    high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return high


class Chromium:
    """Headless Chromium driven over the DevTools protocol on fds 3/4 (NUL-framed JSON)."""

    def __init__(self, exe: Path, profile: Path) -> None:
        cmd = [str(exe), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--no-first-run", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--disable-extensions", "--disable-default-apps", "--mute-audio",
               "--hide-scrollbars", f"--user-data-dir={profile}", "--remote-debugging-pipe",
               "about:blank"]
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()
        # the child gets the pipe ends as fds 3 (commands in) and 4 (answers out); they are
        # first moved above 9 so that the dup2 onto 3 cannot clobber the other one
        to_chrome_r, from_chrome_w = _high_fd(to_chrome_r), _high_fd(from_chrome_w)

        def child_fds() -> None:
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

        self.proc = subprocess.Popen(cmd, pass_fds=(3, 4), preexec_fn=child_fds,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []
        self.session: str | None = None

    def _read(self, timeout: float) -> dict:
        while b"\0" not in self._buf:
            ready, _, _ = select.select([self._r], [], [], max(timeout, 0.0))
            if not ready:
                raise TimeoutError("no answer from chromium")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium closed the pipe (exit {self.proc.poll()})")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: dict | None = None, timeout: float = 30.0,
             browser: bool = False) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if self.session and not browser:
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout
        while True:
            ans = self._read(end - time.monotonic())
            if ans.get("id") == self._id:
                assert "error" not in ans, f"{method}: {ans['error']}"
                return ans.get("result", {})
            self.events.append(ans)

    def wait_event(self, method: str, timeout: float = 30.0) -> dict:
        for i, ev in enumerate(self.events):
            if ev.get("method") == method:
                return self.events.pop(i)
        end = time.monotonic() + timeout
        while True:
            ev = self._read(end - time.monotonic())
            if ev.get("method") == method:
                return ev
            self.events.append(ev)

    def js(self, expression: str, timeout: float = 30.0):
        """Evaluate ``expression`` in the page (awaiting a promise); return its JSON value."""
        res = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                             "awaitPromise": True}, timeout=timeout)
        assert "exceptionDetails" not in res, res["exceptionDetails"]
        return res["result"].get("value")

    def open_page(self) -> None:
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.send("Target.attachToTarget",
                                 {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page", "Network"):
            self.send(f"{domain}.enable")
        self.send("Emulation.setDeviceMetricsOverride", VIEWPORT)

    def problems(self) -> list[str]:
        """Console errors, uncaught exceptions, error log entries seen so far."""
        out = []
        for ev in self.events:
            m, p = ev.get("method"), ev.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console.error: " + " ".join(str(a.get("value", a.get("description")))
                                                        for a in p.get("args", [])))
            elif m == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                out.append(f"exception: {d.get('exception', {}).get('description', d.get('text'))}")
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(f"log error: {p['entry'].get('text')} {p['entry'].get('url', '')}")
        return out

    def requested_urls(self) -> list[str]:
        return [ev["params"]["request"]["url"] for ev in self.events
                if ev.get("method") == "Network.requestWillBeSent"]

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=5, browser=True)
        except (AssertionError, OSError, RuntimeError, TimeoutError):
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._w)
        os.close(self._r)


def _png_width(path: Path) -> int:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">I", head[16:20])[0]


def _make_report(copy: Path) -> subprocess.CompletedProcess:
    """The README's own-data command, on the copy's absolute folders."""
    cmd = ["make", "--no-print-directory", "-C", str(REPO), "report", "DATASET=quick",
           f"RAW_DIR={copy / 'raw'}", f"RESULTS_DIR={copy / 'results'}",
           f"TRUTH_DIR={copy / 'truth'}"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stdout}\n{res.stderr}"
    return res


@pytest.fixture(scope="module")
def built_report(quick_run, tmp_path_factory) -> dict[str, Path]:
    """report.html of a copy of the quick run (mtimes preserved), built by `make report`."""
    copy = tmp_path_factory.mktemp("report") / "copy"
    shutil.copytree(quick_run["root"], copy, symlinks=True)
    out = _make_report(copy)
    html = copy / "results" / "quick" / "report.html"
    assert f"{html}: written" in out.stdout, out.stdout
    return {"html": html, "results": copy / "results" / "quick", "root": copy}


def test_report_file_is_self_contained(built_report) -> None:
    html = built_report["html"]
    text = html.read_text(encoding="utf-8")
    res = built_report["results"]
    figures = sorted(p.name for p in (res / "figures").glob("*.png"))
    assert figures, "the quick run drew no figures"
    for name in figures:  # each figure embedded as a data URI, not linked
        assert f"filename={name};base64," in text, name
    assert 'threep-headline' in text, "front page lacks the headline table"
    table = pd.read_csv(res / "report" / "headline.csv")
    assert list(table["quantity"]) == [r.quantity for r in PAPER]
    truth = json.loads((built_report["root"] / "truth" / "quick.json").read_text())["quantities"]
    for key in ("transmission.effective_length_ratio", "friction.drag_peak_force_mN"):
        row = table.loc[table["key"] == key].iloc[0]
        assert row["truth"] == pytest.approx(truth[key], rel=1e-6), key  # from truth_dir


_READY_JS = """new Promise(resolve => {
    const t0 = performance.now();
    (function poll() {
        const ready = document.querySelector('#threep-headline') &&
            document.querySelector('#loading-screen').style.display === 'none';
        if (ready || performance.now() - t0 > 10000) resolve(!!ready);
        else setTimeout(poll, 50);
    })();
})"""

_FRONT_JS = """(() => {
    const t = document.querySelector('#threep-headline table.headline');
    const gap = document.querySelector('#threep-gap'), fit = document.querySelector('#threep-overlay');
    const r = t.getBoundingClientRect();
    return {rows: [...t.querySelectorAll('tbody tr:not(.sec)')].map(tr => tr.cells[0].textContent),
            imgs: [...document.images].map(i => [i.src.slice(0, 40), i.naturalWidth]),
            top: r.top, left: r.left, gapTop: gap ? gap.getBoundingClientRect().top : -1,
            gapText: gap ? gap.textContent : '', fitText: fit ? fit.textContent : ''};
})()"""

# Horizontal overflow: of the page, of the content pane (the app's own scroll area) and of
# the widest things on it; optionally after opening the caption of one result first.
_WIDTH_JS = """(async (openPath) => {
    const sleep = ms => new Promise(r => setTimeout(r, ms));
    if (openPath) { app.showResultInfo(openPath); await sleep(400); }
    const pane = document.querySelector('#app > div > div.grow');
    const right = sel => { const el = document.querySelector(sel);
                           return el ? el.getBoundingClientRect().right : -1; };
    const ths = [...document.querySelectorAll('#threep-headline table.headline th')];
    return {page: document.scrollingElement.scrollWidth, inner: innerWidth,
            pane: pane.scrollWidth, paneClient: pane.clientWidth,
            table: right('#threep-headline table.headline'), graph: right('#rulegraph'),
            lastHeader: ths.length ? ths[ths.length - 1].textContent : '',
            lastHeaderRight: ths.length ? ths[ths.length - 1].getBoundingClientRect().right : -1,
            caption: openPath ? (document.querySelector('nav').textContent.includes('Fig.')) : null};
})"""

# Every result, opened as a reader does: its category in the menu, then the eye button of
# its row. Images must load (natural width), HTML opens in a frame; other files are
# download links (not clicked, their href must be an embedded data: URI).
_VIEW_ALL_JS = """(async () => {
    const sleep = ms => new Promise(r => setTimeout(r, ms));
    const shown = {};
    for (const cat of Object.keys(categories)) {
        const item = [...document.querySelectorAll('li > a[href="#"]')].find(
            a => a.textContent.trim() === cat);
        if (!item) { shown['missing menu entry ' + cat] = -1; continue; }
        item.click();
        await sleep(100);
        const rows = [...document.querySelectorAll('nav table tbody tr')];
        for (const tr of rows) {
            const path = tr.cells[0].textContent.trim();
            const eye = tr.querySelector('a[type=button][iconname=eye]');
            const mime = results[path] ? results[path].mime_type : 'unknown';
            if (!eye) { shown[path] = 'no button'; continue; }
            const viewable = mime.startsWith('image/') || mime === 'text/html' ||
                mime === 'application/pdf';
            if (!viewable) {
                shown[path] = eye.href.startsWith('data:') ? 'download' : 'link ' + eye.href;
                continue;
            }
            eye.click();
            const t0 = performance.now();
            let img, frame;
            while (performance.now() - t0 < 5000) {
                if (app.state.resultPath === path) {
                    img = [...document.images].find(i => i.src === results[path].data_uri);
                    frame = document.querySelector('iframe');
                    if (img && img.complete) break;  // loaded, or failed to decode
                    if (!mime.startsWith('image/') && frame &&
                        frame.src === results[path].data_uri) break;
                }
                await sleep(25);
            }
            shown[path] = mime.startsWith('image/') ? (img ? img.naturalWidth : 0)
                : (frame && frame.src === results[path].data_uri ? 'frame' : 'none');
        }
        app.setView({navbarMode: 'menu'});
        await sleep(50);
    }
    return {shown, images: Object.keys(results).filter(
                p => results[p].mime_type.startsWith('image/')),
            cats: Object.keys(categories)};
})()"""


def _open(browser: Chromium, html: Path) -> None:
    browser.open_page()
    browser.send("Browser.setDownloadBehavior", {"behavior": "deny"}, browser=True)
    browser.send("Page.navigate", {"url": html.as_uri()})
    browser.wait_event("Page.loadEventFired", timeout=40)
    assert browser.js(_READY_JS), f"{html}: the front page never showed the headline table"


def test_report_renders_in_chromium(built_report, tmp_path: Path) -> None:
    exe = _ensure_chromium()
    t0 = time.monotonic()
    browser = Chromium(exe, tmp_path / "profile")
    try:
        _open(browser, built_report["html"])
        # front page: the headline table at the top, one row per paper number
        front = browser.js(_FRONT_JS)
        assert front["rows"] == [r.quantity for r in PAPER]
        assert 0 <= front["gapTop"] < VIEWPORT["height"] / 2 and front["left"] > 0, front
        assert "Verdict:" in front["gapText"] and "gap closure" in front["gapText"]
        for sym in ("F+max/m", "\u03b3", "\u03b2", "95 % CI", "bounds"):
            assert sym in front["fitText"], (sym, front["fitText"])
        assert front["imgs"] and all(w > 0 for _, w in front["imgs"]), front["imgs"]
        out = tmp_path / "report.png"
        out.write_bytes(_screenshot(browser))
        assert _png_width(out) == VIEWPORT["width"] and out.stat().st_size > 50_000

        # nothing scrolls sideways: front page, workflow diagram, and with a caption open
        fig = next(p for p in browser.js("Object.keys(results)") if p.endswith("fig8.png"))
        for open_path in (None, fig):
            w = browser.js(f"({_WIDTH_JS})({json.dumps(open_path)})")
            assert w["page"] <= w["inner"] and w["pane"] <= w["paneClient"], (open_path, w)
            assert 0 < w["table"] <= w["inner"] and 0 < w["graph"] <= w["inner"], (open_path, w)
            assert w["lastHeader"] == "vs truth" and w["lastHeaderRight"] <= w["inner"], w
            assert w["caption"] in (None, True), w
        browser.js("app.setView({navbarMode: 'menu'})")

        seen = browser.js(_VIEW_ALL_JS, timeout=60)
        res = built_report["results"]
        figures = {p.name: _png_width(p)  # the paper's figures and the gap diagnosis figures
                   for p in [*(res / "figures").glob("*.png"), *(res / "gap").glob("*.png")]}
        images = {Path(p).name: p for p in seen["images"]}
        assert set(images) == set(figures), (sorted(images), sorted(figures))
        for name, width in figures.items():  # displayed, at the PNG's own pixel width
            assert seen["shown"].get(images[name]) == width, (name, seen["shown"])
        by_name = {Path(p).name: v for p, v in seen["shown"].items()}
        assert by_name.get("headline.html") == "frame", seen["shown"]
        assert by_name.get("headline.csv") == "download", seen["shown"]
        assert {"Headline", "Transmission", "Friction", "Locomotion", "Claws",
                "Models", "Gap"} <= set(seen["cats"])

        problems = browser.problems()
        assert not problems, "\n".join(problems)
        foreign = [u for u in browser.requested_urls()
                   if not u.startswith(("file:", "data:", "about:"))]
        assert not foreign, f"the report fetched from outside the file: {foreign}"
    finally:
        browser.close()
    assert time.monotonic() - t0 < 90


def _screenshot(browser: Chromium) -> bytes:
    """The viewport as PNG, once fonts are loaded and the styles have settled."""
    browser.js("document.fonts.ready.then(() => new Promise(r => setTimeout(r, 500)))")
    return base64.b64decode(browser.send("Page.captureScreenshot", {"format": "png"})["data"])


def test_report_prints_to_several_pages(built_report, tmp_path: Path) -> None:
    """Print / save as PDF gives the whole front page on several pages, without the menu."""
    import re

    browser = Chromium(_ensure_chromium(), tmp_path / "profile")
    try:
        _open(browser, built_report["html"])
        pdf = base64.b64decode(browser.send("Page.printToPDF", {"printBackground": True},
                                            timeout=60)["data"])
        pages = len(re.findall(rb"/Type\s*/Page[^s]", pdf))
        assert pages >= 3, pages
        browser.send("Emulation.setEmulatedMedia", {"media": "print"})
        laid = browser.js("""(() => ({
            height: document.scrollingElement.scrollHeight, inner: innerHeight,
            tableBottom: document.querySelector('#threep-headline table.headline')
                .getBoundingClientRect().bottom,
            nav: getComputedStyle(document.querySelector('nav')).display,
            width: document.scrollingElement.scrollWidth, innerWidth}))()""")
        assert laid["height"] > 2 * laid["inner"] and laid["tableBottom"] <= laid["height"], laid
        assert laid["nav"] == "none" and laid["width"] <= laid["innerWidth"], laid
    finally:
        browser.close()


def test_report_holds_no_machine_path(built_report) -> None:
    """Built from absolute /tmp folders, the report names none of them (nor the repository),
    in job parameters, rule inputs or anywhere outside the embedded files."""
    import re

    text = re.sub(r"base64,[A-Za-z0-9+/=]+", "base64,", built_report["html"].read_text("utf-8"))
    for bad in (*MACHINE_PATHS, str(REPO), str(built_report["root"])):
        i = text.find(bad)
        assert i < 0, f"{bad!r} in the report: ...{text[max(i - 80, 0):i + 80]}..."
    i = text.find("threep_analysis.pipeline")
    shown = text[max(i - 120, 0):i + 40]
    # the job parameters, rewritten (the stage command is a list: each item one shell word)
    assert "stage=['python', '-m', 'threep_analysis.pipeline']" in text, shown
    assert "dataset=[raw_dir]/quick" in text  # the dataset folder, rewritten


def test_browser_checks_catch_a_broken_figure_and_a_console_error(built_report,
                                                                   tmp_path: Path) -> None:
    """The same checks on a damaged copy: one figure's data replaced, one console.error."""
    exe = _ensure_chromium()
    text = built_report["html"].read_text(encoding="utf-8")
    marker = "filename=fig4.png;base64,"
    i = text.index(marker) + len(marker)
    j = text.index('"', i)
    bad = text[:i] + base64.b64encode(b"not a png").decode() + text[j:]
    head, body_end, tail = bad.rpartition("</body>")
    bad = head + "<script>console.error('injected');</script>" + body_end + tail
    damaged = tmp_path / "damaged.html"
    damaged.write_text(bad, encoding="utf-8")
    browser = Chromium(exe, tmp_path / "profile")
    try:
        _open(browser, damaged)
        seen = browser.js(_VIEW_ALL_JS, timeout=60)
        widths = {Path(p).name: v for p, v in seen["shown"].items()}
        assert widths["fig4.png"] == 0
        assert widths["fig6.png"] > 0
        assert any("injected" in p for p in browser.problems()), browser.problems()
    finally:
        browser.close()


def test_make_report_rebuilds_only_when_an_input_changed(built_report) -> None:
    """A second `make report` with nothing changed skips Snakemake and leaves report.html
    alone; a result rewritten with the same bytes makes Snakemake check (no rebuild, the
    content stamp is unchanged); changed bytes rebuild it."""
    html = built_report["html"]
    before = html.stat().st_mtime_ns
    out = _make_report(built_report["root"])
    assert "nothing changed since the last make all" in out.stdout, out.stdout
    assert "Building DAG" not in out.stdout + out.stderr and html.stat().st_mtime_ns == before
    csv = built_report["results"] / "report" / "headline.csv"
    csv.write_bytes(csv.read_bytes())  # newer, same content
    out = _make_report(built_report["root"])
    assert "up to date (its inputs are unchanged)" in out.stdout, out.stdout
    assert html.stat().st_mtime_ns == before
    csv.write_bytes(csv.read_bytes() + b"\n")
    out = _make_report(built_report["root"])
    assert f"{html}: written" in out.stdout and html.stat().st_mtime_ns > before, out.stdout


def _main(argv: list[str]) -> int:
    """``python tests/test_report.py REPORT.html OUT.png``: the front-page screenshot at
    the test's viewport (how docs/img/report.png is made, from the demo's report)."""
    if len(argv) != 2:
        print(_main.__doc__, file=sys.stderr)
        return 2
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        browser = Chromium(_ensure_chromium(), Path(tmp) / "profile")
        try:
            _open(browser, Path(argv[0]).resolve())
            Path(argv[1]).write_bytes(_screenshot(browser))
        finally:
            browser.close()
    print(f"wrote {argv[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
