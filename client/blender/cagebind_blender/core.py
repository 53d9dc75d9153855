"""What the add-on does, apart from its UI: arrays out of Blender objects, the
bind running in a background thread, the per-binding weights cache, the live
deformation written into a shape key, and the frame bake.

Spaces: the mesh is bound in its own object space and the cage is expressed in
that space (mesh.matrix_world^-1 @ cage.matrix_world), as the Mesh Deform
modifier does; moving the cage object, or the mesh object away from it,
deforms the mesh."""

import threading

import bpy
import numpy as np

try:  # the package bundled inside the add-on zip (make blender-addon)
    from . import cagebind
except ImportError:  # a development checkout: the package installed with pip
    import cagebind

LIVE_KEY = "cagebind"
BAKE_PREFIX = "cagebind_f"

# binding id -> {"weights": (N, K) array, "sidecar": dict}; weights are
# downloaded once per binding and session.
_cache = {}
# object name -> the cage positions (mesh space) last applied, so that the
# handler's own shape-key write does not deform again.
_last = {}
_fetching = set()


def prefs(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon else None


def client(context=None):
    p = prefs(context)
    url = p.server_url if p else "http://127.0.0.1:8080"
    token = (p.token or None) if p else None
    return cagebind.Client(url, token=token)


def mesh_arrays(obj):
    """The object's own mesh (not evaluated): vertices (N, 3) in object
    space and its polygons (an (M, k) array when all have k corners)."""
    me = obj.data
    v = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.vertices.foreach_get("co", v)
    loops = np.empty(len(me.loops), dtype=np.int64)
    me.loops.foreach_get("vertex_index", loops)
    start = np.empty(len(me.polygons), dtype=np.int64)
    total = np.empty(len(me.polygons), dtype=np.int64)
    me.polygons.foreach_get("loop_start", start)
    me.polygons.foreach_get("loop_total", total)
    if len(total) and np.all(total == total[0]):
        faces = loops[start[:, None] + np.arange(total[0])]
    else:
        faces = [loops[s : s + t] for s, t in zip(start, total)]
    return v.reshape(-1, 3).astype(np.float64), faces


def cage_in_mesh_space(obj, cage, depsgraph=None):
    """The cage's evaluated vertices (its modifiers, shape keys and edit
    mode included) in the mesh object's space, float64 (C, 3)."""
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    ce = cage.evaluated_get(depsgraph)
    me = ce.to_mesh()
    try:
        v = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", v)
    finally:
        ce.to_mesh_clear()
    v = v.reshape(-1, 3).astype(np.float64)
    oe = obj.evaluated_get(depsgraph)
    m = np.array(oe.matrix_world.inverted_safe() @ ce.matrix_world, dtype=np.float64)
    return v @ m[:3, :3].T + m[:3, 3]


class BindTask:
    """One bind in a background thread: upload, submit, follow the job
    (cancellable), download the weights and the sidecar. The main thread
    prepares the arrays and reads state / fraction / message; poll() says
    whether it ended. Blender data is never touched from the thread."""

    def __init__(self, obj, context=None):
        props = obj.cagebind
        if props.cage is None:
            raise ValueError("choose a cage object first")
        if props.cage == obj:
            raise ValueError("the cage must be another object")
        self.obj_name = obj.name
        self.mesh = mesh_arrays(obj)
        self.cage = (cage_in_mesh_space(obj, props.cage), mesh_arrays(props.cage)[1])
        self.method = props.method
        self.params = method_params(props)
        self.client = client(context)
        self.state, self.fraction, self.message = "starting", 0.0, "uploading"
        self.binding = self.error = None
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def cancel(self):
        self._cancel.set()

    def _progress(self, job):
        self.state, self.fraction = job.state, job.fraction
        self.message = "%s %d%%%s" % (job.stage or job.state, round(100 * job.fraction),
                                      " (eta %.0f s)" % job.eta_s if job.eta_s else "")
        return not self._cancel.is_set()

    def _run(self):
        try:
            m = self.client.upload_mesh(self.mesh)
            c = self.client.upload_cage(self.cage)
            self.message = "binding"
            b = self.client.bind(m, c, method=self.method, progress=self._progress, poll_max=0.5,
                                 **self.params)
            self.message = "downloading the weights"
            _cache[b.id] = {"weights": b.weights(dtype="f32"), "sidecar": b.sidecar}
            self.binding = b
            self.state = "succeeded"
        except cagebind.CagebindError as e:
            self.error = str(e.detail or e)
            self.state = "canceled" if self._cancel.is_set() else "failed"
        except Exception as e:  # network errors: reported in the panel
            self.error = "%s: %s" % (type(e).__name__, e)
            self.state = "failed"

    def poll(self):
        """True once the thread has ended (state succeeded, failed, canceled)."""
        return self._thread.ident is not None and not self._thread.is_alive()

    def wait(self, timeout=None):
        self._thread.join(timeout)

    def finish(self):
        """Main thread, after poll(): records the binding on the object and
        deforms it once."""
        obj = bpy.data.objects.get(self.obj_name)
        if obj is None:
            return
        props = obj.cagebind
        props.job_state = self.state
        props.error = self.error or ""
        if self.binding is None:
            return
        b = self.binding
        props.binding_id = b.id
        props.quality = format_quality(b.quality, b.doc)
        props.live = True
        _last.pop(obj.name, None)
        ensure_live_key(obj)
        update_object(obj)


def method_params(props):
    if props.method == "harmonic":
        return {"resolution": props.resolution, "solver": props.solver,
                "correction": props.harmonic_correction}
    if props.method == "imvc":
        return {"distance": props.distance, "correction": props.imvc_correction}
    return {}


def format_quality(q, doc):
    if not q:
        return ""
    parts = ["%s %s" % (doc.get("method"), doc.get("engine") or "")]
    for key, label in (("err_max_rel", "reconstruction err"), ("pou_max", "partition of unity"),
                       ("min_weight", "min weight"), ("outside", "points outside")):
        if q.get(key) is not None:
            v = q[key]
            parts.append("%s %s" % (label, ("%.2g" % v) if isinstance(v, float) else v))
    return "; ".join(parts)


def ensure_live_key(obj):
    """The shape key the deformation is written to (value 1, relative to
    the basis), so that the mesh's own positions stay untouched."""
    me = obj.data
    if me.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    kb = me.shape_keys.key_blocks.get(LIVE_KEY)
    if kb is None:
        kb = obj.shape_key_add(name=LIVE_KEY, from_mix=False)
    kb.slider_min, kb.slider_max = 0.0, 1.0
    kb.value = 1.0
    kb.mute = False
    return kb


def weights_for(binding_id, context=None):
    """The cached weights and sidecar, or None while they are fetched in the
    background (after a file is opened, say)."""
    hit = _cache.get(binding_id)
    if hit is not None or binding_id in _fetching:
        return hit
    _fetching.add(binding_id)
    c = client(context)

    def fetch():
        try:
            b = c.binding(binding_id)
            _cache[binding_id] = {"weights": b.weights(dtype="f32"), "sidecar": b.sidecar}
        except Exception as e:  # shown on the next redraw
            _cache[binding_id] = {"error": str(e)}
        finally:
            _fetching.discard(binding_id)
        # a depsgraph update on the main thread applies them
        bpy.app.timers.register(_tag_all, first_interval=0.0)

    threading.Thread(target=fetch, daemon=True).start()
    return None


def _tag_all():
    for o in bpy.data.objects:
        if o.type == "MESH" and o.cagebind.binding_id:
            _last.pop(o.name, None)
            o.data.update()
    return None


def _set_error(props, msg):
    if props.error != msg:  # a write is an update: only when it changes
        props.error = msg


def update_object(obj, depsgraph=None):
    """Deforms obj with its cage's current positions into the live key;
    returns True when it wrote new positions."""
    props = obj.cagebind
    if not props.binding_id or not props.live or props.cage is None:
        return False
    hit = weights_for(props.binding_id)
    if hit is None:
        return False
    if "error" in hit:
        _set_error(props, hit["error"])
        return False
    w, sc = hit["weights"], hit["sidecar"]
    v = cage_in_mesh_space(obj, props.cage, depsgraph)
    if len(v) != len(sc["cage"]["vertices"]):
        _set_error(props, "the cage has %d vertices; it was bound with %d"
                   % (len(v), len(sc["cage"]["vertices"])))
        return False
    last = _last.get(obj.name)
    if last is not None and last.shape == v.shape and np.array_equal(last, v):
        return False
    _last[obj.name] = v
    if len(obj.data.vertices) != w.shape[0]:
        _set_error(props, "the mesh has %d vertices; it was bound with %d"
                   % (len(obj.data.vertices), w.shape[0]))
        return False
    p = cagebind.apply(w, sc, v)
    kb = ensure_live_key(obj)
    kb.data.foreach_set("co", p.astype(np.float32).ravel())
    obj.data.update()
    _set_error(props, "")
    return True


@bpy.app.handlers.persistent
def on_depsgraph_update(scene, depsgraph):
    for o in scene.objects:
        if o.type == "MESH" and o.cagebind.binding_id and o.cagebind.live:
            try:
                update_object(o, depsgraph)
            except Exception as e:  # never break Blender's update loop
                _set_error(o.cagebind, "live deform: %s" % e)


@bpy.app.handlers.persistent
def on_load(*_):
    _last.clear()


def unbind(obj):
    """Removes the live and baked shape keys (and a basis only they used)
    and forgets the binding; the mesh's own positions were never changed."""
    me = obj.data
    if me.shape_keys is not None:
        for kb in list(me.shape_keys.key_blocks):
            if kb.name == LIVE_KEY or kb.name.startswith(BAKE_PREFIX):
                obj.shape_key_remove(kb)
        keys = me.shape_keys.key_blocks if me.shape_keys else []
        if len(keys) == 1 and keys[0].name == "Basis":
            obj.shape_key_remove(keys[0])
    props = obj.cagebind
    props.binding_id = props.quality = props.error = props.job_state = ""
    props.live = False
    _last.pop(obj.name, None)


def bake(obj, context, frame_start, frame_end):
    """Deforms every frame of the cage's animation in one server request and
    writes one shape key per frame, keyed to 1 on its frame and 0 on its
    neighbours. The live key is muted (the baked keys replace it)."""
    props = obj.cagebind
    scene = context.scene
    keep = scene.frame_current
    frames = list(range(frame_start, frame_end + 1))
    cages = []
    try:
        for f in frames:
            scene.frame_set(f)
            cages.append(cage_in_mesh_space(obj, props.cage, context.evaluated_depsgraph_get()))
    finally:
        scene.frame_set(keep)
    b = client(context).binding(props.binding_id)
    pos = b.deform(np.array(cages), dtype="f32")
    props.live = False
    me = obj.data
    if me.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    live = me.shape_keys.key_blocks.get(LIVE_KEY)
    if live is not None:
        live.mute = True
    for kb in list(me.shape_keys.key_blocks):
        if kb.name.startswith(BAKE_PREFIX):
            obj.shape_key_remove(kb)
    for f, p in zip(frames, pos):
        kb = obj.shape_key_add(name="%s%04d" % (BAKE_PREFIX, f), from_mix=False)
        kb.data.foreach_set("co", np.ascontiguousarray(p, dtype=np.float32).ravel())
        for g, val in ((f - 1, 0.0), (f, 1.0), (f + 1, 0.0)):
            kb.value = val
            kb.keyframe_insert("value", frame=g)
    me.update()
    return len(frames)
