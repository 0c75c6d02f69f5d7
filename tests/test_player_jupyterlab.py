"""The trame player (humangen.viz.show) in a real JupyterLab with its default settings, driven from headless
Chromium: Play, Stop and the slider must move the drawn view and leave the kernel idle and answering.

Issue 21: JupyterLab 4.6 sends widget messages to kernel subshell threads by default (commsOverSubshells:
perCommTarget), and the player's slider callback rendered VTK there; Play then deadlocked the kernel. Only a real
server, kernel and browser show that, so this test starts all three (about 2 minutes). It is skipped where its
tools are missing (playwright, a Chromium, trame-pyvista, an OpenGL backend for VTK) or HUMANGEN_PLAYER_E2E=0;
`make test-player` installs the Python ones and runs it alone (HUMANGEN_PLAYER_E2E=require: a missing tool fails).
HUMANGEN_PLAYER_SHOTS=DIR keeps the screenshots and logs there.

By hand, with every step logged: python tests/test_player_jupyterlab.py [DIR [disabled]] ("disabled": with
commsOverSubshells set to it, to compare); HUMANGEN_PLAYER_E2E_CONTROL=unfixed puts the code before the fix back into
the notebook (a draw on the calling thread, VTK's output not redirected), and the test then fails on the hang.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BVH = ROOT / "data" / "cmu-walk" / "08" / "08_01.bvh"
FRAMES = list(range(130, 210, 4))  # what show(frames=range(130, 210)) shows of a 120 fps file at fps=30
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# what VTK printed, by the thousand, when it rendered on the wrong thread
VTK_FLOOD = ("Frame buffer object was not initialized correctly", "color attachment")
BUSY_LIMIT_S = 30.0  # longest a kernel may stay busy after the browser stopped asking it for frames


def chromium() -> str | None:
    for name in (os.environ.get("HUMANGEN_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def missing() -> str | None:
    """Why this test cannot run here, or None."""
    import importlib.util

    for mod, pkg in (("playwright", "playwright"), ("jupyterlab", "jupyterlab"), ("trame_pyvista", "trame-pyvista"),
                     ("ipywidgets", "ipywidgets"), ("anywidget", "anywidget")):
        if importlib.util.find_spec(mod) is None:
            return f"{pkg} is not installed (make test-player installs it)"
    if chromium() is None:
        return "no Chromium (apt-get install chromium, or HUMANGEN_CHROMIUM=/path/to/chrome)"
    from humangen.viz import poses

    if poses.render_backend() == "matplotlib":
        return f"no OpenGL backend for VTK ({poses.INSTALL_HINT})"
    return None


# --- the notebook, the server, the page ----------------------------------------------------------------------------

PROBE = """\
import json, threading
_probe_n = globals().get("_probe_n", 0) + 1
print("PROBE " + json.dumps({"n": _probe_n, "frame": w.player.frame, "slider": w.player.slider.value,
                             "handed_off": w.player.handoff.handed_off,
                             "unit_cm": round(viz.poses.GRID_CM / w.player.scene.grid, 3),
                             "threads": sorted({t.name.split("-")[0] for t in threading.enumerate()})}))"""


UNFIXED = """\
from humangen.viz import player as _p

def _draw_here(self, frame):
    self.handed_off += 1
    self.draw(frame)

_p.MainThreadDraw.request = _draw_here
_p._vtk_output_to_file = lambda: None"""


def write_notebook(path: Path) -> None:
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3 (ipykernel)", "language": "python"}
    nb.cells = [
        nbformat.v4.new_code_cell("from humangen import viz\nfrom humangen.fills import fill_slerp\n"
                                  "from humangen.io.bvh import read_bvh\n\n"
                                  f"m = read_bvh({str(BVH)!r})\nf = fill_slerp(m, [(150, 190)])"),
        nbformat.v4.new_code_cell('w = viz.show({"reference": m, "SLERP": f}, frames=range(130, 210))\nw'),
        nbformat.v4.new_code_cell(PROBE),
    ]
    if os.environ.get("HUMANGEN_PLAYER_E2E_CONTROL") == "unfixed":
        # the negative control: the code before the fix (draw on whatever thread calls, VTK's output not
        # redirected), to see this test fail on the hang
        nb.cells.insert(1, nbformat.v4.new_code_cell(UNFIXED))
    nbformat.write(nb, path)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = children(todo.pop())
        out += kids
        todo += kids
    return out


def children(pid: int) -> list[int]:
    """The processes whose parent is pid (Linux /proc; empty elsewhere)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


class Lab:
    """A JupyterLab server on localhost in a fresh folder with fresh (default) settings, a token and a log."""

    def __init__(self, work: Path, comms: str | None = None):
        self.work, self.port, self.token = work, free_port(), secrets.token_hex(16)
        self.base = f"http://127.0.0.1:{self.port}"
        env = {k: v for k, v in os.environ.items()
               if k not in ("CI", "HUMANGEN_PLAYER_BACKEND", "HUMANGEN_VIZ_BACKEND", "JPY_SESSION_NAME")}
        # no user or site settings: what JupyterLab ships is what is tested (commsOverSubshells: perCommTarget)
        for var in ("JUPYTERLAB_SETTINGS_DIR", "JUPYTERLAB_WORKSPACES_DIR", "JUPYTER_CONFIG_DIR", "JUPYTER_DATA_DIR",
                    "JUPYTER_RUNTIME_DIR", "IPYTHONDIR"):
            d = work / var.lower()
            d.mkdir()
            env[var] = str(d)
        if comms:  # a user setting, to compare with the default by hand (python tests/... DIR disabled)
            cfg = work / "jupyterlab_settings_dir" / "@jupyterlab" / "apputils-extension"
            cfg.mkdir(parents=True)
            (cfg / "kernels-settings.jupyterlab-settings").write_text(json.dumps({"commsOverSubshells": comms}))
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
        write_notebook(work / "player.ipynb")
        self.log_path = work / "lab.log"
        self._log = open(self.log_path, "wb")
        # its own session, so teardown can end the server and the kernels it started, and nothing else
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "jupyter", "lab", "--allow-root", "--no-browser", f"--port={self.port}",
             "--ServerApp.ip=127.0.0.1", f"--IdentityProvider.token={self.token}", f"--ServerApp.root_dir={work}",
             "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"],
            cwd=work, env=env, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + 90
        while True:
            try:
                self.api("status")
                break
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"JupyterLab did not start: {self.log()[-2000:]}") from None
                time.sleep(0.5)

    def api(self, path: str):
        req = urllib.request.Request(f"{self.base}/api/{path}", headers={"Authorization": f"token {self.token}"})
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read() or b"null")

    def lab_setting(self, plugin: str, key: str) -> str:
        """The value JupyterLab uses: the user's setting, else its schema's default."""
        req = urllib.request.Request(f"{self.base}/lab/api/settings/{plugin}",
                                     headers={"Authorization": f"token {self.token}"})
        with urllib.request.urlopen(req, timeout=10) as r:
            got = json.loads(r.read())
        if key in (got.get("settings") or {}):
            return f"{got['settings'][key]} (user setting)"
        return f"{got['schema']['properties'][key]['default']} (default)"

    def kernel_state(self) -> str:
        kernels = self.api("kernels")
        return kernels[0]["execution_state"] if kernels else "none"

    def wait_idle(self, limit_s: float) -> float:
        """Seconds until the kernel reports idle; AssertionError (the hang) if it stays busy past limit_s."""
        t0 = time.monotonic()
        state = self.kernel_state()
        while state != "idle":
            assert time.monotonic() - t0 < limit_s, (f"kernel still {state!r} after {limit_s:.0f} s: the player hangs "
                                                     f"it (issue 21)")
            time.sleep(0.25)
            state = self.kernel_state()
        return time.monotonic() - t0

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def close(self) -> None:
        if self.proc.poll() is not None:
            self._log.close()
            return
        kernels = children(self.proc.pid)  # jupyter_client starts each kernel in a session of its own
        try:
            for k in self.api("kernels"):
                req = urllib.request.Request(f"{self.base}/api/kernels/{k['id']}", method="DELETE",
                                             headers={"Authorization": f"token {self.token}"})
                urllib.request.urlopen(req, timeout=10).close()
        except OSError:
            pass
        for sig, wait in ((signal.SIGTERM, 20), (signal.SIGKILL, 10)):
            try:
                os.killpg(self.proc.pid, sig)  # the group this Popen started: the server and its kernels
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
                break
            except subprocess.TimeoutExpired:
                continue
        for pid in kernels:  # one that hung past the server's shutdown
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self._log.close()


class Page:
    """The notebook open in headless Chromium, with the player's controls and a record of what happened."""

    def __init__(self, browser, lab: Lab, shots: Path):
        self.lab, self.shots, self.notes = lab, shots, []
        self.page = browser.new_page(viewport={"width": 1100, "height": 1000})
        self.console = []
        self.page.on("console", lambda m: self.console.append(f"{m.type}: {m.text}"))
        self.page.on("response", lambda r: r.status >= 400 and self.console.append(f"HTTP {r.status} {r.url}"))
        self.t0 = time.monotonic()

    def note(self, text: str) -> None:
        self.notes.append(f"{time.monotonic() - self.t0:6.1f}s {text}")
        with open(self.shots / "steps.log", "a") as f:  # as it happens: a hung run still shows how far it got
            f.write(self.notes[-1] + "\n")

    def shot(self, name: str) -> bytes:
        png = self.page.locator("iframe.pyvista").screenshot()
        (self.shots / f"{name}.png").write_bytes(png)
        return png

    def readout(self) -> str:
        return self.page.locator(".widget-readout").first.inner_text().strip()

    def open_and_run_all(self) -> None:
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        pg = self.page
        pg.goto(f"{self.lab.base}/lab/tree/player.ipynb?token={self.lab.token}")
        pg.wait_for_selector(".jp-Notebook", timeout=90_000)
        pg.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=90_000)
        self.note("notebook open, kernel idle")
        # a click that lands while JupyterLab is still laying the page out can be lost: try again until a cell runs
        for attempt in range(5):
            pg.click(".lm-MenuBar-itemLabel:text-is('Run')")
            pg.click(".lm-Menu-itemLabel:text-is('Run All Cells')")
            try:
                pg.wait_for_selector(".jp-InputPrompt:has-text('[*]'), .jp-InputPrompt:has-text('[1]')",
                                     timeout=10_000)
                break
            except PlaywrightTimeout:
                pg.keyboard.press("Escape")
        else:
            raise AssertionError("Run All Cells did not start the notebook")
        pg.wait_for_selector(".jp-InputPrompt:has-text('[1]')", timeout=120_000)
        self.note("the first cell ran")
        pg.wait_for_selector(".widget-play", timeout=180_000)
        self.wait_probe(1, 120)
        self.note("all cells ran: the player is shown")

    def wait_view(self, limit_s: float = 60) -> bytes:
        """Until trame's view inside the iframe shows the scene (the page draws it a while after the widget)."""
        t0 = time.monotonic()
        while True:
            png = self.page.locator("iframe.pyvista").screenshot()
            if drawn(png) > 0.02:
                return png
            assert time.monotonic() - t0 < limit_s, f"the trame view drew nothing in {limit_s:.0f} s"
            time.sleep(0.5)

    def run_probe(self, n: int, limit_s: float = BUSY_LIMIT_S) -> dict:
        """Run the probe cell again: a kernel that answers within limit_s, and what it last drew."""
        cell = self.page.locator(".jp-Notebook .jp-Cell").last
        cell.locator(".jp-InputPrompt").click()
        self.page.keyboard.press("Control+Enter")
        return self.wait_probe(n, limit_s)

    def wait_probe(self, n: int, limit_s: float) -> dict:
        cell = self.page.locator(".jp-Notebook .jp-Cell").last
        t0 = time.monotonic()
        while True:
            text = cell.locator(".jp-OutputArea").inner_text() if cell.locator(".jp-OutputArea").count() else ""
            for line in text.splitlines():
                if line.startswith("PROBE "):
                    got = json.loads(line[6:])
                    if got["n"] == n:
                        return got
            if "Error" in text or "Traceback" in text:
                raise AssertionError(f"the probe cell failed: {text[-1500:]}")
            assert time.monotonic() - t0 < limit_s, (f"the kernel did not answer a cell within {limit_s:.0f} s "
                                                     f"(state {self.lab.kernel_state()!r}): it hangs (issue 21)")
            time.sleep(0.25)

    def button(self, icon: str):
        return self.page.locator(f".widget-play button:has(i.fa-{icon})")

    def play_to(self, last: str, limit_s: float) -> list[tuple[float, str]]:
        """Click Play; the readouts seen, with times, until the readout shows `last`."""
        seen = [(0.0, self.readout())]
        self.button("play").click()
        t0 = time.monotonic()
        while seen[-1][1] != last:
            assert time.monotonic() - t0 < limit_s, (f"Play: the readout did not reach {last} in {limit_s:.0f} s "
                                                     f"(seen {[r for _, r in seen]})")
            time.sleep(0.05)
            r = self.readout()
            if r != seen[-1][1]:
                seen.append((round(time.monotonic() - t0, 2), r))
        return seen


def drawn(png: bytes) -> float:
    """Share of a view screenshot's pixels below the menu bar that are not near-white: the floor grid and the
    skeletons; about 0 for a view that has not drawn yet."""
    import numpy as np
    from PIL import Image

    gray = np.asarray(Image.open(io.BytesIO(png)).convert("L"))[70:]
    return float((gray < 200).mean())


def image_change(a: bytes, b: bytes) -> float:
    """Mean absolute difference of two PNG screenshots, 0-255."""
    import numpy as np
    from PIL import Image

    x, y = (np.asarray(Image.open(io.BytesIO(p)).convert("L"), dtype=float) for p in (a, b))
    if x.shape != y.shape:
        return 255.0
    return float(np.abs(x - y).mean())


class Watchdog:
    """Past limit_s, ends every process this run started (server, kernel, browser, playwright's driver), so a hang
    that no single wait catches still fails the test instead of holding it."""

    def __init__(self, limit_s: float):
        import threading

        self.fired = False
        self.timer = threading.Timer(limit_s, self._fire)
        self.timer.daemon = True
        self.timer.start()

    def _fire(self) -> None:
        self.fired = True
        for pid in reversed(descendants(os.getpid())):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def cancel(self) -> None:
        self.timer.cancel()


TOTAL_LIMIT_S = 420.0  # a passing run takes 1-2 minutes on a busy 2-core machine


def drive(shots: Path, comms: str | None = None) -> dict:
    """Start JupyterLab, play the notebook's player from Chromium, assert every step; a summary of what was seen."""
    from playwright.sync_api import sync_playwright

    shots.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="humangen-lab-"))
    t_start = time.monotonic()
    watchdog = Watchdog(TOTAL_LIMIT_S)
    lab = Lab(work, comms)
    summary: dict = {"shots": str(shots)}
    page = None
    try:
        summary["commsOverSubshells"] = lab.lab_setting("@jupyterlab/apputils-extension:kernels-settings",
                                                        "commsOverSubshells")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium(), headless=True, args=CHROMIUM_ARGS)
            try:
                page = Page(browser, lab, shots)
                page.note(f"JupyterLab up, commsOverSubshells: {summary['commsOverSubshells']}")
                page.open_and_run_all()
                page.wait_view()
                time.sleep(1.0)
                assert page.readout() == str(FRAMES[0])
                first = page.shot("0-first-frame")
                summary["first_drawn"] = round(drawn(first), 3)
                page.note(f"view drawn at frame {page.readout()}")

                # (1) Play runs to the last frame; the kernel drew it and is idle; the image in the page changed
                seen = page.play_to(str(FRAMES[-1]), limit_s=90)
                page.note(f"Play: readout {seen[0][1]} -> {seen[-1][1]} in {seen[-1][0]} s ({len(seen)} readouts)")
                summary["play_readouts"] = seen
                summary["play_idle_after_s"] = round(lab.wait_idle(BUSY_LIMIT_S), 2)
                page.note(f"kernel idle {summary['play_idle_after_s']} s after the last frame")
                probe = page.run_probe(2)
                page.note(f"probe after Play: {probe}")
                summary["probe_after_play"] = probe
                assert probe["frame"] == FRAMES[-1], f"Play ended at {FRAMES[-1]} but the view drew {probe['frame']}"
                assert probe["slider"] == FRAMES[-1]
                time.sleep(1.5)  # the last image on its way to the browser
                last = page.shot("1-after-play")
                summary["play_image_change"] = round(image_change(first, last), 2)
                assert drawn(last) > 0.02, "after Play the view is blank"
                assert summary["play_image_change"] > 1.0, "Play: the drawn image did not change"

                # (2) Stop during a second Play: back to the first frame, and it stays there
                page.button("play").click()
                t0 = time.monotonic()
                while page.readout() in (str(FRAMES[-1]), str(FRAMES[0])) and time.monotonic() - t0 < 30:
                    time.sleep(0.05)
                at = page.readout()
                page.button("stop").click()
                page.note(f"Stop clicked at readout {at}")
                time.sleep(1.0)
                summary["stop_idle_after_s"] = round(lab.wait_idle(BUSY_LIMIT_S), 2)
                stopped = page.readout()
                time.sleep(1.5)
                assert page.readout() == stopped == str(FRAMES[0]), (f"Stop: readout {stopped} then "
                                                                     f"{page.readout()}, expected {FRAMES[0]} to stay")
                probe = page.run_probe(3)
                summary["probe_after_stop"] = probe
                assert probe["frame"] == FRAMES[0], f"after Stop the view drew {probe['frame']}, not {FRAMES[0]}"
                time.sleep(1.0)
                after_stop = page.shot("2-after-stop")
                summary["stop_image_vs_first"] = round(image_change(first, after_stop), 2)
                assert summary["stop_image_vs_first"] < 2.0, "after Stop the view does not show the first frame again"
                page.note(f"Stop: back at {stopped}, kernel idle; image vs the first {summary['stop_image_vs_first']}")

                # (3) the slider: its handle dragged two thirds along; the view follows
                slider = page.page.locator(".widget-readout").first.locator("xpath=..")
                hb, tb = slider.locator(".noUi-handle").bounding_box(), slider.locator(".noUi-base").bounding_box()
                y = hb["y"] + hb["height"] / 2
                page.page.mouse.move(hb["x"] + hb["width"] / 2, y)
                page.page.mouse.down()
                page.page.mouse.move(tb["x"] + 0.66 * tb["width"], y, steps=8)
                page.page.mouse.up()
                time.sleep(1.0)
                summary["slider_idle_after_s"] = round(lab.wait_idle(BUSY_LIMIT_S), 2)
                slid = page.readout()
                assert slid not in (str(FRAMES[0]), str(FRAMES[-1])), f"the slider drag left the readout at {slid}"
                probe = page.run_probe(4)
                summary["probe_after_slider"] = probe
                assert probe["frame"] == int(slid), f"slider at {slid} but the view drew {probe['frame']}"
                time.sleep(1.5)
                slider_img = page.shot("3-after-slider")
                summary["slider_image_change"] = round(image_change(after_stop, slider_img), 2)
                assert summary["slider_image_change"] > 1.0, "the slider moved but the drawn image did not change"
                page.note(f"slider: readout {slid}, the view drew {probe['frame']}")

                # what the run says about the rest of the issue
                summary["subshell_thread_seen"] = "subshell" in probe["threads"]
                assert probe["handed_off"] > 0 or "disabled" in summary["commsOverSubshells"], (
                    "no widget message came from another thread: this run did not test what issue 21 is about")
                assert probe["unit_cm"] == pytest.approx(5.644), "a CMU BVH is drawn at real size (unit_of)"
                page.page.screenshot(path=str(shots / "4-notebook.png"))
            finally:
                if page is not None:
                    with contextlib.suppress(Exception):  # the browser may be gone (the watchdog)
                        page.page.screenshot(path=str(shots / "page-at-end.png"))
                    (shots / "console.log").write_text("\n".join(page.console))
                    summary["steps"] = page.notes
                    summary["console_errors"] = [c for c in page.console if c.startswith(("error", "HTTP"))]
                with contextlib.suppress(Exception):
                    browser.close()
        log = lab.log()
        summary["vtk_flood_lines"] = sum(log.count(s) for s in VTK_FLOOD)
        assert summary["vtk_flood_lines"] == 0, "VTK's errors reached the kernel's output (see lab.log)"
        assert not [c for c in summary["console_errors"] if "/paraview/" in c], "trame's client asked for a launcher"
        summary["wall_s"] = round(time.monotonic() - t_start, 1)
        return summary
    except Exception as e:
        if watchdog.fired:
            raise AssertionError(f"the run took more than {TOTAL_LIMIT_S:.0f} s and was ended: {e}") from e
        raise
    finally:
        watchdog.cancel()
        lab.close()
        shutil.copy(lab.log_path, shots / "lab.log")
        (shots / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
        shutil.rmtree(work, ignore_errors=True)


WANTED = os.environ.get("HUMANGEN_PLAYER_E2E", "auto")  # auto: run where the tools are; require; 0: never
WHY_NOT = "HUMANGEN_PLAYER_E2E=0" if WANTED == "0" else missing()


@pytest.mark.skipif(WHY_NOT is not None and WANTED != "require", reason=str(WHY_NOT))
def test_play_stop_and_slider_in_jupyterlab_with_default_settings(tmp_path):
    assert WHY_NOT is None, f"make test-player cannot run the player test: {WHY_NOT}"
    shots = Path(os.environ["HUMANGEN_PLAYER_SHOTS"]) if os.environ.get("HUMANGEN_PLAYER_SHOTS") else tmp_path
    summary = drive(shots)
    print(json.dumps(summary, indent=1, default=str))
    assert summary["commsOverSubshells"] == "perCommTarget (default)"


if __name__ == "__main__":
    if WHY_NOT:
        sys.exit(f"cannot run: {WHY_NOT}")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit("SIGTERM"))  # so a timeout still runs the clean-up
    out = Path(sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="humangen-player-e2e-"))
    t = time.monotonic()
    try:
        s = drive(out, comms=sys.argv[2] if len(sys.argv) > 2 else None)
        print(json.dumps(s, indent=1, default=str))
        print(f"PASS in {time.monotonic() - t:.0f} s; screenshots and logs in {out}")
    except BaseException:
        print(f"FAIL after {time.monotonic() - t:.0f} s; screenshots and logs in {out}")
        raise
