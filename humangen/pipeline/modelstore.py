"""The model store: every model a profile trains, committed beside the report (the profile's `store`, reports/store/
for the paper profile), keyed by a digest of everything its training computes from. `make report` loads what was
trained once and trains only what is missing or stale; `make reproduce` retrains all of it and compares.

    <store>/<name>-<digest>.pt    the finished checkpoint without optimiser or RNG state (humangen.checkpoints'
                                  format: loads with torch.load(weights_only=True))
    <store>/<name>-<digest>.json  {"name", "digest", "file", "sha256", "bytes", "material", "provenance"}

A model trained under one name and kept under another (a recipe that became the default: its material is the
default's, so nothing is trained again) says so in its provenance's `trained_as`.

The material is the request the pipeline makes (models.pose_material, models.inbetween_material): the dataset's
content key, every hyperparameter with the defaults that live in code resolved, the seed, and `code`: per module
that the training runs, a hash of its syntax tree with docstrings dropped (comments never reach the tree). The
modules are the training module and the dataset pipeline, followed through their humangen imports; drawing
(humangen.viz) is left out, since no training reads it. So a comment edit keeps every stored model, and an edit of
what a training computes makes exactly the models that run that code stale.

A stored file whose hash or material does not match its record is an error naming it: it is never used, and never
silently trained over.
"""
from __future__ import annotations

import ast
import datetime
import functools
import hashlib
import json
import os
import platform
import subprocess
from pathlib import Path

from .. import paths
from ..atomic import write_text
from .profiles import relative

ROOTS = {"pose": ("humangen.training.pose", "humangen.datasets"),
         "inbetween": ("humangen.training.inbetween", "humangen.datasets"),
         "vqvae": ("humangen.training.vqvae", "humangen.datasets")}
# drawing: imported by a preview helper, never by what a training computes; readers: hashed by what they return
NOT_TRAINING = ("humangen.viz", "humangen.io", "humangen.retarget")
DROPPED = ("optimizer", "rng")  # what resuming needs and a finished model does not


class StoreError(ValueError):
    """A stored model that does not verify; the message names the file and what is wrong."""


# --- the digest ----------------------------------------------------------------------------------------------


def canonical(material: dict) -> str:
    return json.dumps(material, sort_keys=True)


def digest(material: dict) -> str:
    return hashlib.blake2b(canonical(material).encode(), digest_size=6).hexdigest()


def _module_file(mod: str, root: Path) -> Path | None:
    p = root.joinpath(*mod.split("."))
    for f in (p / "__init__.py", p.with_suffix(".py")):
        if f.is_file():
            return f
    return None


def _imports(mod: str, tree: ast.Module, is_package: bool, root: Path) -> set[str]:
    """The humangen modules `mod` imports anywhere in its body (a function's lazy import counts too)."""
    pkg = mod.split(".") if is_package else mod.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = ".".join((pkg[:len(pkg) - node.level + 1] if node.level else [])
                            + ([node.module] if node.module else []))
            for name in [base] + [f"{base}.{a.name}" for a in node.names]:
                if name.startswith("humangen") and _module_file(name, root):
                    out.add(name)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("humangen") and _module_file(a.name, root)}
    return out


def _without_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


def code_hash(source: str) -> str:
    """A hash of what the code does: its syntax tree without docstrings, written back as code (ast.unparse
    normalises layout and drops comments)."""
    tree = _without_docstrings(ast.parse(source))
    return hashlib.blake2b(ast.unparse(tree).encode(), digest_size=8).hexdigest()


def fingerprint_of(roots, root: Path, exclude=NOT_TRAINING) -> dict[str, str]:
    """{module file relative to root: code_hash} over the modules `roots` import, transitively."""
    seen, todo, out = set(), list(roots), {}
    while todo:
        mod = todo.pop()
        if mod in seen or any(mod == e or mod.startswith(e + ".") for e in exclude):
            continue
        seen.add(mod)
        f = _module_file(mod, root)
        if f is None:
            raise ValueError(f"module {mod} not found under {root}")
        src = f.read_text()
        out[f.relative_to(root).as_posix()] = code_hash(src)
        todo += sorted(_imports(mod, ast.parse(src), f.name == "__init__.py", root))
    return dict(sorted(out.items()))


@functools.lru_cache(maxsize=None)
def _fingerprint(kind: str) -> tuple:
    return tuple(fingerprint_of(ROOTS[kind], paths.ROOT).items())


def fingerprint(kind: str) -> dict[str, str]:
    """The code fingerprint of a training of this kind ("pose" or "inbetween") as the project's files are now."""
    return dict(_fingerprint(kind))


def data_hash(ds) -> str:
    """A hash of everything a training reads from a loaded dataset (humangen.datasets.Dataset): per trial in order
    its id, subject and split, its motion's arrays (rotations, root path, joint translations), rate, up axis and
    skeleton; the joint set, feet, axes, representation and normaliser. Not the files' paths (a clone elsewhere
    trains the same model), nor how the readers got there (that is the point: they are not fingerprinted)."""
    import numpy as np

    from ..datasets import _skeleton_meta

    cached = getattr(ds, "_data_hash", None)
    if cached:
        return cached
    h = hashlib.blake2b(digest_size=12)
    spec = ds.spec
    head = {"joints": spec.joints, "feet": spec.feet, "axes": [spec.up_axis, spec.forward_axis], "rep": ds.rep,
            "trials": [(t.id, t.subject, t.split) for t in spec.trials], "norm": {
                k: (np.asarray(v).tolist() if not isinstance(v, str) else v)
                for k, v in sorted(ds.normalizer.to_dict().items())}}
    h.update(json.dumps(head, sort_keys=True).encode())
    for t in spec.trials:
        m = ds.motions[t.id]
        h.update(json.dumps({"fps": float(m.fps), "up": int(m.up_axis), "skeleton": _skeleton_meta(m.skeleton)},
                            sort_keys=True).encode())
        for a in (m.lrot, m.root_pos, m.joint_trans):
            if a is None:
                h.update(b"none")
            else:
                a = np.ascontiguousarray(a)
                h.update(f"{a.dtype.str}{a.shape}".encode())
                h.update(a.tobytes())
    out = h.hexdigest()
    try:
        ds._data_hash = out  # a loaded dataset is not changed in place by the pipeline
    except AttributeError:
        pass
    return out


def differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    """What changed between two materials, one phrase each ("code of humangen/windows.py", "hp.max_tokens 32 -> 48")."""
    out = []
    for k in sorted(set(old) | set(new)):
        a, b, key = old.get(k), new.get(k), f"{prefix}{k}"
        if a == b:
            continue
        if k == "code" and isinstance(a, dict) and isinstance(b, dict):
            out += [f"code of {m}" + ("" if m in a and m in b else " (added)" if m in b else " (no longer run)")
                    for m in sorted(set(a) | set(b)) if a.get(m) != b.get(m)]
        elif isinstance(a, dict) and isinstance(b, dict):
            out += differences(a, b, key + ".")
        else:
            out.append(f"{key} {json.dumps(a)} -> {json.dumps(b)}")
    return out


# --- provenance ----------------------------------------------------------------------------------------------


def git_commit() -> str:
    """HEAD's commit, with "+changes" when tracked files differ from it (the code that trained is then uncommitted)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=paths.ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "humangen"],
                               cwd=paths.ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head or "unknown") + ("+changes" if dirty else "")


def provenance(*, commit: str, profile: str, seed: int, wall_s: float, steps: int, threads: int,
               resumed: bool) -> dict:
    """commit: the code's when the training started (git_commit)."""
    from .runner import machine
    import torch

    return {"commit": commit, "profile": profile, "seed": int(seed),
            "date": datetime.datetime.now().isoformat(timespec="seconds"), "wall_s": round(float(wall_s), 3),
            "optimizer_steps": int(steps), "steps_per_s": round(steps / wall_s, 2) if wall_s > 0 else None,
            "machine": machine(), "torch": str(torch.__version__), "python": platform.python_version(),
            "threads": int(threads), "resumed": bool(resumed)}


# --- the store -----------------------------------------------------------------------------------------------


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class Store:
    """One folder of stored models (see the module docstring)."""

    def __init__(self, folder: str | Path):
        folder = Path(folder)
        self.dir = folder if folder.is_absolute() else paths.ROOT / folder

    def _paths(self, name: str, dig: str) -> tuple[Path, Path]:
        return self.dir / f"{name}-{dig}.pt", self.dir / f"{name}-{dig}.json"

    def records(self) -> list[dict]:
        """Every record in the store, read as it is (not verified)."""
        if not self.dir.is_dir():
            return []
        out = []
        for f in sorted(self.dir.glob("*.json")):
            try:
                out.append({**json.loads(f.read_text()), "_record": f})
            except (OSError, json.JSONDecodeError) as e:
                raise StoreError(f"{f}: unreadable store record ({type(e).__name__}: {e})") from None
        return out

    def record(self, name: str, material: dict) -> dict | None:
        """The verified record of this request, or None when the store has none; StoreError when a record or its
        file does not verify."""
        dig = digest(material)
        pt, rec = self._paths(name, dig)
        if not rec.exists():
            return None
        try:
            r = json.loads(rec.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise StoreError(f"{rec}: unreadable store record ({type(e).__name__}: {e})") from None
        if r.get("digest") != dig or canonical(r.get("material", {})) != canonical(material):
            raise StoreError(f"{rec}: its material does not hash to {dig} (the record was edited, or written by "
                             f"other code): delete it and retrain {name}")
        if not pt.is_file():
            raise StoreError(f"{pt}: missing, though {rec.name} records it: restore it (git checkout) or retrain "
                             f"{name}")
        sha = _sha256(pt)
        if sha != r.get("sha256"):
            raise StoreError(f"{pt}: its SHA-256 {sha[:16]}... is not the recorded {str(r.get('sha256'))[:16]}... "
                             f"(the file was changed or damaged): restore it (git checkout) or retrain {name}")
        return r

    def load(self, name: str, material: dict, kind: str) -> dict | None:
        """The stored checkpoint of this request (verified), or None."""
        from .. import checkpoints

        r = self.record(name, material)
        if r is None:
            return None
        return checkpoints.load(self.dir / r["file"], kind)

    def why_missing(self, name: str, material: dict) -> str:
        """Why the store has no model for this request: nothing of that name, or what differs from the nearest
        stored one."""
        same = [r for r in self.records() if r.get("name") == name]
        if not same:
            return f"the store {relative(self.dir)} has no {name}"
        near = min(same, key=lambda r: len(differences(r.get("material", {}), material)))
        diff = differences(near.get("material", {}), material)
        shown = "; ".join(diff[:6]) + (f"; and {len(diff) - 6} more" if len(diff) > 6 else "")
        return f"stale: {near['file']} was trained on other inputs ({shown})"

    def put(self, name: str, material: dict, ck: dict, kind: str, prov: dict) -> Path:
        """Store a finished checkpoint (its optimiser and RNG state dropped) with its record; both written
        atomically, the record last, so a half-written pair is never read as stored."""
        from .. import checkpoints

        dig = digest(material)
        pt, rec = self._paths(name, dig)
        self.dir.mkdir(parents=True, exist_ok=True)
        small = {k: v for k, v in ck.items() if k not in (*DROPPED, "format", "torch")}
        checkpoints.save(pt, kind, small)
        r = {"name": name, "digest": dig, "file": pt.name, "sha256": _sha256(pt), "bytes": pt.stat().st_size,
             "kind": kind, "material": material, "provenance": prov}
        write_text(rec, json.dumps(r, indent=1, sort_keys=True) + "\n")
        return pt

    def remove_others(self, name: str, keep: str) -> list[str]:
        """Delete the stored models of this name other than digest `keep` (stale ones); returns their files."""
        gone = []
        for r in self.records():
            if r.get("name") == name and r.get("digest") != keep:
                for f in (self.dir / r["file"], r["_record"]):
                    if Path(f).exists():
                        os.unlink(f)
                gone.append(r["file"])
        return gone

