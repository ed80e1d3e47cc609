"""PyBullet client setup: a client as every world needs it, its disconnection, the choice of the
substep kernel, the EGL renderer plugin, and PyBullet's C-level printing kept out of the user's
standard output."""

from __future__ import annotations

import contextlib
import os
import sys
import warnings

import pybullet as pb
from pybullet_utils import bullet_client

from rvas_gym.sim import kernel
from rvas_gym.vehicle import GRAVITY


def load_egl_plugin(client) -> int:
    """Load PyBullet's EGL renderer plugin into ``client`` (a :class:`BulletClient`, or the
    ``pybullet`` module bound to a client); its id, or -1 where it does not load. The plugin prints
    its OpenGL version to the process's stdout: that is kept out of the user's."""
    import pkgutil

    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        return -1
    fd = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            return client.loadPlugin(loader.get_filename(), "_eglRendererPlugin")
    finally:
        os.dup2(fd, 1)
        os.close(fd)

def new_client(physics_dt: float, gui: bool = False) -> bullet_client.BulletClient:
    """A PyBullet client set up as every world needs it: gravity, a fixed step of ``physics_dt``
    with no substeps, deterministic pair ordering; PyBullet's connection banner silenced."""
    with quiet_stdout():  # PyBullet prints "argv[0]=" on every connection
        c = bullet_client.BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT)
    c.setGravity(0, 0, -GRAVITY)
    c.setPhysicsEngineParameter(fixedTimeStep=physics_dt, numSubSteps=0, deterministicOverlappingPairs=1)
    return c

def disconnect(client: bullet_client.BulletClient | None) -> None:
    """Disconnect a client of :func:`new_client` (``None``, or one already gone: nothing to do)."""
    if client is None:
        return
    try:
        client.disconnect()
    except Exception:  # noqa: BLE001 - already gone
        pass

@contextlib.contextmanager
def quiet_stdout():
    """Silence the process's C-level standard output (file descriptor 1, where PyBullet's printf
    goes whatever ``sys.stdout`` is) for the block."""
    fd = 1
    try:
        sys.stdout.flush()
    except (AttributeError, OSError, ValueError):
        pass
    try:
        saved = os.dup(fd)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)

def select_kernel(name: str):
    """``(function, name)`` of the substep kernel asked for (see :class:`World`)."""
    if name not in ("auto", "c", "python"):
        raise ValueError(f"kernel must be 'auto', 'c' or 'python', got {name!r}")
    if name == "auto":
        name = "python" if os.environ.get("RVAS_GYM_KERNEL", "").lower() == "python" else "auto"
    if name in ("auto", "c"):
        try:
            from rvas_gym.sim import _kernel
        except ImportError:
            if name == "c":
                raise ValueError("kernel='c' asked for, but the C kernel rvas_gym.sim._kernel was not built "
                                 "(reinstall with a C compiler: make install)") from None
            warnings.warn("the C kernel rvas_gym.sim._kernel was not built (no C compiler at install?): the "
                          "physics runs on the pure-Python kernel, several times slower; reinstall with a C "
                          "compiler (make install) for the fast path", RuntimeWarning, stacklevel=3)
        else:
            return _kernel.contact_math, "c"
    return kernel.contact_math, "python"
