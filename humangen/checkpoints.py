"""Checkpoints: plain dicts of tensors and JSON-like values, written atomically, read with weights_only=True.

One format for every model: {"format": FORMATS[kind], "torch": version, "config": {...}, "model": state_dict, ...}.
Training (humangen.training) writes them; fills (humangen.fills) and the command line read them, so inference never
imports training code. Nothing here unpickles arbitrary objects: torch.load(weights_only=True) refuses them.
"""
from __future__ import annotations

import contextlib
import json
import os
import pickle
import warnings
import zipfile
from pathlib import Path

from .atomic import atomic_path

# kind -> the format string stored in the file (kept from the first checkpoints, so old files still load)
FORMATS = {"pose": "humangen-checkpoint-1", "inbetween": "humangen-inbetween-1"}


class CheckpointError(ValueError):
    """A file that is not a usable humangen checkpoint; the message names the file and the problem."""


def plain(v, where: str = "config"):
    """v itself, after checking it holds only JSON-like values (so the checkpoint loads with weights_only=True)."""
    try:
        json.dumps(v)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{where} must hold only plain values (str, int, float, bool, None, lists, dicts): {e}")
    return v


def save(path: str | os.PathLike, kind: str, ck: dict) -> Path:
    """Write ck (with its format and torch version added) to path, atomically."""
    import torch

    path = Path(path)
    ck = {"format": FORMATS[kind], "torch": str(torch.__version__), **ck}
    plain(ck.get("config", {}), f"{path}: config")
    with atomic_path(path) as tmp:  # fsynced before the rename: a crash never leaves a short checkpoint
        torch.save(ck, tmp)
    return path


def load(path: str | os.PathLike, kind: str | tuple[str, ...]) -> dict:
    """The checkpoint dict at path, of one of the given kinds; CheckpointError for anything else."""
    import torch

    path = Path(path)
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    want = " or ".join(f"a {k} model" for k in kinds)
    if not path.exists():
        raise CheckpointError(f"{path}: no such file")
    if path.is_dir():
        raise CheckpointError(f"{path}: is a directory, not a checkpoint file")
    if path.stat().st_size == 0:
        raise CheckpointError(f"{path}: empty file, not a humangen checkpoint")
    try:
        with warnings.catch_warnings():  # torch warns about the pickle protocol of files it then refuses
            warnings.simplefilter("ignore")
            ck = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        # weights_only refused an object: a pickle of arbitrary code, or a file of another program
        raise CheckpointError(f"{path}: not a humangen checkpoint (it holds objects other than tensors and plain "
                              "values, which are never loaded)") from None
    except PermissionError:
        raise CheckpointError(f"{path}: cannot be read (permission denied)") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError, KeyError, IndexError) as e:
        raise CheckpointError(f"{path}: not a humangen checkpoint, or truncated ({type(e).__name__})") from None
    fmt = ck.get("format") if isinstance(ck, dict) else None
    by_format = {v: k for k, v in FORMATS.items()}
    if not isinstance(fmt, str) or fmt not in by_format:
        raise CheckpointError(f"{path}: not a humangen checkpoint (format {fmt!r})")
    if by_format[fmt] not in kinds:
        raise CheckpointError(f"{path}: a {by_format[fmt]} model checkpoint, expected {want}")
    for key in ("config", "model"):
        if not isinstance(ck.get(key), dict):
            raise CheckpointError(f"{path}: damaged checkpoint ({key!r} missing or not a dict)")
    return ck


def kind_of(ck: dict) -> str:
    by_format = {v: k for k, v in FORMATS.items()}
    fmt = ck.get("format")
    if not isinstance(fmt, str) or fmt not in by_format:
        raise CheckpointError(f"not a humangen checkpoint (format {fmt!r})")
    return by_format[fmt]


@contextlib.contextmanager
def reading(source):
    """Turn the errors of building a model from a checkpoint's contents (a missing key, a wrong shape) into one
    CheckpointError naming the file; source: the path, or the dict itself when it came from memory."""
    where = source if not isinstance(source, dict) else "checkpoint"
    try:
        yield
    except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as e:
        if isinstance(e, CheckpointError):
            raise
        what = f"missing {e}" if isinstance(e, KeyError) else " ".join(str(e).split())[:300] or type(e).__name__
        raise CheckpointError(f"{where}: damaged or incompatible checkpoint ({what})") from None
