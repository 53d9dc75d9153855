"""The Blender add-on, headless, against a real cagebindd (CPU engine):

    BLENDER_USER_SCRIPTS=$(mktemp -d) blender -b --factory-startup \
        --python-exit-code 1 --python tests/blender/test_addon.py

(tests/blender/run.sh does this). Installs build/cagebind-blender.zip into
the temporary user scripts directory, enables it, starts a daemon on a free
loopback port, binds a sphere to a box cage, moves a cage vertex and checks
the evaluated mesh against W V' (and Green's against the server's deform),
follows and cancels a background bind, bakes an animated cage and unbinds.
Prints TAP-style lines and "blender: N passed, N failed"; exits 1 on a
failure. Environment: CAGEBIND_BUILD (default build/release),
CAGEBIND_ADDON_ZIP (default build/cagebind-blender.zip)."""

import atexit
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
import urllib.request

import bpy
import numpy as np
from mathutils import Vector

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BUILD = os.environ.get("CAGEBIND_BUILD", os.path.join(ROOT, "build", "release"))
ZIP = os.environ.get("CAGEBIND_ADDON_ZIP", os.path.join(ROOT, "build", "cagebind-blender.zip"))

n = failed = 0


def check(what, cond, diag=""):
    global n, failed
    n += 1
    if cond:
        print("ok %d - %s" % (n, what))
    else:
        failed += 1
        print("not ok %d - %s" % (n, what))
        if diag:
            print("# " + str(diag))
    sys.stdout.flush()


def finish():
    print("blender: %d passed, %d failed" % (n - failed, failed))
    sys.stdout.flush()
    sys.exit(1 if failed else 0)


# --- the daemon -----------------------------------------------------------
user_scripts = os.environ.get("BLENDER_USER_SCRIPTS", "")
if not user_scripts or not os.path.isdir(user_scripts) or not os.access(user_scripts, os.W_OK):
    print("blender test: set BLENDER_USER_SCRIPTS to a temporary directory (tests/blender/run.sh)")
    sys.exit(2)
for f in (ZIP, os.path.join(BUILD, "cagebindd")):
    if not os.path.exists(f):
        print("blender test: %s is missing (make blender-addon; make)" % f)
        sys.exit(2)
tmp = tempfile.mkdtemp(prefix="cagebind-blender-")
log = open(os.path.join(tmp, "daemon.log"), "wb")
daemon = subprocess.Popen([os.path.join(BUILD, "cagebindd"), "--listen", "127.0.0.1:0",
                           "--data-dir", os.path.join(tmp, "data"), "--engine", "cpu",
                           "--workers", "1"], stdout=subprocess.PIPE, stderr=log)


def stop():
    daemon.terminate()
    try:
        daemon.wait(10)
    except subprocess.TimeoutExpired:
        daemon.kill()
    shutil.rmtree(tmp, ignore_errors=True)


atexit.register(stop)
line = daemon.stdout.readline().decode()
if not line.startswith("listening on "):
    print("blender test: cagebindd printed no address: %r" % line)
    sys.exit(1)
URL = line.split()[-1]


def http(method, path, body=None, ctype=None):
    req = urllib.request.Request(URL + path, data=body, method=method)
    if ctype:
        req.add_header("Content-Type", ctype)
    with urllib.request.urlopen(req, timeout=60) as r:
        return r.read()


def npy(data):
    return np.load(io.BytesIO(data), allow_pickle=False)


def npy_body(a):
    b = io.BytesIO()
    np.save(b, np.asarray(a, dtype="<f8"))
    return b.getvalue()


# --- the add-on -----------------------------------------------------------
def run():
    bpy.ops.preferences.addon_install(filepath=ZIP)
    installed = os.path.join(user_scripts, "addons", "cagebind_blender", "cagebind", "client.py")
    check("the zip installs the add-on with the client package inside it",
          os.path.exists(installed), installed)
    bpy.ops.preferences.addon_enable(module="cagebind_blender")
    import cagebind_blender.core as core

    check("the add-on is enabled and runs the bundled package",
          "cagebind_blender" in bpy.context.preferences.addons
          and core.cagebind.__name__ == "cagebind_blender.cagebind", core.cagebind.__name__)
    prefs = bpy.context.preferences.addons["cagebind_blender"].preferences
    prefs.server_url = URL

    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    scene = bpy.context.scene

    def sphere(name, loc):
        bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, radius=0.55, location=loc)
        o = bpy.context.object
        o.name = name
        o.rotation_euler = (0.2, 0.0, 0.4)
        return o

    # A cage at another place and scale than the meshes: the add-on binds in the mesh's space.
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(0.1, 0.05, 0.0))
    cage = bpy.context.object
    cage.name = "Cage"
    cage.scale = (1.1, 1.0, 1.05)
    a = sphere("Mvc", (0.15, 0.0, 0.0))
    b = sphere("Green", (0.05, 0.1, 0.0))
    c = sphere("Slow", (0.1, 0.0, 0.05))
    bpy.context.view_layer.update()
    rest = {o.name: np.array([v.co[:] for v in o.data.vertices]) for o in (a, b, c)}
    diag = float(np.linalg.norm(np.ptp(rest["Mvc"], axis=0)))

    def cage_local(obj):
        m = obj.matrix_world.inverted() @ cage.matrix_world
        return np.array([(m @ Vector(v.co))[:] for v in cage.data.vertices])

    def evaluated(obj):
        dg = bpy.context.evaluated_depsgraph_get()
        oe = obj.evaluated_get(dg)
        me = oe.to_mesh()
        p = np.array([v.co[:] for v in me.vertices])
        oe.to_mesh_clear()
        return p

    # Bind through the background task the modal operator polls on its timer.
    a.cagebind.cage = cage
    a.cagebind.method = "mvc"
    task = core.BindTask(a).start()
    seen = set()
    t0 = time.time()
    while not task.poll() and time.time() - t0 < 60:
        seen.add(task.message)
        time.sleep(0.02)
    task.finish()
    check("a background bind ends succeeded and records the binding on the object",
          task.state == "succeeded" and a.cagebind.binding_id.startswith("sha256:"),
          (task.state, task.error))
    check("the panel's quality report is filled in", "reconstruction err" in a.cagebind.quality,
          a.cagebind.quality)
    kb = a.data.shape_keys.key_blocks.get(core.LIVE_KEY) if a.data.shape_keys else None
    check("the deformation goes to a shape key at 1 over the kept basis",
          kb is not None and kb.value == 1.0 and a.data.shape_keys.key_blocks[0].name == "Basis")
    check("the mesh's own positions are untouched",
          np.array_equal(np.array([v.co[:] for v in a.data.vertices]), rest["Mvc"]))
    bpy.context.view_layer.update()
    check("at rest the evaluated mesh is the mesh (to 1e-5 of the diagonal)",
          np.abs(evaluated(a) - rest["Mvc"]).max() <= 1e-5 * diag,
          np.abs(evaluated(a) - rest["Mvc"]).max())

    # Green through the operator as a script calls it (it waits).
    bpy.context.view_layer.objects.active = b
    b.cagebind.cage = cage
    b.cagebind.method = "green"
    r = bpy.ops.cagebind.bind()
    check("bpy.ops.cagebind.bind() binds with Green", r == {"FINISHED"} and b.cagebind.binding_id,
          (r, b.cagebind.error))

    # The panel and the status bar draw, through a layout that checks every property named.
    import cagebind_blender.ui as ui

    class Layout:
        def __init__(self):
            self.props, self.ops, self.labels = [], [], []
            self.enabled = True

        def column(self, **kw):
            return self

        row = column

        def prop(self, data, attr, **kw):
            assert attr in data.bl_rna.properties, attr
            self.props.append(attr)

        def operator(self, idname, **kw):
            mod, name = idname.split(".")
            assert hasattr(getattr(bpy.ops, mod), name), idname
            self.ops.append(idname)

        def label(self, text="", **kw):
            self.labels.append(text)

    class Drawn:
        layout = None

    for obj, want_ops in ((a, ["cagebind.unbind", "cagebind.bake"]), (c, ["cagebind.bind"])):
        bpy.context.view_layer.objects.active = obj
        d = Drawn()
        d.layout = Layout()
        ui.CAGEBIND_PT_panel.draw(d, bpy.context)
        check("the panel of %s draws %s" % (obj.name, ", ".join(want_ops)),
              d.layout.ops == want_ops and "cage" in d.layout.props and "method" in d.layout.props
              and (obj != a or any("reconstruction err" in t for t in d.layout.labels)),
              (d.layout.ops, d.layout.props, d.layout.labels))
    ui._running["Slow"] = type("T", (), {"message": "solve 40%"})()
    d = Drawn()
    d.layout = Layout()
    ui.draw_status(d, bpy.context)
    ui._running.clear()
    check("the status bar draws a running bind's progress",
          d.layout.props == ["progress"] and d.layout.labels == ["cagebind Slow:"], d.layout.props)

    # Move a cage vertex: the handler deforms both meshes.
    cage.data.vertices[6].co = Vector(cage.data.vertices[6].co) + Vector((0.35, 0.25, -0.2))
    cage.data.vertices[1].co = Vector(cage.data.vertices[1].co) * 1.2
    cage.data.update()
    bpy.context.view_layer.update()
    bpy.context.view_layer.update()
    W = npy(http("GET", "/v1/bindings/%s/weights?dtype=f32" % a.cagebind.binding_id))
    Vp = cage_local(a)
    want = W.astype(np.float64) @ Vp
    got = evaluated(a)
    err = np.abs(got - want).max()
    print("# mvc: %d points, %d cage vertices, max |P - W V'| = %.3g (diag %.3g)"
          % (len(got), len(Vp), err, diag))
    check("after a cage vertex moved the evaluated mesh is W V' (to 1e-5 of the diagonal)",
          err <= 1e-5 * diag and np.abs(got - rest["Mvc"]).max() > 1e-2, err)
    server = npy(http("POST", "/v1/bindings/%s/deform?format=npy" % b.cagebind.binding_id,
                      npy_body(cage_local(b)), "application/x-npy"))
    errg = np.abs(evaluated(b) - server).max()
    print("# green: max |P - server deform| = %.3g" % errg)
    check("Green's live deformation equals the server's (stretch included) to 1e-5 diag",
          errg <= 1e-5 * diag, errg)
    check("the live key follows, the basis keeps the rest positions",
          np.array_equal(np.array([k.co[:] for k in a.data.shape_keys.key_blocks[0].data]),
                         rest["Mvc"]))

    # After a file is opened the weights are fetched again, in the background.
    core._cache.clear()
    core._last.clear()
    check("without cached weights the handler does not wait for them",
          core.update_object(a) is False and a.cagebind.binding_id in core._fetching)
    t0 = time.time()
    while a.cagebind.binding_id not in core._cache and time.time() - t0 < 30:
        time.sleep(0.02)
    core._tag_all()  # what the timer the fetch registers runs on the main thread
    bpy.context.view_layer.update()
    bpy.context.view_layer.update()
    check("once fetched, the weights deform the mesh again",
          np.abs(evaluated(a) - want).max() <= 1e-5 * diag, np.abs(evaluated(a) - want).max())
    # Binding again at the cage's new pose makes that pose the rest.
    bpy.context.view_layer.objects.active = b
    old = b.cagebind.binding_id
    r = bpy.ops.cagebind.bind("INVOKE_DEFAULT")
    bpy.context.view_layer.update()
    check("the Bind button without a window (blender -b) waits; a rebind rests at the new pose",
          r == {"FINISHED"} and b.cagebind.binding_id not in ("", old)
          and np.abs(evaluated(b) - rest["Green"]).max() <= 1e-5 * diag, r)

    # Moving the cage object moves the bound mesh with it.
    cage.location.z += 0.3
    bpy.context.view_layer.update()
    bpy.context.view_layer.update()
    check("moving the cage object deforms the mesh (cage taken in the mesh's space)",
          np.abs(evaluated(a) - W.astype(np.float64) @ cage_local(a)).max() <= 1e-5 * diag)
    cage.location.z -= 0.3

    # A long bind canceled from the task (what Esc does in the modal operator).
    c.cagebind.cage = cage
    c.cagebind.method = "harmonic"
    c.cagebind.resolution = 256
    c.cagebind.solver = "jacobi"
    slow = core.BindTask(c).start()
    t0 = time.time()
    while slow.state not in ("running",) and not slow.poll() and time.time() - t0 < 30:
        time.sleep(0.02)
    slow.cancel()
    slow.wait(60)
    slow.finish()
    check("a canceled bind ends canceled and leaves the object unbound",
          slow.state == "canceled" and not c.cagebind.binding_id, (slow.state, slow.error))
    # The modal operator's own code, driven by timer and Esc events as Blender's event
    # loop would (blender -b has none): progress in the status bar, Esc cancels.
    calls = []
    wm = type("WM", (), {"progress_update": lambda s, v: calls.append(("progress", v)),
                         "progress_end": lambda s: calls.append(("end",)),
                         "event_timer_remove": lambda s, t: calls.append(("timer_removed",))})()
    ws = type("WS", (), {"status_text_set": lambda s, t: calls.append(("status", t))})()
    ctx = type("Ctx", (), {"window_manager": wm, "workspace": ws, "screen": None})()
    op = type("Op", (), {})()
    op.report = lambda kind, msg: calls.append(("report", sorted(kind)[0], msg))
    op._end = lambda context, task: ui.CAGEBIND_OT_bind._end(op, context, task)
    op._task, op._timer = core.BindTask(c).start(), object()
    ev = lambda t: type("Ev", (), {"type": t})()  # noqa: E731
    results = [ui.CAGEBIND_OT_bind.modal(op, ctx, ev("MOUSEMOVE"))]
    t0 = time.time()
    while op._task.state != "running" and time.time() - t0 < 30:
        results.append(ui.CAGEBIND_OT_bind.modal(op, ctx, ev("TIMER")))
        time.sleep(0.05)
    results.append(ui.CAGEBIND_OT_bind.modal(op, ctx, ev("ESC")))
    while results[-1] == {"PASS_THROUGH"} and time.time() - t0 < 60:
        time.sleep(0.05)
        results.append(ui.CAGEBIND_OT_bind.modal(op, ctx, ev("TIMER")))
    status = [x[1] for x in calls if x[0] == "status"]
    check("the modal bind shows its stage in the status bar and Esc cancels it",
          results[-1] == {"CANCELLED"} and op._task.state == "canceled"
          and any(t and "Esc cancels" in t for t in status) and status[-1] is None
          and ("timer_removed",) in calls and ("end",) in calls
          and calls[-1][:2] == ("report", "WARNING") and not c.cagebind.binding_id,
          (results[-3:], op._task.state, calls[-4:]))

    t0 = time.time()  # a running job stops at its next step
    while time.time() - t0 < 20:
        jobs = json.loads(http("GET", "/v1/jobs"))["jobs"]
        if not any(j["state"] in ("queued", "running") for j in jobs):
            break
        time.sleep(0.1)
    # (the second bind may have found the first job still stopping and followed it)
    slow_jobs = [j["state"] for j in jobs if j["method"] == "harmonic"]
    check("the server canceled the job", slow_jobs and set(slow_jobs) == {"canceled"},
          [j["state"] for j in jobs])

    # Bake: the cage object animated over 3 frames, one deform request.
    bpy.context.view_layer.update()
    for f, z in ((1, 0.0), (2, 0.2), (3, -0.15)):
        cage.location.z = 0.0 + z
        cage.keyframe_insert("location", frame=f)
    scene.frame_start, scene.frame_end = 1, 3
    bpy.context.view_layer.objects.active = a
    r = bpy.ops.cagebind.bake()
    keys = [k.name for k in a.data.shape_keys.key_blocks]
    check("bake writes one shape key per frame", r == {"FINISHED"} and
          [k for k in keys if k.startswith(core.BAKE_PREFIX)] ==
          ["cagebind_f0001", "cagebind_f0002", "cagebind_f0003"], keys)
    scene.frame_set(2)
    want2 = W.astype(np.float64) @ cage_local(a)
    got2 = evaluated(a)
    check("at frame 2 the evaluated mesh is the baked frame, W V'(2)",
          np.abs(got2 - want2).max() <= 1e-5 * diag, np.abs(got2 - want2).max())
    scene.frame_set(3)
    check("at frame 3 too", np.abs(evaluated(a) - W.astype(np.float64) @ cage_local(a)).max()
          <= 1e-5 * diag)

    bpy.ops.cagebind.unbind()
    bpy.context.view_layer.update()
    check("unbind removes the keys and gives the mesh back as it was",
          a.data.shape_keys is None and not a.cagebind.binding_id
          and np.array_equal(evaluated(a), rest["Mvc"]))

    # The README's snippet, on objects of its names.
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    code = text.split("\n## From Blender\n", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    c.name, cage.name = "Sphere", "Cube"
    c.cagebind.method = "mvc"
    exec(compile(code, "README.md", "exec"), {})
    bpy.context.view_layer.update()
    keys = [k.name for k in c.data.shape_keys.key_blocks] if c.data.shape_keys else []
    check("the README's Blender snippet binds with Green and bakes",
          c.cagebind.binding_id and c.cagebind.method == "green" and "cagebind_f0003" in keys,
          keys)

    bpy.ops.preferences.addon_disable(module="cagebind_blender")
    check("disabling the add-on removes its handlers and properties",
          core.on_depsgraph_update not in bpy.app.handlers.depsgraph_update_post
          and not hasattr(bpy.types.Object, "cagebind"))


try:
    run()
except Exception:
    traceback.print_exc()
    check("the test ran to its end", False)
finish()
