"""Figures of the Python client against a running daemon (not a test):
upload, bind, weights download, server deform and local apply, and the
largest difference between apply and the server's deform relative to the
mesh's diagonal.

    build/release/cagebindd --listen 127.0.0.1:0 --engine cpu --data-dir /tmp/cbd &
    /usr/bin/python3 client/python/bench/bench_client.py URL [POINTS] [CAGE_SUBDIV]
"""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
import cagebind  # noqa: E402


def cube_cage(k):
    """The cube [-1, 1]^3, each face a k x k grid of outward quads."""
    index, verts, quads = {}, [], []
    t = np.linspace(-1, 1, k + 1)
    for axis in range(3):
        for side in (-1.0, 1.0):
            def vid(i, j):
                p = [0.0, 0.0, 0.0]
                p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3] = side, t[i], t[j]
                key = tuple(round(x, 9) for x in p)
                if key not in index:
                    index[key] = len(verts)
                    verts.append(p)
                return index[key]
            for i in range(k):
                for j in range(k):
                    q = [vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)]
                    quads.append(q if side > 0 else q[::-1])
    return np.array(verts), np.array(quads)


def main():
    url = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 20000
    k = int(sys.argv[3]) if len(sys.argv) > 3 else 4
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.8, 0.8, (n, 3))
    tris = rng.integers(0, n, (max(n // 2, 1), 3))
    cv, cf = cube_cage(k)
    c = cagebind.Client(url)
    t = time.perf_counter()
    mesh = c.upload_mesh((pts, tris))
    cage = c.upload_cage((cv, cf))
    print("upload (arrays as PLY): %d points, cage %d vertices / %d quads: %.3f s"
          % (n, len(cv), len(cf), time.perf_counter() - t))
    rows = []
    for method in ("mvc", "green"):
        t = time.perf_counter()
        b = c.bind(mesh, cage, method=method, poll_max=0.1)
        tb = time.perf_counter() - t
        t = time.perf_counter()
        w = b.weights()
        tw = time.perf_counter() - t
        posed = cv * [1.4, 0.9, 1.1] + 0.05 * rng.standard_normal(cv.shape)
        frames = np.stack([posed, posed * 0.9, posed[:, ::-1]])
        t = time.perf_counter()
        srv = b.deform(frames)
        ts = time.perf_counter() - t
        t = time.perf_counter()
        loc = cagebind.apply(w, b.sidecar, frames)
        ta = time.perf_counter() - t
        d = np.linalg.norm(srv.reshape(-1, 3).max(0) - srv.reshape(-1, 3).min(0))
        rows.append((method, w.shape, tb, w.nbytes / tw / 1e6, ts, ta, np.abs(loc - srv).max() / d))
    print("%-6s %-14s %8s %12s %14s %12s %14s" % ("method", "weights", "bind s", "download MB/s",
                                                   "deform 3 fr s", "apply 3 fr s", "max err/diag"))
    for m, sh, tb, mbs, ts, ta, e in rows:
        print("%-6s %-14s %8.2f %12.0f %14.3f %12.3f %14.2e" % (m, "%dx%d" % sh, tb, mbs, ts, ta, e))


if __name__ == "__main__":
    main()
