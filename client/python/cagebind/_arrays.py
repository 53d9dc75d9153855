"""Array helpers: binary PLY and .npy bodies built in memory, local apply.

NumPy is imported by the functions that need it, so that the HTTP client
works without it.
"""

import io
import struct


def _np():
    try:
        import numpy
    except ImportError as e:  # pragma: no cover - depends on the host
        raise ImportError("cagebind: this function needs NumPy (pip install numpy)") from e
    return numpy


def ply_bytes(vertices, faces=None):
    """A binary little-endian PLY of `vertices` (N, 3) and `faces`.

    `faces` is an (M, k) integer array (triangles, quads), a sequence of
    polygons of any lengths, or None for no faces. Coordinates are written as
    doubles, so float32 and float64 positions keep every bit; the same arrays
    always give the same bytes, hence the same upload id.
    """
    np = _np()
    v = np.ascontiguousarray(vertices, dtype="<f8")
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError("vertices: expected shape (N, 3), got %s" % (v.shape,))
    if not np.all(np.isfinite(v)):
        raise ValueError("vertices: a coordinate is not finite")
    n = v.shape[0]
    polys = []
    if faces is not None:
        try:
            f = np.asarray(faces)
        except ValueError:  # ragged: polygons of several sizes
            f = None
        if f is not None and f.ndim == 2 and f.dtype != object and f.shape[1] <= 255:
            polys = f
        elif f is not None and f.size == 0:
            polys = []
        else:
            polys = [np.asarray(p) for p in faces]
    out = io.BytesIO()
    nf = len(polys)
    # uchar corner counts, uint only when a polygon has more than 255.
    wide = not isinstance(polys, np.ndarray) and any(p.size > 255 for p in polys)
    out.write(
        (
            "ply\nformat binary_little_endian 1.0\ncomment cagebind python client\n"
            "element vertex %d\nproperty double x\nproperty double y\nproperty double z\n"
            "element face %d\nproperty list %s int vertex_indices\nend_header\n"
            % (n, nf, "uint" if wide else "uchar")
        ).encode("ascii")
    )
    out.write(v.tobytes())
    if isinstance(polys, np.ndarray) and nf:
        k = polys.shape[1]
        _check_face(polys, n, k)
        rec = np.empty(nf, dtype=[("k", "u1"), ("i", "<i4", (k,))])
        rec["k"] = k
        rec["i"] = polys
        out.write(rec.tobytes())
    else:
        for p in polys:
            _check_face(p.reshape(1, -1), n, p.size)
            out.write(struct.pack("<I" if wide else "<B", p.size))
            out.write(np.ascontiguousarray(p, dtype="<i4").tobytes())
    return out.getvalue()


def _check_face(f, n, k):
    np = _np()
    if k < 3:
        raise ValueError("faces: a face has %d corners (at least 3)" % k)
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError("faces: expected integer indices, got %s" % f.dtype)
    if f.size and (f.min() < 0 or f.max() >= n):
        raise ValueError("faces: an index is outside 0..%d" % (n - 1))


def npy_bytes(array, dtype="<f8"):
    """The .npy file of `array` as bytes."""
    np = _np()
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array, dtype=dtype), allow_pickle=False)
    return buf.getvalue()


def npy_load(data):
    np = _np()
    return np.load(io.BytesIO(data), allow_pickle=False)


def face_normals(verts, tris):
    """Unit normals of the triangles (0 for a degenerate one), as the engine."""
    np = _np()
    a, b, c = verts[..., tris[:, 0], :], verts[..., tris[:, 1], :], verts[..., tris[:, 2], :]
    n = np.cross(b - a, c - a)
    ln = np.sqrt(np.sum(n * n, axis=-1, keepdims=True))
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def green_stretch(rest, deformed, tris):
    """Per-triangle stretch factor s_j of Lipman, Levin and Cohen-Or 2008,
    eq. (9), computed as the engine does: 1 for a degenerate rest triangle.
    `deformed` may carry leading frame axes."""
    np = _np()

    def dot(x, y):
        return np.sum(x * y, axis=-1)

    u = rest[tris[:, 1]] - rest[tris[:, 0]]
    v = rest[tris[:, 2]] - rest[tris[:, 0]]
    up = deformed[..., tris[:, 1], :] - deformed[..., tris[:, 0], :]
    vp = deformed[..., tris[:, 2], :] - deformed[..., tris[:, 0], :]
    n = np.cross(u, v)
    area = 0.5 * np.sqrt(dot(n, n))
    q = dot(up, up) * dot(v, v) - 2.0 * dot(up, vp) * dot(u, v) + dot(vp, vp) * dot(u, u)
    q = np.maximum(q, 0.0)
    den = np.sqrt(8.0) * area
    return np.where(area > 0, np.sqrt(q) / np.where(area > 0, den, 1.0), 1.0)


def _rows(weights, rhs, out, block=None):
    """out[f] = weights @ rhs[f], in float64 whatever the weights' dtype,
    by blocks of rows (about 4 MB as float64, which stay in cache: 5x
    faster than 64k-row blocks on 200k x 650 float32 weights), so that
    float32 weights are never converted whole."""
    np = _np()
    n, k = weights.shape
    block = block or max(64, (1 << 19) // max(k, 1))
    f = rhs.shape[0]
    b = np.ascontiguousarray(rhs.transpose(1, 0, 2).reshape(k, 3 * f))  # one GEMM for all frames
    for r0 in range(0, n, block):
        w = np.asarray(weights[r0 : r0 + block], dtype=np.float64)
        out[:, r0 : r0 + block, :] = (w @ b).reshape(-1, f, 3).transpose(1, 0, 2)
    return out


def apply(weights, sidecar, deformed_cage, displacement=False, rest_points=None):
    """Deformed points from weights, the binding's sidecar and a deformed cage.

    weights: (N, K) array (a binding's .npy); sidecar: its document (a dict,
    ``Binding.sidecar``); deformed_cage: (C, 3), or (F, C, 3) for F frames,
    in the cage file's vertex order. Returns (N, 3) or (F, N, 3) float64.

    mvc, harmonic, imvc: P' = W V'. green: P' = Phi V' + Psi (s * N'), with
    N' the deformed cage triangles' unit normals and s their stretch factors
    (docs/formats.md, "Deformation"). With displacement=True (and the rest
    points), P' = P + W (X' - X), X the rest right-hand side.
    """
    np = _np()
    cage = sidecar.get("cage") or {}
    try:
        rest = np.asarray(cage["vertices"], dtype=np.float64).reshape(-1, 3)
    except (KeyError, ValueError, TypeError) as e:
        raise ValueError("sidecar: no usable cage.vertices") from e
    method = sidecar.get("method")
    nv = rest.shape[0]
    v = np.asarray(deformed_cage, dtype=np.float64)
    single = v.ndim == 2
    if single:
        v = v[None]
    if v.ndim != 3 or v.shape[1:] != (nv, 3):
        raise ValueError("deformed_cage: expected shape (%d, 3) or (F, %d, 3), got %s"
                         % (nv, nv, np.shape(deformed_cage)))
    if not np.all(np.isfinite(v)):
        raise ValueError("deformed_cage: a coordinate is not finite")
    w = weights
    if displacement and rest_points is None:
        raise ValueError("displacement=True needs rest_points")
    if w.ndim != 2:
        raise ValueError("weights: expected a 2-d array, got shape %s" % (w.shape,))
    if method == "green":
        tris = np.asarray(cage.get("triangles"), dtype=np.int64).reshape(-1, 3)
        k = nv + tris.shape[0]
        s = green_stretch(rest, v, tris)
        rhs = np.concatenate([v, s[..., None] * face_normals(v, tris)], axis=1)
        if displacement:
            rhs = rhs - np.concatenate([rest, face_normals(rest, tris)], axis=0)
    else:
        k = nv
        rhs = v - rest if displacement else v
    if w.shape[1] != k:
        raise ValueError("weights: %d columns, the %s binding's cage needs %d"
                         % (w.shape[1], method, k))
    out = np.empty((v.shape[0], w.shape[0], 3))
    _rows(w, rhs, out)
    if displacement:
        out += np.asarray(rest_points, dtype=np.float64)
    return out[0] if single else out
