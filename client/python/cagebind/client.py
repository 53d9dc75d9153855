"""HTTP client of the cagebind daemon (docs/openapi.yaml), standard library only."""

import ast
import http.client
import json
import os
import socket
import ssl
import time
import urllib.parse

from . import _arrays

USER_AGENT = "cagebind-python/0.1.0"

# Upload formats by file extension; the server sniffs the others.
_FORMATS = {".obj": "obj", ".off": "off", ".ply": "ply", ".stl": "stl"}
# What a dropped download raises, and how often it is resumed.
class _Dropped(Exception):
    """The connection closed before Content-Length bytes came."""


_TRANSPORT_ERRORS = (_Dropped, http.client.IncompleteRead, http.client.RemoteDisconnected,
                     ConnectionError, socket.timeout, TimeoutError)


class CagebindError(Exception):
    """An error answer of the server (its RFC 9457 problem document) or a
    client-side failure (status None).

    status, type, title, detail and instance come from the problem; body is
    the whole document (a dict), or the raw text when the answer was none."""

    def __init__(self, status, body, method="", url=""):
        self.status = status
        self.body = body
        doc = body if isinstance(body, dict) else {}
        self.type = doc.get("type")
        self.title = doc.get("title")
        self.detail = doc.get("detail") if doc else (body if isinstance(body, str) else None)
        self.instance = doc.get("instance")
        self.method, self.url = method, url
        where = ("%s %s: " % (method, url)) if method else ""
        what = " ".join(str(x) for x in (status, self.title) if x)
        super().__init__("%s%s%s" % (where, what + ": " if what else "", self.detail))


class Upload:
    """An uploaded mesh or cage: its id and the server's summary (a cage's
    validation report under summary["report"])."""

    def __init__(self, summary, created):
        self.summary = summary
        self.id = summary["id"]
        self.created = created

    def __str__(self):
        return self.id

    def __repr__(self):
        return "Upload(%r, %s vertices)" % (self.id, self.summary.get("vertices"))


class Job:
    """A bind job's state as last read (refresh() reads it again)."""

    def __init__(self, client, doc, retry_after=None):
        self.client = client
        self._set(doc, retry_after)

    def _set(self, doc, retry_after):
        self.doc = doc
        self.id = doc["id"]
        self.state = doc.get("state")
        prog = doc.get("progress") or {}
        self.fraction = float(prog.get("fraction") or 0.0)
        self.stage = prog.get("stage")
        self.eta_s = doc.get("eta_s")
        self.binding_id = doc.get("binding")
        self.error = doc.get("error")
        self.retry_after = retry_after

    @property
    def done(self):
        return self.state in ("succeeded", "failed", "canceled")

    def refresh(self):
        doc, hdrs = self.client._json("GET", "/v1/jobs/" + self.id, want_headers=True)
        self._set(doc, _retry_after(hdrs))
        return self

    def cancel(self):
        return self.client.cancel(self)

    def wait_seconds(self, cap=None):
        """How long to wait before the next poll: Retry-After, else the eta
        (1 to 30 s, as the server rounds it), at most `cap`."""
        s = self.retry_after
        if s is None:
            s = min(max(float(self.eta_s or 1.0), 1.0), 30.0)
        return s if cap is None else min(s, cap)

    def __repr__(self):
        return "Job(%r, %s, %.0f%%)" % (self.id, self.state, 100 * self.fraction)


class Binding:
    """A binding on the server: metadata (doc), weights, sidecar, deform."""

    def __init__(self, client, doc):
        self.client = client
        self.doc = doc
        self.id = doc["id"]
        self.method = doc.get("method")
        self.points = doc.get("points")
        self.columns = doc.get("columns")
        self.quality = doc.get("quality")
        self._sidecar = None

    def __repr__(self):
        return "Binding(%r, %s, %s x %s)" % (self.id, self.method, self.points, self.columns)

    @property
    def sidecar(self):
        """The sidecar document (docs/formats.md): the cage as bound
        (vertices, triangles), Green's rest areas and Gram terms, quality."""
        if self._sidecar is None:
            self._sidecar = self.client._json("GET", "/v1/bindings/%s/sidecar" % self.id)
        return self._sidecar

    def weights(self, dtype="f32", part=None, out=None):
        """The weights as a NumPy array (points x columns), read straight
        into the array as they arrive; a dropped connection is resumed with
        Range from the byte reached. `out`: a path to save the .npy to
        instead (returns the path)."""
        q = {"dtype": dtype}
        if part:
            q["part"] = part
        return self.client._download_npy("/v1/bindings/%s/weights" % self.id, q, out)

    def deform(self, cage_positions, dtype="f64"):
        """Deformed mesh positions from the server: (C, 3) gives (N, 3),
        (F, C, 3) frames give (F, N, 3), in one request."""
        body = _arrays.npy_bytes(cage_positions)
        data = self.client._bytes("POST", "/v1/bindings/%s/deform" % self.id,
                                  {"format": "npy", "dtype": dtype}, body,
                                  {"Content-Type": "application/x-npy"})
        return _arrays.npy_load(data)

    def apply(self, weights, deformed_cage):
        """Local deformation with these weights (cagebind.apply)."""
        return _arrays.apply(weights, self.sidecar, deformed_cage)


def _retry_after(headers):
    v = headers.get("Retry-After") if headers else None
    try:
        return float(v) if v is not None else None
    except ValueError:
        return None


def _id(x):
    return x.id if hasattr(x, "id") else str(x)


class Client:
    """A cagebind server at `url` (e.g. "http://127.0.0.1:8080"); `token`
    is sent as "Authorization: Bearer TOKEN" (for a server behind a proxy
    that checks it). `timeout`: seconds per network operation. `cafile`: a
    PEM bundle an https:// server's certificate is checked against (a
    private CA, a self-signed server's own certificate) instead of the
    system's."""

    def __init__(self, url, token=None, timeout=60.0, retries=3, cafile=None):
        u = urllib.parse.urlsplit(url)
        if u.scheme not in ("http", "https") or not u.hostname:
            raise ValueError("cagebind: server URL must be http(s)://HOST[:PORT], got %r" % url)
        self.url = url.rstrip("/")
        self._scheme, self._host, self._port = u.scheme, u.hostname, u.port
        self._base = u.path.rstrip("/")
        self.token = token
        self.timeout = timeout
        self.retries = retries
        self._tls = ssl.create_default_context(cafile=cafile) if u.scheme == "https" else None

    # --- transport -------------------------------------------------------
    def _open(self, method, path, query=None, body=None, headers=None):
        """Sends one request on a new connection; returns the response, whose
        body is not read yet, and the connection (to close)."""
        target = self._base + path
        if query:
            target += "?" + urllib.parse.urlencode(query)
        h = {"User-Agent": USER_AGENT, "Accept-Encoding": "identity"}
        if self.token:
            h["Authorization"] = "Bearer " + self.token
        h.update(headers or {})
        if self._tls is not None:
            conn = http.client.HTTPSConnection(self._host, self._port, timeout=self.timeout,
                                               context=self._tls)
        else:
            conn = http.client.HTTPConnection(self._host, self._port, timeout=self.timeout)
        try:
            conn.request(method, target, body=body, headers=h)
            resp = conn.getresponse()
        except BaseException:
            conn.close()
            raise
        return resp, conn

    def _request(self, method, path, query=None, body=None, headers=None, ok=(200, 201, 202)):
        resp, conn = self._open(method, path, query, body, headers)
        try:
            data = resp.read()
        finally:
            conn.close()
        if resp.status not in ok:
            raise self._error(resp, data, method, path)
        return resp, data

    def _error(self, resp, data, method, path):
        ctype = resp.getheader("Content-Type", "")
        body = data.decode("utf-8", "replace")
        if "json" in ctype:
            try:
                body = json.loads(body)
            except ValueError:
                pass
        return CagebindError(resp.status, body, method, self.url + path)

    def _json(self, method, path, query=None, body=None, want_headers=False, ok=(200, 201, 202)):
        hdrs = {"Accept": "application/json"}
        if body is not None:
            body = json.dumps(body).encode()
            hdrs["Content-Type"] = "application/json"
        resp, data = self._request(method, path, query, body, hdrs, ok)
        doc = json.loads(data) if data else None
        return (doc, resp.headers) if want_headers else doc

    def _bytes(self, method, path, query, body, headers):
        return self._request(method, path, query, body, headers)[1]

    # --- objects ---------------------------------------------------------
    def _upload(self, kind, src, fmt):
        query = {}
        if isinstance(src, (str, os.PathLike)):
            with open(src, "rb") as f:
                body = f.read()
            fmt = fmt or _FORMATS.get(os.path.splitext(str(src))[1].lower())
        elif isinstance(src, (bytes, bytearray, memoryview)):
            body = bytes(src)
        else:
            if isinstance(src, dict):
                v, f = src.get("vertices"), src.get("faces")
            elif isinstance(src, (tuple, list)) and len(src) == 2:
                v, f = src
            else:
                raise TypeError("cagebind: upload a path, bytes, (vertices, faces) "
                                "or {'vertices': ..., 'faces': ...}")
            body, fmt = _arrays.ply_bytes(v, f), "ply"
        if fmt:
            query["format"] = fmt
        resp, data = self._request("POST", "/v1/%s" % kind, query, body,
                                   {"Content-Type": "application/octet-stream"})
        return Upload(json.loads(data), resp.status == 201)

    def upload_mesh(self, path_or_arrays, format=None):
        """Uploads a model: a file path, its bytes (`format` obj|off|ply|stl,
        else sniffed), or arrays `(vertices (N, 3), faces)` sent as a binary
        PLY built in memory. The id is the SHA-256 of the bytes, so the same
        file or the same arrays give the same id."""
        return self._upload("meshes", path_or_arrays, format)

    def upload_cage(self, path_or_arrays, format=None):
        """Uploads a cage, as upload_mesh; a refused cage raises
        CagebindError 422 with the reasons in body["reasons"]."""
        return self._upload("cages", path_or_arrays, format)

    # --- bindings and jobs -----------------------------------------------
    def submit(self, mesh, cage, method="mvc", precision="fp32", **params):
        """Posts a bind; returns the Job, or the Binding when it exists."""
        req = {"mesh": _id(mesh), "cage": _id(cage), "method": method, "precision": precision,
               "params": params}
        doc, hdrs = self._json("POST", "/v1/bindings", body=req, want_headers=True,
                               ok=(202, 303))
        if "state" not in doc:  # 303: {binding, job}
            return self.binding(doc["binding"])
        return Job(self, doc, _retry_after(hdrs))

    def wait(self, job, progress=None, poll_max=None):
        """Follows the job to its end and returns its Binding. progress(job)
        is called after each poll; returning False cancels the job (as does
        KeyboardInterrupt), which raises CagebindError. poll_max caps the
        wait between polls (the server's Retry-After otherwise)."""
        try:
            while True:
                if progress is not None and progress(job) is False:
                    self.cancel(job)
                    raise CagebindError(None, "bind canceled by the progress callback",
                                        "POST", self.url + "/v1/jobs/%s:cancel" % job.id)
                if job.done:
                    break
                time.sleep(job.wait_seconds(poll_max))
                job.refresh()
        except KeyboardInterrupt:
            try:
                self.cancel(job)
            except (CagebindError, OSError):  # finished meanwhile, or unreachable
                pass
            raise
        if job.state != "succeeded":
            err = job.error or {"title": "job " + str(job.state),
                                "detail": "job %s ended %s" % (job.id, job.state)}
            raise CagebindError(err.get("status"), err, "GET", self.url + "/v1/jobs/" + job.id)
        return self.binding(job.binding_id)

    def bind(self, mesh, cage, method="mvc", progress=None, precision="fp32", poll_max=None,
             **params):
        """Binds mesh to cage (ids or Uploads) with `method` (mvc, green,
        harmonic, imvc) and its parameters; follows the job (see wait) and
        returns the Binding."""
        r = self.submit(mesh, cage, method, precision, **params)
        if isinstance(r, Binding):
            return r
        return self.wait(r, progress, poll_max)

    def binding(self, binding_id):
        return Binding(self, self._json("GET", "/v1/bindings/" + _id(binding_id)))

    def job(self, job_id):
        doc, hdrs = self._json("GET", "/v1/jobs/" + _id(job_id), want_headers=True)
        return Job(self, doc, _retry_after(hdrs))

    def jobs(self):
        """Every job the server keeps, oldest first (all pages)."""
        out, query = [], {"limit": 1000}
        while True:
            doc = self._json("GET", "/v1/jobs", query)
            out += [Job(self, j) for j in doc["jobs"]]
            if not doc.get("next") or not doc["jobs"]:
                return out
            query = {"limit": 1000, "after": doc["jobs"][-1]["id"]}

    def cancel(self, job):
        """Cancels a queued (at once) or running (at its next step) job."""
        doc = self._json("POST", "/v1/jobs/%s:cancel" % _id(job))
        if isinstance(job, Job):
            job._set(doc, None)
            return job
        return Job(self, doc)

    # --- downloads -------------------------------------------------------
    def _download_npy(self, path, query, out_path):
        """Reads a .npy download into a NumPy array (or a file), resuming a
        dropped connection with Range / If-Range up to `retries` times."""
        sink = _NpySink(out_path)
        etag = None
        attempts = 0
        try:
            while True:
                hdrs = {}
                if sink.offset:
                    hdrs["Range"] = "bytes=%d-" % sink.offset
                    if etag:
                        hdrs["If-Range"] = etag
                conn = None
                try:
                    resp, conn = self._open("GET", path, query, None, hdrs)
                    if resp.status == 200:
                        sink.restart()
                        etag = resp.getheader("ETag")
                    elif resp.status != 206:
                        raise self._error(resp, resp.read(), "GET", path)
                    elif not resp.getheader("Content-Range", "").startswith(
                            "bytes %d-" % sink.offset):
                        raise CagebindError(206, "weights: the server resumed at %r, not at "
                                            "byte %d" % (resp.getheader("Content-Range"),
                                                         sink.offset), "GET", self.url + path)
                    sink.consume(resp)
                    return sink.result()
                except _TRANSPORT_ERRORS as e:
                    attempts += 1
                    if attempts > self.retries:
                        raise CagebindError(None, "weights: the connection dropped %d times, "
                                            "the last at byte %d (%s)"
                                            % (attempts, sink.offset, type(e).__name__),
                                            "GET", self.url + path) from e
                finally:
                    if conn is not None:
                        conn.close()
        except BaseException:
            sink.abort()
            raise


def _itemsize(descr):
    if not isinstance(descr, str) or descr[1:2] not in ("f", "i", "u") or not descr[2:].isdigit():
        raise CagebindError(None, "weights: unexpected .npy dtype %r" % (descr,))
    return int(descr[2:])


class _NpySink:
    """Receives a .npy in pieces: the header is parsed once, then the data
    is read straight into the destination array (or written to a file)."""

    def __init__(self, path=None):
        self.path = path
        self.offset = 0
        self.head = bytearray()
        self.hlen = None
        self.need = None
        self.array = None
        self.view = None
        self.file = None

    def restart(self):
        self.abort()
        self.__init__(self.path)

    def _header(self):
        h = bytes(self.head)
        if h[:6] != b"\x93NUMPY":
            raise CagebindError(None, "weights: the answer is not a .npy")
        if len(h) < 10:
            return False
        major = h[6]
        n = 10 + int.from_bytes(h[8:10], "little") if major == 1 else None
        if major != 1:
            if len(h) < 12:
                return False
            n = 12 + int.from_bytes(h[8:12], "little")
        if len(h) < n:
            return False
        self.hlen = n
        info = ast.literal_eval(h[(10 if major == 1 else 12) : n].decode("latin1"))
        if self.path is not None:
            self.file = open(self.path + ".part", "wb")
            self.file.write(h[:n])
        else:
            np = _arrays._np()
            order = "F" if info.get("fortran_order") else "C"
            self.array = np.empty(info["shape"], dtype=np.dtype(info["descr"]), order=order)
            self.view = memoryview(self.array.reshape(-1, order="A")).cast("B")
        count = 1
        for d in info["shape"]:
            count *= d
        self.need = n + count * _itemsize(info["descr"])
        rest = h[n:]
        self.head = None
        if len(rest) > (len(self.view) if self.file is None else len(rest)):
            raise CagebindError(None, "weights: more bytes than the .npy header says")
        if self.file is not None:
            self.file.write(rest)
        else:
            self.view[: len(rest)] = rest
        return True

    def consume(self, resp):
        while self._more(resp):
            if self.hlen is None:
                b = resp.read(4096)
                if not b:
                    raise _Dropped()
                self.head += b
                self.offset += len(b)
                if len(self.head) >= 6:
                    self._header()
                continue
            if self.file is not None:
                b = resp.read(min(1 << 20, self.need - self.offset))
                if not b:
                    raise _Dropped()
                self.file.write(b)
                self.offset += len(b)
            else:
                at = self.offset - self.hlen
                n = resp.readinto(self.view[at : at + (1 << 20)])
                if not n:
                    raise _Dropped()
                self.offset += n
        if resp.read(1):
            raise CagebindError(None, "weights: more bytes than the .npy header says")

    def _more(self, resp):
        """Whether bytes are still due (the header's size; until it is known,
        the answer's length)."""
        if self.need is not None:
            return self.offset < self.need
        return resp.length is None or resp.length > 0 or not self.head

    def result(self):
        if self.file is not None:
            self.file.close()
            self.file = None
            os.replace(self.path + ".part", self.path)
            return self.path
        return self.array

    def abort(self):
        if self.file is not None:
            self.file.close()
            self.file = None
            try:
                os.remove(self.path + ".part")
            except OSError:
                pass
