"""humangen.viz.player.show: the html fallback, the static strip, the backend choice and input errors (headless,
matplotlib-drawn frames, a synthetic skeleton)."""
import re

import numpy as np
import pytest

from humangen import paths
from humangen.io.bvh import read_bvh
from humangen.motion import Motion
from humangen.skeleton import Skeleton
from humangen.viz import player, poses, show

from conftest import shipped


def skeleton(extra: bool = False) -> Skeleton:
    # root, chest, head, left knee, left foot, right knee, right foot (cm, Y up, offsets from the parent)
    names = ["hips", "chest", "head", "lknee", "lfoot", "rknee", "rfoot"] + (["tail"] if extra else [])
    parents = [-1, 0, 1, 0, 3, 0, 5] + ([0] if extra else [])
    offsets = [(0, 0, 0), (0, 40, 0), (0, 35, 0), (12, -45, 0), (0, -48, 0), (-12, -45, 0), (0, -48, 0)]
    offsets += [(0, 0, -10)] if extra else []
    return Skeleton(names, np.array(parents), np.array(offsets, float), unit_cm=1.0)


def motion(t: int = 24, sk: Skeleton | None = None, shift: float = 0.0) -> Motion:
    sk = sk or skeleton()
    lrot = np.broadcast_to(np.eye(3), (t, sk.n_joints, 3, 3)).copy()
    a = 0.4 * np.sin(np.arange(t) / 3)
    c, s = np.cos(a), np.sin(a)
    swing = np.zeros((t, 3, 3))
    swing[:, 0, 0] = 1
    swing[:, 1, 1], swing[:, 1, 2], swing[:, 2, 1], swing[:, 2, 2] = c, -s, s, c  # about X: legs swing in Z
    lrot[:, 3], lrot[:, 5] = swing, swing.transpose(0, 2, 1)
    root = np.stack([np.zeros(t) + shift, np.full(t, 95.0), 4.0 * np.arange(t)], axis=1)
    return Motion(lrot, root, 120.0, sk, up_axis=1)


def n_frames_in(html: str) -> int:
    return len(re.findall(r'frames\[\d+\] = "data:image/', html))


@pytest.fixture(autouse=True)
def no_server(monkeypatch):
    monkeypatch.delenv("HUMANGEN_PLAYER_BACKEND", raising=False)
    monkeypatch.delenv("JPY_SESSION_NAME", raising=False)


def test_html_fallback_has_every_shown_frame():
    m = motion(24)
    out = player.show({"reference": m, "SLERP": motion(24, shift=3.0), "model": motion(24, shift=6.0)},
                      frames=range(2, 20), step=3, backend="html", renderer="matplotlib", size=(160, 180))
    html = out.data
    assert n_frames_in(html) == len(range(2, 20, 3)) == 6
    assert 'data-frames="6"' in html and 'data-first="2"' in html and 'data-last="17"' in html
    assert "<input" in html and "range" in html  # matplotlib's jshtml slider
    assert "reference, SLERP, model" in html


def test_html_default_step_plays_in_real_time():
    m = motion(24)  # 120 fps, shown at 30 fps: every 4th frame
    html = player.show(m, backend="html", renderer="matplotlib", size=(120, 140)).data
    assert n_frames_in(html) == 6
    html = player.show(m, frames=(0, 5), fps=120, backend="html", renderer="matplotlib", size=(120, 140)).data
    assert n_frames_in(html) == 5


def test_static_strip_is_a_png():
    out = player.show([motion(), motion(shift=2.0)], backend="static", renderer="matplotlib", size=(120, 140),
                      panels=3)
    assert out.data[:8] == b"\x89PNG\r\n\x1a\n"


def test_max_frames_guard():
    with pytest.raises(ValueError, match="max_frames=5.*step="):
        player.show(motion(24), step=1, max_frames=5, backend="html", renderer="matplotlib")


@pytest.mark.parametrize("motions, kw, match", [
    ({}, {}, "empty"),
    ({"a": motion(24), "b": motion(20)}, {}, "same length"),
    ({"a": motion(24), "b": motion(24, skeleton(extra=True))}, {}, "skeleton"),
    ({"a": motion(24)}, {"frames": range(20, 30)}, "outside"),
    ({"a": motion(24)}, {"frames": (5, 50)}, "within"),
    ({"a": motion(24)}, {"frames": range(3, 3)}, "no frame"),
    ({"a": np.zeros((3, 3))}, {}, "not a humangen.motion.Motion"),
    ({"a": motion(24)}, {"backend": "vr"}, "backend"),
    ({"a": motion(24)}, {"step": 0}, "step"),
    ({"a": motion(24), "b": motion(24)}, {"colors": ["red"]}, "colours"),
    ("not motions", {}, "expected a Motion"),
])
def test_bad_input(motions, kw, match):
    with pytest.raises(ValueError, match=match):
        player.show(motions, **{"renderer": "matplotlib", "backend": "html", **kw})


def test_auto_picks_html_without_a_server(monkeypatch):
    assert not player.in_jupyter_server()  # pytest is no Jupyter kernel
    assert player.choose_backend("auto") == "html"
    monkeypatch.setenv("HUMANGEN_PLAYER_BACKEND", "static")
    assert player.choose_backend("auto") == "static"
    assert player.choose_backend("html") == "html"


def test_auto_needs_a_jupyter_server_session(monkeypatch):
    class ZMQInteractiveShell:  # what IPython's get_ipython() returns in a kernel
        pass

    import IPython

    monkeypatch.setattr(IPython, "get_ipython", lambda: ZMQInteractiveShell())
    monkeypatch.delenv("CI", raising=False)
    assert not player.in_jupyter_server()  # a papermill/nbclient kernel: no JPY_SESSION_NAME
    monkeypatch.setenv("JPY_SESSION_NAME", "notebooks/00_data.ipynb")
    assert player.in_jupyter_server()
    monkeypatch.setattr(player, "trame_available", lambda: False)
    assert player.choose_backend("auto") == "html"


def test_colours_by_role():
    cols = player._colors(["reference", "SLERP", "model", "in-betweener"], None)
    assert cols[:3] == ["reference", "slerp", "model"] and cols[3] not in cols[:3]
    assert player._colors(["a"], {"a": "red"}) == ["red"]


@pytest.mark.skipif(poses.render_backend() == "matplotlib", reason="no off-screen OpenGL here")
def test_trame_player_moves_in_time():
    m = motion(24)
    lays = [poses.Layer(m.positions(), m.skeleton.bones(), "reference", "reference"),
            poses.Layer(motion(24, shift=4.0).positions(), m.skeleton.bones(), "model", "model")]
    p = player.TramePlayer(lays, list(range(0, 24, 2)), "y", 1.0, (160, 160), None, 0, {})
    try:
        before = np.array(p.plotter.actors["layer1"].mapper.dataset.points).copy()
        p.set_frame(10)
        after = np.array(p.plotter.actors["layer1"].mapper.dataset.points)
        assert p.frame == 10 and not np.allclose(before, after)
        with pytest.raises(ValueError):
            p.set_frame(99)
    finally:
        p.plotter.close()


def test_html_animation_is_the_same_bytes_every_time():
    """A stored notebook must not change when nothing did: matplotlib's random element ids are replaced by a
    digest of the frames, so two different animations still get different ids."""
    a = player.show(motion(), frames=range(0, 4), step=1, backend="html", renderer="matplotlib").data
    b = player.show(motion(), frames=range(0, 4), step=1, backend="html", renderer="matplotlib").data
    c = player.show(motion(shift=5.0), frames=range(0, 4), step=1, backend="html", renderer="matplotlib").data
    ids = [re.search(r"_anim_img([0-9a-f]{32})", h).group(1) for h in (a, b, c)]
    assert a == b and ids[0] == ids[1] != ids[2]


# --- nothing the project shows loads from the network --------------------------------------------------------------

# (a stored notebook holds the HTML JSON-escaped: a quote may follow a backslash)
EXTERNAL = re.compile(r"""<(?:link|script)\b[^>]*\b(?:href|src)\s*=\s*\\?["']?(?:https?:)?//"""
                      r"""|url\(\s*\\?["']?(?:https?:)?//|@import\s+\\?["'](?:https?:)?//""", re.I)


def test_the_html_player_needs_no_network():
    m = read_bvh(shipped("data/cmu-walk/08/08_01.bvh"))
    page = show(m, frames=range(0, 6), backend="html", renderer="matplotlib").data
    assert not EXTERNAL.search(page) and "font-awesome" not in page and 'class="fa ' not in page
    assert page.count("\u25b6") >= 1  # the play button has its symbol


def test_offline_refuses_an_icon_it_does_not_know():
    from humangen.viz.player import offline

    with pytest.raises(ValueError, match="network"):
        offline('<button><i class="fa fa-new-icon"></i></button>')


@pytest.mark.parametrize("where", ["notebooks", "reports/notebooks", "reports/book"])
def test_no_stored_notebook_or_book_page_loads_from_the_network(where):
    root = paths.ROOT / where
    files = sorted(root.rglob("*.ipynb" if "notebooks" in where else "*.html"))
    assert files, f"nothing under {where}"
    bad = [f.relative_to(paths.ROOT).as_posix() for f in files if EXTERNAL.search(f.read_text(errors="replace"))]
    assert not bad, f"these load scripts, styles or fonts from the network: {bad}"


def test_show_takes_the_unit_from_the_shipped_dataset():
    from humangen.viz.player import unit_of

    cmu = read_bvh(shipped("data/cmu-walk/08/08_01.bvh"))  # read_bvh's default: unit 1
    assert cmu.skeleton.unit_cm == 1.0 and unit_of(cmu) == pytest.approx(5.644)
    assert unit_of(read_bvh(shipped("data/bandai-walk-1/dataset-1_walk-back_sad_001.bvh"))) == 1.0
    assert unit_of(read_bvh(shipped("data/cmu-walk/08/08_01.bvh"), unit_cm=2.5)) == 2.5  # a unit given wins


def test_a_draw_asked_for_from_another_thread_runs_on_the_owners_loop():
    """What JupyterLab's comm subshells do to the slider's callback: it arrives on another thread. The draw must
    run on the thread that built the player (its asyncio loop), and a burst of requests draws the latest once."""
    import asyncio
    import threading

    from humangen.viz.player import MainThreadDraw

    drawn = []

    async def main():
        handoff = MainThreadDraw(lambda t: drawn.append((t, threading.get_ident())))
        workers = [threading.Thread(target=handoff.request, args=(t,)) for t in range(5)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        for _ in range(10):
            await asyncio.sleep(0.01)
        handoff.request(99)  # from the owner's own thread: drawn at once
        return threading.get_ident(), handoff

    owner, handoff = asyncio.run(main())
    assert drawn and all(tid == owner for _, tid in drawn)
    assert handoff.handed_off == 5  # what the JupyterLab test reads to know the subshell path was taken
    assert drawn[-1][0] == 99 and len(drawn) <= 3  # the burst coalesced: no backlog of draws


@pytest.mark.parametrize("src, want", [
    ("http://localhost:41887/index.html?ui=P_1&reconnect=auto",
     "http://localhost:41887/index.html?ui=P_1&reconnect=auto&sessionURL=ws%3A%2F%2Flocalhost%3A41887%2Fws"),
    ("https://hub.example/user/a/proxy/9000/index.html?ui=P",
     "https://hub.example/user/a/proxy/9000/index.html?ui=P&sessionURL=wss%3A%2F%2Fhub.example%2Fuser%2Fa%2Fproxy"
     "%2F9000%2Fws"),
    ("proxy/9000/index.html?ui=P", "proxy/9000/index.html?ui=P"),  # relative: the client finds its socket itself
])
def test_the_trame_view_names_its_websocket(src, want):
    """Without sessionURL trame's client first POSTs to a launcher at .../paraview/ (the console's 405)."""
    assert player.session_url(src) == want


@pytest.mark.skipif(poses.render_backend() == "matplotlib", reason="no off-screen OpenGL here")
def test_the_trame_legend_is_below_the_menu_bar():
    m = motion(24)
    lays = [poses.Layer(m.positions(), m.skeleton.bones(), "reference", "reference"),
            poses.Layer(motion(24, shift=4.0).positions(), m.skeleton.bones(), "slerp", "SLERP")]
    p = player.TramePlayer(lays, list(range(0, 24, 2)), "y", 1.0, (360, 400), None, 0, {})
    try:
        for i in range(2):
            x, y, _ = p.plotter.actors[f"legend{i}"].GetPositionCoordinate().GetValue()
            top_px = (1 - y) * 400 - player._LEGEND_LINE_PX  # the line's top, in pixels from the view's top
            assert top_px >= player._MENU_BOTTOM_PX, f"legend line {i} is under trame-pyvista's menu bar"
    finally:
        p.plotter.close()


def test_show_draws_a_cmu_bvh_at_real_size(monkeypatch):
    """No unit argument: show() takes CMU's 5.644 cm a unit from the shipped dataset, so the joints, bones and the
    50 cm floor grid are drawn to the body's scale (and _Scene's out-of-scale warning stays silent)."""
    import warnings

    seen = []
    scene = poses._Scene

    def spy(layers, up, unit_cm, *a, **k):
        seen.append(unit_cm)
        return scene(layers, up, unit_cm, *a, **k)

    monkeypatch.setattr(poses, "_Scene", spy)
    m = read_bvh(shipped("data/cmu-walk/08/08_01.bvh"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        show(m, frames=range(0, 2), backend="html", renderer="matplotlib", size=(120, 140))
    assert seen == [pytest.approx(5.644)]
