"""`show(motions)`: an interactive 3D player for one or several layered motions, with a time slider.

    from humangen.viz import show
    show({"reference": ref, "SLERP": slerp, "model": filled}, frames=range(150, 230))

Backends (`backend=`):
- "trame": pyvista's trame backend in JupyterLab (rotate, zoom, and a play button with a frame slider from
  ipywidgets). Needs `trame-pyvista[jupyter]` installed (it brings trame, trame-vtk, trame-vuetify, ipywidgets,
  anywidget), a kernel started by a Jupyter server, and an OpenGL backend for VTK (EGL, OSMesa or X).
- "html": an HTML5 animation with play/pause and a frame slider (matplotlib's `to_jshtml`), every frame a JPEG
  embedded in the page, so it works with no server and no network: CI, papermill runs, the built book.
- "static": one PNG strip of `panels` evenly spaced frames (`viz.poses.pose_strip`).
- "auto" (default): "trame" inside a JupyterLab/Notebook kernel where trame and an OpenGL backend work, else
  "html". `HUMANGEN_PLAYER_BACKEND` overrides it.

Skeleton positions come from `Motion.positions()` (forward kinematics) and are drawn with the renderers, camera and
palette of `viz.poses`, so the player looks like the report's figures.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import math
import os
import re
import warnings
from typing import Mapping

import numpy as np

from . import poses

BACKENDS = ("auto", "trame", "html", "static")
# Colour keys (viz.poses.COLORS) tried for layers whose label names no role, in order.
_EXTRA_COLORS = ("model", "sample", "error", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
TRAME_PACKAGES = "trame-pyvista[jupyter]"


# --- input ---------------------------------------------------------------------------------------------------------


def _as_dict(motions) -> dict[str, object]:
    """{label: Motion}; a bare Motion or a list/tuple of them get labels."""
    if hasattr(motions, "positions") and hasattr(motions, "skeleton"):
        motions = {"motion": motions}
    elif isinstance(motions, (list, tuple)):
        motions = {(f"motion {i}" if len(motions) > 1 else "motion"): m for i, m in enumerate(motions)}
    if not isinstance(motions, Mapping):
        raise ValueError(f"show: expected a Motion, a list of Motions or a dict {{label: Motion}}, got "
                         f"{type(motions).__name__}")
    if not motions:
        raise ValueError("show: no motions to show (the dict is empty)")
    out = {}
    for label, m in motions.items():
        if not (hasattr(m, "positions") and hasattr(m, "skeleton") and hasattr(m, "n_frames")):
            raise ValueError(f"show: {label!r} is a {type(m).__name__}, not a humangen.motion.Motion")
        out[str(label)] = m
    first_label, first = next(iter(out.items()))
    for label, m in out.items():
        if not m.skeleton.matches(first.skeleton):
            raise ValueError(f"show: {label!r} has another skeleton than {first_label!r} "
                             f"({m.skeleton.n_joints} vs {first.skeleton.n_joints} joints, or other names/parents); "
                             f"layered motions must share one skeleton")
        if m.n_frames != first.n_frames:
            raise ValueError(f"show: {label!r} has {m.n_frames} frames, {first_label!r} {first.n_frames}; layered "
                             f"motions must have the same length (slice them, e.g. motion[a:b])")
        if getattr(m, "up_axis", 1) != getattr(first, "up_axis", 1):
            raise ValueError(f"show: {label!r} and {first_label!r} have different up axes")
        if not np.isclose(m.fps, first.fps):
            raise ValueError(f"show: {label!r} is at {m.fps} fps, {first_label!r} at {first.fps} fps")
    return out


def _frame_list(frames, n: int) -> list[int]:
    """Frame indices from None (all), a range, a slice, a (start, stop) pair or a sequence of ints."""
    if frames is None:
        idx = list(range(n))
    elif isinstance(frames, slice):
        idx = list(range(n))[frames]
    elif isinstance(frames, tuple) and len(frames) == 2 and all(isinstance(v, (int, np.integer)) for v in frames):
        a, b = int(frames[0]), int(frames[1])
        if not 0 <= a < b <= n:
            raise ValueError(f"show: frames ({a}, {b}) is not a range within the motions' {n} frames (0 <= start "
                             f"< stop <= {n})")
        idx = list(range(a, b))
    else:
        try:
            idx = [int(f) for f in frames]
        except (TypeError, ValueError):
            raise ValueError(f"show: frames must be None, a range, a slice, (start, stop) or frame indices, got "
                             f"{frames!r}") from None
    if not idx:
        raise ValueError(f"show: frames {frames!r} selects no frame of the motions' {n}")
    bad = [f for f in idx if not 0 <= f < n]
    if bad:
        raise ValueError(f"show: frames {bad[:5]} are outside the motions' {n} frames (0..{n - 1})")
    return idx


def _colors(labels: list[str], colors) -> list:
    """Per label: the caller's colour, else by role (reference, SLERP/linear, ...), else the next unused one."""
    if colors is None:
        colors = {}
    elif not isinstance(colors, Mapping):
        colors = list(colors)
        if len(colors) != len(labels):
            raise ValueError(f"show: {len(colors)} colours for {len(labels)} motions")
        colors = dict(zip(labels, colors))
    out, used = [], set()
    for label in labels:
        low = label.lower()
        if label in colors:
            c = colors[label]
        elif low in ("reference", "ref", "ground truth", "truth", "original"):
            c = "reference"
        elif "slerp" in low or "linear" in low or "lerp" in low:
            c = "slerp"
        elif low in ("context", "keyframes"):
            c = "context"
        else:
            c = next((k for k in _EXTRA_COLORS if k not in used), "model")
        used.add(c if isinstance(c, str) else None)
        out.append(c)
    return out


def unit_of(motion) -> float:
    """Centimetres per unit of the motion: its skeleton's when it was read with a unit, else, for a file of a
    dataset the project ships (read with read_bvh's default), that dataset's (CMU's BVH are not in cm), else 1."""
    unit = float(motion.skeleton.unit_cm)
    path = (getattr(motion, "source", None) or {}).get("path")
    if unit != 1.0 or not path:
        return unit
    from pathlib import Path

    from ..datasets import DatasetError, get_spec

    try:
        where = Path(path).resolve()
    except OSError:
        return unit
    for name in ("cmu-walk", "walk-mix"):  # every shipped BVH: CMU's walks and Bandai Namco's
        try:
            spec = get_spec(name)
        except (DatasetError, OSError):
            continue
        for t in spec.trials:
            if Path(t.path).resolve() == where:
                return float(spec.unit_cm if t.unit_cm is None else t.unit_cm)
    return unit


def _up(motion) -> str:
    axis = getattr(motion, "up_axis", 1)
    if axis not in (1, 2):
        raise ValueError(f"show: up axis {axis} (x) is not supported; the player draws Y-up or Z-up motions")
    return "y" if axis == 1 else "z"


# --- backend choice ------------------------------------------------------------------------------------------------


def in_jupyter_server() -> bool:
    """True in a kernel started by a Jupyter server (JupyterLab, Notebook), where an iframe can reach the kernel's
    trame server; False in a terminal, a plain IPython, or a papermill/nbconvert run (their kernels have no
    frontend: jupyter_server's session manager sets JPY_SESSION_NAME, nbclient does not)."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    if shell is None or type(shell).__name__ != "ZMQInteractiveShell":
        return False
    return bool(os.environ.get("JPY_SESSION_NAME")) and not os.environ.get("CI")


def trame_available() -> bool:
    """trame-pyvista (pyvista's trame backend) and ipywidgets importable."""
    return all(importlib.util.find_spec(m) is not None for m in ("trame", "trame_pyvista", "ipywidgets"))


def choose_backend(backend: str = "auto") -> str:
    """The backend `show` uses: "auto" resolves to "trame" in a Jupyter server's kernel with trame and an OpenGL
    renderer, else "html" (HUMANGEN_PLAYER_BACKEND=trame|html|static pins it)."""
    if backend not in BACKENDS:
        raise ValueError(f"show: backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "auto":
        backend = os.environ.get("HUMANGEN_PLAYER_BACKEND", "auto")
        if backend not in BACKENDS:
            raise ValueError(f"HUMANGEN_PLAYER_BACKEND must be one of {BACKENDS}, got {backend!r}")
    if backend != "auto":
        return backend
    if in_jupyter_server() and trame_available() and poses.render_backend() != "matplotlib":
        return "trame"
    return "html"


# --- public API ----------------------------------------------------------------------------------------------------


def show(motions, frames=None, *, fps: float = 30.0, step: int | None = None, colors=None, backend: str = "auto",
         max_frames: int = 240, renderer: str = "auto", size: tuple[int, int] = (360, 400), panels: int = 5,
         title: str | None = None, frame_offset: int = 0, azimuth: float = 70.0, elevation: float = 12.0,
         heading=None):
    """Play one or several layered motions in 3D with a time slider.

    motions: a Motion, a list of them, or {label: Motion} (e.g. {"reference": m, "SLERP": m2, "model": m3}); all
    of one skeleton, length, frame rate and up axis. Labels pick colours from `viz.poses.COLORS` ("reference"
    grey and translucent, "SLERP"/"linear" blue, others green, then orange, red, ...); `colors` ({label: colour} or
    a list) overrides them.
    frames: None (all), range(a, b), slice, (a, b), or frame indices. step: show every step-th of them; default
    round(motion fps / fps), so the html animation plays in real time at `fps` frames a second.
    max_frames: the html backend embeds one image per shown frame (about 25 KB each at the default size); more
    than this is a ValueError saying how to shorten the range or raise the step. The static strip shows `panels`
    evenly spaced frames of the range (and warns past max_frames); the trame view draws frames on demand, so
    the cap does not apply to it.
    renderer: how html/static frames are drawn ("auto": pyvista off-screen where OpenGL works, else matplotlib;
    "pyvista"; "matplotlib"), as in `viz.poses`.
    Returns what displays in Jupyter: an ipywidgets box (trame), IPython.display.HTML (html) or
    IPython.display.Image (static).
    """
    mots = _as_dict(motions)
    labels = list(mots)
    first = mots[labels[0]]
    idx = _frame_list(frames, first.n_frames)
    if not fps > 0:
        raise ValueError(f"show: fps must be positive, got {fps}")
    if step is None:
        step = max(1, round(first.fps / fps))
    if int(step) != step or step < 1:
        raise ValueError(f"show: step must be a positive integer, got {step}")
    shown = idx[::int(step)]
    if max_frames < 1:
        raise ValueError(f"show: max_frames must be at least 1, got {max_frames}")
    kind = choose_backend(backend)
    if len(shown) > max_frames and kind == "html":
        raise ValueError(f"show: {len(shown)} frames to show (frames {idx[0]}..{idx[-1]}, step {step}) is more "
                         f"than max_frames={max_frames}; pass a shorter frames=range(a, b), a larger step= (e.g. "
                         f"{math.ceil(len(idx) / max_frames)}), or a larger max_frames= (the page grows by about "
                         f"25 KB a frame)")
    if len(shown) > max_frames and kind == "static":
        warnings.warn(f"show: {len(shown)} frames selected, more than max_frames={max_frames}; the static strip "
                      f"shows {min(panels, len(shown))} of them, evenly spaced", RuntimeWarning, stacklevel=2)
    cols = _colors(labels, colors)
    layers = [poses.Layer(m.positions(), m.skeleton.bones(), c, label) for (label, m), c in zip(mots.items(), cols)]
    up = _up(first)
    unit_cm = unit_of(first)
    view = dict(azimuth=azimuth, elevation=elevation, heading=heading)
    if kind == "static":
        return _static(layers, shown, panels, up, unit_cm, renderer, size, title, frame_offset, view)
    if kind == "html":
        return _html(layers, shown, fps, up, unit_cm, renderer, size, title, frame_offset, view)
    return _trame(layers, shown, fps, up, unit_cm, size, title, frame_offset, view)


def _caption(layers, shown: list[int], frame_offset: int, title: str | None) -> str:
    names = ", ".join(lay.label for lay in poses._as_layers(layers))
    span = f"frames {shown[0] + frame_offset}-{shown[-1] + frame_offset}"
    if len(shown) > 1:
        span += f", every {shown[1] - shown[0]}" if len(set(np.diff(shown))) == 1 and shown[1] - shown[0] > 1 else ""
    return (f"{title}: " if title else "") + f"{names}; {span} ({len(shown)} shown)"


def _static(layers, shown, panels, up, unit_cm, renderer, size, title, frame_offset, view):
    import tempfile
    from pathlib import Path

    from IPython.display import Image

    if panels < 1:
        raise ValueError(f"show: panels must be at least 1, got {panels}")
    pick = [shown[round(i)] for i in np.linspace(0, len(shown) - 1, min(panels, len(shown)))]
    with tempfile.TemporaryDirectory() as tmp:
        png = poses.pose_strip(layers, pick, Path(tmp) / "strip.png", cols=len(pick), up=up, unit_cm=unit_cm,
                               title=title, backend=renderer, panel_size=size, frame_offset=frame_offset, **view)
        return Image(data=png.read_bytes(), format="png")


def render_frames(layers, shown: list[int], up: str, unit_cm: float, renderer: str = "auto",
                  size: tuple[int, int] = (360, 400), title: str | None = None, frame_offset: int = 0,
                  **view) -> list[np.ndarray]:
    """(H, W, 3) uint8 images, one per frame in `shown`: the layers overlaid, a legend header, the frame number."""
    lays = poses._as_layers(layers)
    scene = poses._Scene(lays, up, unit_cm, view.get("azimuth", 70.0), view.get("elevation", 12.0),
                         view.get("heading"))
    shown = scene.check_frames(shown)
    rend = poses._panels(poses._resolve(renderer), scene, size, shown, reach=poses._GIF_REACH)
    legend = [(lay.label, lay.color) for lay in lays if lay.label] if len(lays) > 1 else []
    try:
        return [poses._layout([rend.render(t)], [f"Frame number: {t + frame_offset}"], 1, title, legend)
                for t in shown]
    finally:
        rend.close()


def _html(layers, shown, fps, up, unit_cm, renderer, size, title, frame_offset, view):
    import matplotlib
    from matplotlib.animation import FuncAnimation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from IPython.display import HTML

    images = render_frames(layers, shown, up, unit_cm, renderer, size, title, frame_offset, **view)
    h, w = images[0].shape[:2]
    dpi = 100
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    im = ax.imshow(images[0], interpolation="nearest")

    def update(i):
        im.set_data(images[i])
        return (im,)

    anim = FuncAnimation(fig, update, frames=len(images), interval=1000.0 / fps, blit=False, repeat=True)
    limit_mb = max(20.0, 0.05 * len(images) + 1)  # never let matplotlib drop frames silently
    with matplotlib.rc_context({"animation.frame_format": "jpeg", "animation.embed_limit": limit_mb}):
        body = anim.to_jshtml(fps=fps, default_mode="loop")
    # matplotlib names the page elements with a random uuid; a digest of the frames instead keeps a stored
    # notebook byte-equal from run to run (and two different animations on one page apart)
    m = re.search(r"_anim_img([0-9a-f]{32})", body)
    if m:
        digest = hashlib.blake2b(body.replace(m.group(1), "").encode(), digest_size=16).hexdigest()
        body = body.replace(m.group(1), digest)
    body = offline(body)
    caption = _caption(layers, shown, frame_offset, title)
    html = (f'<div class="humangen-player" data-frames="{len(images)}" data-first="{shown[0] + frame_offset}" '
            f'data-last="{shown[-1] + frame_offset}">{body}<p style="font-size:90%">{_escape(caption)}</p></div>')
    return HTML(html)


# matplotlib's animation controls draw Font Awesome icons from a stylesheet on a CDN: offline (the book opened from
# the disk, a notebook without network) the buttons would be blank. Each icon becomes a Unicode symbol instead.
_ICONS = {"fa fa-minus": "\u2212", "fa fa-fast-backward": "\u23ee", "fa fa-step-backward": "\u23f4\u23f4",
          "fa fa-play fa-flip-horizontal": "\u25c0", "fa fa-pause": "\u23f8", "fa fa-play": "\u25b6",
          "fa fa-step-forward": "\u23f5\u23f5", "fa fa-fast-forward": "\u23ed", "fa fa-plus": "+"}


def offline(page: str) -> str:
    """matplotlib's to_jshtml page with nothing loaded from the network: the stylesheet link dropped, every icon a
    character (ValueError if one is left, so a new matplotlib cannot bring the blank buttons back unnoticed)."""
    page = re.sub(r"<link[^>]*font-awesome[^>]*>", "", page)
    page = re.sub(r'<i class="([^"]+)"></i>', lambda m: f'<span aria-hidden="true">{_ICONS.get(m.group(1), m.group(0))}'
                  "</span>", page)
    left = re.findall(r'<i class="fa[^"]*"|https?://[^"\s\']+\.(?:css|js|woff2?|ttf)', page)
    if left:
        raise ValueError(f"show: the html player would still load or need {left[:3]} from the network")
    return page


def _escape(text: str) -> str:
    import html

    return html.escape(text, quote=True)


# trame-pyvista's menu bar: 36 px high, 20 px from the view's top (its VCard style); a legend line's height
_MENU_BOTTOM_PX, _LEGEND_LINE_PX = 56, 16


class TramePlayer:
    """The trame backend's state: a pyvista plotter with one mesh per layer, and `set_frame(t)` to move in time.
    Built without Jupyter (so its update logic is testable off-screen); `widget()` adds the trame view and the
    ipywidgets play/slider controls."""

    def __init__(self, layers, shown, up, unit_cm, size, title, frame_offset, view, off_screen: bool = True):
        lays = poses._as_layers(layers)
        self.scene = poses._Scene(lays, up, unit_cm, view.get("azimuth", 70.0), view.get("elevation", 12.0),
                                  view.get("heading"))
        self.shown = self.scene.check_frames(shown)
        self.frame_offset = frame_offset
        self.title = title
        # viz.poses' pyvista panel: its floor, sphere glyph, tube meshes and camera, on a notebook plotter.
        self.panels = poses._PyvistaPanels(self.scene, size, self.shown, reach=poses._GIF_REACH)
        self.plotter = self.panels.pl
        # Legend: one text line per layer in its colour (the near-white reference darkened to stay readable),
        # top left below the band trame-pyvista's menu bar covers (it spans the whole width of a 360 px view).
        if len(lays) > 1:
            height = float(size[1])
            for i, lay in enumerate(lay for lay in lays if lay.label):
                rgb = tuple(0.6 * c for c in lay.color) if min(lay.color) > 0.8 else lay.color
                y = 1.0 - (_MENU_BOTTOM_PX + 4 + (i + 1) * _LEGEND_LINE_PX) / height  # text anchors at its bottom
                self.plotter.add_text(lay.label, position=(0.02, max(y, 0.0)), viewport=True, font_size=9,
                                      color=rgb, name=f"legend{i}")
        self.text = None
        self.frame = None
        self.set_frame(self.shown[0])

    def set_frame(self, t: int, follow: bool = True) -> None:
        """Draw frame t (an index into the motions); the camera follows layer 0's root when `follow`."""
        s, pl = self.scene, self.plotter
        t = int(t)
        if not 0 <= t < s.pos[0].shape[0]:
            raise ValueError(f"frame {t} is outside the motions' {s.pos[0].shape[0]} frames")
        for i, (lay, p) in enumerate(zip(s.layers, s.pos)):
            pl.add_mesh(self.panels._mesh(p[t], lay.bones), name=f"layer{i}", color=lay.color, opacity=lay.opacity,
                        smooth_shading=True, ambient=0.3, diffuse=0.8, specular=0.35, specular_power=20,
                        reset_camera=False)
        label = (f"{self.title}   " if self.title else "") + f"Frame number: {t + self.frame_offset}"
        self.text = pl.add_text(label, position="lower_left", font_size=10, color="black", name="frame_label")
        if follow:
            cam = pl.camera
            cam.focal_point = tuple(s.focal(t))
            cam.position = tuple(s.camera(t))
            cam.up = (0.0, 0.0, 1.0)
            pl.renderer.ResetCameraClippingRange()
        self.frame = t

    def widget(self, fps: float = 30.0):
        """The trame view with a Play button and a frame slider under it (needs trame-pyvista and ipywidgets)."""
        import ipywidgets as widgets

        # trame-vtklocal prints "Using wasm_dir: ..." (the empty folder of _no_wasm_download) into the cell
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                view = self.plotter.show(jupyter_backend="trame", return_viewer=True,
                                         jupyter_kwargs={"handler": _iframe_widget})
        finally:
            print("".join(line for line in out.getvalue().splitlines(True) if not line.startswith("Using wasm_dir:")),
                  end="")
        viewer = getattr(view, "viewer", None)
        slider = widgets.SelectionSlider(options=[(str(t + self.frame_offset), t) for t in self.shown],
                                         value=self.shown[0], description="frame",
                                         continuous_update=True, layout=widgets.Layout(width="70%"))
        play = widgets.Play(min=0, max=len(self.shown) - 1, step=1, interval=max(10, round(1000 / fps)),
                            description="play")

        def draw(t):
            self.set_frame(t)
            self.plotter.render()
            if viewer is not None:
                viewer.update()

        handoff = MainThreadDraw(draw)

        def on_play(change):
            slider.value = self.shown[int(change["new"])]

        def on_slide(change):
            handoff.request(change["new"])

        play.observe(on_play, names="value")
        slider.observe(on_slide, names="value")
        self.slider, self.play, self.handoff = slider, play, handoff
        box = widgets.VBox([view, widgets.HBox([play, slider])])
        box.player = self  # the state behind the widget, for a notebook (or a test) to inspect
        return box


class MainThreadDraw:
    """Runs draw(frame) on the thread that built the player, whatever thread asks.

    JupyterLab 4.6 delivers widget messages on a kernel subshell thread by default (commsOverSubshells:
    perCommTarget), so a slider callback runs off the thread that owns VTK's OpenGL context: rendering there fails
    ("Frame buffer object was not initialized correctly", then tens of thousands of lines), and VTK writes them
    into the kernel's captured stdout while holding the GIL; once that pipe is full the write blocks, and the thread
    that drains it waits for the GIL: the kernel hangs for good (issue 21).
    A request from another thread is handed to the owning thread's asyncio loop (ipykernel runs one there, and so
    does trame's server, which sends the new image); requests that arrive while one waits replace its frame, so
    Play never queues more draws than the loop can run. VTK's messages go to a log file, never to a cell's output.
    tests/test_player_jupyterlab.py plays it in a real JupyterLab with its defaults."""

    def __init__(self, draw, loop=None):
        import asyncio
        import threading

        self.draw, self.owner = draw, threading.get_ident()
        if loop is None:
            try:
                loop = asyncio.get_running_loop()
            except RuntimeError:
                loop = None
        self.loop, self.pending, self._lock = loop, None, threading.Lock()
        self.handed_off = 0  # requests that came from another thread
        _vtk_output_to_file()

    def request(self, frame) -> None:
        import threading

        if threading.get_ident() == self.owner or self.loop is None:
            self.draw(frame)
            return
        with self._lock:
            self.handed_off += 1
            queued, self.pending = self.pending is not None, frame
        if not queued:
            self.loop.call_soon_threadsafe(self._run)

    def _run(self) -> None:
        with self._lock:
            frame, self.pending = self.pending, None
        if frame is not None:
            self.draw(frame)


def _vtk_output_to_file() -> None:
    """VTK's warnings and errors (the whole process's) into <temp folder>/humangen-vtk-errors.log
    (pyvista.set_error_output_file), not the kernel's stdout."""
    import tempfile
    from pathlib import Path

    import pyvista

    pyvista.set_error_output_file(str(Path(tempfile.gettempdir()) / "humangen-vtk-errors.log"))


def _iframe_widget(viewer, src, **kwargs):
    """trame-pyvista's iframe widget, its URL naming the trame server's websocket (see `session_url`)."""
    from trame_pyvista.jupyter import Widget

    return Widget(viewer, session_url(src), **kwargs)


def session_url(src: str) -> str:
    """The trame view's URL with `sessionURL`: without it trame's client first POSTs to a session launcher at
    <page>/paraview/, which this server does not run (the browser console's '405 Method Not Allowed'), then falls
    back to <host>/ws. A relative URL (jupyter-server-proxy) is left as it is: only the browser knows its base."""
    from urllib.parse import quote

    m = re.match(r"(https?)://([^/?#]+)(/(?:[^?#]*/)?)index\.html", src)
    if not m or "sessionURL=" in src:
        return src
    ws = f"{'wss' if m.group(1) == 'https' else 'ws'}://{m.group(2)}{m.group(3)}ws"
    return src + ("&" if "?" in src else "?") + "sessionURL=" + quote(ws, safe="")


def _trame(layers, shown, fps, up, unit_cm, size, title, frame_offset, view):
    if not trame_available():
        raise RuntimeError(f"show(backend='trame') needs pyvista's trame backend: pip install '{TRAME_PACKAGES}' "
                           f"(or use backend='html', which needs nothing more)")
    if poses.render_backend() == "matplotlib":
        raise RuntimeError("show(backend='trame') needs an OpenGL backend for VTK (EGL/OSMesa/X: "
                           f"{poses.INSTALL_HINT}); backend='html' works without one")
    _no_wasm_download()
    player = TramePlayer(layers, shown, up, unit_cm, size, title, frame_offset, view)
    return player.widget(fps)


def _no_wasm_download() -> None:
    """trame-pyvista's server loads trame-vtklocal, which downloads VTK's WebAssembly build from the internet at
    its first start (for a 'wasm' view this player never uses) and, offline, prints a connection traceback into
    the cell. An empty VTK_WASM_DIR_OVERRIDE makes it skip that; a value the user set is kept."""
    if "VTK_WASM_DIR_OVERRIDE" not in os.environ:
        import tempfile

        os.environ["VTK_WASM_DIR_OVERRIDE"] = tempfile.mkdtemp(prefix="humangen-no-vtk-wasm-")
