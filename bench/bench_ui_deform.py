"""The viewer's two ways to deform after a cage edit, timed in headless
Chromium: W X in the page (f32 weights downloaded once) against the deform
route (POST /v1/bindings/{id}/deform, a (C, 3) .npy in, (N, 3) f64 out).
Prints a table; the viewer's threshold (SERVER_DEFORM_WEIGHTS in
server/ui/app.js) comes from it (docs/ui.md).

    /usr/bin/python3 bench/bench_ui_deform.py [POINTS]   (default 50000)
"""

import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "browser"))
import cdp  # noqa: E402
import test_ui as T  # noqa: E402


def sphere(n):
    rows = int(np.sqrt(n / 1.25))
    cols = n // rows
    th = np.linspace(0.1, np.pi - 0.1, rows)
    ph = np.linspace(0, 2 * np.pi, cols, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([0.8 * np.sin(t) * np.cos(p), 0.6 * np.sin(t) * np.sin(p), 0.6 * np.cos(t)], -1).reshape(-1, 3)
    f = []
    for i in range(rows - 1):
        for j in range(cols):
            a, b = i * cols + j, i * cols + (j + 1) % cols
            f += [(a, a + cols, b), (b, a + cols, b + cols)]
    return v, np.array(f)


def grid_box(k):
    """A box cage [-1, 1] x [-0.75, 0.75]^2 with k x k quads per face, as triangles."""
    ext = np.array([1.0, 0.75, 0.75])
    verts, index, tris = [], {}, []

    def vid(p):
        key = tuple(np.round(p, 9))
        if key not in index:
            index[key] = len(verts)
            verts.append(p)
        return index[key]

    s = np.linspace(-1, 1, k + 1)
    for axis in range(3):
        for sign in (-1, 1):
            u, w = [a for a in range(3) if a != axis]
            for i in range(k):
                for j in range(k):
                    q = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis], p[u], p[w] = sign, s[i + di], s[j + dj]
                        q.append(vid(p * ext))
                    # outward: (u, w, axis) right-handed for sign +1
                    right = (u, w, axis) in ((0, 1, 2), (1, 2, 0), (2, 0, 1))
                    if (sign > 0) != right:
                        q = q[::-1]
                    tris += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    return np.array(verts), np.array(tris)


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 50000
    gen = T.daemon.__wrapped__()
    d = next(gen)
    api = d["api"]
    v, f = sphere(n)
    mesh = api.upload("/v1/meshes", T.obj_text(v, f, "bench sphere"))
    print("%d points; time per deformation, ms (mean of 5)" % len(v))
    print("%-8s %6s %10s %10s %10s" % ("method", "cage", "weights", "page", "route"))
    with cdp.Browser() as b:
        for k in (1, 2, 4):
            cv, cf = grid_box(k)
            cage = api.upload("/v1/cages", T.obj_text(cv, cf, "bench cage %d" % k))
            for method in ("mvc", "green"):
                binding = api.bind(mesh, cage, method)
                b.navigate(d["base"] + "/ui/?binding=%s&test=1" % binding)
                b.wait_for("window.__cagebind && window.__cagebind.ready", timeout=300)
                b.evaluate("window.__cagebind.timeDeform(0, 1)")  # warm both paths
                t = b.evaluate("window.__cagebind.timeDeform(0, 5)")
                cols = len(cv) + (len(cf) if method == "green" else 0)
                print("%-8s %6d %10d %10.1f %10.1f" % (method, len(cv), len(v) * cols, t["js_ms"], t["server_ms"]))
                sys.stdout.flush()
                assert b.errors() == [], b.errors()
    try:
        next(gen)
    except StopIteration:
        pass


if __name__ == "__main__":
    main()
