"""A headless Chromium driven over the DevTools protocol (CDP), for the
browser tests: Debian's chromium and python3-websocket, nothing from PyPI.

    with Browser() as b:
        b.navigate("http://127.0.0.1:PORT/ui/?test=1")
        b.wait_for("window.__cagebind && window.__cagebind.ready")
        b.evaluate("document.title")
        b.screenshot("build/browser/page.png")
        b.console      # [{"level", "text", "url"}], console calls and log entries
        b.exceptions   # uncaught exceptions, as text
        b.requests     # [{"url", "method", "status", "failed"}]

WebGL runs on SwiftShader (CPU), so screenshots of a WebGL canvas work on a
machine without a GPU.
"""

import base64
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time

import websocket  # python3-websocket

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")


def find_chromium():
    env = os.environ.get("CB_CHROMIUM")
    if env:
        return env
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class CDPError(RuntimeError):
    pass


class Browser:
    """One headless Chromium with one page. Console messages, uncaught
    exceptions and network requests are collected from the start."""

    def __init__(self, width=1280, height=900, chromium=None, timeout=60.0):
        self.chromium = chromium or find_chromium()
        if not self.chromium:
            raise CDPError("chromium not found (Debian package chromium; or set CB_CHROMIUM)")
        self.width, self.height, self.timeout = width, height, timeout
        self.console, self.exceptions, self.requests = [], [], []
        # JavaScript dialogs (alert, confirm, prompt): each one's message is
        # recorded and accepted, a prompt with prompt_answer.
        self.dialogs, self.prompt_answer = [], ""

        self._by_id = {}
        self._next = 0
        self._replies = {}
        self._cond = threading.Condition()
        self._proc = None
        self._ws = None
        self._dir = None

    # ----------------------------------------------------------- lifetime

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def start(self):
        self._dir = tempfile.mkdtemp(prefix="cb-chromium-")
        args = [
            self.chromium,
            "--headless=new",
            "--no-sandbox",
            "--remote-debugging-port=0",
            "--remote-debugging-address=127.0.0.1",
            "--user-data-dir=" + self._dir,
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--metrics-recording-only",
            "--mute-audio",
            # WebGL on the CPU: ANGLE over SwiftShader.
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--ignore-gpu-blocklist",
            "--window-size=%d,%d" % (self.width, self.height),
            "about:blank",
        ]
        self._proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        port_file = os.path.join(self._dir, "DevToolsActivePort")
        deadline = time.time() + self.timeout
        while not os.path.exists(port_file) or os.path.getsize(port_file) == 0:
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode(errors="replace")
                raise CDPError("chromium exited with %s: %s" % (self._proc.returncode, err[-2000:]))
            if time.time() > deadline:
                raise CDPError("chromium did not write DevToolsActivePort")
            time.sleep(0.05)
        with open(port_file) as f:
            port = int(f.readline().strip())
        # The first page target: its websocket from the HTTP endpoint.
        import urllib.request

        targets = []
        while time.time() < deadline:
            with urllib.request.urlopen("http://127.0.0.1:%d/json/list" % port) as r:
                targets = [t for t in json.load(r) if t.get("type") == "page"]
            if targets:
                break
            time.sleep(0.05)
        if not targets:
            raise CDPError("chromium has no page target")
        self._ws = websocket.create_connection(
            targets[0]["webSocketDebuggerUrl"], timeout=self.timeout, suppress_origin=True
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(domain + ".enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=self.width,
            height=self.height,
            deviceScaleFactor=1,
            mobile=False,
        )

    def close(self):
        if self._ws:
            try:
                self._ws.close()
            except Exception:
                pass
            self._ws = None
        if self._proc and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        if self._proc and self._proc.stderr:
            self._proc.stderr.close()
        self._proc = None
        if self._dir:
            # Chromium's helper processes may still write a moment after
            # the browser exits.
            for _ in range(20):
                shutil.rmtree(self._dir, ignore_errors=True)
                if not os.path.exists(self._dir):
                    break
                time.sleep(0.1)
            self._dir = None

    # ----------------------------------------------------------- protocol

    def _read(self):
        while True:
            try:
                msg = json.loads(self._ws.recv())
            except Exception:
                with self._cond:
                    self._replies[None] = "closed"
                    self._cond.notify_all()
                return
            if "id" in msg:
                with self._cond:
                    self._replies[msg["id"]] = msg
                    self._cond.notify_all()
            else:
                self._event(msg.get("method"), msg.get("params", {}))

    def _event(self, method, p):
        if method == "Runtime.consoleAPICalled":
            text = " ".join(
                str(a.get("value", a.get("description", a.get("type")))) for a in p.get("args", [])
            )
            self.console.append({"level": p.get("type"), "text": text, "url": ""})
        elif method == "Log.entryAdded":
            e = p.get("entry", {})
            self.console.append(
                {"level": e.get("level"), "text": e.get("text"), "url": e.get("url", "")}
            )
        elif method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            exc = d.get("exception", {})
            self.exceptions.append(exc.get("description") or d.get("text", "exception"))
        elif method == "Page.javascriptDialogOpening":
            self.dialogs.append(p.get("message", ""))
            # Sent from the reader thread without waiting: its reply is read
            # here, and the page stays blocked until it is answered.
            with self._cond:
                self._next += 1
                mid = self._next
            self._ws.send(json.dumps({"id": mid, "method": "Page.handleJavaScriptDialog",
                                      "params": {"accept": True,
                                                 "promptText": self.prompt_answer}}))
        elif method == "Network.requestWillBeSent":
            r = p.get("request", {})
            self._by_id[p["requestId"]] = entry = {
                "url": r.get("url"),
                "method": r.get("method"),
                "status": None,
                "failed": None,
            }
            self.requests.append(entry)
        elif method == "Network.responseReceived":
            e = self._by_id.get(p["requestId"])
            if e is not None:
                e["status"] = p.get("response", {}).get("status")
        elif method == "Network.loadingFailed":
            e = self._by_id.get(p["requestId"])
            if e is not None:
                e["failed"] = p.get("errorText", "failed")

    def call(self, method, **params):
        """One CDP command; returns its result or raises CDPError."""
        with self._cond:
            self._next += 1
            mid = self._next
        self._ws.send(json.dumps({"id": mid, "method": method, "params": params}))
        deadline = time.time() + self.timeout
        with self._cond:
            while mid not in self._replies:
                if None in self._replies:
                    raise CDPError("%s: the browser connection closed" % method)
                left = deadline - time.time()
                if left <= 0:
                    raise CDPError("%s: no answer in %.0f s" % (method, self.timeout))
                self._cond.wait(left)
            msg = self._replies.pop(mid)
        if "error" in msg:
            raise CDPError("%s: %s" % (method, msg["error"]))
        return msg.get("result", {})

    # ------------------------------------------------------------ helpers

    def navigate(self, url):
        self.call("Page.navigate", url=url)

    def evaluate(self, expression, await_promise=True):
        """The value of a JavaScript expression (JSON-serializable), awaited
        when it is a promise. A thrown exception raises CDPError."""
        r = self.call(
            "Runtime.evaluate",
            expression=expression,
            returnByValue=True,
            awaitPromise=await_promise,
        )
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise CDPError(
                "%s: %s" % (expression[:80], d.get("exception", {}).get("description", d.get("text")))
            )
        return r.get("result", {}).get("value")

    def wait_for(self, expression, timeout=None, interval=0.1):
        """Polls until the expression is truthy; returns its value."""
        deadline = time.time() + (timeout or self.timeout)
        last = None
        while time.time() < deadline:
            try:
                v = self.evaluate(expression)
                if v:
                    return v
            except CDPError as e:
                last = e
            time.sleep(interval)
        raise CDPError("timed out waiting for %s%s" % (expression, " (%s)" % last if last else ""))

    def screenshot(self, path, clip=None):
        """A PNG of the viewport, or of clip ({x, y, width, height, scale}
        in CSS pixels); returns its bytes."""
        args = {"format": "png"}
        if clip:
            args["clip"] = clip
        data = base64.b64decode(self.call("Page.captureScreenshot", **args)["data"])
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "wb") as f:
            f.write(data)
        return data

    def mouse(self, kind, x, y, button="left", buttons=1):
        """Input.dispatchMouseEvent: kind is mousePressed, mouseMoved or
        mouseReleased."""
        self.call(
            "Input.dispatchMouseEvent",
            type=kind,
            x=x,
            y=y,
            button=button if kind != "mouseMoved" else ("left" if buttons else "none"),
            buttons=buttons if kind != "mouseReleased" else 0,
            clickCount=1 if kind != "mouseMoved" else 0,
        )

    def wheel(self, x, y, delta_y):
        self.call("Input.dispatchMouseEvent", type="mouseWheel", x=x, y=y, deltaX=0, deltaY=delta_y)

    def drag(self, x0, y0, x1, y1, steps=8):
        self.mouse("mouseMoved", x0, y0, buttons=0)
        self.mouse("mousePressed", x0, y0)
        for k in range(1, steps + 1):
            t = k / steps
            self.mouse("mouseMoved", x0 + t * (x1 - x0), y0 + t * (y1 - y0))
        self.mouse("mouseReleased", x1, y1)

    def errors(self):
        """Console errors and uncaught exceptions so far."""
        return [c["text"] for c in self.console if c["level"] == "error"] + list(self.exceptions)


# ------------------------------------------------------------- PNG reading


def png_decode(data):
    """(width, height, rows of RGB(A) tuples' bytes, channels) of an 8-bit
    RGB or RGBA PNG, without PIL: zlib and the PNG filters."""
    import struct
    import zlib

    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            if depth != 8 or ctype not in (2, 6):
                raise ValueError("PNG: only 8-bit RGB or RGBA is read")
            ch = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    raw = zlib.decompress(idat)
    stride = w * ch
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - ch] if i >= ch else 0
            b = prev[i]
            c = prev[i - ch] if i >= ch else 0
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
    return w, h, rows, ch
