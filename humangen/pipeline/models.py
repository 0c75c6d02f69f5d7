"""The model cache: the report's pose models and the in-betweener, trained once per dataset and recipe, then loaded.

A model lives in <models_dir>/<name>-<digest>/, the digest taken over the dataset's content key (its files and every
loading parameter: `Dataset.key`) and every hyperparameter, so two datasets or two recipes never share (or
overwrite) a folder. run.json there records what the digest was taken over; a finished checkpoint is reused only
when that record equals the request, an unfinished one of the same record is resumed. Callers get checkpoint dicts
and fills built from them, so a model always meets data through its own saved normaliser.
"""
from __future__ import annotations

import contextlib
import copy
import fcntl
import hashlib
import json
from pathlib import Path

from .. import checkpoints, paths
from ..atomic import write_text
from ..datasets import Dataset
from ..fills import InbetweenFill, LatentFill

CHECKPOINT = "checkpoint.pt"
RECORD = "run.json"


def _trainers():
    """The training entry points, imported only when something is trained (gated_checkpoint imports the
    calibration the same way)."""
    from ..training import train, train_inbetween

    return train, train_inbetween


def resolve(path: str | Path) -> Path:
    p = Path(path)
    return p if p.is_absolute() else paths.ROOT / p


def _canonical(material: dict) -> str:
    return json.dumps(material, sort_keys=True)


def model_dir(models_dir: str | Path, name: str, material: dict) -> Path:
    digest = hashlib.blake2b(_canonical(material).encode(), digest_size=6).hexdigest()
    return resolve(models_dir) / f"{name}-{digest}"


def _dataset_fields(ds: Dataset) -> dict:
    if not ds.key:
        raise ValueError(f"dataset {ds.name} has no content key (load it with humangen.datasets.load_dataset)")
    return {"dataset": ds.name, "dataset_key": ds.key}


def pose_material(ds: Dataset, name: str, hparams: dict, seed: int) -> dict:
    return {"kind": "pose", "model": name, **_dataset_fields(ds), "epochs": int(hparams["epochs"]),
            "batch_size": int(hparams["batch_size"]), "lr": float(hparams["lr"]), "seed": int(seed)}


def inbetween_material(ds: Dataset, hp: dict, seed: int) -> dict:
    """Every entry of the profile's `inbetween` section but `threads` (how fast, not what, it trains)."""
    recipe = {k: v for k, v in hp.items() if k != "threads"}
    return json.loads(json.dumps({"kind": "inbetween", **_dataset_fields(ds), "seed": int(seed), **recipe}))


@contextlib.contextmanager
def _locked(folder: Path):
    """One process trains a folder at a time; a second waits, then finds the model finished."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def _cached(folder: Path, material: dict, kind: str, finished) -> tuple[dict | None, bool]:
    """(the finished checkpoint or None, whether a checkpoint of this same record may be resumed)."""
    ck_path, rec = folder / CHECKPOINT, folder / RECORD
    if not ck_path.exists():
        return None, False
    same = rec.exists() and json.loads(rec.read_text()) == json.loads(_canonical(material))
    if not same:
        return None, False
    ck = checkpoints.load(ck_path, kind)
    return (ck if finished(ck) else None), True


def _train_or_load(folder: Path, material: dict, kind: str, finished, train) -> dict:
    with _locked(folder):
        ck, resumable = _cached(folder, material, kind, finished)
        if ck is not None:
            return ck
        write_text(folder / RECORD, _canonical(material) + "\n")
        train(folder, resume=resumable)
        return checkpoints.load(folder / CHECKPOINT, kind)


def pose_checkpoint(ds: Dataset, name: str, hparams: dict, models_dir: str | Path, seed: int = 0,
                    progress: bool | None = None) -> dict:
    """The finished checkpoint of pose model `name` trained on ds with these hyperparameters (epochs, batch_size,
    lr) and seed: loaded when it exists, else trained (resuming an interrupted run) on one thread."""
    material = pose_material(ds, name, hparams, seed)

    def train(folder, resume):
        train_pose, _ = _trainers()
        train_pose(name, ds.split_features("train"), ds.split_features("test"), epochs=material["epochs"],
                   batch_size=material["batch_size"], lr=material["lr"], seed=material["seed"], out_dir=folder,
                   normalizer=ds.normalizer.to_dict(), progress=progress, threads=1, resume=resume,
                   config={**_dataset_fields(ds), "joints": list(ds.joints), "rep": ds.rep})

    return _train_or_load(model_dir(models_dir, name, material), material, "pose",
                          lambda ck: int(ck["epoch"]) >= material["epochs"], train)


def pose_fill(ds: Dataset, name: str, hparams: dict, models_dir: str | Path, seed: int = 0,
              progress: bool | None = None) -> LatentFill:
    return LatentFill.from_checkpoint(pose_checkpoint(ds, name, hparams, models_dir, seed, progress), name=name)


def validation_ids(ds: Dataset, subjects) -> list[str]:
    """The training-split trials of the given subjects (held out of the in-betweener's training)."""
    subjects = set(subjects or [])
    return [t.id for t in ds.spec.trials if t.split == "train" and t.subject in subjects]


def inbetween_checkpoint(ds: Dataset, hp: dict, models_dir: str | Path, seed: int = 0,
                         progress: bool | None = None) -> dict:
    """The finished (and, with validation subjects, calibrated) in-betweener for the profile's `inbetween` section
    hp (steps, batch_size, lr, max_gap, context, threads, val_subjects, optional arch and hp)."""
    material = inbetween_material(ds, hp, seed)
    args = {k: v for k, v in hp.items() if k not in ("val_subjects", "threads")}
    val_ids = validation_ids(ds, hp.get("val_subjects"))
    calibrates = bool(val_ids) and dict(hp.get("hp") or {}).get("calibrate", True)

    def finished(ck):
        return int(ck["step"]) >= int(hp["steps"]) and (not calibrates or "calibration" in ck["config"])

    def train(folder, resume):
        _, train_inbetween = _trainers()
        train_inbetween(ds, out_dir=folder, seed=int(seed), val_ids=val_ids, progress=progress,
                        threads=int(hp.get("threads", 1)), resume=resume, **args)

    return _train_or_load(model_dir(models_dir, "inbetween", material), material, "inbetween", finished, train)


def gated_checkpoint(ck: dict, ds: Dataset) -> dict:
    """ck with its calibration refitted as the on/off gate (training.inbetween.GATE_GRID): per gap length and
    protocol the correction as trained where it beats SLERP by the recipe's margin on the checkpoint's own
    validation trials of ds (the training side it was calibrated on), else none. The ablation of the shrink table's
    finer grid; ck itself is left as it was."""
    from ..training.inbetween import GATE_GRID, calibrate

    cfg = copy.deepcopy(ck["config"])
    if not cfg.get("val_ids"):
        raise ValueError(f"the in-betweener trained on {cfg.get('dataset')} has no validation trials to gate on")
    if cfg.get("dataset_key") and ds.key and cfg["dataset_key"] != ds.key:
        raise ValueError(f"dataset {ds.name} ({ds.key}) is not the one the in-betweener was trained on "
                         f"({cfg.get('dataset')}, {cfg['dataset_key']}): gate it on that one")
    missing = [t for t in cfg["val_ids"] if t not in ds.motions]
    if missing:
        raise ValueError(f"dataset {ds.name} lacks the model's validation trials {missing[:3]}: gate it on the "
                         f"dataset it was trained on ({cfg.get('dataset')})")
    model = InbetweenFill.from_checkpoint({**ck, "config": cfg}).model
    cfg["calibration"] = calibrate(model, ds, cfg["val_ids"], cfg, grid=GATE_GRID)
    return {**ck, "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}, "config": cfg}


def inbetween_fills(ck: dict) -> dict:
    """The in-betweener under each evaluation protocol: it reads as many frames before a gap as the protocol
    allows."""
    from ..evaluation import PROTOCOLS

    return {p: InbetweenFill.from_checkpoint(ck, context=c) for p, c in PROTOCOLS.items()}
