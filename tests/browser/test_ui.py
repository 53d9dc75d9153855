"""The web viewer (/ui/) in headless Chromium against a real cagebindd with a
small model and cage, bound with mvc and green.

    /usr/bin/python3 -m pytest -q tests/browser/test_ui.py

Environment: CB_BUILD (default build/release) holds cagebindd and cagebind;
CB_SCREENSHOT_DIR (default build/browser) receives the screenshots, whose
paths are printed; CB_UI_PNG, when set, receives the README's screenshot
(make ui-screenshot). Everything listens on 127.0.0.1 only.
"""

import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import time
import urllib.request

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
try:
    import cdp  # noqa: E402  (needs python3-websocket)
except ImportError as e:
    if os.environ.get("CI") == "true":
        raise
    pytest.skip("%s (scripts/deps.sh --test)" % e, allow_module_level=True)

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.path.join(ROOT, os.environ.get("CB_BUILD", "build/release"))
SHOTS = os.path.join(ROOT, os.environ.get("CB_SCREENSHOT_DIR", "build/browser"))

if cdp.find_chromium() is None:
    if os.environ.get("CI") == "true":
        raise RuntimeError("chromium is missing: scripts/deps.sh --test installs it")
    pytest.skip("chromium is not installed (scripts/deps.sh --test)", allow_module_level=True)

# ------------------------------------------------------------------ fixtures


def icosphere(level):
    t = (1 + 5**0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    v = [np.array(p, float) / np.linalg.norm(p) for p in v]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(level):
        mid, nf = {}, []

        def m(a, b):
            k = (min(a, b), max(a, b))
            if k not in mid:
                p = v[a] + v[b]
                v.append(p / np.linalg.norm(p))
                mid[k] = len(v) - 1
            return mid[k]

        for a, b, c in f:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return np.array(v), np.array(f)


def obj_text(v, f, comment):
    lines = ["# " + comment]
    lines += ["v %.17g %.17g %.17g" % tuple(p) for p in v]
    lines += ["f %d %d %d" % (a + 1, b + 1, c + 1) for a, b, c in f]
    return "\n".join(lines) + "\n"


def model_and_cage():
    v, f = icosphere(3)  # 642 vertices, 1280 triangles
    v = v * np.array([0.8, 0.45, 0.45])
    v[:, 1] += 0.15 * np.sin(3 * v[:, 0])  # a bend, so it is no ellipsoid
    cv = np.array([[x, y, z] for x in (-1, 1) for y in (-0.75, 0.75) for z in (-0.75, 0.75)])
    # Outward triangles of the box (vertex index = 4 x + 2 y + z of the bits).
    cf = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
          (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v, f, cv, np.array(cf)


class Api:
    def __init__(self, base, token=None):
        self.base = base
        self.token = token

    def request(self, method, path, body=None, ctype=None):
        req = urllib.request.Request(self.base + path, data=body, method=method)
        if ctype:
            req.add_header("Content-Type", ctype)
        if self.token:
            req.add_header("Authorization", "Bearer " + self.token)
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, dict(r.headers), r.read()

    def json(self, method, path, obj=None):
        body = json.dumps(obj).encode() if obj is not None else None
        return json.loads(self.request(method, path, body, "application/json" if body else None)[2])

    def upload(self, route, text):
        return json.loads(self.request("POST", route, text.encode(), "model/obj")[2])["id"]

    def bind(self, mesh, cage, method):
        job = self.json("POST", "/v1/bindings", {"mesh": mesh, "cage": cage, "method": method,
                                                 "precision": "fp64", "params": {}})
        for _ in range(600):
            j = self.json("GET", "/v1/jobs/" + job["id"])
            if j["state"] not in ("queued", "running"):
                assert j["state"] == "succeeded", j
                return j["binding"]
            time.sleep(0.1)
        raise AssertionError("bind did not finish")

    def weights(self, binding):
        return npy_load(self.request("GET", "/v1/bindings/%s/weights?dtype=f32" % binding)[2])


def npy_load(data):
    assert data[:6] == b"\x93NUMPY"
    hl = struct.unpack("<H", data[8:10])[0] if data[6] == 1 else struct.unpack("<I", data[8:12])[0]
    off = (10 if data[6] == 1 else 12) + hl
    header = eval(data[off - hl : off].decode("latin1"))  # a Python dict literal
    return np.frombuffer(data[off:], dtype=np.dtype(header["descr"])).reshape(header["shape"])


@pytest.fixture(scope="module")
def daemon():
    d = tempfile.mkdtemp(prefix="cb-ui-test-")
    log = open(os.path.join(d, "daemon.log"), "w")
    proc = subprocess.Popen(
        [os.path.join(BUILD, "cagebindd"), "--listen", "127.0.0.1:0", "--data-dir", d,
         "--workers", "2", "--engine", "cpu", "--log-level", "warn"],
        stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("listening on http://127.0.0.1:"), line
        base = line.split()[-1]
        api = Api(base)
        for _ in range(200):
            try:
                if api.request("GET", "/readyz")[0] == 200:
                    break
            except Exception:
                time.sleep(0.05)
        v, f, cv, cf = model_and_cage()
        model_obj = obj_text(v, f, "ui test model")
        mesh = api.upload("/v1/meshes", model_obj)
        cage = api.upload("/v1/cages", obj_text(cv, cf, "ui test cage"))
        ctx = {"base": base, "api": api, "mesh": mesh, "cage": cage, "dir": d,
               "v": v, "f": f, "cv": cv, "cf": cf}
        ctx["mvc"] = api.bind(mesh, cage, "mvc")
        ctx["green"] = api.bind(mesh, cage, "green")
        path = os.path.join(d, "model.obj")
        with open(path, "w") as fh:
            fh.write(model_obj)
        ctx["model_path"] = path
        yield ctx
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
        subprocess.run(["rm", "-rf", d])


@pytest.fixture(scope="module")
def browser():
    with cdp.Browser(width=1200, height=860) as b:
        yield b


def open_page(browser, daemon, query):
    browser.console.clear()
    browser.exceptions.clear()
    browser.requests.clear()
    browser.navigate(daemon["base"] + "/ui/?" + query + "&test=1")
    browser.wait_for("window.__cagebind && window.__cagebind.ready", timeout=90)
    hook_errors = browser.evaluate("window.__cagebind.errors")
    assert hook_errors == [], hook_errors


def assert_clean(browser, daemon):
    """No console error, no exception, every request to the daemon and
    answered below 400."""
    assert browser.errors() == []
    assert browser.requests, "no request was logged"
    for r in browser.requests:
        assert r["url"].startswith(daemon["base"] + "/"), r
        assert r["failed"] is None and r["status"] is not None and r["status"] < 400, r


def panel_clip(browser, k=0):
    r = browser.evaluate(
        "(() => { const r = document.querySelectorAll('.panel canvas')[%d].getBoundingClientRect();"
        " return {x: r.left, y: r.top, width: r.width, height: r.height}; })()" % k)
    return {"x": r["x"], "y": r["y"], "width": r["width"], "height": r["height"], "scale": 1}


def shot(browser, name, clip=None):
    path = os.path.join(SHOTS, name)
    data = browser.screenshot(path, clip=clip)
    print("screenshot: " + os.path.relpath(path, ROOT))
    return data


def viridis_pixels(png):
    """Pixel count, grey-level variance and the pixels near the viridis
    ramp (the painted model) of a PNG."""
    w, h, rows, ch = cdp.png_decode(png)
    px = np.frombuffer(b"".join(rows), np.uint8).reshape(h, w, ch)[:, :, :3].astype(float)
    stops = np.array([[0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.530],
                      [0.207, 0.372, 0.553], [0.164, 0.471, 0.558], [0.128, 0.567, 0.551],
                      [0.135, 0.659, 0.518], [0.267, 0.749, 0.441], [0.478, 0.821, 0.318],
                      [0.741, 0.873, 0.150], [0.993, 0.906, 0.144]])
    t = np.linspace(0, len(stops) - 1, 101)
    i = np.minimum(t.astype(int), len(stops) - 2)
    ramp = (stops[i] + (t - i)[:, None] * (stops[i + 1] - stops[i])) * 255
    flat = px.reshape(-1, 3)
    # A lit viridis colour is a scaled ramp colour: compare directions.
    unit = flat / (np.linalg.norm(flat, axis=1, keepdims=True) + 1e-9)
    ru = ramp / np.linalg.norm(ramp, axis=1, keepdims=True)
    close = (unit @ ru.T).max(axis=1) > 0.99
    chroma = flat.max(axis=1) - flat.min(axis=1) > 40
    return w * h, float(flat.mean(axis=1).var()), int((close & chroma).sum())


def visible_vertices(browser):
    """Cage vertices drawn inside the canvas, nearest the centre first."""
    r = panel_clip(browser)
    cx, cy = r["x"] + r["width"] / 2, r["y"] + r["height"] / 2
    out = []
    for j in range(8):
        s = browser.evaluate("window.__cagebind.vertexScreen(%d)" % j)
        if r["x"] + 10 < s["x"] < r["x"] + r["width"] - 10 and r["y"] + 10 < s["y"] < r["y"] + r["height"] - 10:
            out.append((math.hypot(s["x"] - cx, s["y"] - cy), j))
    assert len(out) >= 2, "fewer than two cage vertices are on screen"
    return [j for _, j in sorted(out)]


def diag(daemon):
    cv = daemon["cv"]
    return float(np.linalg.norm(cv.max(axis=0) - cv.min(axis=0)))


def face_normals(v, t):
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(ln > 0, n / np.where(ln > 0, ln, 1), 0)


def green_stretch(rest, d, t):
    u, v = rest[t[:, 1]] - rest[t[:, 0]], rest[t[:, 2]] - rest[t[:, 0]]
    up, vp = d[t[:, 1]] - d[t[:, 0]], d[t[:, 2]] - d[t[:, 0]]
    area = 0.5 * np.linalg.norm(np.cross(u, v), axis=1)
    s = lambda a, b: (a * b).sum(axis=1)  # noqa: E731
    q = s(up, up) * s(v, v) - 2 * s(up, vp) * s(u, v) + s(vp, vp) * s(u, u)
    return np.where(area > 0, np.sqrt(np.maximum(q, 0)) / (np.sqrt(8.0) * np.where(area > 0, area, 1)), 1.0)


def expected_positions(daemon, binding, cage):
    """W V' (Green: Phi V' + Psi s n', Lipman et al. 2008) in float64 from the
    API's f32 weights and sidecar."""
    api = daemon["api"]
    W = api.weights(binding).astype(np.float64)
    side = json.loads(api.request("GET", "/v1/bindings/%s/sidecar" % binding)[2])
    rest = np.array(side["cage"]["vertices"], float)
    tris = np.array(side["cage"]["triangles"], int)
    cage = np.asarray(cage, float).reshape(-1, 3)
    X = cage
    if side["method"] == "green":
        X = np.vstack([cage, green_stretch(rest, cage, tris)[:, None] * face_normals(cage, tris)])
    return W @ X


# ---------------------------------------------------------------------- tests


def test_the_viewer_paints_a_binding_and_its_screenshot_is_not_blank(browser, daemon):
    open_page(browser, daemon, "binding=" + daemon["mvc"])
    png = shot(browser, "ui-mvc.png", panel_clip(browser))
    n, var, painted = viridis_pixels(png)
    assert var > 50, "the canvas is nearly uniform (variance %.1f)" % var
    assert painted > 0.03 * n, "only %d of %d pixels carry viridis colours" % (painted, n)
    panels = browser.evaluate("window.__cagebind.panels()")
    assert [p["method"] for p in panels] == ["mvc"]
    assert_clean(browser, daemon)


def test_picking_a_cage_vertex_shows_the_min_and_max_of_its_weights(browser, daemon):
    open_page(browser, daemon, "binding=" + daemon["mvc"])
    W = daemon["api"].weights(daemon["mvc"])
    # A real click on a cage vertex's screen position picks it.
    for j in visible_vertices(browser)[:2]:
        s = browser.evaluate("window.__cagebind.vertexScreen(%d)" % j)
        browser.mouse("mouseMoved", s["x"], s["y"], buttons=0)
        browser.mouse("mousePressed", s["x"], s["y"])
        browser.mouse("mouseReleased", s["x"], s["y"])
        legend = browser.wait_for(
            "(() => { const l = window.__cagebind.panels()[0].legend;"
            " return l && l.index === %d ? l : null; })()" % j)
        assert legend["kind"] == "phi" and legend["column"] == j
        assert legend["min"] == float(W[:, j].min()) and legend["max"] == float(W[:, j].max())
        text = browser.evaluate("document.querySelector('.legend-range').textContent")
        assert text.startswith("min ")
    assert browser.evaluate("window.__cagebind.edits") == 0, "a click moved the cage"
    assert_clean(browser, daemon)


def test_dragging_a_cage_vertex_deforms_the_model_as_w_times_the_cage(browser, daemon):
    open_page(browser, daemon, "binding=" + daemon["mvc"])
    before = np.array(browser.evaluate("window.__cagebind.cage()"))
    j = visible_vertices(browser)[0]
    s = browser.evaluate("window.__cagebind.vertexScreen(%d)" % j)
    browser.drag(s["x"], s["y"], s["x"] + 60, s["y"] - 40)
    browser.wait_for("window.__cagebind.edits > 0")
    browser.wait_for("window.__cagebind.panels()[0].measures")
    cage = np.array(browser.evaluate("window.__cagebind.cage()"))
    moved = np.abs(cage - before).reshape(-1, 3).max(axis=1)
    assert moved[j] > 0.02 * diag(daemon), "the dragged vertex did not move"
    assert np.all(np.delete(moved, j) == 0), "other cage vertices moved"
    want = expected_positions(daemon, daemon["mvc"], cage)
    got = np.array(browser.evaluate("window.__cagebind.positions(0)")).reshape(-1, 3)
    drawn = np.array(browser.evaluate("window.__cagebind.rendered(0)")).reshape(-1, 3)
    tol = 1e-5 * diag(daemon)
    assert np.abs(got - want).max() <= tol
    assert np.abs(drawn - want).max() <= tol
    assert np.abs(want - daemon["v"]).max() > 0.01 * diag(daemon), "the edit changed nothing"
    shot(browser, "ui-mvc-dragged.png", panel_clip(browser))
    assert_clean(browser, daemon)


def test_green_deforms_with_phi_psi_and_stretch_as_the_server_does(browser, daemon):
    open_page(browser, daemon, "binding=" + daemon["green"])
    api = daemon["api"]
    cage = daemon["cv"].copy()
    cage[6] += [0.3, 0.2, -0.25]
    cage[1] -= [0.1, 0.3, 0.0]
    for j in (6, 1):
        browser.evaluate("window.__cagebind.setCageVertex(%d, %s)" % (j, json.dumps(list(cage[j]))))
    got = np.array(browser.evaluate("window.__cagebind.positions(0)")).reshape(-1, 3)
    tol = 1e-5 * diag(daemon)
    assert np.abs(got - expected_positions(daemon, daemon["green"], cage)).max() <= tol
    # The deform route, with the f64 weights, agrees within the f32 rounding.
    body = cdp_npy(cage)
    server = npy_load(api.request("POST", "/v1/bindings/%s/deform?format=npy" % daemon["green"],
                                  body, "application/x-npy")[2])
    assert np.abs(got - server).max() <= tol
    # psi of a face: its column's range.
    W = api.weights(daemon["green"])
    t = int(np.argmin(W[:, 8:].min(axis=0)))  # the face whose psi goes most negative
    legends = browser.evaluate("window.__cagebind.pick('psi', %d)" % t)
    col = W[:, 8 + t]
    assert legends[0]["kind"] == "psi" and legends[0]["column"] == 8 + t
    assert legends[0]["min"] == float(col.min()) and legends[0]["max"] == float(col.max())
    assert legends[0]["negatives"] == int((col < 0).sum())
    assert_clean(browser, daemon)


def test_a_big_model_deforms_through_the_deform_route_with_the_same_result(browser, daemon):
    open_page(browser, daemon, "binding=" + daemon["green"])
    browser.evaluate("window.__cagebind.deformVia('server')")
    cage = daemon["cv"].copy()
    cage[3] += [-0.2, 0.25, 0.3]
    browser.requests.clear()
    browser.evaluate("window.__cagebind.setCageVertex(3, %s)" % json.dumps(list(cage[3])))
    assert browser.evaluate("window.__cagebind.panels()[0].via") == "server"
    posts = [r for r in browser.requests if r["method"] == "POST"]
    assert len(posts) == 1 and "/deform?format=npy&dtype=f64" in posts[0]["url"], posts
    got = np.array(browser.evaluate("window.__cagebind.positions(0)")).reshape(-1, 3)
    want = expected_positions(daemon, daemon["green"], cage)
    assert np.abs(got - want).max() <= 1e-5 * diag(daemon)
    assert_clean(browser, daemon)


def cdp_npy(a):
    a = np.ascontiguousarray(a, "<f8")
    h = "{'descr': '<f8', 'fortran_order': False, 'shape': %s, }" % (tuple(a.shape),)
    h += " " * (63 - (10 + len(h)) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h.encode() + a.tobytes()


def write_obj(path, v, f):
    with open(path, "w") as fh:
        fh.write(obj_text(v, f, "deformed"))


def test_compare_shows_both_bindings_with_the_measures_of_cagebind_measure(browser, daemon):
    open_page(browser, daemon, "compare=%s,%s" % (daemon["mvc"], daemon["green"]))
    assert browser.evaluate("document.querySelectorAll('.panel').length") == 2
    cage = daemon["cv"].copy()
    cage[7] += [0.35, 0.3, 0.2]
    browser.evaluate("window.__cagebind.setCageVertex(7, %s)" % json.dumps(list(cage[7])))
    legends = browser.evaluate("window.__cagebind.pick('psi', 2)")
    assert [(l["kind"], l["column"]) for l in legends] == [("phi", 0), ("psi", 8 + 2)]
    legends = browser.evaluate("window.__cagebind.pick('phi', 7)")
    assert [l["column"] for l in legends] == [7, 7]
    panels = browser.evaluate("window.__cagebind.panels()")
    assert [p["method"] for p in panels] == ["mvc", "green"]
    assert browser.evaluate("document.querySelectorAll('.panel svg.hist').length") == 4
    assert browser.evaluate("document.querySelectorAll('.panel svg.ratio-plot').length") == 2
    assert browser.evaluate("document.querySelectorAll('.panel table.measures').length") == 2
    if os.environ.get("CB_UI_PNG"):
        browser.evaluate("window.scrollTo(0, 0)")
        data = shot(browser, "ui-compare.png")
        with open(os.environ["CB_UI_PNG"], "wb") as fh:
            fh.write(data)
    else:
        shot(browser, "ui-compare.png")
    tol = 1e-6
    for k, p in enumerate(panels):
        assert p["plots"] == 3
        m = p["measures"]
        pos = np.array(browser.evaluate("window.__cagebind.positions(%d)" % k)).reshape(-1, 3)
        assert np.abs(pos - expected_positions(daemon, p["binding"], cage)).max() <= 1e-5 * diag(daemon)
        deformed = os.path.join(daemon["dir"], "deformed-%d.obj" % k)
        write_obj(deformed, pos, daemon["f"])
        out = subprocess.run([os.path.join(BUILD, "cagebind"), "measure", daemon["model_path"],
                              deformed, "--json"], capture_output=True, text=True, check=True)
        ref = json.loads(out.stdout)
        pairs = [(m["area_ratio"], ref["area_ratio"]), (m["volume_ratio"], ref["volume_ratio"]),
                 (m["area"], ref["b"]["area"]), (m["volume"], ref["b"]["volume"]),
                 (m["gauss_abs_mean"], ref["b"]["gauss_abs_mean"]),
                 (m["dihedral_cos_mean"], ref["b"]["dihedral_cos_mean"]),
                 (m["rest"]["area"], ref["a"]["area"]), (m["rest"]["volume"], ref["a"]["volume"])]
        for got, want in pairs:
            assert math.isclose(got, want, rel_tol=tol, abs_tol=1e-12), (got, want)
        for key in ("gauss_histogram", "dihedral_cos_histogram"):
            assert m[key]["counts"] == ref["b"][key]["counts"], key
            assert [m[key]["lo"], m[key]["hi"]] == [ref["b"][key]["lo"], ref["b"][key]["hi"]]
            assert m["rest"][key]["counts"] == ref["a"][key]["counts"], key
    assert_clean(browser, daemon)


def test_dragging_off_the_cage_orbits_and_the_wheel_zooms_both_panels(browser, daemon):
    open_page(browser, daemon, "compare=%s,%s" % (daemon["mvc"], daemon["green"]))
    cam = lambda k: browser.evaluate("window.__cagebind.camera(%d)" % k)  # noqa: E731
    before = cam(0)
    r = panel_clip(browser, 0)
    x, y = r["x"] + 15, r["y"] + r["height"] - 15  # a corner, away from every cage vertex
    browser.drag(x, y, x + 120, y - 30)
    after = cam(0)
    assert np.linalg.norm(np.subtract(after["position"], before["position"])) > 0.05
    assert np.allclose(after["target"], before["target"])  # orbit: around the same point
    same = lambda a, b: np.allclose(a["position"], b["position"], atol=1e-9) and np.allclose(a["target"], b["target"], atol=1e-9)  # noqa: E731,E501
    assert same(cam(1), after), "the other panel's camera did not follow"
    assert browser.evaluate("window.__cagebind.edits") == 0
    dist = lambda c: np.linalg.norm(np.subtract(c["position"], c["target"]))  # noqa: E731
    browser.wheel(r["x"] + r["width"] / 2, r["y"] + r["height"] / 2, -300)
    browser.wait_for("window.__cagebind.camera(0).position[0] !== %r" % after["position"][0])
    zoomed = cam(0)
    assert dist(zoomed) < 0.99 * dist(after)  # one wheel step: a dolly of 0.95
    assert same(cam(1), zoomed)
    assert_clean(browser, daemon)


def test_a_running_bind_shows_its_progress(browser, daemon):
    api = daemon["api"]
    job = api.json("POST", "/v1/bindings", {"mesh": daemon["mesh"], "cage": daemon["cage"],
                                            "method": "harmonic", "precision": "fp64",
                                            "params": {}})
    open_page(browser, daemon, "job=" + job["id"])
    sel = "document.querySelector('.job[data-job=\"%s\"]')" % job["id"]
    browser.wait_for(sel + " !== null")
    assert browser.evaluate(sel + ".querySelector('progress') !== null")
    state = browser.wait_for(
        "(() => { const e = %s; return e && e.dataset.state === 'succeeded' ? e.dataset.state : null; })()" % sel,
        timeout=120)
    assert state == "succeeded"
    assert browser.evaluate(sel + ".querySelector('a').getAttribute('href')").startswith("?binding=sha256%3A")
    assert_clean(browser, daemon)


def test_a_bad_link_names_the_problem_on_the_page(browser, daemon):
    api = daemon["api"]
    v, f, cv, cf = model_and_cage()
    other = api.upload("/v1/cages", obj_text(cv * 1.1, cf, "another cage"))
    bound = api.bind(daemon["mesh"], other, "mvc")
    nobody = "sha256:" + "0" * 64
    for query, words in (("binding=" + nobody, "no binding with id " + nobody),
                         ("compare=%s,%s" % (daemon["mvc"], bound), "is bound to another cage")):
        browser.console.clear()
        browser.exceptions.clear()
        browser.navigate(daemon["base"] + "/ui/?" + query + "&test=1")
        browser.wait_for("window.__cagebind && window.__cagebind.ready")
        errors = browser.evaluate("window.__cagebind.errors")
        assert len(errors) == 1 and words in errors[0], errors
        assert words in browser.evaluate("document.getElementById('status').textContent")
        assert browser.exceptions == []


def test_the_ui_lists_meshes_cages_and_bindings(browser, daemon):
    open_page(browser, daemon, "binding=" + daemon["mvc"])
    browser.wait_for("document.querySelectorAll('#library-body tr').length >= 4")
    options = browser.evaluate("Array.from(document.querySelectorAll('#binding-select option')).map(o => o.value)")
    assert daemon["mvc"] in options and daemon["green"] in options
    assert_clean(browser, daemon)


def test_on_a_server_with_tokens_the_viewer_asks_once_and_sends_the_token(browser, daemon):
    d = tempfile.mkdtemp(prefix="cb-ui-tokens-")
    exe = os.path.join(BUILD, "cagebindd")
    token = subprocess.run([exe, "token", "add", "--tokens", os.path.join(d, "tokens"), "anna"],
                           check=True, capture_output=True, text=True).stdout.strip()
    log = open(os.path.join(d, "daemon.log"), "w")
    proc = subprocess.Popen(
        [exe, "--listen", "127.0.0.1:0", "--data-dir", os.path.join(d, "data"), "--workers", "1",
         "--engine", "cpu", "--tokens", os.path.join(d, "tokens")],
        stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        base = proc.stdout.readline().split()[-1]
        api = Api(base, token)
        for _ in range(200):
            try:
                if api.request("GET", "/readyz")[0] == 200:
                    break
            except Exception:
                time.sleep(0.05)
        v, f, cv, cf = model_and_cage()
        binding = api.bind(api.upload("/v1/meshes", obj_text(v, f, "token model")),
                           api.upload("/v1/cages", obj_text(cv, cf, "token cage")), "mvc")
        browser.dialogs.clear()
        browser.prompt_answer = token
        browser.navigate(base + "/ui/?binding=" + binding + "&test=1")
        browser.wait_for("window.__cagebind && window.__cagebind.ready", timeout=90)
        assert browser.evaluate("window.__cagebind.errors") == []
        assert len(browser.dialogs) == 1 and "token" in browser.dialogs[0], browser.dialogs
        assert browser.evaluate("sessionStorage.getItem('cagebind.token')") == token
        # A reload keeps the token of this tab: no second question.
        browser.navigate(base + "/ui/?binding=" + binding + "&test=1")
        browser.wait_for("window.__cagebind && window.__cagebind.ready", timeout=90)
        assert browser.evaluate("window.__cagebind.errors") == []
        assert len(browser.dialogs) == 1
        log.flush()
        assert "tenant=anna" in open(os.path.join(d, "daemon.log")).read()
    finally:
        browser.prompt_answer = ""
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
        subprocess.run(["rm", "-rf", d])
