import subprocess
import sys

import numpy as np
import pytest

from humangen import choicefile, cli
from humangen.io.bvh import read_bvh
from humangen.paths import DATA, ROOT

from test_bvh import SIX

SHIPPED = DATA / "cmu-walk" / "08" / "08_03.bvh"
BANDAI = DATA / "bandai-walk-1" / "dataset-1_walk-back_sad_001.bvh"  # a held-out (test) style
CMU_MODEL = ROOT / "reports" / "models" / "inbetween.pt"  # notebook 41's, trained on cmu-walk at 120 fps


def test_parse_frames():
    assert cli.parse_frames(["120:160"], 500) == [(119, 160)]
    assert cli.parse_frames(["300:320,10:20"], 500) == [(9, 20), (299, 320)]
    for bad, msg in [("0:10", "START"), ("10:600", "STOP"), ("a:b", "START:STOP"), ("10:5", "START")]:
        with pytest.raises(ValueError, match=msg):
            cli.parse_frames([bad], 500)
    with pytest.raises(ValueError, match="overlap"):
        cli.parse_frames(["10:30", "20:40"], 500)


def test_inpaint_slerp_on_a_shipped_bvh(tmp_path):
    out = tmp_path / "filled.bvh"
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:140", "--method", "slerp", "-o", str(out)]) == 0
    a, b = read_bvh(SHIPPED), read_bvh(out)
    assert b.n_frames == a.n_frames and b.skeleton.names == a.skeleton.names
    np.testing.assert_allclose(b.lrot[:99], a.lrot[:99], atol=1e-6)
    assert np.abs(b.lrot[100:140] - a.lrot[100:140]).max() > 1e-3


@pytest.mark.parametrize("path, frames", [(SHIPPED, (100, 140)), (BANDAI, (40, 70))])
def test_inpaint_with_the_default_model_on_cmu_and_bandai_files(tmp_path, path, frames):
    """The default (walk-mix) model takes a CMU file (31 joints, 120 fps, CMU units) and a Bandai one (22 joints,
    30 fps, cm, a translation on every joint) as they are: the known frames come back as written, the gap closer to
    the real motion than holding the pose."""
    if not cli.DEFAULT_MODEL.exists():
        pytest.skip(f"{cli.DEFAULT_MODEL} is written by the paper profile's notebook 42")
    a0, b0 = frames
    out = tmp_path / "filled.bvh"
    r = subprocess.run([sys.executable, "-m", "humangen", "inpaint", str(path), "--frames", f"{a0}:{b0}",
                        "-o", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "retargeted" in r.stdout
    a, b = read_bvh(path), read_bvh(out)
    assert b.skeleton.names == a.skeleton.names and b.n_frames == a.n_frames
    np.testing.assert_allclose(b.lrot[:a0 - 1], a.lrot[:a0 - 1], atol=1e-5)
    np.testing.assert_allclose(b.lrot[b0 + 1:], a.lrot[b0 + 1:], atol=1e-5)
    err = np.abs(b.positions()[a0:b0] - a.positions()[a0:b0]).mean()
    hold = np.abs(a.positions()[a0 - 1][None] - a.positions()[a0:b0]).mean()
    assert err < hold


def test_inpaint_errors_are_clear(tmp_path, capsys):
    other = tmp_path / "other.bvh"
    other.write_text(SIX)
    model = cli.DEFAULT_MODEL
    if model.exists():
        assert cli.main(["inpaint", str(other), "--frames", "1:2", "-o", str(tmp_path / "o.bvh")]) == 2
        assert "skeleton" in capsys.readouterr().err
    assert cli.main(["inpaint", str(tmp_path / "missing.bvh"), "--frames", "1:2", "--method", "slerp",
                     "-o", str(tmp_path / "o.bvh")]) == 2
    assert "missing.bvh" in capsys.readouterr().err
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "1:2", "--model", str(tmp_path / "none.pt"),
                     "-o", str(tmp_path / "o.bvh")]) == 2
    assert "none.pt" in capsys.readouterr().err
    assert not (tmp_path / "o.bvh").exists()


# --- every user error: exit 2, one "humangen inpaint: error:" line, nothing written --------------------------------


def _bad_models(tmp_path):
    import pickle

    import torch

    good = cli.DEFAULT_MODEL
    cases = {}
    (tmp_path / "random.pt").write_bytes(np.random.default_rng(0).bytes(4096))
    cases["random bytes"] = tmp_path / "random.pt"
    if good.exists():
        (tmp_path / "short.pt").write_bytes(good.read_bytes()[:5000])
        cases["truncated"] = tmp_path / "short.pt"
    (tmp_path / "empty.pt").write_bytes(b"")
    cases["empty"] = tmp_path / "empty.pt"
    (tmp_path / "folder.pt").mkdir()
    cases["directory"] = tmp_path / "folder.pt"
    cases["/dev/null"] = "/dev/null"
    torch.save({"format": "humangen-inbetween-1", "config": {"arch": {}}, "model": {}}, tmp_path / "shape.pt")
    cases["wrong shape"] = tmp_path / "shape.pt"
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    cases["another program's"] = tmp_path / "other.pt"

    class Evil:
        def __reduce__(self):
            return (open, (str(tmp_path / "PWNED"), "w"))

    (tmp_path / "evil.pt").write_bytes(pickle.dumps({"format": "humangen-inbetween-1", "x": Evil()}))
    cases["malicious pickle"] = tmp_path / "evil.pt"
    return cases


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("humangen inpaint: error: "), err
    assert "Traceback" not in err[0] and "weights_only" not in err[0]
    return err[0]


def test_bad_models_get_one_clear_line(tmp_path, capsys):
    out = tmp_path / "o.bvh"
    for what, model in _bad_models(tmp_path).items():
        rc = cli.main(["inpaint", str(SHIPPED), "--frames", "100:140", "--model", str(model), "-o", str(out)])
        assert rc == 2, what
        line = _one_error_line(capsys)
        assert str(model) in line, (what, line)
        assert not out.exists()
    assert not (tmp_path / "PWNED").exists()  # nothing a file names is ever unpickled


def test_bad_outputs_are_refused(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    for bad in [tmp_path, tmp_path / "afile" / "o.bvh"]:
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:140", "--method", "slerp", "-o", str(bad)]) == 2
        assert str(bad) in _one_error_line(capsys)
    copy = tmp_path / "in.bvh"
    copy.write_bytes(SHIPPED.read_bytes())
    assert cli.main(["inpaint", str(copy), "--frames", "100:140", "--method", "slerp", "-o", str(copy)]) == 2
    assert "--force" in _one_error_line(capsys)
    assert copy.read_bytes() == SHIPPED.read_bytes()
    assert cli.main(["inpaint", str(copy), "--frames", "100:140", "--method", "slerp", "-o", str(copy),
                     "--force"]) == 0
    assert copy.read_bytes() != SHIPPED.read_bytes()


def test_a_30_fps_file_is_resampled_to_the_models_rate_and_back(tmp_path):
    from humangen.fills import InbetweenFill, fill_slerp
    from humangen.io.bvh import write_bvh
    from humangen.metrics import joint_position_error_cm
    from humangen.motion import resample

    if not CMU_MODEL.exists():
        pytest.skip("no committed CMU-only in-betweener")
    m30 = resample(read_bvh(SHIPPED)[1:], 30.0)
    write_bvh(m30, tmp_path / "in30.bvh")
    m30 = read_bvh(tmp_path / "in30.bvh")
    specs = [f"{a}:{a + 8}" for a in range(20, m30.n_frames - 20, 20)]
    out = tmp_path / "out30.bvh"
    assert cli.main(["inpaint", str(tmp_path / "in30.bvh"), "--frames", ",".join(specs), "--model", str(CMU_MODEL),
                     "-o", str(out)]) == 0
    filled = read_bvh(out)
    assert filled.fps == pytest.approx(30.0) and filled.n_frames == m30.n_frames
    gaps = cli.parse_frames(specs, m30.n_frames)
    gap_frames = np.concatenate([np.arange(a + 1, b) for a, b in gaps])
    known = np.setdiff1d(np.arange(m30.n_frames), gap_frames)
    np.testing.assert_allclose(filled.lrot[known], m30.lrot[known], atol=1e-5)
    model_err = joint_position_error_cm(filled, m30, gap_frames)
    slerp_err = joint_position_error_cm(fill_slerp(m30, gaps, root="lerp"), m30, gap_frames)
    assert model_err < 0.9 * slerp_err  # 8 frames at 30 fps are 32 at the model's 120: it beats SLERP there
    # run as if it were 120 fps (what the CLI did before): another, worse answer
    naive = InbetweenFill.from_checkpoint(CMU_MODEL)._fill(m30, gaps, "lerp")
    assert joint_position_error_cm(naive, m30, gap_frames) > model_err


def test_user_errors_exit_2_without_a_traceback(tmp_path):
    """As a user runs it: a separate process, so warnings and tracebacks would show on stderr."""
    broken = tmp_path / "broken.bvh"
    broken.write_text(SIX[:250])
    (tmp_path / "random.pt").write_bytes(b"\x00\x01 not a checkpoint" * 50)
    ok = ["--frames", "100:140", "-o", str(tmp_path / "o.bvh")]
    cases = [[str(SHIPPED), "--frames", "0:10", "--method", "slerp", "-o", str(tmp_path / "o.bvh")],
             [str(tmp_path / "missing.bvh"), *ok, "--method", "slerp"],
             [str(broken), *ok, "--method", "slerp"],
             [str(SHIPPED), *ok, "--model", str(tmp_path / "random.pt")],
             [str(SHIPPED), *ok, "--model", str(tmp_path)],
             [str(SHIPPED), "--frames", "100:140", "--method", "slerp", "-o", str(tmp_path)],
             [str(SHIPPED), *ok, "--method", "slerp", "--device", "tpu"]]
    # all at once: each is a process of its own, and most of its time is importing torch
    procs = [(args, subprocess.Popen([sys.executable, "-m", "humangen", "inpaint", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=ROOT)) for args in cases]
    try:
        for args, proc in procs:
            _, err = proc.communicate(timeout=300)
            lines = err.strip().splitlines()
            assert proc.returncode == 2, (args, err)
            assert "Traceback" not in err and len(lines) == 1, (args, err)
            assert lines[0].startswith("humangen inpaint: error: "), lines
    finally:
        for _, proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert not (tmp_path / "o.bvh").exists()


def test_checkpoint_errors_name_the_file_for_odd_contents(tmp_path):
    import torch

    from humangen import checkpoints
    from humangen.fills import LatentFill

    odd = tmp_path / "odd.pt"
    torch.save({"format": ["a list"], "config": {}, "model": {}}, odd)
    with pytest.raises(checkpoints.CheckpointError, match="odd.pt: not a humangen checkpoint"):
        checkpoints.load(odd, "pose")
    wrong = tmp_path / "wrong.pt"
    torch.save({"format": checkpoints.FORMATS["pose"], "config": {"model": "vae", "input_dim": 189,
                "joints": ["Hips"]}, "model": {"encoder.0.weight": torch.zeros(2, 2)}, "normalizer": {}}, wrong)
    with pytest.raises(checkpoints.CheckpointError, match=r"wrong.pt: damaged or incompatible checkpoint \(.*encoder"):
        LatentFill.from_checkpoint(wrong, device="cpu")
    with pytest.raises(ValueError, match="device"):
        LatentFill.from_checkpoint(wrong, device="tpu")


def test_up_axis_follows_the_joint_map_unless_told():
    from humangen import retarget as rt

    assert cli.up_axis("auto", rt.SMPL_MAP) == 2 and cli.up_axis("auto", rt.CMU_MAP) == 1
    assert cli.up_axis("y", rt.SMPL_MAP) == 1 and cli.up_axis("z", rt.BANDAI_MAP) == 2


def test_a_missing_default_model_says_what_to_pass(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "DEFAULT_MODEL", tmp_path / "absent.pt")
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:140", "-o", str(tmp_path / "o.bvh")]) == 2
    line = _one_error_line(capsys)
    assert "absent.pt" in line and "--model" in line and "--method slerp" in line


# --- issue 20's second sweep: what -o and the input may be, untrained and too-long cases ---------------------------


def test_o_through_a_symlink_writes_its_target_and_keeps_the_link(tmp_path):
    target, link = tmp_path / "target.bvh", tmp_path / "link.bvh"
    target.write_text("old")
    link.symlink_to(target)
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:110", "--method", "slerp", "-o", str(link)]) == 0
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert read_bvh(target).n_frames == read_bvh(SHIPPED).n_frames


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_o_or_input_that_is_not_a_regular_file_is_refused(tmp_path, kind, capsys):
    import os

    if kind == "fifo":
        special = tmp_path / "pipe"
        os.mkfifo(special)
    else:
        special = tmp_path / "null"
        os.symlink("/dev/null", special)  # a link to a device node: refused like the node itself
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:110", "--method", "slerp", "-o", str(special)]) == 2
    assert "not a regular file" in capsys.readouterr().err
    if kind == "fifo":  # reading a FIFO would block forever: refused at once
        assert cli.main(["inpaint", str(special), "--frames", "100:110", "--method", "slerp",
                         "-o", str(tmp_path / "o.bvh")]) == 2
        assert "not a regular file" in capsys.readouterr().err


def test_an_untrained_checkpoint_is_refused(tmp_path, capsys):
    from humangen import checkpoints

    if not CMU_MODEL.exists():
        pytest.skip(f"{CMU_MODEL} is written by the paper profile's notebook 41")
    ck = checkpoints.load(CMU_MODEL, "inbetween")
    checkpoints.save(tmp_path / "untrained.pt", "inbetween", {**{k: v for k, v in ck.items()
                                                                if k not in ("format", "torch")}, "step": 0})
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:110", "--model", str(tmp_path / "untrained.pt"),
                     "-o", str(tmp_path / "o.bvh")]) == 2
    assert "untrained model" in capsys.readouterr().err and not (tmp_path / "o.bvh").exists()


def test_a_gap_longer_than_the_training_warns(capsys):
    cli._warn_long_gaps([(99, 700)], 120.0, {"max_gap": 120, "fps": 30.0})
    assert "100:700 are longer than the 4 s" in capsys.readouterr().err
    cli._warn_long_gaps([(99, 500)], 120.0, {"max_gap": 120, "fps": 30.0})
    assert capsys.readouterr().err == ""


def test_an_unknown_skeleton_is_one_line(tmp_path, capsys):
    if not cli.DEFAULT_MODEL.exists():
        pytest.skip(f"{cli.DEFAULT_MODEL} is written by the paper profile's notebook 42")
    lines = ["HIERARCHY", "ROOT Foo", "{", " OFFSET 0 0 0", " CHANNELS 6 Xposition Yposition Zposition Zrotation "
             "Xrotation Yrotation", " JOINT Bar", " {", "  OFFSET 0 10 0", "  CHANNELS 3 Zrotation Xrotation Yrotation",
             "  End Site", "  {", "   OFFSET 0 5 0", "  }", " }", "}", "MOTION", "Frames: 20", "Frame Time: 0.0333333"]
    lines += [f"0 0 {i} 0 0 0 0 0 0" for i in range(20)]
    f = tmp_path / "unknown.bvh"
    f.write_text("\n".join(lines) + "\n")
    assert cli.main(["inpaint", str(f), "--frames", "5:10", "-o", str(tmp_path / "o.bvh")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no joint map fits" in err and "cmu, bandai, smpl" in err


# --- motion matching beside the default model (humangen.matching) --------------------------------------------------


def test_the_default_model_is_blended_with_motion_matching_unless_told_not_to(tmp_path):
    if not (cli.DEFAULT_MODEL.exists() and cli.DEFAULT_MATCH.exists()):
        pytest.skip(f"{cli.DEFAULT_MATCH} is written by the paper profile's notebook 42")
    outs = {}
    for match in (None, "none", str(cli.DEFAULT_MATCH)):
        out = tmp_path / f"filled-{match}.bvh"
        extra = [] if match is None else ["--match", match]
        r = subprocess.run([sys.executable, "-m", "humangen", "inpaint", str(SHIPPED), "--frames", "100:220",
                            "-o", str(out)] + extra, capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 0, r.stderr
        assert ("blended with motion matching" in r.stdout) == (match != "none"), r.stdout
        outs[match] = read_bvh(out)
    a, b = outs[None], outs["none"]
    np.testing.assert_array_equal(a.lrot, outs[str(cli.DEFAULT_MATCH)].lrot)  # the default is that file
    np.testing.assert_array_equal(a.lrot[:100], b.lrot[:100])  # known frames, keyframe 99 included
    np.testing.assert_array_equal(a.lrot[220:], b.lrot[220:])
    assert np.abs(a.lrot[100:220] - b.lrot[100:220]).max() > 1e-3  # the blend changed the gap
    ref = read_bvh(SHIPPED)  # a test subject: both fills beat SLERP's distance from the truth here
    err = {k: np.abs(v.positions()[100:220] - ref.positions()[100:220]).mean() for k, v in outs.items()}
    hold = np.abs(ref.positions()[99][None] - ref.positions()[100:220]).mean()
    assert err[None] < hold and err["none"] < hold


def test_a_split_table_cuts_a_gap_of_a_file_at_another_rate_on_the_models_frames(tmp_path, capsys):
    """08_03 is at 120 fps, the default model at 30: the second pass resamples every piece, so each cut must lie on a
    model frame (else its keyframe would be built from frames of the piece before it)."""
    if not (cli.DEFAULT_MODEL.exists() and cli.DEFAULT_MATCH.exists()):
        pytest.skip(f"{cli.DEFAULT_MATCH} is written by the paper profile's notebook 42")
    from humangen import matching
    from humangen.retarget import shared_body

    db, k, table, info = matching.load(cli.DEFAULT_MATCH, shared_body())
    cut = matching.save(tmp_path / "cut.npz", db, k, table, info["meta"], info["root_table"], [(0.5, 4)])
    whole = matching.save(tmp_path / "whole.npz", db, k, table, info["meta"], info["root_table"], [(0.5, 1)])
    outs = {}
    for name, path in (("cut", cut), ("whole", whole)):
        out = tmp_path / f"{name}.bvh"
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:220", "--match", str(path), "-o", str(out)]) == 0
        said = capsys.readouterr().out
        assert ("long gaps cut into pieces, coarse to fine, at 0.5 s: 4" in said) == (name == "cut"), said
        outs[name] = read_bvh(out)
    a, b = outs["cut"], outs["whole"]
    np.testing.assert_array_equal(a.lrot[:100], b.lrot[:100])  # known frames stay
    np.testing.assert_array_equal(a.lrot[220:], b.lrot[220:])
    assert np.isfinite(a.lrot).all() and np.abs(a.lrot[100:220] - b.lrot[100:220]).max() > 1e-4  # refilled


def test_match_errors_are_clear(tmp_path, capsys):
    out = tmp_path / "o.bvh"
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--match", str(tmp_path / "absent.npz"),
                     "-o", str(out)]) == 2
    assert "absent.npz: motion-matching database not found" in capsys.readouterr().err
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--method", "slerp", "--match", "x.npz",
                     "-o", str(out)]) == 2
    assert "--match and --method slerp" in capsys.readouterr().err
    cmu_only = cli.paths.REPORTS / "models" / "inbetween.pt"
    if cli.DEFAULT_MATCH.exists() and cmu_only.exists():  # the CMU-only model is on CMU's own skeleton
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--model", str(cmu_only), "--match",
                         str(cli.DEFAULT_MATCH), "-o", str(out)]) == 2
        assert "is not" in capsys.readouterr().err
    if cli.DEFAULT_MATCH.exists() and cli.DEFAULT_MODEL.exists():  # a database chosen for another model
        from humangen import matching
        from humangen.retarget import shared_body

        db, k, table, info = matching.load(cli.DEFAULT_MATCH, shared_body())
        other = matching.save(tmp_path / "other.npz", db, k, table, {"model": "0" * 20})
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--match", str(other), "-o", str(out)]) == 2
        assert "chosen for another model" in capsys.readouterr().err
    assert not out.exists()


# --- the blend's choice files: the reversed answer (humangen.reversal) and the mirror check (humangen.agreement) ---


@pytest.mark.parametrize("option, table, extra, said_on", [
    # the model inside the blend averaged with its reversed answer (the mirror check off, so only this acts)
    ("reversal", [(0.5, 0.5)], ["--agreement", "none"],
     ("played backwards (its frames after each gap hidden) at 0.5 s: 0.5",)),
    ("agreement", [(0.5, 0.5, 1.0)], [], ("checked against its mirror image", "0.5 s: mean, pull 1")),
])
def test_a_choice_file_changes_the_gap_frames_and_none_turns_it_off(option, table, extra, said_on, tmp_path, capsys):
    if not (cli.DEFAULT_MODEL.exists() and cli.DEFAULT_MATCH.exists()):
        pytest.skip(f"{cli.DEFAULT_MATCH} is written by the paper profile's notebook 42")
    import importlib

    from humangen.matching import model_digest

    module = importlib.import_module(f"humangen.{option}")
    model = model_digest(cli._trained(cli.DEFAULT_MODEL)["model"])
    on = module.save(tmp_path / "on.json", table,
                     {"model": model, "matching": choicefile.file_digest(cli.DEFAULT_MATCH)})
    outs = {}
    for name, choice in (("on", str(on)), ("off", "none")):
        out = tmp_path / f"{name}.bvh"
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "100:160", f"--{option}", choice, "-o", str(out)]
                        + extra) == 0
        said = capsys.readouterr().out
        assert all(t in said for t in said_on) == (name == "on"), said
        outs[name] = read_bvh(out)
    a, b = outs["on"], outs["off"]
    np.testing.assert_array_equal(a.lrot[:100], b.lrot[:100])  # known frames stay
    np.testing.assert_array_equal(a.lrot[160:], b.lrot[160:])
    assert np.isfinite(a.lrot).all() and np.abs(a.lrot[100:160] - b.lrot[100:160]).max() > 1e-5


def test_reversal_errors_are_clear(tmp_path, capsys):
    out = tmp_path / "o.bvh"
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--method", "slerp", "--reversal", "x.json",
                     "-o", str(out)]) == 2
    assert "--reversal and --method slerp" in capsys.readouterr().err
    if cli.DEFAULT_MATCH.exists() and cli.DEFAULT_MODEL.exists():
        from humangen import reversal

        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--reversal", str(tmp_path / "absent.json"),
                         "-o", str(out)]) == 2
        assert "absent.json: reversal table not found" in capsys.readouterr().err
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--match", "none", "--reversal",
                         str(tmp_path / "a.json"), "-o", str(out)]) == 2
        assert "--reversal acts on the blend" in capsys.readouterr().err
        bad = tmp_path / "bad.json"
        bad.write_text("{")
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--reversal", str(bad), "-o", str(out)]) == 2
        assert "bad.json: not a readable reversal table" in capsys.readouterr().err
        for key in ("model", "matching"):
            other = reversal.save(tmp_path / f"other-{key}.json", [(1.0, 0.5)], {key: "0" * 20})
            assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--reversal", str(other),
                             "-o", str(out)]) == 2
            assert f"chosen for another {key}" in capsys.readouterr().err
        # weights chosen on top of one mirror check, used with another (here: none)
        other = reversal.save(tmp_path / "other-check.json", [(1.0, 0.5)], {"agreement": "0" * 20})
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--reversal", str(other), "--agreement",
                         "none", "-o", str(out)]) == 2
        assert "chosen with another mirror check" in capsys.readouterr().err
    assert not out.exists()


def test_agreement_errors_are_clear(tmp_path, capsys):
    out = tmp_path / "o.bvh"
    assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--method", "slerp", "--agreement", "x.json",
                     "-o", str(out)]) == 2
    assert "--agreement and --method slerp" in capsys.readouterr().err
    if cli.DEFAULT_MATCH.exists() and cli.DEFAULT_MODEL.exists():
        from humangen import agreement

        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--agreement", str(tmp_path / "absent.json"),
                         "-o", str(out)]) == 2
        assert "absent.json: agreement table not found" in capsys.readouterr().err
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--match", "none", "--agreement",
                         str(tmp_path / "a.json"), "-o", str(out)]) == 2
        assert "needs a --match database" in capsys.readouterr().err
        bad = tmp_path / "bad.json"
        bad.write_text("{")
        assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--agreement", str(bad), "-o", str(out)]) == 2
        assert "bad.json: not a readable agreement table" in capsys.readouterr().err
        for key in ("model", "matching"):
            other = agreement.save(tmp_path / f"other-{key}.json", [(1.0, 0.5, 0.0)], {key: "0" * 20})
            assert cli.main(["inpaint", str(SHIPPED), "--frames", "10:20", "--agreement", str(other),
                             "-o", str(out)]) == 2
            assert f"chosen for another {key}" in capsys.readouterr().err
    assert not out.exists()


def test_the_default_fill_is_the_pipelines_shipped_blend(tmp_path, capsys):
    """`humangen inpaint`'s default on a file on the shared body is the blend notebook 42 scores on the test split
    (pipeline.longgaps.blend_methods with the shipped files' tables: model, matching, root path, pieces, mirror
    check, reversal), to the BVH file's precision."""
    from humangen import agreement, matching, reversal
    from humangen.fills import InbetweenFill
    from humangen.io.bvh import write_bvh
    from humangen.pipeline import longgaps
    from humangen.retarget import retarget, shared_body

    files = (cli.DEFAULT_MODEL, cli.DEFAULT_MATCH, cli.DEFAULT_AGREEMENT, cli.DEFAULT_REVERSAL)
    if not all(f.exists() for f in files):
        pytest.skip("the shipped files are written by the paper profile's notebook 42")
    body = shared_body()
    walk = retarget(read_bvh(DATA / "bandai-walk-1" / "dataset-1_walk_musical_001.bvh"), body)
    src = write_bvh(walk, tmp_path / "shared.bvh")
    out = tmp_path / "out.bvh"
    frames = ["20:35", "100:160"]  # 0.5 s and 2 s at 30 fps: the second reversed, both mirror-checked, 2 s cut
    assert cli.main(["inpaint", str(src), "-o", str(out)] + [a for f in frames for a in ("--frames", f)]) == 0
    said = capsys.readouterr().out
    assert "played backwards" in said and "checked against its mirror image" in said, said
    got = read_bvh(out)
    motion = read_bvh(src)
    db, k, table, info = matching.load(cli.DEFAULT_MATCH, body)
    atable, _ = agreement.load(cli.DEFAULT_AGREEMENT)
    rtable, _ = reversal.load(cli.DEFAULT_REVERSAL)
    fill = longgaps.blend_methods({"cli": InbetweenFill.from_checkpoint(cli.DEFAULT_MODEL)}, matching.MatchFill(db, k),
                                  table, with_matching=False, root_table=info["root_table"],
                                  split_table=info["split_table"], agreement_table=atable,
                                  reversal_table=rtable)["cli"][longgaps.BLEND]
    want = fill(motion, [(19, 35), (99, 160)])
    for a, b in ((19, 35), (99, 160)):
        g, w = got.positions()[a + 1:b], want.positions()[a + 1:b]
        assert np.abs(g - w).max() < 1e-3, (a, b, np.abs(g - w).max())  # cm: the file's six decimals
