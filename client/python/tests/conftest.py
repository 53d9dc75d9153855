"""Fixtures: a real cagebindd (CPU engine) on a free loopback port with a
temporary data directory, the CLI next to it, small meshes and cages.

CAGEBIND_BUILD names the build directory (default build/release of the
repository); the package under test is the one Python imports (the source
tree when run from there, the installed one otherwise)."""

import os
import select
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
BUILD = os.environ.get("CAGEBIND_BUILD", os.path.join(ROOT, "build", "release"))
if os.environ.get("CAGEBIND_TEST_INSTALLED") != "1":
    sys.path.insert(0, os.path.join(ROOT, "client", "python"))

import cagebind  # noqa: E402


def start_daemon(data_dir, *flags):
    exe = os.path.join(BUILD, "cagebindd")
    if not os.access(exe, os.X_OK):
        pytest.fail("%s is missing: run make first" % exe)
    log = open(os.path.join(os.path.dirname(str(data_dir)), "daemon.log"), "ab")
    p = subprocess.Popen([exe, "--listen", "127.0.0.1:0", "--data-dir", str(data_dir),
                          "--engine", "cpu", "--openapi", os.path.join(ROOT, "docs", "openapi.yaml")]
                         + list(flags), stdout=subprocess.PIPE, stderr=log)
    line = p.stdout.readline().decode()
    if not line.startswith("listening on "):
        p.kill()
        pytest.fail("cagebindd printed no address: %r" % line)
    return p, line.split()[-1]


@pytest.fixture(scope="session")
def daemon(tmp_path_factory):
    d = tmp_path_factory.mktemp("cbd")
    p, url = start_daemon(d / "data", "--workers", "1")
    yield url
    p.terminate()
    try:
        p.wait(10)
    except subprocess.TimeoutExpired:
        p.kill()


@pytest.fixture(scope="session")
def client(daemon):
    return cagebind.Client(daemon)


def cube_cage():
    """The cube [-1, 1]^3 as six outward quads (8 vertices)."""
    v = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)
    f = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6],
                  [3, 0, 4, 7]])
    return v, f


def inner_mesh(n=4, r=0.7):
    """A small closed mesh inside the cube: an n x n x n grid's boundary
    points as a triangulated box of half-size r."""
    t = np.linspace(-r, r, n)
    verts, index = [], {}
    for i, x in enumerate(t):
        for j, y in enumerate(t):
            for k, z in enumerate(t):
                if 0 in (i, j, k) or n - 1 in (i, j, k):
                    index[(i, j, k)] = len(verts)
                    verts.append((x, y, z))
    faces = []
    for axis in range(3):
        for side in (0, n - 1):
            for a in range(n - 1):
                for b in range(n - 1):
                    def key(p, q):
                        c = [0, 0, 0]
                        c[axis] = side
                        c[(axis + 1) % 3], c[(axis + 2) % 3] = p, q
                        return index[tuple(c)]
                    q = [key(a, b), key(a + 1, b), key(a + 1, b + 1), key(a, b + 1)]
                    if side == 0:
                        q.reverse()
                    faces += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    return np.array(verts), np.array(faces)


def write_obj(path, v, f):
    with open(path, "w") as out:
        for p in v:
            out.write("v %.17g %.17g %.17g\n" % tuple(p))
        for q in f:
            out.write("f " + " ".join(str(i + 1) for i in q) + "\n")
    return str(path)


@pytest.fixture(scope="session")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("meshes")
    mv, mf = inner_mesh()
    cv, cf = cube_cage()
    return {"mesh": write_obj(d / "mesh.obj", mv, mf), "cage": write_obj(d / "cage.obj", cv, cf),
            "mesh_v": mv, "mesh_f": mf, "cage_v": cv, "cage_f": cf, "dir": d}


@pytest.fixture(scope="session")
def uploads(daemon, files):
    c = cagebind.Client(daemon)
    return c.upload_mesh(files["mesh"]), c.upload_cage(files["cage"])


def posed_cage(cv, frames=None):
    """The cube stretched, sheared and with one corner pulled out: a pose
    where Green's stretch factors differ from 1."""
    rng = np.random.default_rng(7)
    out = []
    for f in range(frames or 1):
        a = np.array([[1.3 + 0.1 * f, 0.2, 0], [0, 0.8, 0.1], [0.1, 0, 1.1]])
        v = cv @ a.T + [0.3, -0.2, 0.1 * f]
        v = v + 0.15 * rng.standard_normal(v.shape)
        out.append(v)
    return out[0] if frames is None else np.array(out)


class CuttingProxy:
    """A TCP relay (for GET requests) in front of the daemon that cuts the
    answers to the first `cuts` requests whose line contains `needle` after
    `keep` body bytes; it records every request's head."""

    def __init__(self, upstream, needle, keep, cuts=1):
        host, port = upstream.split("//")[1].split(":")
        self.up = (host, int(port.rstrip("/")))
        self.needle, self.keep, self.armed = needle.encode(), keep, cuts
        self.requests = []
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.url = "http://127.0.0.1:%d" % self.sock.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._relay, args=(c,), daemon=True).start()

    def _relay(self, c):
        u = socket.create_connection(self.up)
        try:
            head = b""
            while b"\r\n\r\n" not in head:
                b = c.recv(65536)
                if not b:
                    return
                head += b
            self.requests.append(head.split(b"\r\n\r\n")[0].decode("latin1"))
            cut = self.armed > 0 and self.needle in head.split(b"\r\n")[0]
            if cut:
                self.armed -= 1
            u.sendall(head)
            got, hdr_end = b"", None
            while True:  # GET requests only: nothing more comes from the client
                r, _, _ = select.select([u, c], [], [], 30)
                if not r:
                    break
                if c in r and not c.recv(65536):
                    break
                if u not in r:
                    continue
                b = u.recv(65536)
                if not b:
                    break
                got += b
                if cut:
                    if hdr_end is None and b"\r\n\r\n" in got:
                        hdr_end = got.index(b"\r\n\r\n") + 4
                    if hdr_end is not None and len(got) >= hdr_end + self.keep:
                        c.sendall(got[: hdr_end + self.keep])
                        return
                else:
                    c.sendall(b)
        finally:
            u.close()
            c.close()

    def close(self):
        self.sock.close()
