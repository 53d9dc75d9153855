"""cagebind: a client of the cagebind service (cage-based deformation
weights) and the local deformation that applies its weights.

    import cagebind
    c = cagebind.Client("http://127.0.0.1:8080")
    b = c.bind(c.upload_mesh("model.obj"), c.upload_cage("cage.obj"), method="green")
    W = b.weights()                       # (points, columns) float32
    P = cagebind.apply(W, b.sidecar, posed_cage_vertices)

Standard library only; the array functions import NumPy when called.
"""

from ._arrays import apply, face_normals, green_stretch, npy_bytes, ply_bytes
from .client import Binding, CagebindError, Client, Job, Upload

__version__ = "0.1.0"
__all__ = ["Client", "Binding", "Job", "Upload", "CagebindError", "apply", "green_stretch",
           "face_normals", "ply_bytes", "npy_bytes"]
