"""Command line: `humangen report`, `humangen inpaint`.

    humangen inpaint INPUT.bvh --frames 120:160 [--frames 300:320] [--model CKPT | --method slerp] -o OUTPUT.bvh

--frames A:B names the missing frames A .. B-1 (0-based, as in Python); frames A-1 and B are the keyframes the
fill starts and ends on, and a model that uses context reads the frames before A-1 too.

The default model is the in-betweener trained on every walking dataset (notebook 42), on the shared body of
humangen.retarget: a CMU, Bandai Namco or AMASS-layout file is retargeted onto it through the joint map its joint
names choose, filled at the model's frame rate, and mapped back; an unknown skeleton gets an error listing the
supported ones and how to train on your own data. With the default model the fill is blended with motion matching
(humangen.matching: a real stretch of walking from the model's training trials, weighted per gap length as chosen on
validation in notebook 42); `--match none` turns that off, `--match FILE` names another database. The blend is then
checked against its own mirror image where notebook 42 chose so (humangen.agreement); `--agreement none` turns that
off. Inside the blend the model is averaged with its own answer for the motion played backwards where notebook 42
chose so (humangen.reversal); `--reversal none` turns that off.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from . import paths

DEFAULT_MODEL = paths.REPORTS / "models" / "inbetween_mix.pt"
# motion matching's database with the k and blend weights notebook 42 chose on validation (humangen.matching)
DEFAULT_MATCH = paths.REPORTS / "models" / "inbetween_mix_match.npz"
# the mirror weight and strength per gap of the blend's mirror check, chosen on validation for that model and database
DEFAULT_AGREEMENT = paths.REPORTS / "models" / "inbetween_mix_agreement.json"
# the weight per gap toward the model's answer for the motion played backwards, chosen on validation likewise
DEFAULT_REVERSAL = paths.REPORTS / "models" / "inbetween_mix_reversal.json"


def parse_frames(specs: list[str], n_frames: int) -> list[tuple[int, int]]:
    """["120:160", ...] -> keyframe pairs [(119, 160), ...], checked against the motion's length."""
    gaps = []
    for spec in ",".join(specs).split(","):
        try:
            a, b = (int(x) for x in spec.split(":"))
        except ValueError:
            raise ValueError(f"--frames {spec!r}: expected START:STOP, e.g. 120:160") from None
        if not 1 <= a < b <= n_frames - 1:
            raise ValueError(f"--frames {spec!r}: need 1 <= START < STOP <= {n_frames - 1} (the motion has "
                             f"{n_frames} frames; the frames before START and at STOP must exist as keyframes)")
        gaps.append((a - 1, b))
    gaps.sort()
    for (a0, b0), (a1, b1) in zip(gaps, gaps[1:]):
        if a1 < b0:
            raise ValueError(f"--frames ranges overlap: {a0 + 1}:{b0} and {a1 + 1}:{b1}")
    return gaps


def _shown(path: Path) -> str:
    """A path as the help shows it: relative to the project root when it lies inside."""
    try:
        return str(path.relative_to(paths.ROOT))
    except ValueError:
        return str(path)


def up_axis(choice: str, source) -> int:
    """--up-axis: "auto" takes the joint map's convention (Y for CMU and Bandai Namco BVH, Z for AMASS/SMPL
    layouts, as AMASS stores them); "y" / "z" say what the file really uses."""
    return {"y": 1, "z": 2}.get(choice, source.up_axis)


def _output_path(args) -> Path:
    """-o checked before any work: not a folder, not under a file, not a device, FIFO or socket, not the input
    unless --force. A symbolic link is written through: its target is replaced (atomically), the link kept."""
    out = Path(args.output)
    if out.is_symlink():
        out = out.resolve()
    if out.exists() and not out.is_dir() and not out.is_file():
        raise ValueError(f"-o {args.output}: is not a regular file (a device, FIFO or socket); humangen writes "
                         "files only: give a file name")
    if out.is_dir():
        raise ValueError(f"-o {out}: is a folder; give a file name, e.g. {out / 'filled.bvh'}")
    parent = next((p for p in out.absolute().parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise ValueError(f"-o {out}: {parent} is a file, not a folder")
    if out.exists() and Path(args.input).exists() and out.samefile(args.input) and not args.force:
        raise ValueError(f"-o {out} is the input file; it would be overwritten (pass --force to do that)")
    return out


def _source(skeleton):
    """The joint map of the skeleton; an unknown one is a one-line error naming the supported maps, one whose names
    fit a map but whose hierarchy does not says which joint hangs where."""
    import re

    from .retarget import HierarchyMismatch, RetargetError, source_of, supported_sources

    try:
        return source_of(skeleton)
    except HierarchyMismatch:
        raise
    except RetargetError:
        names = ", ".join(re.findall(r"^\s*- (\w+):", supported_sources(), flags=re.M))
        shown = ", ".join(skeleton.names[:6]) + (", ..." if skeleton.n_joints > 6 else "")
        raise ValueError(f"no joint map fits this skeleton ({skeleton.n_joints} joints: {shown}); the default model "
                         f"takes {names} skeletons; for another, train on it (dataset bvh-folder) or map it with "
                         "humangen.retarget.register_source (README: Filling gaps in your own motions)") from None


def _trained(ckpt: Path) -> dict:
    """The checkpoint at ckpt; one of no optimiser step is an untrained network: refused, never used as a model."""
    from . import checkpoints

    ck = checkpoints.load(ckpt, "inbetween")
    if int(ck.get("step", 0)) < 1:
        raise ValueError(f"{ckpt}: an untrained model (0 optimiser steps); train it first, or pass --method slerp")
    return ck


def _match_path(args) -> Path | None:
    """The motion-matching database to blend with: --match FILE, none for --match none, and by default the shipped
    one when the default model is used and the file is there."""
    if args.match is None:
        return DEFAULT_MATCH if not args.model and DEFAULT_MATCH.exists() else None
    if args.match == "none":
        return None
    path = Path(args.match)
    if not path.is_file():
        raise FileNotFoundError(f"{args.match}: motion-matching database not found (notebook 42 writes "
                                f"{_shown(DEFAULT_MATCH)}; or pass --match none)")
    return path


def _choice_path(value: str | None, match_path: Path | None, flag: str, default: Path, what: str) -> Path | None:
    """A blend stage's settings file (the mirror check's, the reversal's): `--flag FILE`, none for `--flag none`,
    and by default the shipped file when the blend uses the shipped database and the file is there."""
    if value == "none":
        return None
    if match_path is None:
        if value is not None:
            raise ValueError(f"--{flag} acts on the blend with motion matching: it needs a --match database (or "
                             "the default model's)")
        return None
    if value is None:
        shipped = match_path.resolve() == DEFAULT_MATCH.resolve()  # the default database however it is named
        return default if shipped and default.exists() else None
    path = Path(value)
    if not path.is_file():
        raise FileNotFoundError(f"{value}: {what} not found (notebook 42 writes {_shown(default)}; or pass "
                                f"--{flag} none)")
    return path


def _check_chosen_for(path: Path, meta: dict, model: str, match_path: Path, flag: str) -> None:
    """A settings file notebook 42 wrote names the model and the database it was chosen for; one of your own may
    name neither (then nothing is checked)."""
    from .choicefile import file_digest

    for key, have in (("model", model), ("matching", file_digest(match_path))):
        if meta.get(key) and meta[key] != have:
            raise ValueError(f"{_shown(path)}: its settings were chosen for another {key} ({meta[key]}), not this "
                             f"one ({have}); rerun notebook 42 (`make report`) or pass --{flag} none")


def _warn_long_gaps(gaps, fps: float, cfg: dict) -> None:
    """Gaps longer than the model was trained on are filled, with a warning naming them."""
    longest = int(cfg["max_gap"]) / float(cfg["fps"])
    long = [(a + 1, b) for a, b in gaps if (b - a - 1) / fps > longest + 1e-9]
    if long:
        print(f"humangen inpaint: warning: gap(s) {', '.join(f'{a}:{b}' for a, b in long)} are longer than the "
              f"{longest:g} s the model was trained on; its fill there is an extrapolation (compare with "
              "--method slerp)", file=sys.stderr)


_MAX_RATE_RATIO = 1000.0  # real files are 24-480 fps against a 30 or 120 fps model: 16x at most


def _at_edge(motion, gaps, rate: float):
    """The motion, extended past its last frame where the model's rate needs it: resampled to `rate`, a gap that
    ends near the last frame has its keyframe at the first model frame at or after STOP, which can lie after the
    file's last frame (3:341 of 344 frames at 120 fps: model frame 86 is input frame 344). The added frames carry on
    at the last two frames' velocity (held, when the one before the last is inside a gap); the caller crops the
    result back. A rate that far from the model's is refused here, before resampling allocates for it."""
    import numpy as np

    ratio = motion.fps / rate  # input frames per model frame
    if not 1.0 / _MAX_RATE_RATIO <= ratio <= _MAX_RATE_RATIO:
        raise ValueError(f"{motion.source.get('path', 'the motion')}: its {motion.fps:g} fps is over "
                         f"{_MAX_RATE_RATIO:g} times {'above' if ratio > 1 else 'below'} the model's {rate:g} fps; "
                         "check its Frame Time (or fill with --method slerp)")
    if abs(ratio - 1.0) < 1e-9:
        return motion
    t = motion.n_frames
    hb = int(np.ceil(max(b for _, b in gaps) * (rate / motion.fps) - 1e-9))  # STOP as the fill maps it
    k = max(0, int(np.ceil(hb * ratio - (t - 1) - 1e-6)))
    while len(np.arange(0.0, t + k - 1 + 1e-9, ratio)) - 1 < hb:  # the resampled length, as resample computes it
        k += 1
    if k == 0:
        return motion
    in_gap = any(a < t - 2 < b for a, b in gaps)
    step = np.eye(3) if in_gap else np.swapaxes(motion.lrot[t - 2], -1, -2) @ motion.lrot[t - 1]  # (J, 3, 3)
    lrot, root = [motion.lrot[t - 1]], [motion.root_pos[t - 1]]
    v = 0.0 if in_gap else motion.root_pos[t - 1] - motion.root_pos[t - 2]
    for _ in range(k):
        lrot.append(lrot[-1] @ step)
        root.append(root[-1] + v)
    jt = None
    if motion.joint_trans is not None:
        w = 0.0 if in_gap else motion.joint_trans[t - 1] - motion.joint_trans[t - 2]
        jt = np.concatenate([motion.joint_trans, motion.joint_trans[t - 1] + w * np.arange(1, k + 1)[:, None, None]])
    return replace(motion, lrot=np.concatenate([motion.lrot, np.stack(lrot[1:])]),
                   root_pos=np.concatenate([motion.root_pos, np.stack(root[1:])]), joint_trans=jt)


def _about(path, e: Exception) -> str:
    """An error's message about the file at `path`, naming it once."""
    msg = str(e)
    return msg if msg.startswith(str(path)) else f"{path}: {msg}"


def _write(text: str, out_path: Path) -> None:
    """Write the output atomically; a failure names -o, not the hidden temporary file beside it."""
    from .atomic import atomic_path

    try:
        with atomic_path(out_path) as tmp:
            tmp.write_text(text, encoding="utf-8", newline="")
    except OSError as e:
        raise OSError(f"-o {out_path}: cannot write it: {e.strerror or e}") from None


def cmd_inpaint(args) -> int:
    from .device import resolve as resolve_device
    from .fills import InbetweenFill, RetargetedFill, fill_slerp
    from .io.bvh import filled_text, read_bvh
    from .retarget import shared_body

    out_path = _output_path(args)
    resolve_device(args.device)  # a bad --device fails before any work, whatever the method
    src = Path(args.input)
    if src.exists() and not src.is_dir() and not src.is_file():
        raise ValueError(f"{args.input}: not a regular file (a pipe, device or socket); humangen reads BVH files: "
                         "save the stream to a file first")
    motion = read_bvh(args.input)
    gaps = parse_frames(args.frames, motion.n_frames)
    if args.method == "slerp":
        if args.model:
            raise ValueError("--model and --method slerp exclude each other (SLERP uses no model)")
        if args.match not in (None, "none"):
            raise ValueError("--match and --method slerp exclude each other (SLERP uses no database)")
        if args.agreement not in (None, "none"):
            raise ValueError("--agreement and --method slerp exclude each other (SLERP has no blend to check)")
        if args.reversal not in (None, "none"):
            raise ValueError("--reversal and --method slerp exclude each other (SLERP has no model to reverse)")
        out = fill_slerp(motion, gaps, root="lerp")
        used = "SLERP"
    else:
        ckpt = Path(args.model) if args.model else DEFAULT_MODEL
        if not ckpt.exists():
            raise FileNotFoundError(f"{ckpt}: model checkpoint not found (train one with `make report`, or pass "
                                    "--model CKPT, e.g. --model reports/models/inbetween.pt, or --method slerp)")
        trained = _trained(ckpt)  # read twice: from_checkpoint names the file in its errors
        fill = InbetweenFill.from_checkpoint(ckpt, device=args.device)
        rate = float(fill.config["fps"])
        _warn_long_gaps(gaps, motion.fps, fill.config)
        body = shared_body()
        on_shared = fill.config["skeleton"] == body.signature()
        match_path, blended = _match_path(args), ""
        # before any work: --agreement and --reversal need a database
        agreement_path = _choice_path(args.agreement, match_path, "agreement", DEFAULT_AGREEMENT, "agreement table")
        reversal_path = _choice_path(args.reversal, match_path, "reversal", DEFAULT_REVERSAL, "reversal table")
        if args.reversal is None and reversal_path is not None and (
                agreement_path is None or agreement_path.resolve() != DEFAULT_AGREEMENT.resolve()):
            reversal_path = None  # the shipped weights were chosen on top of the shipped mirror check only
        if match_path is not None:
            from .matching import BlendFill, MatchFill, SplitFill, load, model_digest

            if not on_shared:
                raise ValueError(f"--match: the database is on the shared body, the model {ckpt} is not (pass "
                                 "--match none)")
            db, k, table, info = load(match_path, body)
            want, have = info["meta"].get("model"), model_digest(trained["model"])
            if want and want != have:  # its weights per gap were chosen on validation for another model
                raise ValueError(f"{_shown(match_path)}: its blend and root weights and pieces were chosen for "
                                 f"another model (weights {want}), not {_shown(ckpt)} ({have}); rerun notebook 42 "
                                 "(`make report`) or pass --match none")
            settings, checked = [], []
            if agreement_path is not None:
                from . import agreement

                settings, ameta = agreement.load(agreement_path)
                _check_chosen_for(agreement_path, ameta, have, match_path, "agreement")
                settings = settings if any(m > 0 or s > 0 for _, m, s in settings) else []  # none: no second fill
                checked = [f"{g:g} s: " + (f"mean, pull {s:g}" if m > 0 and s > 0 else "mean" if m > 0
                                           else f"pull {s:g}") for g, m, s in settings if m > 0 or s > 0]
            weights, reversed_at = [], []
            if reversal_path is not None:
                from . import reversal
                from .choicefile import file_digest

                weights, rmeta = reversal.load(reversal_path)
                _check_chosen_for(reversal_path, rmeta, have, match_path, "reversal")
                used_check = file_digest(agreement_path) if agreement_path is not None else "none"
                if rmeta.get("agreement") and rmeta["agreement"] != used_check:  # chosen on top of another check
                    raise ValueError(f"{_shown(reversal_path)}: its weights were chosen with another mirror check "
                                     f"({rmeta['agreement']}), not this one ({used_check}); pass the --agreement "
                                     "file it was chosen with, or --reversal none")
                reversed_at = [f"{g:g} s: {w:g}" for g, w in weights if w > 0]
            match = MatchFill(db, k=k)

            def checked_blend(model):  # as pipeline.longgaps.reversed_blend builds it
                f = BlendFill(model, match, table, root_table=info["root_table"])
                if any(p > 1 for _, p in info["split_table"]):
                    f = SplitFill(f, info["split_table"], fps=rate)  # the cuts on the model's frames
                if settings:
                    from .agreement import AgreementFill

                    f = AgreementFill(f, settings)
                return f

            inbetween = fill
            fill = checked_blend(inbetween)
            if reversed_at:  # per gap, the blend around the model as it is or around its mean with the reversed
                fill = reversal.PerGap({0.0: fill, **{w: checked_blend(reversal.ReversalFill(inbetween, w, rate=rate))
                                                      for w in sorted({w for _, w in weights if w > 0})}}, weights)
            straight = [f"{g:g} s: {w:g}" for g, w in info["root_table"] if w > 0]
            cut = [f"{g:g} s: {p}" for g, p in info["split_table"] if p > 1]
            blended = f", blended with motion matching ({_shown(match_path)}, k={k}" + (
                f"; root toward the keyframes' straight line at {', '.join(straight)}" if straight else "") + (
                f"; long gaps cut into pieces, coarse to fine, at {', '.join(cut)}" if cut else "") + (
                f"; checked against its mirror image (averaged with it, pulled toward SLERP where they disagree) at "
                f"{', '.join(checked)}"
                if checked else "") + (
                f"; the model averaged with its answer for the motion played backwards (its frames after each gap "
                f"hidden) at {', '.join(reversed_at)}, the nearest length's choice per gap"
                if reversed_at else "") + ")"
        try:
            extended = _at_edge(motion, gaps, rate)
            if on_shared and motion.skeleton.signature() != body.signature():
                source = _source(motion.skeleton)
                motion = replace(motion, up_axis=up_axis(args.up_axis, source))
                extended = replace(extended, up_axis=motion.up_axis)
                out = RetargetedFill(fill, body)(extended, gaps, root="lerp")
                via = f", retargeted {source.name} -> shared body -> {source.name}"
            else:
                out = fill(extended, gaps, root="lerp")
                via = ""
            out = out[:motion.n_frames]
        except ValueError as e:  # the fill's own message, with the file it is about
            raise ValueError(_about(args.input, e)) from None
        used = f"model {ckpt}{blended}" + (f" (resampled {motion.fps:g} -> {rate:g} -> {motion.fps:g} fps{via})"
                                  if abs(rate - motion.fps) > 1e-6 else f" ({via[2:]})" if via else "")
    # the input's own lines for every frame outside the gaps: its values, Euler branches and line ends as written
    text = filled_text(out, args.input, [f for a, b in gaps for f in range(a + 1, b)])
    _write(text, out_path)
    n = sum(b - a - 1 for a, b in gaps)
    print(f"filled {n} frames in {len(gaps)} gap(s) of {args.input} with {used}; wrote {out_path}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="humangen", description="Generative models of human walking motion.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    rp = sub.add_parser("report", help="run the notebooks and build the report (see python -m humangen.pipeline -h)")
    rp.add_argument("rest", nargs=argparse.REMAINDER)
    ip = sub.add_parser("inpaint", help="fill missing frames of a BVH file")
    ip.add_argument("input", help="BVH file: a CMU, Bandai Namco or AMASS-layout skeleton for the default model, "
                    "else the skeleton the --model was trained on")
    ip.add_argument("--frames", action="append", required=True, metavar="START:STOP",
                    help="missing frames START .. STOP-1 (repeat or comma-separate for several gaps)")
    ip.add_argument("--model", default=None,
                    help=f"in-betweening checkpoint (default: {_shown(DEFAULT_MODEL)})")
    ip.add_argument("--method", choices=["model", "slerp"], default="model")
    ip.add_argument("--match", default=None, metavar="FILE|none",
                    help=f"blend the model with motion matching from this database (default with the default model: "
                         f"{_shown(DEFAULT_MATCH)} when present; none: the model alone)")
    ip.add_argument("--agreement", default=None, metavar="FILE|none",
                    help=f"check the blend against its mirror image by these settings per gap (default with the "
                         f"default database: {_shown(DEFAULT_AGREEMENT)} when present; none: no check)")
    ip.add_argument("--reversal", default=None, metavar="FILE|none",
                    help=f"average the model inside the blend with its answer for the motion played backwards by "
                         f"these weights per gap (default with the default database: {_shown(DEFAULT_REVERSAL)} when "
                         f"present; none: the model as it is)")
    ip.add_argument("-o", "--output", required=True, help="BVH file to write")
    ip.add_argument("--force", action="store_true", help="allow -o to be the input file (overwrites it)")
    ip.add_argument("--device", default="auto", help="auto (CUDA when present, else CPU), cpu or cuda[:N]")
    ip.add_argument("--up-axis", choices=["auto", "y", "z"], default="auto",
                    help="the file's up axis for retargeting (auto: Y for CMU and Bandai Namco, Z for AMASS/SMPL)")
    args = ap.parse_args(argv)
    if args.cmd == "report":
        from .pipeline.runner import main as report_main

        return report_main(args.rest)
    try:
        return cmd_inpaint(args)
    except (ValueError, OSError, KeyError, RuntimeError) as e:  # the readers' and checkpoints' errors name the file
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"humangen inpaint: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
