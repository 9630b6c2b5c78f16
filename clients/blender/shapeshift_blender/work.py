"""HTTP off Blender's main thread: a task runs its request on a worker thread, and a
timer (`bpy.app.timers`) brings its result back to the main thread, where Blender's
data may be touched, and reports how it ended."""
import threading
import traceback

import bpy

_tasks = []
# What the last tasks reported, newest last: (level, message). The panel shows the
# newest; tests read them.
reports = []
# The running task's progress, for the panel: (what, fraction or None).
progress = {}


class Task:
    """`fetch()` runs on a worker thread (HTTP only, no Blender data); `apply(result)`
    on the main thread. Either may raise: the error is reported, never a traceback."""

    def __init__(self, what, fetch, apply):
        self.what = what
        self.fetch = fetch
        self.apply = apply
        self.result = None
        self.error = None
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"shapeshift: {what}", daemon=True)

    def _run(self):
        try:
            self.result = self.fetch()
        except Exception as e:  # reported on the main thread
            self.error = e
        finally:
            self.done.set()


def start(what, fetch, apply):
    """Starts a task; `drain` (the timer) finishes it."""
    task = Task(what, fetch, apply)
    _tasks.append(task)
    progress[what] = None
    task.thread.start()
    if not bpy.app.timers.is_registered(drain):
        bpy.app.timers.register(drain, first_interval=0.1)
    return task


def report(level, message):
    """Into the report area (through the add-on's report operator), the panel and the
    console."""
    reports.append((level, message))
    del reports[:-20]
    print(f"shapeshift {level}: {message}")
    try:
        bpy.ops.shapeshift.report(level=level, message=message)
    except (RuntimeError, AttributeError):
        # Headless Blender raises on an ERROR report (the message is printed above);
        # an unregistered add-on has no operator.
        pass
    _redraw()


def describe(error):
    """The service's message (its code and text), or what went wrong on the way."""
    if getattr(error, "code", None) is not None:  # the client's error names its code
        return str(error)
    if isinstance(error, OSError):
        return f"cannot reach the service: {error}"
    return f"{type(error).__name__}: {error}"


def drain():
    """Finishes the tasks whose requests are done; the timer runs again while any are
    left (0.1 s), and stops when none is."""
    for task in [t for t in _tasks if t.done.is_set()]:
        _tasks.remove(task)
        progress.pop(task.what, None)
        if task.error is not None:
            report("ERROR", f"{task.what}: {describe(task.error)}")
            continue
        try:
            message = task.apply(task.result)
        except Exception as e:
            traceback.print_exc()
            report("ERROR", f"{task.what}: {describe(e)}")
            continue
        report("INFO", message or f"{task.what}: done")
    _redraw()
    return 0.1 if _tasks else None


def wait_all(timeout=300.0):
    """Runs `drain` until no task is left (headless Blender has no event loop to run
    the timer: scripts and tests call this)."""
    import time
    end = time.monotonic() + timeout
    while _tasks and time.monotonic() < end:
        for t in list(_tasks):
            t.done.wait(0.05)
        drain()
    return not _tasks


def busy():
    return bool(_tasks)


def _redraw():
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", []):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
