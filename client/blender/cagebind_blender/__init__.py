"""cagebind for Blender: bind a mesh to a cage object through a cagebind
server, deform it live while the cage is edited, bake the cage's animation
into shape keys."""

bl_info = {
    "name": "cagebind",
    "author": "cagebind",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Properties > Object Data > cagebind",
    "description": "Cage deformation (MVC, Green, harmonic, interior MVC) computed by a cagebind server",
    "category": "Animation",
}

from . import ui  # noqa: E402


def register():
    ui.register()


def unregister():
    ui.unregister()
