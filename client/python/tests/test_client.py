"""The Python client against a real cagebindd (CPU engine)."""

import os
import ssl
import subprocess
import time

import numpy as np
import pytest

import cagebind
from conftest import BUILD, ROOT, CuttingProxy, cube_cage, posed_cage, start_daemon

METHODS = {"mvc": {}, "green": {}, "harmonic": {"resolution": 16}, "imvc": {}}
CLI_FLAGS = {"harmonic": ["--resolution", "16"]}


def diag(p):
    return float(np.linalg.norm(p.max(0) - p.min(0)))


@pytest.fixture(scope="module")
def bindings(client, uploads):
    mesh, cage = uploads
    return {m: client.bind(mesh, cage, method=m, poll_max=0.2, **p) for m, p in METHODS.items()}


def test_uploading_a_file_and_the_same_arrays_twice_gives_one_id_each(client, files):
    a = client.upload_mesh(files["mesh"])
    assert a.id.startswith("sha256:") and a.summary["vertices"] == len(files["mesh_v"])
    assert client.upload_mesh(files["mesh"]).id == a.id
    arr = client.upload_mesh((files["mesh_v"], files["mesh_f"]))
    again = client.upload_mesh({"vertices": files["mesh_v"].astype(np.float32).astype(float),
                                "faces": files["mesh_f"].tolist()})
    assert arr.summary["format"] == "ply" and arr.summary["vertices"] == len(files["mesh_v"])
    assert arr.summary["triangles"] == len(files["mesh_f"])
    assert client.upload_mesh((files["mesh_v"], files["mesh_f"])).id == arr.id
    # float32 positions change the bytes; the geometry of the OBJ and the PLY is the same.
    assert again.id != arr.id
    assert arr.summary["geometry"] == a.summary["geometry"]


def test_a_cage_uploaded_from_arrays_keeps_its_quads_and_gets_a_report(client, files):
    c = client.upload_cage((files["cage_v"], files["cage_f"]))
    assert c.summary["vertices"] == 8 and c.summary["triangles"] == 12
    assert c.summary["report"]["closed"] is True
    assert c.summary["geometry"] == client.upload_cage(files["cage"]).summary["geometry"]


def test_a_polygon_of_300_corners_uploads_as_one_face(client):
    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    disc = np.stack([0.5 * np.cos(t), 0.5 * np.sin(t), 0 * t], axis=1)
    for faces in ([list(range(300))], np.arange(300)[None]):
        up = client.upload_mesh((disc, faces))
        assert up.summary["vertices"] == 300 and up.summary["triangles"] == 298


def test_ply_bytes_refuses_bad_arrays_before_sending():
    with pytest.raises(ValueError, match=r"vertices: expected shape \(N, 3\)"):
        cagebind.ply_bytes(np.zeros((4, 2)), [[0, 1, 2]])
    with pytest.raises(ValueError, match="outside 0..3"):
        cagebind.ply_bytes(np.zeros((4, 3)), [[0, 1, 4]])
    with pytest.raises(ValueError, match="2 corners"):
        cagebind.ply_bytes(np.zeros((4, 3)), [[0, 1, 2], [0, 1]])
    with pytest.raises(ValueError, match="not finite"):
        cagebind.ply_bytes(np.full((4, 3), np.nan), [[0, 1, 2]])


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_binds_and_its_weights_are_a_partition_of_unity(bindings, files, method):
    b = bindings[method]
    w = b.weights()
    assert w.dtype == np.float32 and w.shape == (len(files["mesh_v"]), b.columns)
    phi = w[:, :8].astype(float)
    assert np.abs(phi.sum(1) - 1).max() < 1e-5
    if method in ("mvc", "imvc"):  # linear precision: they reproduce the rest points
        assert np.abs(phi @ files["cage_v"] - files["mesh_v"]).max() < 1e-5
    assert b.sidecar["method"] == method and b.sidecar["binding"] == b.id


@pytest.mark.parametrize("method", list(METHODS))
def test_the_weights_equal_those_the_command_line_writes(bindings, files, method, tmp_path):
    out = tmp_path / "w.npy"
    cmd = [os.path.join(BUILD, "cagebind"), "bind", files["mesh"], files["cage"], "--method",
           method, "--engine", "cpu", "--dtype", "f32", "-q", "-o", str(out)] + \
        CLI_FLAGS.get(method, [])
    subprocess.run(cmd, check=True)
    cli = np.load(out)
    w = bindings[method].weights()
    assert cli.shape == w.shape and cli.dtype == w.dtype
    assert np.array_equal(cli, w)
    saved = bindings[method].weights(out=str(tmp_path / "dl.npy"))
    assert np.array_equal(np.load(saved), cli)
    assert not os.path.exists(saved + ".part")


@pytest.mark.parametrize("method", ["mvc", "green", "harmonic", "imvc"])
def test_local_apply_equals_the_servers_deform_to_1e6_of_the_diagonal(bindings, files, method):
    b = bindings[method]
    w = b.weights(dtype="f32")
    frames = posed_cage(files["cage_v"], frames=3)
    server = b.deform(frames)
    local = cagebind.apply(w, b.sidecar, frames)
    assert server.shape == local.shape == (3, len(files["mesh_v"]), 3)
    tol = 1e-6 * diag(server.reshape(-1, 3))
    assert np.abs(local - server).max() <= tol, np.abs(local - server).max()
    one = b.deform(frames[1])
    assert one.shape == (len(files["mesh_v"]), 3) and np.abs(one - server[1]).max() <= tol
    assert np.abs(b.apply(w, frames[1]) - one).max() <= tol


def test_greens_stretch_matters_a_stretched_cage_moves_the_points(bindings, files):
    b = bindings["green"]
    w = b.weights()
    v = posed_cage(files["cage_v"])
    sc = b.sidecar
    tris = np.array(sc["cage"]["triangles"])
    s = cagebind.green_stretch(np.array(sc["cage"]["vertices"]), v, tris)
    assert np.abs(s - 1).max() > 0.05
    # The rest pose reproduces the mesh with s = 1; a rigid motion keeps s = 1.
    rot = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    s_rigid = cagebind.green_stretch(np.array(sc["cage"]["vertices"]), files["cage_v"] @ rot.T,
                                     tris)
    assert np.abs(s_rigid - 1).max() < 1e-12
    unstretched = w[:, :8].astype(float) @ v + w[:, 8:].astype(float) @ cagebind.face_normals(v, tris)
    server = b.deform(v)
    assert np.abs(unstretched - server).max() > 1e-3
    rest = cagebind.apply(w, sc, files["cage_v"])
    assert np.abs(rest - files["mesh_v"]).max() < 1e-5


@pytest.mark.parametrize("method", ["mvc", "green"])
def test_apply_as_displacement_adds_w_times_the_cage_motion_to_the_rest_points(bindings, files,
                                                                              method):
    b = bindings[method]
    w = b.weights(dtype="f64")
    frames = posed_cage(files["cage_v"], frames=2)
    d = cagebind.apply(w, b.sidecar, frames, displacement=True, rest_points=files["mesh_v"])
    # Both reproduce the rest points at rest (fp32 weights: to about 1e-7), so they agree.
    assert np.abs(d - cagebind.apply(w, b.sidecar, frames)).max() < 1e-6
    rest = cagebind.apply(w, b.sidecar, files["cage_v"], displacement=True,
                          rest_points=files["mesh_v"])
    assert np.array_equal(rest, files["mesh_v"])
    with pytest.raises(ValueError, match="needs rest_points"):
        cagebind.apply(w, b.sidecar, frames, displacement=True)


def test_apply_refuses_a_cage_of_the_wrong_size(bindings):
    b = bindings["mvc"]
    with pytest.raises(ValueError, match=r"expected shape \(8, 3\)"):
        cagebind.apply(b.weights(), b.sidecar, np.zeros((7, 3)))


def test_the_progress_callback_sees_the_job_until_it_succeeds(client, uploads):
    mesh, cage = uploads
    seen = []
    b = client.bind(mesh, cage, method="harmonic", resolution=24, poll_max=0.05,
                    progress=lambda j: seen.append((j.state, j.fraction)))
    assert seen and seen[-1][0] == "succeeded" and seen[-1][1] == 1.0
    assert all(0 <= f <= 1 for _, f in seen)
    assert b.method == "harmonic" and b.doc["params"]["resolution"] == 24
    # The same bind again is the same binding (303), with no job to follow.
    seen.clear()
    again = client.bind(mesh, cage, method="harmonic", resolution=24, progress=seen.append)
    assert again.id == b.id and seen == []


def test_a_callback_returning_false_cancels_the_job_on_the_server(client, files, uploads):
    # A harmonic bind that runs for a while: a fine grid and a tight tolerance.
    mesh, cage = uploads
    calls = []

    def stop(job):
        calls.append(job.state)
        return len(calls) < 2

    with pytest.raises(cagebind.CagebindError, match="canceled"):
        client.bind(mesh, cage, method="harmonic", resolution=200, tolerance=1e-12,
                    solver="jacobi", poll_max=0.05, progress=stop)
    jobs = [j for j in client.jobs() if j.doc["params"].get("resolution") == 200]
    assert len(jobs) == 1
    j = jobs[0]
    for _ in range(100):
        if j.refresh().done:
            break
        time.sleep(0.1)
    assert j.state == "canceled"
    with pytest.raises(cagebind.CagebindError) as e:  # it left no binding
        client.binding(j.binding_id)
    assert e.value.status == 404


def test_keyboard_interrupt_while_waiting_cancels_the_job(client, uploads):
    mesh, cage = uploads
    job = client.submit(mesh, cage, method="harmonic", resolution=192, tolerance=1e-12,
                        solver="jacobi")
    assert isinstance(job, cagebind.Job)

    def interrupt(j):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        client.wait(job, progress=interrupt)
    assert job.refresh().state in ("canceled",) or job.doc["cancel_requested"]
    assert any(j.id == job.id for j in client.jobs())
    with pytest.raises(cagebind.CagebindError) as e:
        for _ in range(100):
            if job.refresh().done:
                break
            time.sleep(0.1)
        client.cancel(job)  # a finished job: 409
    assert e.value.status == 409 and e.value.type == "urn:cagebind:problem:job-finished"


def test_errors_raise_cagebind_error_with_the_problem_body(client, uploads):
    mesh, cage = uploads
    with pytest.raises(cagebind.CagebindError) as e:
        client.bind(mesh, cage, method="harmonic", resolution=3)
    err = e.value
    assert err.status == 422 and err.type == "urn:cagebind:problem:bad-parameter"
    assert "params.resolution" in err.detail and err.title and err.body["status"] == 422
    assert err.instance == "/v1/bindings"
    with pytest.raises(cagebind.CagebindError) as e:
        client.upload_cage((np.zeros((4, 3)), [[0, 1, 2], [0, 2, 3]]))
    assert e.value.status == 422 and e.value.body.get("reasons")
    with pytest.raises(cagebind.CagebindError) as e:
        client.binding("sha256:" + "0" * 64)
    assert e.value.status == 404 and e.value.body["instance"].startswith("/v1/bindings/")


def test_a_download_cut_once_resumes_with_range_and_gives_the_same_weights(daemon, bindings):
    b = bindings["green"]
    whole = b.weights()
    proxy = CuttingProxy(daemon, "/weights", keep=1000)
    try:
        c = cagebind.Client(proxy.url)
        got = c.binding(b.id).weights()
    finally:
        proxy.close()
    assert np.array_equal(got, whole)
    heads = [h for h in proxy.requests if "/weights" in h.split("\r\n")[0]]
    assert len(heads) == 2, heads
    assert "Range" not in heads[0]
    # The client had the first 1000 bytes: it asks for the rest, if the file is the same.
    assert "\r\nRange: bytes=1000-\r\n" in heads[1] and "\r\nIf-Range: " in heads[1]


def test_a_download_cut_every_time_gives_up_after_the_retries_with_an_error(daemon, bindings,
                                                                          tmp_path):
    b = bindings["mvc"]
    dest = str(tmp_path / "w.npy")
    proxy = CuttingProxy(daemon, "/weights", keep=100, cuts=10)
    try:
        c = cagebind.Client(proxy.url, retries=2)
        with pytest.raises(cagebind.CagebindError, match="dropped 3 times, the last at byte 300"):
            c.binding(b.id).weights()
        with pytest.raises(cagebind.CagebindError, match="dropped 3 times"):
            c.binding(b.id).weights(out=dest)
    finally:
        proxy.close()
    assert not os.path.exists(dest + ".part") and not os.path.exists(dest)


def test_a_token_is_sent_as_a_bearer_authorization(daemon, bindings):
    proxy = CuttingProxy(daemon, "never", keep=0)
    try:
        cagebind.Client(proxy.url, token="s3cret").binding(bindings["mvc"].id)
    finally:
        proxy.close()
    assert "Authorization: Bearer s3cret" in proxy.requests[0]


def test_a_daemon_with_tokens_serves_the_client_with_its_token_only(tmp_path, files):
    from conftest import start_daemon
    tokens = str(tmp_path / "tokens")
    tok = subprocess.run([os.path.join(BUILD, "cagebindd"), "token", "add", "--tokens", tokens,
                          "anna"], check=True, capture_output=True, text=True).stdout.strip()
    p, url = start_daemon(tmp_path / "data", "--workers", "1", "--tokens", tokens)
    try:
        with pytest.raises(cagebind.CagebindError) as e:
            cagebind.Client(url).upload_cage(files["cage"])
        assert e.value.status == 401
        assert cagebind.Client(url, token=tok).upload_cage(files["cage"]).id.startswith("sha256:")
    finally:
        p.terminate()
        p.wait(10)


def test_an_https_server_is_trusted_through_cafile(tmp_path):
    key, cert = tmp_path / "key.pem", tmp_path / "cert.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
                    "ec_paramgen_curve:prime256v1", "-nodes", "-keyout", str(key), "-out",
                    str(cert), "-days", "2", "-subj", "/CN=localhost", "-addext",
                    "subjectAltName=IP:127.0.0.1"], check=True, capture_output=True)
    p, url = start_daemon(tmp_path / "data", "--workers", "1", "--tls-cert", str(cert),
                          "--tls-key", str(key))
    try:
        assert url.startswith("https://127.0.0.1:")
        c = cagebind.Client(url, cafile=str(cert))
        v, f = cube_cage()
        assert c.upload_cage((v, f)).created
        assert isinstance(c.jobs(), list)
        with pytest.raises(ssl.SSLCertVerificationError):
            cagebind.Client(url, retries=0).jobs()
    finally:
        p.terminate()
        p.wait(10)


@pytest.mark.skipif(os.environ.get("CAGEBIND_TEST_INSTALLED") != "1",
                    reason="run from the source tree")
def test_the_package_under_test_is_the_pip_installed_one():
    assert "site-packages" in cagebind.__file__, cagebind.__file__


def test_the_readme_snippet_runs_against_the_daemon(daemon, files, tmp_path, monkeypatch, capsys):
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    section = text.split("\n## From Python\n", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert "cagebind.apply(" in code and "http://127.0.0.1:8080" in code
    for name in ("mesh", "cage"):
        (tmp_path / ("model.obj" if name == "mesh" else "cage.obj")).write_bytes(
            open(files[name], "rb").read())
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace("http://127.0.0.1:8080", daemon), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "422 urn:cagebind:problem:bad-parameter" in out and "job-" in out
