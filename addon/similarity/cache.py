"""The SAMPLE dual space cached per object (thesis 4.1, "Establishing the Dual Space").

Where the space lives:

* in memory: a small LRU keyed by the mesh hash (``core.sample.dual_space.mesh_hash`` of the base
  mesh's vertex positions and loop triangles), so a renamed object, an undo that restores the
  geometry or a second object sharing the mesh all find it again;
* on disk: a sidecar ``.npz`` (``DualSpace.save``) in the folder ``<blend name>.volsample/`` next to
  the .blend, written by a ``save_pre`` handler when the file is saved; the object's
  ``volsample_similarity`` properties (saved with the .blend) hold the hash, the parameters and the
  sidecar path relative to the .blend, so reopening the file finds it.  (A sidecar, not packed data:
  the heightmaps alone are 1 KiB per vertex, 100 MiB for a 100K-vertex mesh, too much for a text
  datablock or an ID property.)

Stale detection: the object remembers the hash it was built for; when the current base mesh hashes
differently the space is stale (it is never used for a changed mesh: ``DualSpace.load`` checks the
hash too).
"""
from __future__ import annotations

import os
from collections import OrderedDict


import bpy
from bpy.app.handlers import persistent

from .. import bridge
from ..utils import register_classes, unregister_classes

#: Dual spaces kept in memory (each can be ~100 MiB for a 100K-vertex mesh).
MEMORY_LIMIT = 4
_memory: "OrderedDict[str, object]" = OrderedDict()


class VOLSAMPLE_PG_similarity(bpy.types.PropertyGroup):
    """What the .blend remembers about an object's dual space (the arrays live in the sidecar)."""

    mesh_hash: bpy.props.StringProperty(name="Mesh Hash", default="")
    sidecar: bpy.props.StringProperty(name="Sidecar", default="", description="The dual space file, relative to the .blend")
    radius: bpy.props.FloatProperty(name="Region Size", default=0.025)
    grid: bpy.props.IntProperty(name="Grid", default=16)
    order: bpy.props.IntProperty(name="Order", default=8)
    n_vertices: bpy.props.IntProperty(name="Vertices", default=0)
    build_seconds: bpy.props.FloatProperty(name="Build Time", default=0.0)
    # last hash check, for the panel (drawing must not hash a 100K-vertex mesh on every redraw)
    checked_hash: bpy.props.StringProperty(name="Checked Hash", default="", options={"SKIP_SAVE"})


# ---------------------------------------------------------------------- the base mesh
class MeshState:
    """The base mesh (no modifiers, edit-mode changes flushed) as arrays, with its hash."""

    def __init__(self, obj: bpy.types.Object, mesh: bpy.types.Mesh | None = None):
        from ...core.sample.dual_space import mesh_hash

        if obj is None or obj.type != "MESH":
            raise ValueError("the active object is not a mesh")
        if mesh is None:
            if obj.mode == "EDIT":
                obj.update_from_editmode()
            mesh = obj.data
        self.object = obj
        self.mesh = mesh
        self.vertices = bridge.mesh_vertices(mesh)
        self.triangles = bridge.mesh_triangles(mesh)
        self.hash = mesh_hash(self.vertices, self.triangles)

    def hash_with(self, vertices) -> str:
        """The hash of these positions with the current topology (e.g. an Edit Begin snapshot)."""
        from ...core.sample.dual_space import mesh_hash

        return mesh_hash(vertices, self.triangles)


# ---------------------------------------------------------------------- lookup / store
def space_key(digest: str, radius: float, grid: int, order: int) -> str:
    """Cache key of a dual space: the mesh hash and the build settings (a rebuild of the same mesh
    with another region size, grid or order is another space)."""
    return f"{digest}-r{float(radius):.6g}-g{int(grid)}-o{int(order)}"


def _key_of(space) -> str:
    return space_key(space.mesh_hash, space.radius, space.grid, space.order)


def _props_key(props, digest: str | None = None) -> str:
    return space_key(digest or props.mesh_hash, props.radius, props.grid, props.order)


def _remember(space) -> None:
    key = _key_of(space)
    _memory[key] = space
    _memory.move_to_end(key)
    while len(_memory) > MEMORY_LIMIT:
        _memory.popitem(last=False)


def sidecar_path(obj) -> str:
    """Absolute path of the object's sidecar file ('' if none recorded)."""
    rel = obj.volsample_similarity.sidecar
    return bpy.path.abspath(rel) if rel else ""


def lookup(obj, digest: str):
    """The dual space built for the mesh with hash ``digest`` with the object's recorded build
    settings: memory first, then the object's sidecar (validated against the hash and the
    settings).  None if there is none for this geometry."""
    props = obj.volsample_similarity
    key = _props_key(props, digest)
    space = _memory.get(key)
    if space is not None:
        _memory.move_to_end(key)
        return space
    if props.mesh_hash != digest:
        return None
    path = sidecar_path(obj)
    if not path or not os.path.isfile(path):
        return None
    from ...core.sample.dual_space import DualSpace

    space = DualSpace.load(path)
    if _key_of(space) != key:
        return None
    _remember(space)
    return space


def store(obj, space, build_seconds: float = 0.0) -> None:
    """Record a freshly built space for ``obj`` (memory now, sidecar on the next save)."""
    _remember(space)
    props = obj.volsample_similarity
    props.mesh_hash = space.mesh_hash
    props.checked_hash = space.mesh_hash
    props.radius = space.radius
    props.grid = space.grid
    props.order = space.order
    props.n_vertices = len(space.vertex_map)
    props.build_seconds = float(build_seconds)
    if bpy.data.filepath:
        write_sidecar(obj, bpy.data.filepath)


def forget(obj=None) -> None:
    """Drop the memory cache (all, or the object's entry); the object keeps its sidecar record."""
    if obj is None:
        _memory.clear()
    else:
        _memory.pop(_props_key(obj.volsample_similarity), None)


def status(obj) -> str:
    """'none', 'ready' (last check matched), 'unchecked' or 'stale' (cheap: no hashing)."""
    props = obj.volsample_similarity
    if not props.mesh_hash:
        return "none"
    if props.n_vertices != len(obj.data.vertices):
        return "stale"
    if not props.checked_hash:
        return "unchecked"
    return "ready" if props.checked_hash == props.mesh_hash else "stale"


def check(obj, state: MeshState | None = None) -> str:
    """Hash the mesh now, remember the result for the panel, return ``status``."""
    state = state or MeshState(obj)
    obj.volsample_similarity.checked_hash = state.hash
    return status(obj)


# ---------------------------------------------------------------------- sidecar files
def sidecar_folder(blend_path: str) -> str:
    stem = os.path.splitext(os.path.basename(blend_path))[0]
    return os.path.join(os.path.dirname(os.path.abspath(blend_path)), stem + ".volsample")


def write_sidecar(obj, blend_path: str) -> str | None:
    """Write the object's in-memory space beside ``blend_path``; record its relative path."""
    props = obj.volsample_similarity
    space = _memory.get(_props_key(props))
    if space is None:
        # not in memory: keep an existing sidecar if it is where the new .blend will look
        old = sidecar_path(obj)
        if old and os.path.isfile(old):
            folder = sidecar_folder(blend_path)
            if os.path.dirname(os.path.abspath(old)) != folder:
                from ...core.sample.dual_space import DualSpace

                space = DualSpace.load(old)
            else:
                return old
        else:
            return None
    folder = sidecar_folder(blend_path)
    os.makedirs(folder, exist_ok=True)
    settings = f"r{float(props.radius):.6g}_g{int(props.grid)}_o{int(props.order)}"
    path = os.path.join(folder, f"{bpy.path.clean_name(obj.name)}_{props.mesh_hash[:16]}_{settings}.npz")
    if not os.path.isfile(path):
        tmp = path + ".tmp"
        space.save(tmp)
        os.replace(tmp, path)
    props.sidecar = bpy.path.relpath(path, start=os.path.dirname(os.path.abspath(blend_path)))
    return path


@persistent
def _on_save_pre(*args):
    path = args[0] if args and isinstance(args[0], str) and args[0] else bpy.data.filepath
    if not path:
        return
    for obj in bpy.data.objects:
        if obj.type == "MESH" and obj.volsample_similarity.mesh_hash:
            try:
                write_sidecar(obj, path)
            except (OSError, ValueError) as exc:  # never block saving the user's file (nor the
                # other objects' sidecars): a stale/corrupt old sidecar raises ValueError
                print(f"VolSample: could not write the dual space of {obj.name!r}: {exc}")


CLASSES = (VOLSAMPLE_PG_similarity,)


def register():
    register_classes(CLASSES)
    bpy.types.Object.volsample_similarity = bpy.props.PointerProperty(type=VOLSAMPLE_PG_similarity)
    if _on_save_pre not in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.append(_on_save_pre)


def unregister():
    while _on_save_pre in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(_on_save_pre)
    del bpy.types.Object.volsample_similarity
    unregister_classes(CLASSES)
