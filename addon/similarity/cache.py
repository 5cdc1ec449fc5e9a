"""The SAMPLE dual space cached per object (thesis 4.1, "Establishing the Dual Space").

Where the space lives:

* in memory: a small LRU keyed by the mesh hash (``core.sample.dual_space.mesh_hash`` of the base
  mesh's vertex positions and loop triangles) and the build settings, so a renamed object, an
  undo that restores the geometry or a second object sharing the mesh all find it again; it is
  released when the add-on is unregistered;
* on disk (``DualSpace.save``), where the add-on preference "Similarity Spaces" says:
  - "Cache Folder" (default): ``<cache directory>/similarity/<hash>_<settings>.npz``, the cache
    directory being the preference "Cache Directory" or, when empty, the extension's user folder
    (``bpy.utils.extension_path_user(package, path="cache")``).  Written right after Build
    Similarity Space (saved or unsaved .blend) and on every save; found again by the mesh hash
    and settings alone (content-addressed), so any .blend on this machine with that geometry
    finds it;
  - "Beside the .blend": ``<blend name>.volsample/<object>_<hash>_<settings>.npz`` next to the
    .blend (travels with the project folder).  Written right after the build when the .blend has
    a path, else when it is first saved, and on every save (Save As writes it beside the new
    file).
  The object's ``volsample_similarity`` properties (saved with the .blend) hold the hash, the
  settings and the file's path (relative to the .blend beside it, absolute in the cache folder).
  A space updated after the add-on's own edits (``common.refresh_space``) is kept in memory and
  written on the next save.  (A file, not packed data: the heightmaps alone are 1 KiB per vertex,
  100 MiB for a 100K-vertex mesh, too much for a text datablock or an ID property.)
* A folder that cannot be written (read-only, a file where the folder should be): the space stays
  in memory for the session, ``store`` returns the reason (Build Similarity Space reports it as a
  warning and succeeds), a save prints one console line per new reason and the Similarity panel
  shows it (``storage_error``); nothing raises into Blender.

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
from ..preferences import cache_directory
from ..utils import preferences as addon_preferences

#: Dual spaces kept in memory (each can be ~100 MiB for a 100K-vertex mesh).
MEMORY_LIMIT = 4
_memory: "OrderedDict[str, object]" = OrderedDict()


class StorageError(Exception):
    """A dual space could not be written: the message names the folder and the reason."""


class VOLSAMPLE_PG_similarity(bpy.types.PropertyGroup):
    """What the .blend remembers about an object's dual space (the arrays live in a file)."""

    mesh_hash: bpy.props.StringProperty(
        name="Mesh Hash", default="",
        description="Hash of the base mesh (positions and triangles) the space was built for")
    sidecar: bpy.props.StringProperty(
        name="Space File", default="",
        description="The dual space file (relative to the .blend beside it, absolute in the "
                    "cache folder)")
    radius: bpy.props.FloatProperty(name="Region Size", default=0.025,
                                    description="Heightmap radius, fraction of the diagonal")
    grid: bpy.props.IntProperty(name="Grid", default=16, description="Heightmap cells per side")
    order: bpy.props.IntProperty(name="Order", default=8, description="Highest Zernike order")
    n_vertices: bpy.props.IntProperty(name="Vertices", default=0,
                                      description="Vertices of the mesh the space was built for")
    build_seconds: bpy.props.FloatProperty(name="Build Time", default=0.0,
                                           description="Seconds the build took")
    # last hash check, for the panel (drawing must not hash a 100K-vertex mesh on every redraw)
    checked_hash: bpy.props.StringProperty(name="Checked Hash", default="", options={"SKIP_SAVE"},
                                           description="Hash of the mesh at the last check")
    storage_error: bpy.props.StringProperty(
        name="Storage Error", default="", options={"SKIP_SAVE"},
        description="Why the space could not be written to disk (kept in memory)")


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
    """Absolute path of the object's recorded space file ('' if none recorded)."""
    rel = obj.volsample_similarity.sidecar
    return bpy.path.abspath(rel) if rel else ""


def _settings(radius, grid, order) -> str:
    return f"r{float(radius):.6g}_g{int(grid)}_o{int(order)}"


def storage_mode() -> str:
    """"CACHE" or "SIDECAR" (the add-on preference "Similarity Spaces")."""
    return addon_preferences().similarity_storage


def _cache_file(digest, radius, grid, order) -> str:
    folder = os.path.join(cache_directory(create=False), "similarity")
    return os.path.join(folder, f"{digest[:24]}_{_settings(radius, grid, order)}.npz")


def _props_cache_file(props) -> str:
    return _cache_file(props.mesh_hash, props.radius, props.grid, props.order)


def sidecar_folder(blend_path: str) -> str:
    stem = os.path.splitext(os.path.basename(blend_path))[0]
    return os.path.join(os.path.dirname(os.path.abspath(blend_path)), stem + ".volsample")


def _sidecar_file(obj, blend_path) -> str:
    props = obj.volsample_similarity
    settings = _settings(props.radius, props.grid, props.order)
    name = f"{bpy.path.clean_name(obj.name)}_{props.mesh_hash[:16]}_{settings}.npz"
    return os.path.join(sidecar_folder(blend_path), name)


def _load_checked(path, key):
    from ...core.sample.dual_space import DualSpace

    space = DualSpace.load(path)
    return space if _key_of(space) == key else None


def lookup(obj, digest: str):
    """The dual space built for the mesh with hash ``digest`` with the object's recorded build
    settings: memory first, then the object's recorded file, then the cache folder (each
    validated against the hash and the settings).  None if there is none for this geometry."""
    props = obj.volsample_similarity
    key = _props_key(props, digest)
    space = _memory.get(key)
    if space is not None:
        _memory.move_to_end(key)
        return space
    if props.mesh_hash != digest:
        return None
    for path in (sidecar_path(obj), _props_cache_file(props)):
        if path and os.path.isfile(path):
            space = _load_checked(path, key)
            if space is not None:
                _remember(space)
                return space
    return None


def find(digest: str, radius: float, grid: int, order: int, sampling: str = "auto"):
    """A space already built for this geometry and these settings, in memory or in the cache
    folder (unreadable files count as none), or None (Build Similarity Space then builds).
    ``sampling`` "surface" or "vertex" asks for a space whose heightmaps were taken that way
    (another one is rebuilt); "auto" takes either."""
    key = space_key(digest, radius, grid, order)
    space = _memory.get(key)
    if space is None:
        path = _cache_file(digest, radius, grid, order)
        if not os.path.isfile(path):
            return None
        try:
            space = _load_checked(path, key)
        except ValueError:
            return None
        if space is None:
            return None
        _remember(space)
    return space if sampling in ("auto", space.sampling) else None


def _write(space, path, overwrite=False) -> str:
    """Write ``space`` to ``path`` (through a temporary file; unless it is there and not
    ``overwrite``); StorageError naming the folder and the reason."""
    if os.path.isfile(path) and not overwrite:
        return path
    folder = os.path.dirname(path)
    try:
        os.makedirs(folder, exist_ok=True)
        tmp = path + ".tmp"
        space.save(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if isinstance(exc, (FileExistsError, NotADirectoryError)) or os.path.isfile(folder):
            reason = "a file is in the way of the folder"
        raise StorageError(f"cannot write the similarity space to {folder}: {reason}") from None
    return path


def write_space(obj, blend_path: str | None = None, overwrite: bool = False) -> str | None:
    """Write the object's space where the preference says (module docstring); record and return
    its path, or None when there is nothing to write yet (beside an unsaved .blend, or no space
    in memory or on disk).  Raises ``StorageError`` when the folder cannot be written."""
    props = obj.volsample_similarity
    blend_path = blend_path if blend_path is not None else bpy.data.filepath
    key = _props_key(props)
    space = _memory.get(key)
    mode = storage_mode()
    if mode == "SIDECAR" and not blend_path:
        return None
    target = _props_cache_file(props) if mode == "CACHE" else _sidecar_file(obj, blend_path)
    if space is None:  # not in memory: copy the recorded file if it is not where it belongs
        old = sidecar_path(obj)
        if not old or not os.path.isfile(old):
            return None
        if os.path.abspath(old) == os.path.abspath(target) or os.path.isfile(target):
            space = None
        else:
            try:
                space = _load_checked(old, key)
            except ValueError as exc:  # a damaged old file: nothing to copy
                raise StorageError(str(exc)) from None
            if space is None:
                return None
    if space is not None:
        _write(space, target, overwrite=overwrite)
    if mode == "SIDECAR":
        props.sidecar = bpy.path.relpath(target, start=os.path.dirname(os.path.abspath(blend_path)))
    else:
        props.sidecar = target
    props.storage_error = ""
    return target


def store(obj, space, build_seconds: float = 0.0, write: bool = True) -> str | None:
    """Record ``space`` for ``obj``: in memory and in the object's properties now; with ``write``
    also on disk now where the preference allows it (the cache folder, or beside a saved .blend;
    otherwise on the next save).  Returns None, or the reason it could not be written (the space
    is then kept in memory, and the panel shows the reason)."""
    _remember(space)
    props = obj.volsample_similarity
    props.mesh_hash = space.mesh_hash
    props.checked_hash = space.mesh_hash
    props.radius = space.radius
    props.grid = space.grid
    props.order = space.order
    props.n_vertices = len(space.vertex_map)
    props.build_seconds = float(build_seconds)
    props.storage_error = ""
    if not write:
        return None
    try:
        write_space(obj, overwrite=True)
    except StorageError as exc:
        props.storage_error = str(exc)
        return str(exc)
    return None


def forget(obj=None) -> None:
    """Drop the memory cache (all, or the object's entry); the object keeps its file record."""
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


# ---------------------------------------------------------------------- saving with the .blend
def _tell(messages) -> None:
    """Show the save problems in a popup once the save is done (a timer); not in background
    Blender (no windows: a popup there crashes it), where the console line is the report."""
    if bpy.app.background:
        return

    def draw(menu, context):
        for line in messages:
            menu.layout.label(text=line)

    def show():
        wm = bpy.context.window_manager
        if wm is not None and wm.windows:
            wm.popup_menu(draw, title="VolSample: similarity spaces not saved", icon="ERROR")
        return None  # run once

    bpy.app.timers.register(show, first_interval=0.1)


@persistent
def _on_save_pre(*args):
    path = args[0] if args and isinstance(args[0], str) and args[0] else bpy.data.filepath
    new_messages = []
    for obj in bpy.data.objects:
        if obj.type != "MESH" or not obj.volsample_similarity.mesh_hash:
            continue
        props = obj.volsample_similarity
        try:
            write_space(obj, path)
        except StorageError as exc:  # never block saving the user's file (nor other objects')
            message = f"{obj.name}: {exc} (kept in memory for this session)"
            if props.storage_error != message:  # one line per new reason, not on every save
                print(f"VolSample: {message}")
                new_messages.append(message)
            props.storage_error = message
    if new_messages:
        _tell(new_messages)


CLASSES = (VOLSAMPLE_PG_similarity,)
PROPERTIES = ((bpy.types.Object, "volsample_similarity", bpy.props.PointerProperty(
    type=VOLSAMPLE_PG_similarity, name="VolSample Similarity",
    description="The object's SAMPLE similarity space record (hash, settings, file)")),)
HANDLERS = (("save_pre", _on_save_pre),)


def on_unregister():
    forget()  # the memory cache (up to MEMORY_LIMIT spaces, ~100 MiB each) goes with the add-on
