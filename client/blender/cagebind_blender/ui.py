"""Preferences, per-object settings, operators and the panel."""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)

from . import core


class CAGEBIND_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    server_url: StringProperty(name="Server URL", default="http://127.0.0.1:8080")
    token: StringProperty(name="Token", subtype="PASSWORD",
                          description="Sent as 'Authorization: Bearer TOKEN'; empty sends none")

    def draw(self, context):
        self.layout.prop(self, "server_url")
        self.layout.prop(self, "token")


def _is_cage(self, obj):
    return obj.type == "MESH" and obj != self.id_data


class CagebindObject(bpy.types.PropertyGroup):
    cage: PointerProperty(name="Cage", type=bpy.types.Object, poll=_is_cage,
                          description="A closed mesh around this one")
    method: EnumProperty(name="Method", default="mvc", items=[
        ("mvc", "Mean value", "Mean value coordinates (Ju et al. 2005)"),
        ("green", "Green", "Green coordinates (Lipman et al. 2008): keeps shape under stretch"),
        ("harmonic", "Harmonic", "Harmonic coordinates on a grid (Joshi et al. 2007)"),
        ("imvc", "Interior MVC", "Interior-distance mean value coordinates (Rustamov et al. 2009)"),
    ])
    resolution: IntProperty(name="Resolution", default=64, min=16, max=256,
                            description="Grid cells along the cage's longest side")
    solver: EnumProperty(name="Solver", default="multigrid", items=[
        ("multigrid", "Multigrid", ""), ("cg", "Conjugate gradients", ""), ("jacobi", "Jacobi", "")])
    harmonic_correction: EnumProperty(name="Correction", default="exact", items=[
        ("none", "None", ""), ("exact", "Exact", "Restore linear precision")])
    distance: EnumProperty(name="Distance", default="edges", items=[
        ("edges", "Edges", "Along the cage's edges"), ("surface", "Surface", "Through its faces")])
    imvc_correction: EnumProperty(name="Correction", default="exact", items=[
        ("exact", "Exact", ""), ("thesis", "Thesis", ""), ("none", "None", "")])
    binding_id: StringProperty(name="Binding")
    live: BoolProperty(name="Live", default=False,
                       description="Deform while the cage is edited")
    job_state: StringProperty()
    progress: FloatProperty(min=0, max=1, subtype="FACTOR")
    quality: StringProperty()
    error: StringProperty()


# object name -> its running BindTask, for the status bar's progress.
_running = {}


def draw_status(self, context):
    """Appended to the status bar: a progress bar per running bind."""
    for name, task in list(_running.items()):
        obj = bpy.data.objects.get(name)
        if obj is None:
            continue
        row = self.layout.row(align=True)
        row.label(text="cagebind %s:" % name, icon="MOD_MESHDEFORM")
        row.prop(obj.cagebind, "progress", text=task.message, slider=True)


def _redraw(context):
    for a in context.screen.areas if context.screen else []:
        if a.type in ("STATUSBAR", "PROPERTIES"):
            a.tag_redraw()


class CAGEBIND_OT_bind(bpy.types.Operator):
    """Bind this mesh to its cage on the cagebind server (in the background;
    Esc cancels)"""

    bl_idname = "cagebind.bind"
    bl_label = "Bind"

    _task = None
    _timer = None

    @classmethod
    def poll(cls, context):
        o = context.object
        return o is not None and o.type == "MESH" and o.cagebind.cage is not None

    def _start(self, context):
        try:
            return core.BindTask(context.object, context).start()
        except ValueError as e:
            self.report({"ERROR"}, str(e))
            return None

    def execute(self, context):
        # Scripts (and EXEC_DEFAULT) wait for the bind; the UI uses invoke.
        task = self._start(context)
        if task is None:
            return {"CANCELLED"}
        task.wait()
        return self._end(context, task)

    def invoke(self, context, event):
        if context.window is None:  # no event loop (blender -b): wait instead
            return self.execute(context)
        self._task = self._start(context)
        if self._task is None:
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        context.object.cagebind.job_state = "running"
        context.object.cagebind.progress = 0.0
        _running[self._task.obj_name] = self._task
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        t = self._task
        if event.type == "ESC":
            t.cancel()
        if event.type != "TIMER" and event.type != "ESC":
            return {"PASS_THROUGH"}
        obj = bpy.data.objects.get(t.obj_name)
        if obj is not None:
            obj.cagebind.progress = t.fraction
        context.window_manager.progress_update(round(100 * t.fraction))
        if context.workspace is not None:
            context.workspace.status_text_set("cagebind: %s; Esc cancels" % t.message)
        _redraw(context)
        if not t.poll():
            return {"PASS_THROUGH"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        _running.pop(t.obj_name, None)
        return self._end(context, t)

    def _end(self, context, task):
        task.finish()
        _redraw(context)
        if task.state == "succeeded":
            self.report({"INFO"}, "cagebind: bound (%s)" % task.binding.id[:19])
            return {"FINISHED"}
        self.report({"WARNING"} if task.state == "canceled" else {"ERROR"},
                    "cagebind: bind %s: %s" % (task.state, task.error))
        return {"CANCELLED"}


class CAGEBIND_OT_unbind(bpy.types.Operator):
    """Forget the binding and remove its shape keys (the mesh is as before)"""

    bl_idname = "cagebind.unbind"
    bl_label = "Unbind"

    @classmethod
    def poll(cls, context):
        o = context.object
        return o is not None and o.type == "MESH" and bool(o.cagebind.binding_id)

    def execute(self, context):
        core.unbind(context.object)
        return {"FINISHED"}


class CAGEBIND_OT_bake(bpy.types.Operator):
    """Deform every frame of the scene range in one server request, as one
    shape key per frame keyed on its frame"""

    bl_idname = "cagebind.bake"
    bl_label = "Bake frames"

    frame_start: IntProperty(name="Start", default=-1, description="-1: the scene's start")
    frame_end: IntProperty(name="End", default=-1, description="-1: the scene's end")

    @classmethod
    def poll(cls, context):
        o = context.object
        return (o is not None and o.type == "MESH" and bool(o.cagebind.binding_id)
                and o.cagebind.cage is not None)

    def execute(self, context):
        s = context.scene
        a = self.frame_start if self.frame_start >= 0 else s.frame_start
        b = self.frame_end if self.frame_end >= 0 else s.frame_end
        if b < a:
            self.report({"ERROR"}, "cagebind: frame range %d..%d is empty" % (a, b))
            return {"CANCELLED"}
        try:
            n = core.bake(context.object, context, a, b)
        except (core.cagebind.CagebindError, OSError, ValueError) as e:
            self.report({"ERROR"}, "cagebind: bake: %s" % e)
            return {"CANCELLED"}
        self.report({"INFO"}, "cagebind: baked %d frames" % n)
        return {"FINISHED"}


class CAGEBIND_PT_panel(bpy.types.Panel):
    bl_label = "cagebind"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "data"

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type == "MESH"

    def draw(self, context):
        p = context.object.cagebind
        col = self.layout.column()
        bound = bool(p.binding_id)
        sub = col.column()
        sub.enabled = not bound
        sub.prop(p, "cage")
        sub.prop(p, "method")
        if p.method == "harmonic":
            sub.prop(p, "resolution")
            sub.prop(p, "solver")
            sub.prop(p, "harmonic_correction")
        elif p.method == "imvc":
            sub.prop(p, "distance")
            sub.prop(p, "imvc_correction")
        row = col.row()
        if bound:
            row.operator("cagebind.unbind")
            row.operator("cagebind.bake")
            col.prop(p, "live")
            col.label(text="Binding " + p.binding_id[:23] + "…")
            for part in p.quality.split("; ") if p.quality else []:
                col.label(text=part)
        else:
            row.operator("cagebind.bind")
        if p.job_state == "running":
            col.prop(p, "progress", text="Binding")
        if p.error:
            col.label(text=p.error, icon="ERROR")


classes = (CAGEBIND_AP_preferences, CagebindObject, CAGEBIND_OT_bind, CAGEBIND_OT_unbind,
           CAGEBIND_OT_bake, CAGEBIND_PT_panel)


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Object.cagebind = PointerProperty(type=CagebindObject)
    bpy.app.handlers.depsgraph_update_post.append(core.on_depsgraph_update)
    bpy.app.handlers.load_post.append(core.on_load)
    bpy.types.STATUSBAR_HT_header.append(draw_status)


def unregister():
    bpy.types.STATUSBAR_HT_header.remove(draw_status)
    for h, f in ((bpy.app.handlers.depsgraph_update_post, core.on_depsgraph_update),
                 (bpy.app.handlers.load_post, core.on_load)):
        if f in h:
            h.remove(f)
    del bpy.types.Object.cagebind
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
