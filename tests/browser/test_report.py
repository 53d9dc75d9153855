"""`cagebind report` in a real browser: the page opens in headless Chromium
with no console error, no exception, no request but the page itself, and
shows what it says (views, plots, tables, file names as text); a screenshot
of the whole page goes to build/report.png.

Chromium is driven through its DevTools protocol over a WebSocket
(python3-websocket); the small client below is all the harness there is.
Run with /usr/bin/python3 -m pytest tests/browser/test_report.py, or as a
script. CB_TEST_BUILD names the build directory (default build/release).
A missing tool fails the test under CI=true and skips it otherwise.
"""
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BUILD = os.environ.get("CB_TEST_BUILD") or os.path.join(ROOT, "build", "release")
if not os.path.isabs(BUILD):
    BUILD = os.path.join(ROOT, BUILD)
CAGEBIND = os.path.join(BUILD, "cagebind")
SCREENSHOT = os.path.join(ROOT, "build", "report.png")
# An odd file name: the page must show it as text, not as markup.
ODD = 'w<b>&"odd"\'.npy'


def need(ok, what):
    if ok:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(what + " (scripts/deps.sh --test installs it)")
    pytest.skip(what)


try:
    import websocket
except ImportError:  # reported by the tests below
    websocket = None


def chromium_path():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


# ---------------------------------------------------------------------------
# A minimal DevTools protocol client: one browser, one page target attached
# in flat mode, commands answered by id, events kept in order.


class Browser:
    def __init__(self, tmp, width=1200, height=900):
        self.dir = tempfile.mkdtemp(prefix="chromium-", dir=tmp)
        self.proc = subprocess.Popen(
            [chromium_path(), "--headless=new", "--no-sandbox", "--disable-gpu",
             "--remote-debugging-port=0", "--user-data-dir=" + self.dir,
             "--no-first-run", "--no-default-browser-check", "--disable-extensions",
             "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--window-size=%d,%d" % (width, height), "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = os.path.join(self.dir, "DevToolsActivePort")
        deadline = time.time() + 30
        lines = []
        while time.time() < deadline:
            if os.path.exists(port_file):
                lines = open(port_file).read().split("\n")
                if len(lines) >= 2 and lines[1]:
                    break
            if self.proc.poll() is not None:
                raise RuntimeError("chromium exited with %s" % self.proc.returncode)
            time.sleep(0.05)
        if len(lines) < 2:
            self.close()
            raise RuntimeError("chromium wrote no DevToolsActivePort")
        self.ws = websocket.create_connection(
            "ws://127.0.0.1:%s%s" % (lines[0].strip(), lines[1].strip()), timeout=30,
            suppress_origin=True)
        self.next_id = 0
        self.events = []
        self.session = None
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget",
                                 {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(domain + ".enable")

    def call(self, method, params=None):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if self.session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        while True:
            m = json.loads(self.ws.recv())
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError("%s: %s" % (method, m["error"]))
                return m.get("result", {})
            if "method" in m:
                self.events.append(m)

    def pump(self, seconds):
        """Collects events for a while."""
        end = time.time() + seconds
        self.ws.settimeout(0.1)
        try:
            while time.time() < end:
                try:
                    m = json.loads(self.ws.recv())
                except websocket.WebSocketTimeoutException:
                    continue
                if "method" in m:
                    self.events.append(m)
        finally:
            self.ws.settimeout(30)

    def load(self, url, timeout=30):
        """Navigates and waits for the load event, then a little more."""
        self.events = []
        self.call("Page.navigate", {"url": url})
        end = time.time() + timeout
        while time.time() < end:
            if any(e["method"] == "Page.loadEventFired" for e in self.events):
                break
            self.pump(0.2)
        else:
            raise RuntimeError("no load event for " + url)
        self.pump(0.5)

    def eval(self, expr):
        r = self.call("Runtime.evaluate", {"expression": expr, "returnByValue": True})
        if "exceptionDetails" in r:
            raise RuntimeError("evaluate %s: %s" % (expr, r["exceptionDetails"]))
        return r["result"].get("value")

    def problems(self):
        """Console errors, exceptions and log errors seen since the last load."""
        out = []
        for e in self.events:
            p = e.get("params", {})
            if e["method"] == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console.%s: %s" % (p["type"], [a.get("value", a.get("description"))
                                                             for a in p.get("args", [])]))
            elif e["method"] == "Runtime.exceptionThrown":
                x = p["exceptionDetails"]
                out.append("exception: %s %s" % (x.get("text"),
                                                  x.get("exception", {}).get("description", "")))
            elif e["method"] == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append("log: %s %s" % (p["entry"].get("text"), p["entry"].get("url", "")))
        return out

    def requests(self):
        return [e["params"]["request"]["url"] for e in self.events
                if e["method"] == "Network.requestWillBeSent"]

    def screenshot(self, path):
        m = self.call("Page.getLayoutMetrics")
        size = m.get("cssContentSize") or m["contentSize"]
        w, h = int(size["width"]), min(int(size["height"]), 16000)
        r = self.call("Page.captureScreenshot", {
            "format": "png", "captureBeyondViewport": True,
            "clip": {"x": 0, "y": 0, "width": w, "height": h, "scale": 1}})
        import base64
        data = base64.b64decode(r["data"])
        with open(path, "wb") as f:
            f.write(data)
        return data

    def close(self):
        try:
            if getattr(self, "ws", None):
                self.ws.close()
        finally:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            shutil.rmtree(self.dir, ignore_errors=True)


def png_pixels(data):
    """Decodes an 8-bit RGB or RGBA, non-interlaced PNG: (width, height, rows)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and ctype in (2, 6) and not interlace, (depth, ctype)
            bpp = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, bpp, rows


# ---------------------------------------------------------------------------
# Fixtures: an ellipsoid in a cube cage, bound with three methods, and the
# report of one deformation.


def write_fixtures(d):
    with open(os.path.join(d, "cage.obj"), "w") as f:
        for x, y, z in [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1),
                        (-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)]:
            f.write("v %d %d %d\n" % (x, y, z))
        f.write("f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n")
    with open(os.path.join(d, "bent.obj"), "w") as f:
        for x, y, z in [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1),
                        (-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)]:
            if y > 0:
                x, z = 1.4 * x, z + 0.7 * x
            f.write("v %r %r %r\n" % (float(x), 1.2 * y, float(z)))
    import math
    S, L, r = 14, 20, 0.7
    with open(os.path.join(d, "ellipsoid.obj"), "w") as f:
        f.write("v 0 %r 0\n" % r)
        for i in range(1, S):
            th = math.pi * i / S
            for j in range(L):
                ph = 2 * math.pi * j / L
                f.write("v %r %r %r\n" % (1.1 * r * math.sin(th) * math.cos(ph), r * math.cos(th),
                                          0.8 * r * math.sin(th) * math.sin(ph)))
        f.write("v 0 %r 0\n" % -r)
        for j in range(L):
            f.write("f 1 %d %d\n" % (2 + (j + 1) % L, 2 + j))
        for i in range(S - 2):
            for j in range(L):
                a, b = 2 + i * L + j, 2 + i * L + (j + 1) % L
                f.write("f %d %d %d %d\n" % (a, b, b + L, a + L))
        s = 2 + (S - 1) * L
        for j in range(L):
            f.write("f %d %d %d\n" % (s, 2 + (S - 2) * L + j, 2 + (S - 2) * L + (j + 1) % L))


def run(*args):
    p = subprocess.run([CAGEBIND] + list(args), capture_output=True, text=True)
    assert p.returncode == 0, (args, p.stderr)
    return p


@pytest.fixture(scope="module")
def work():
    need(os.access(CAGEBIND, os.X_OK), "no %s (make first)" % CAGEBIND)
    need(websocket is not None, "python3-websocket is not installed")
    need(chromium_path() is not None, "chromium is not installed")
    d = tempfile.mkdtemp(prefix="cb-report-")
    try:
        write_fixtures(d)
        j = lambda n: os.path.join(d, n)  # noqa: E731
        run("bind", j("ellipsoid.obj"), j("cage.obj"), "--method", "mvc", "--engine", "cpu",
            "-o", j("mvc.npy"), "-q")
        run("bind", j("ellipsoid.obj"), j("cage.obj"), "--method", "green", "--engine", "cpu",
            "-o", j(ODD), "-q")
        run("bind", j("ellipsoid.obj"), j("cage.obj"), "--method", "harmonic", "--engine", "cpu",
            "--resolution", "16", "-o", j("harmonic.npy"), "-q")
        run("report", j("ellipsoid.obj"), "--cage", j("cage.obj"), "--deformed", j("bent.obj"),
            "--weights", j("mvc.npy"), "--weights", j(ODD), "--weights", j("harmonic.npy"),
            "-o", j("report.html"), "-q")
        b = Browser(d)
        try:
            yield d, b
        finally:
            b.close()
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_the_harness_sees_console_errors_and_outside_requests(work):
    """The checks below can fail: a page with a console error, a thrown
    exception and an image from elsewhere is caught on all three counts."""
    d, b = work
    bad = os.path.join(d, "bad.html")
    with open(bad, "w") as f:
        f.write("<!DOCTYPE html><title>bad</title><img src=\"http://127.0.0.1:9/x.png\">"
                "<script>console.error('seen');throw new Error('thrown')</script>")
    b.load("file://" + bad)
    b.pump(1.0)
    probs = b.problems()
    assert any("seen" in p for p in probs), probs
    assert any("thrown" in p for p in probs), probs
    assert "http://127.0.0.1:9/x.png" in b.requests(), b.requests()


def test_the_report_opens_without_errors_or_requests(work):
    d, b = work
    url = "file://" + os.path.join(d, "report.html")
    b.load(url)
    assert b.problems() == []
    # The only request is the page itself: no font, script, style or image.
    assert b.requests() == [url], b.requests()
    assert b.eval("document.readyState") == "complete"


def test_the_report_shows_its_views_plots_and_tables(work):
    d, b = work
    b.load("file://" + os.path.join(d, "report.html"))
    # Rest pose and three runs, three views each; three histograms.
    assert b.eval("document.querySelectorAll('svg.view').length") == 12
    assert b.eval("document.querySelectorAll('svg.plot').length") == 3
    # Every view drew triangles, and they lie in its box.
    boxes = b.eval("""[...document.querySelectorAll('svg.view')].map(s => {
        const r = s.getBoundingClientRect(), q = [...s.querySelectorAll('polygon')]
            .map(p => p.getBoundingClientRect());
        return [q.length, q.every(p => p.left >= r.left - 1 && p.right <= r.right + 1 &&
                                   p.top >= r.top - 1 && p.bottom <= r.bottom + 1)];
    })""")
    assert all(n > 100 and inside for n, inside in boxes), boxes
    # Each plot has a legend entry per series and tick labels on both axes.
    plots = b.eval("""[...document.querySelectorAll('svg.plot')].map(s =>
        [s.querySelectorAll('path.series').length, s.querySelectorAll('text.legend').length,
         s.querySelectorAll('text.tick').length])""")
    assert plots[0][:2] == [4, 4] and plots[1][:2] == [4, 4] and plots[2][:2] == [3, 3], plots
    assert all(p[2] >= 6 for p in plots), plots
    # Tables: quality and measures per run, three pairs of differences.
    assert b.eval("document.querySelectorAll('table.quality tr[data-run]').length") == 3
    assert b.eval("document.querySelectorAll('table.measures tr[data-run]').length") == 4
    assert b.eval("document.querySelectorAll('table.curvature tr[data-run]').length") == 4
    # Nothing is wider than the page.
    assert b.eval("document.documentElement.scrollWidth <= window.innerWidth"), "too wide"
    assert b.eval("document.querySelectorAll('table.differences tr[data-pair]').length") == 3
    # The odd file name is text on the page, not markup.
    assert ODD in b.eval("document.body.innerText")
    assert b.eval("document.querySelectorAll('table.runs b').length") == 0


def test_a_screenshot_of_the_report_is_not_blank(work):
    d, b = work
    b.load("file://" + os.path.join(d, "report.html"))
    os.makedirs(os.path.dirname(SCREENSHOT), exist_ok=True)
    data = b.screenshot(SCREENSHOT)
    print("screenshot: " + SCREENSHOT)
    w, h, bpp, rows = png_pixels(data)
    assert w >= 800 and h >= 2000, (w, h)
    # Sample the page: many colours, and the runs' hues (blue, vermillion,
    # green of the palette, shaded) present.
    seen, n, s, s2 = set(), 0, 0.0, 0.0
    hues = {"blue": 0, "vermillion": 0, "green": 0}
    for y in range(0, h, 3):
        row = rows[y]
        for x in range(0, w, 3):
            r, g, bl = row[x * bpp], row[x * bpp + 1], row[x * bpp + 2]
            seen.add((r >> 3, g >> 3, bl >> 3))
            v = (r + g + bl) / 3
            n, s, s2 = n + 1, s + v, s2 + v * v
            if bl > r + 40 and bl > g + 10:
                hues["blue"] += 1
            elif r > g + 50 and r > bl + 60:
                hues["vermillion"] += 1
            elif g > r + 40 and g > bl + 5:
                hues["green"] += 1
    var = s2 / n - (s / n) ** 2
    assert var > 100, var
    assert len(seen) > 200, len(seen)
    assert all(c > 200 for c in hues.values()), hues


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q", "-s", "-p", "no:cacheprovider"]))
