"""SIGKILL cagebindd at random moments under a load of uploads, binds and
deletes; after each restart the store must be consistent and hold every
acknowledged write, and at the end exactly the jobs that were running
during two of the kills have failed ("interrupted twice"), every other
acknowledged job succeeded.

  /usr/bin/python3 tests/kill/kill_test.py BUILD_DIR [--kills N] [--seed S]

Standard library only. Prints TAP-style lines, the figures, and a closing
"kill: N passed, N failed" line."""

import argparse
import hashlib
import http.client
import json
import math
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time


def icosphere(level, radius=1.0):
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    v = [tuple(c / math.sqrt(sum(x * x for x in p)) for c in p) for p in v]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(level):
        mid, nf = {}, []

        def m(a, b):
            k = (min(a, b), max(a, b))
            if k not in mid:
                p = [(v[a][i] + v[b][i]) / 2 for i in range(3)]
                n = math.sqrt(sum(x * x for x in p))
                v.append(tuple(x / n for x in p))
                mid[k] = len(v) - 1
            return mid[k]
        for a, b, c in f:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    lines = ["v %.9f %.9f %.9f" % tuple(radius * x for x in p) for p in v]
    lines += ["f %d %d %d" % (a + 1, b + 1, c + 1) for a, b, c in f]
    return ("\n".join(lines) + "\n").encode()


def points_obj(n, rng):
    lines = ["v %.7f %.7f %.7f" % (rng.uniform(-.5, .5), rng.uniform(-.5, .5),
                                   rng.uniform(-.5, .5)) for _ in range(n)]
    lines.append("f 1 2 3")
    return ("\n".join(lines) + "\n").encode()


class Daemon:
    def __init__(self, build, data, log):
        self.build, self.data, self.log = build, data, log
        self.proc, self.port = None, 0

    def start(self):
        logf = open(self.log, "ab")
        self.proc = subprocess.Popen(
            [os.path.join(self.build, "cagebindd"), "--listen", "127.0.0.1:0", "--data-dir",
             self.data, "--engine", "cpu", "--workers", "2", "--log-level", "warn"],
            stdout=subprocess.PIPE, stderr=logf)
        logf.close()
        line = self.proc.stdout.readline().decode()
        if not line.startswith("listening on "):
            raise RuntimeError("cagebindd did not start: %r (see %s)" % (line, self.log))
        self.port = int(line.strip().rsplit(":", 1)[1])
        for _ in range(300):
            try:
                if request(self.port, "GET", "/readyz", timeout=2)[0] == 200:
                    return
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError("cagebindd never became ready")

    def kill(self, sig=signal.SIGKILL):
        self.proc.send_signal(sig)
        self.proc.wait(timeout=60)
        self.proc.stdout.close()
        self.proc = None


def request(port, method, path, body=None, ctype=None, timeout=30):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        h = {"Content-Type": ctype} if ctype else {}
        c.request(method, path, body=body, headers=h)
        r = c.getresponse()
        return r.status, r.read()
    finally:
        c.close()


class Load:
    """Client threads: uploads, binds, deletes. What the daemon acknowledged
    (201/200 upload, 202 bind, 204 delete) is recorded under the lock."""

    def __init__(self, daemon, cage_id, seed):
        self.d, self.cage = daemon, cage_id
        self.lock = threading.Lock()
        self.meshes = {}      # acknowledged, not deleted: id -> points
        self.deleted = set()  # acknowledged deletes
        self.unsure = set()   # deletes sent and not answered (a kill): either way
        self.jobs = set()     # acknowledged bind jobs
        self.run = threading.Event()
        self.stop = False
        self.inflight = 0
        self.seed = seed
        self.counts = {"uploads": 0, "binds": 0, "deletes": 0, "errors": 0}

    def call(self, *a, **k):
        with self.lock:
            self.inflight += 1
        try:
            return request(self.d.port, *a, **k)
        finally:
            with self.lock:
                self.inflight -= 1

    def worker(self, k):
        rng = random.Random(self.seed * 100 + k)
        while not self.stop:
            if not self.run.wait(0.1):
                continue
            try:
                x = rng.random()
                if x < 0.45:
                    n = rng.choice([300, 2000, 8000, 16000])
                    body = points_obj(n, rng)
                    st, out = self.call("POST", "/v1/meshes", body, "model/obj")
                    if st in (200, 201):
                        mid = json.loads(out)["id"]
                        assert mid == "sha256:" + hashlib.sha256(body).hexdigest()
                        with self.lock:
                            self.meshes[mid] = n
                            self.counts["uploads"] += 1
                elif x < 0.85:
                    with self.lock:
                        ids = list(self.meshes)
                    if not ids:
                        continue
                    mid = rng.choice(ids)
                    prec = rng.choice(["fp32", "fp64"])
                    body = json.dumps({"mesh": mid, "cage": self.cage, "method": "mvc",
                                       "precision": prec}).encode()
                    st, out = self.call("POST", "/v1/bindings", body, "application/json")
                    if st == 202:
                        with self.lock:
                            self.jobs.add(json.loads(out)["id"])
                            self.counts["binds"] += 1
                else:
                    with self.lock:
                        ids = list(self.meshes)
                    if not ids:
                        continue
                    mid = rng.choice(ids)
                    with self.lock:
                        if mid not in self.meshes:
                            continue
                        del self.meshes[mid]
                        self.unsure.add(mid)
                    st, _ = self.call("DELETE", "/v1/meshes/" + mid)
                    with self.lock:
                        self.unsure.discard(mid)
                        if st != 204:
                            self.meshes[mid] = 0
                    if st == 204:
                        with self.lock:
                            self.deleted.add(mid)
                            self.counts["deletes"] += 1
            except (OSError, http.client.HTTPException):
                with self.lock:
                    self.counts["errors"] += 1
                time.sleep(0.02)

    def pause(self):
        self.run.clear()
        for _ in range(600):
            with self.lock:
                if self.inflight == 0:
                    return
            time.sleep(0.01)


class Checker:
    def __init__(self, data):
        self.data = data
        self.verified = set()  # blob names whose bytes were hashed once
        self.passed = self.failed = 0

    def check(self, what, ok, diag=""):
        if ok:
            self.passed += 1
        else:
            self.failed += 1
            print("not ok - %s%s" % (what, ("\n# " + diag) if diag else ""))
        return ok

    def db(self):
        c = sqlite3.connect(os.path.join(self.data, "cagebind.db"), timeout=30)
        return c

    def consistent(self, load, label):
        bdir = os.path.join(self.data, "blobs", "sha256")
        # Jobs still run (their blob and row appear together): the rows read
        # before the listing must all have files, the files must all be named
        # by the rows read after it.
        named_before = self.named()
        files = set(os.listdir(bdir))
        named_after = self.named()
        bad = []
        for name in files - self.verified:
            h = hashlib.sha256()
            with open(os.path.join(bdir, name), "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
            if h.hexdigest() == name:
                self.verified.add(name)
            else:
                bad.append(name)
        self.verified &= files
        c = self.db()
        try:
            meshes = {r[0] for r in c.execute("SELECT id FROM meshes")}
            jobs = {r[0] for r in c.execute("SELECT id FROM jobs")}
        finally:
            c.close()
        missing = named_before - files
        orphans = files - named_after
        with load.lock:
            lost_meshes = set(load.meshes) - meshes
            undeleted = load.deleted & meshes
            lost_jobs = load.jobs - jobs
        self.check("%s: every blob matches its sha256" % label, not bad, " ".join(bad[:3]))
        self.check("%s: no record points to a missing blob" % label, not missing,
                   " ".join(sorted(missing)[:3]))
        self.check("%s: no orphan blob after the collection" % label, not orphans,
                   " ".join(sorted(orphans)[:3]))
        self.check("%s: every acknowledged upload is stored and every acknowledged delete "
                   "holds" % label, not lost_meshes and not undeleted,
                   "lost %d, undeleted %d" % (len(lost_meshes), len(undeleted)))
        self.check("%s: every acknowledged job is stored" % label, not lost_jobs,
                   " ".join(sorted(lost_jobs)[:3]))
        return len(files)

    def named(self):
        c = self.db()
        try:
            return {i.split(":", 1)[1] for (i,) in c.execute(
                "SELECT id FROM meshes UNION ALL SELECT id FROM cages"
                " UNION ALL SELECT weights FROM bindings")}
        finally:
            c.close()

    def running_jobs(self):
        c = self.db()
        try:
            return {r[0] for r in c.execute("SELECT id FROM jobs WHERE state = 'running'")}
        finally:
            c.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build")
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=int(time.time()) % 100000)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--keep", action="store_true", help="keep the data directory")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    print("# seed %d" % a.seed)
    tmp = tempfile.mkdtemp(prefix="cagebind-kill-")
    data = os.path.join(tmp, "data")
    d = Daemon(a.build, data, os.path.join(tmp, "daemon.log"))
    chk = Checker(data)
    load = None
    threads = []
    t0 = time.monotonic()
    try:
        d.start()
        st, out = request(d.port, "POST", "/v1/cages", icosphere(2), "model/obj")
        assert st == 201, (st, out)
        cage = json.loads(out)["id"]
        load = Load(d, cage, a.seed)
        threads = [threading.Thread(target=load.worker, args=(k,), daemon=True)
                   for k in range(a.clients)]
        for t in threads:
            t.start()
        load.run.set()
        interrupted = {}  # job -> kills it was running through
        phases = [0.0, 0.0, 0.0]  # restarts, checks, the final wait
        blobs_checked = 0
        for k in range(a.kills):
            time.sleep(rng.uniform(0.3, 2.0))
            d.kill()
            load.run.clear()
            for j in chk.running_jobs():
                interrupted[j] = interrupted.get(j, 0) + 1
            t1 = time.monotonic()
            d.start()
            load.pause()
            t2 = time.monotonic()
            blobs_checked += chk.consistent(load, "kill %d" % (k + 1))
            phases[0] += t2 - t1
            phases[1] += time.monotonic() - t2
            load.run.set()
        load.pause()
        load.stop = True
        for t in threads:
            t.join(10)
        # Every acknowledged job ends.
        t3 = time.monotonic()
        deadline = t3 + 90
        states = {}
        for j in sorted(load.jobs):
            while True:
                st, out = request(d.port, "GET", "/v1/jobs/" + j)
                o = json.loads(out) if st == 200 else {}
                if o.get("state") not in ("queued", "running") or time.monotonic() > deadline:
                    states[j] = o
                    break
                time.sleep(0.1)
        phases[2] = time.monotonic() - t3
        no_binding = [j for j, o in states.items() if o.get("state") == "succeeded" and
                      request(d.port, "GET", "/v1/bindings/%s" % o.get("binding"))[0] != 200]
        chk.check("every succeeded job's binding is stored", not no_binding,
                  " ".join(no_binding[:3]))
        blobs_checked += chk.consistent(load, "the end")
        d.kill(signal.SIGTERM)
        # Once more through a start and its collection.
        d.start()
        blobs_checked += chk.consistent(load, "after a clean restart")
        d.kill(signal.SIGTERM)
        poison = {j for j, n in interrupted.items() if n >= 2 and j in load.jobs}
        succeeded = {j for j, o in states.items() if o.get("state") == "succeeded"}
        failed = {j for j, o in states.items() if o.get("state") == "failed"}
        twice = {j for j in failed
                 if "interrupted twice" in (states[j].get("error") or {}).get("detail", "")}
        chk.check("exactly the jobs running during two kills failed, interrupted twice",
                  failed == poison and twice == poison,
                  "failed %s, expected %s" % (sorted(failed)[:4], sorted(poison)[:4]))
        chk.check("every other acknowledged job succeeded", succeeded == load.jobs - poison,
                  "%d of %d" % (len(succeeded), len(load.jobs - poison)))
        c = load.counts
        print("# seconds: restarts %.1f, checks %.1f, waiting for the last jobs %.1f"
              % tuple(phases))
        print("# kills %d, blobs checked %d, uploads acknowledged %d, deletes acknowledged %d, "
              "jobs acknowledged %d, succeeded %d, failed %d (interrupted twice %d), jobs "
              "running during a kill %d, client errors %d, %.0f s"
              % (a.kills, blobs_checked, c["uploads"], c["deletes"], len(load.jobs),
                 len(succeeded), len(failed), len(twice), len(interrupted), c["errors"],
                 time.monotonic() - t0))
    except Exception as e:  # a crash of the test itself is a failure
        chk.check("the kill test ran", False, repr(e))
    finally:
        if load:
            load.stop = True
            load.run.set()
        if d.proc:
            d.kill()
        if a.keep or chk.failed:
            print("# data kept in %s" % tmp)
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print("kill: %d passed, %d failed" % (chk.passed, chk.failed))
    return 1 if chk.failed else 0


if __name__ == "__main__":
    sys.exit(main())
