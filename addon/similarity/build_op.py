"""Build Similarity Space: the modal operator computing the SAMPLE dual space (thesis 4.1).

The core build (``DualSpace.build``) runs in a Python thread (the heavy stages are numpy and Embree,
which release the GIL), reporting through its ``progress(fraction, stage)`` callback; the modal
timer polls the job, updates the window-manager progress bar and the status text, and Esc makes
the callback return False so the build raises ``BuildCancelled``.  Nothing is stored until the job
has finished successfully (so a cancelled or failed build leaves no partial state), and the thread
never touches bpy: the inputs are copied before it starts, the result is stored from the timer.

Undo: the operator is one undo step (``UNDO``): what it changes in the .blend is the object's
``volsample_similarity`` properties, so Ctrl+Z returns the object to its previous space record (the
spaces themselves stay in the memory cache and on disk, keyed by mesh hash and settings).  Redo
from the Adjust Last Operation panel runs the synchronous ``execute``; a space already built for
this geometry and these settings (in memory or on disk) is reused instead of being rebuilt.
"""
from __future__ import annotations

import threading
import time

import bpy

from . import cache


class BuildJob:
    """One dual-space build in a worker thread (bpy-free; the modal operator and tests poll it).

    ``state``: 'running', 'done', 'cancelled' or 'failed'; ``fraction``/``stage``: the last
    progress report; ``space`` the result when done; ``error`` the message when failed.
    """

    def __init__(self, vertices, triangles, radius, grid, order, name="mesh", threads=2,
                 sampling="auto"):
        self._args = (vertices, triangles)
        self._kwargs = dict(radius=radius, grid=grid, order=order, name=name, threads=threads,
                            sampling=sampling)
        self._cancel = threading.Event()
        self.fraction = 0.0
        self.stage = "starting"
        self.state = "idle"
        self.space = None
        self.error = ""
        self.seconds = 0.0
        self._thread = None

    def _progress(self, fraction, stage):
        self.fraction, self.stage = float(fraction), str(stage)
        return not self._cancel.is_set()

    def _run(self):
        from ...core.sample.dual_space import BuildCancelled, DualSpace

        t0 = time.perf_counter()
        try:
            space = DualSpace.build(*self._args, progress=self._progress, **self._kwargs)
        except BuildCancelled:
            self.state = "cancelled"
        except Exception as exc:  # reported to the user by the operator
            self.error = f"{type(exc).__name__}: {exc}"
            self.state = "failed"
        else:
            self.seconds = time.perf_counter() - t0
            if self._cancel.is_set():  # Esc after the last progress call: still cancelled
                self.state = "cancelled"
            else:
                self.space = space
                self.state = "done"

    def start(self, threaded=True):
        self.state = "running"
        if threaded:
            self._thread = threading.Thread(target=self._run, name="volsample-dual-space", daemon=True)
            self._thread.start()
        else:
            self._run()
        return self

    def cancel(self):
        self._cancel.set()

    def wait(self, timeout=None):
        if self._thread is not None:
            self._thread.join(timeout)
        return self.state

    @property
    def running(self):
        return self.state == "running"


def _status_text(context, text):
    workspace = getattr(context, "workspace", None)
    if workspace is not None and context.window is not None:
        try:
            workspace.status_text_set(text)
        except (AttributeError, RuntimeError, TypeError):
            pass


def _built_message(obj, space, seconds, reused=False) -> str:
    how = "reused (already built)" if reused else f"in {seconds:.1f} s"
    sampling = "per vertex" if space.sampling == "vertex" else "surface samples"
    return (f"Similarity space of {obj.name!r}: {len(space.vertices)} vertices {how} (region "
            f"{100 * space.radius:.2g}% of the diagonal, grid {space.grid}, order {space.order}, "
            f"heightmaps {sampling})")


def finish(obj, job, report) -> set:
    """Store a finished job's result on ``obj`` (the only place a build writes), report, and
    return the operator result.  ``report(type_set, message)`` is the operator's report.  A space
    that could not be written to disk is still built and usable (kept in memory): FINISHED, with
    the reason as a warning."""
    if job.state == "done":
        problem = cache.store(obj, job.space, job.seconds)
        message = _built_message(obj, job.space, job.seconds)
        if problem:
            report({"WARNING"}, f"{message}; not saved to disk: {problem} (kept in memory for "
                                "this session)")
        else:
            report({"INFO"}, message)
        return {"FINISHED"}
    if job.state == "cancelled":
        report({"WARNING"}, "Similarity space build cancelled; nothing was changed")
    else:
        report({"ERROR"}, f"Similarity space build failed: {job.error}")
    return {"CANCELLED"}


class VOLSAMPLE_OT_similarity_build(bpy.types.Operator):
    """Compute the SAMPLE similarity (dual) space of the active mesh: heightmaps, Zernike
    descriptors and their Gaussian region average (runs in the background; Esc cancels)"""

    bl_idname = "volsample.similarity_build"
    bl_label = "Build Similarity Space"
    bl_options = {"REGISTER", "UNDO"}

    radius_percent: bpy.props.FloatProperty(
        name="Region Size", description="Heightmap disc radius, in percent of the bounding-box "
        "diagonal (thesis: 2.5%)", default=2.5, min=0.1, max=50.0, subtype="PERCENTAGE")
    grid: bpy.props.IntProperty(name="Grid", description="Heightmap cells per side",
                                default=16, min=4, max=64)
    order: bpy.props.IntProperty(name="Order", description="Highest Zernike order",
                                 default=8, min=1, max=16)
    sampling: bpy.props.EnumProperty(
        name="Sampling", description="Where the heightmaps are taken", default="AUTO",
        items=(("AUTO", "Automatic", "Per vertex for meshes of up to 50,000 vertices whose "
                "density allows it, surface samples otherwise"),
               ("SURFACE", "Surface Samples", "Heightmaps on surface samples a quarter of the "
                "region radius apart, interpolated to the vertices: the time follows the surface "
                "area, not the vertex count"),
               ("VERTEX", "Per Vertex", "One heightmap per vertex (the thesis, section 4.1): the "
                "time grows with the vertex count")))

    _timer = None
    _job = None

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != "MESH":
            cls.poll_message_set("Select a mesh object (the active object must be a mesh)")
            return False
        if len(obj.data.polygons) == 0:
            cls.poll_message_set("The mesh has no faces")
            return False
        return True

    def _make_job(self, context):
        obj = context.active_object
        state = cache.MeshState(obj)
        return BuildJob(state.vertices, state.triangles, self.radius_percent / 100.0, self.grid,
                        self.order, name=obj.name, sampling=self.sampling.lower())

    def _reuse(self, context) -> bool:
        """Record an existing space of this geometry and these settings (memory or disk) instead
        of rebuilding it (redo, undo then redo, a second object with the same mesh)."""
        obj = context.active_object
        state = cache.MeshState(obj)
        space = cache.find(state.hash, self.radius_percent / 100.0, self.grid, self.order,
                           self.sampling.lower())
        if space is None:
            return False
        problem = cache.store(obj, space, obj.volsample_similarity.build_seconds)
        message = _built_message(obj, space, 0.0, reused=True)
        self.report({"WARNING"} if problem else {"INFO"},
                    message + (f"; not saved to disk: {problem}" if problem else ""))
        return True

    def execute(self, context):
        """Synchronous build (scripts, background mode, redo)."""
        try:
            if self._reuse(context):
                return {"FINISHED"}
            job = self._make_job(context)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        job.start(threaded=False)
        return finish(context.active_object, job, self.report)

    def invoke(self, context, event):
        if context.window is None or context.window_manager is None:
            return self.execute(context)
        try:
            if self._reuse(context):
                return {"FINISHED"}
            self._job = self._make_job(context).start(threaded=True)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._object_name = context.active_object.name
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        _status_text(context, "Building similarity space... (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def step(self, context, event_type="TIMER"):
        """One modal step without Blender events (the modal handler and tests call it): returns
        the modal result set."""
        job = self._job
        if event_type == "ESC" and job.running:
            job.cancel()
            job.wait()
        if job.running:
            if context.window_manager is not None:
                context.window_manager.progress_update(int(100 * job.fraction))
            _status_text(context, f"Similarity space: {job.stage} {100 * job.fraction:.0f}% "
                                  "(Esc to cancel)")
            return {"RUNNING_MODAL"} if event_type == "TIMER" else {"PASS_THROUGH"}
        self._end(context)
        obj = bpy.data.objects.get(self._object_name)
        if obj is None:
            self.report({"ERROR"}, "The object was removed during the build; nothing was stored")
            return {"CANCELLED"}
        return finish(obj, job, self.report)

    def modal(self, context, event):
        if event.type == "ESC":
            return self.step(context, "ESC")
        if event.type == "TIMER":
            return self.step(context, "TIMER")
        return {"PASS_THROUGH"}

    def _end(self, context):
        wm = context.window_manager
        if self._timer is not None and wm is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        if wm is not None:
            wm.progress_end()
        _status_text(context, None)

    def cancel(self, context):  # Blender calls this when the operator is aborted (file load, quit)
        if self._job is not None and self._job.running:
            self._job.cancel()
            self._job.wait()
        self._end(context)


CLASSES = (VOLSAMPLE_OT_similarity_build,)

