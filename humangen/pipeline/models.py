"""Trained models: the report's pose models and the in-betweener, trained once per dataset, recipe and code, then
loaded.

A request is its material (pose_material, inbetween_material): the dataset's content key (its files and every
loading parameter: `Dataset.key`), every hyperparameter with the defaults that live in code resolved, the seed and
the fingerprint of the code the training runs (modelstore.fingerprint). Its digest names both places a model lives:

- the profile's store (reports/store/ for the paper profile; modelstore.Store): committed, verified by hash,
  loaded first. A request it lacks is trained, and the finished model stored, with a line saying why (missing, or
  which input differs from the nearest stored model);
- <models_dir>/<name>-<digest>/, where a training runs: run.json records the material, checkpoint.pt is resumed
  when an interrupted run of the same material is found, and a finished one is loaded when no store is set.

Callers get checkpoint dicts and fills built from them, so a model always meets data through its own saved
normaliser.
"""
from __future__ import annotations

import contextlib
import copy
import fcntl
import hashlib
import json
import math
import time
from pathlib import Path

from .. import checkpoints, paths
from ..atomic import write_text
from ..datasets import Dataset
from ..fills import InbetweenFill, LatentFill
from . import modelstore
from .profiles import mix_ablation_of, mix_recipe, relative, seed_of, seed_targets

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


_canonical = modelstore.canonical


def model_dir(models_dir: str | Path, name: str, material: dict) -> Path:
    return resolve(models_dir) / f"{name}-{modelstore.digest(material)}"


def _dataset_fields(ds: Dataset) -> dict:
    if not ds.key:
        raise ValueError(f"dataset {ds.name} has no content key (load it with humangen.datasets.load_dataset)")
    return {"dataset": ds.name, "dataset_key": ds.key, "data": modelstore.data_hash(ds)}


def pose_material(ds: Dataset, name: str, hparams: dict, seed: int) -> dict:
    """The pose model's request: its network and every default of its training live in the fingerprinted code."""
    return {"kind": "pose", "model": name, **_dataset_fields(ds), "epochs": int(hparams["epochs"]),
            "batch_size": int(hparams["batch_size"]), "lr": float(hparams["lr"]), "seed": int(seed),
            "code": modelstore.fingerprint("pose")}


def vqvae_material(ds: Dataset, hp: dict, vq: dict, seed: int) -> dict:
    """The VQ-VAE's request (claim c24): the pose models' recipe entries and its codebook settings."""
    return {"kind": "vqvae", "model": "vqvae", **_dataset_fields(ds), "epochs": int(hp["epochs"]),
            "batch_size": int(hp["batch_size"]), "lr": float(hp["lr"]), "seed": int(seed),
            "vq": {k: (float(v) if isinstance(v, float) else int(v)) for k, v in sorted(vq.items())},
            "code": modelstore.fingerprint("vqvae")}


# train_inbetween's keyword defaults that change what it computes (the rest say how often it writes files)
INBETWEEN_ARGS = ("max_gap", "context", "calibrate_stride_scale")


def inbetween_material(ds: Dataset, hp: dict, seed: int) -> dict:
    """Every entry of the profile's `inbetween` section but `threads` (how fast, not what, it trains), with arch
    and hp resolved against the code's ARCH and DEFAULTS and train_inbetween's defaults filled in."""
    import inspect

    from ..training.inbetween import ARCH, DEFAULTS, train_inbetween

    defaults = inspect.signature(train_inbetween).parameters
    recipe = {k: v for k, v in hp.items() if k != "threads"}
    recipe.update({k: defaults[k].default for k in INBETWEEN_ARGS if k not in recipe})
    recipe["arch"] = {**ARCH, **dict(hp.get("arch") or {})}
    recipe["hp"] = {**DEFAULTS, **dict(hp.get("hp") or {})}
    return json.loads(json.dumps({"kind": "inbetween", **_dataset_fields(ds), "seed": int(seed), **recipe,
                                  "code": modelstore.fingerprint("inbetween")}))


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


def _train_or_load(folder: Path, name: str, material: dict, kind: str, finished, train, store, retrain: bool,
                   optimizer_steps, profile: str | None) -> dict:
    """The finished checkpoint of this request: from the store when it has it (verified), else trained in folder
    (resumed when an interrupted run of the same material is there) and then stored. retrain: train anew even
    when a finished model exists (the store's entry of this digest is replaced)."""
    st = modelstore.Store(store) if store else None
    if st is not None and not retrain:
        ck = st.load(name, material, kind)
        if ck is not None:
            return ck
        print(f"{name}: training ({st.why_missing(name, material)})", flush=True)
    with _locked(folder):
        if retrain:
            for f in (CHECKPOINT, "checkpoint.prev.pt", "history.csv"):
                (folder / f).unlink(missing_ok=True)
        ck, resumable = _cached(folder, material, kind, finished)
        commit = modelstore.git_commit()  # the code as the training starts
        if ck is None:
            write_text(folder / RECORD, _canonical(material) + "\n")
            train(folder, resume=resumable)
            ck = checkpoints.load(folder / CHECKPOINT, kind)
        if st is not None and (retrain or st.record(name, material) is None):
            env = ck.get("env") or {}
            prov = modelstore.provenance(commit=commit, profile=profile or str(store), seed=int(material["seed"]),
                                         wall_s=float(ck.get("train_s", 0.0)), steps=optimizer_steps(ck),
                                         threads=int(env.get("threads", 1)), resumed=resumable)
            path = st.put(name, material, ck, kind, prov)
            print(f"{name}: stored {relative(path)}", flush=True)
        return ck


def pose_checkpoint(ds: Dataset, name: str, hparams: dict, models_dir: str | Path, seed: int = 0,
                    progress: bool | None = None, store: str | Path | None = None, retrain: bool = False,
                    profile: str | None = None, as_name: str | None = None) -> dict:
    """The finished checkpoint of pose model `name` trained on ds with these hyperparameters (epochs, batch_size,
    lr) and seed: loaded from the store or models_dir when it was trained, else trained (resuming an interrupted
    run) on one thread and stored; as_name: its name in the store when not `name` (a claims sweep setting)."""
    material = pose_material(ds, name, hparams, seed)
    where_name = as_name or name

    def train(folder, resume):
        train_pose, _ = _trainers()
        train_pose(name, ds.split_features("train"), ds.split_features("test"), epochs=material["epochs"],
                   batch_size=material["batch_size"], lr=material["lr"], seed=material["seed"], out_dir=folder,
                   normalizer=ds.normalizer.to_dict(), progress=progress, threads=1, resume=resume,
                   config={**_dataset_fields(ds), "joints": list(ds.joints), "rep": ds.rep})

    per_epoch = math.ceil(len(ds.split_features("train")) / material["batch_size"])
    return _train_or_load(model_dir(models_dir, where_name, material), where_name, material, "pose",
                          lambda ck: int(ck["epoch"]) >= material["epochs"], train, store, retrain,
                          lambda ck: int(ck["epoch"]) * per_epoch, profile)


def vqvae_checkpoint(ds: Dataset, hp: dict, vq: dict, models_dir: str | Path, seed: int = 0,
                     progress: bool | None = None, store: str | Path | None = None, retrain: bool = False,
                     profile: str | None = None, name: str = "claims_vqvae") -> dict:
    """The finished checkpoint of the VQ-VAE (humangen.training.vqvae) trained on ds with the pose recipe hp
    (epochs, batch_size, lr) and codebook settings vq: from the store, else trained on one thread and stored."""
    material = vqvae_material(ds, hp, vq, seed)

    def train(folder, resume):
        from ..training.vqvae import train_vqvae

        train_vqvae(ds.split_features("train"), ds.split_features("test"), epochs=material["epochs"],
                    batch_size=material["batch_size"], lr=material["lr"], seed=material["seed"], out_dir=folder,
                    normalizer=ds.normalizer.to_dict(), progress=progress, threads=1, resume=resume,
                    config={**_dataset_fields(ds), "joints": list(ds.joints), "rep": ds.rep}, **material["vq"])

    per_epoch = math.ceil(len(ds.split_features("train")) / material["batch_size"])
    return _train_or_load(model_dir(models_dir, name, material), name, material, "pose",
                          lambda ck: int(ck["epoch"]) >= material["epochs"], train, store, retrain,
                          lambda ck: int(ck["epoch"]) * per_epoch, profile)


def pose_fill(ds: Dataset, name: str, hparams: dict, models_dir: str | Path, seed: int = 0,
              progress: bool | None = None, store: str | Path | None = None, profile: str | None = None) -> LatentFill:
    return LatentFill.from_checkpoint(pose_checkpoint(ds, name, hparams, models_dir, seed, progress, store,
                                                      profile=profile), name=name)


def validation_ids(ds: Dataset, subjects) -> list[str]:
    """The training-split trials of the given subjects (held out of the in-betweener's training)."""
    subjects = set(subjects or [])
    return [t.id for t in ds.spec.trials if t.split == "train" and t.subject in subjects]


def inbetween_checkpoint(ds: Dataset, hp: dict, models_dir: str | Path, seed: int = 0,
                         progress: bool | None = None, store: str | Path | None = None, retrain: bool = False,
                         name: str = "inbetween", profile: str | None = None) -> dict:
    """The finished (and, with validation subjects, calibrated) in-betweener for the profile's `inbetween` section
    hp (steps, batch_size, lr, max_gap, context, threads, val_subjects, optional arch and hp); name: its name in
    the store (the pipeline's training target: inbetween, inbetween_mix, inbetween_mix_<ablation>)."""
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

    return _train_or_load(model_dir(models_dir, name, material), name, material, "inbetween", finished, train, store,
                          retrain, lambda ck: int(ck["step"]), profile)


def weights_digest(ck: dict) -> str:
    """A digest of a checkpoint's weights and config: what a model derived from it (its gate) depends on."""
    h = hashlib.blake2b(digest_size=8)
    h.update(_canonical(ck["config"]).encode())
    for k in sorted(ck["model"]):
        h.update(k.encode())
        h.update(ck["model"][k].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def gated_checkpoint(ck: dict, ds: Dataset, store: str | Path | None = None, profile: str | None = None) -> dict:
    """ck with its calibration refitted as the on/off gate (training.inbetween.GATE_GRID): per gap length and
    protocol the correction as trained where it beats SLERP by the recipe's margin on the checkpoint's own
    validation trials of ds (the training side it was calibrated on), else none. The ablation of the shrink table's
    finer grid; ck itself is left as it was. With a store, the gate is kept there (name "gate") under a digest of
    ck's weights, the data, the grid and the calibration's code, and loaded on the next run."""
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
    st = modelstore.Store(store) if store and ds.key else None  # data without a content key: not stored
    material = {"kind": "gate", "of": weights_digest(ck), **_dataset_fields(ds), "grid": list(GATE_GRID),
                "code": modelstore.fingerprint("inbetween")} if st is not None else None
    if st is not None:
        stored = st.load("gate", material, "inbetween")
        if stored is not None:  # the gate's record holds its config and shrink table; the weights are ck's
            return {**ck, "model": {**ck["model"], "shrink": stored["model"]["shrink"]}, "config": stored["config"]}
    t = time.perf_counter()
    model = InbetweenFill.from_checkpoint({**ck, "config": cfg}).model
    cfg["calibration"] = calibrate(model, ds, cfg["val_ids"], cfg, grid=GATE_GRID)
    gated = {**ck, "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}, "config": cfg}
    if st is not None:
        import torch

        prov = modelstore.provenance(commit=modelstore.git_commit(), profile=profile or str(store),
                                     seed=int(cfg["seed"]), wall_s=time.perf_counter() - t, steps=0,
                                     threads=torch.get_num_threads(), resumed=False)
        st.put("gate", material, {"config": cfg, "model": {"shrink": gated["model"]["shrink"]}}, "inbetween", prov)
    return gated


def inbetween_fills(ck: dict) -> dict:
    """The in-betweener under each evaluation protocol: it reads as many frames before a gap as the protocol
    allows."""
    from ..evaluation import PROTOCOLS

    return {p: InbetweenFill.from_checkpoint(ck, context=c) for p, c in PROTOCOLS.items()}


# --- a profile's trainings, by the pipeline's target names ---------------------------------------------------


def targets(prof: dict) -> list[str]:
    """Every training a run of the profile makes: its pose models, `inbetween`, and `inbetween_mix` with one
    `inbetween_mix_<ablation>` per walk-mix ablation, and the headline in-betweeners again per extra seed
    (`<target>_seed<k>`, profiles.seed_targets)."""
    from .profiles import mix_ablations, mix_target

    mixes = [mix_target(a) for a in [None, *mix_ablations(prof)]] if "mix" in prof else []
    from .claims import claim_targets

    return [*prof["models"], *(["inbetween"] if "inbetween" in prof else []), *mixes, *seed_targets(prof),
            *claim_targets(prof)]


def _target_recipe(prof: dict, target: str, load) -> tuple[str, Dataset, dict]:
    """(kind, dataset, hyperparameters) of a training target; load(name, args) gives the dataset. A seed target
    (<target>_seed<k>) has its target's; a claims sweep setting (claims_*) its own (claims.sweep_specs)."""
    if target.startswith("claims_"):
        from .claims import claim_dataset, claim_targets

        spec = claim_targets(prof)[target]
        if spec["model"] == "vqvae":
            return "vqvae", claim_dataset(spec, load), {**spec["hp"], "vq": spec["vq"]}
        return "pose", claim_dataset(spec, load), spec["hp"]
    target = seed_of(target)[0]
    if target.startswith("inbetween_mix"):  # inbetween_mix, or inbetween_mix_<ablation>
        name, args, hp = mix_recipe(prof, mix_ablation_of(target))
        return "inbetween", load(name, args), hp
    ds = load(prof["dataset"], prof["dataset_args"])
    if target == "inbetween":
        return "inbetween", ds, prof["inbetween"]
    if target not in prof["models"]:
        raise ValueError(f"profile {prof['name']} trains no {target!r}; it trains {targets(prof)}")
    return "pose", ds, prof["models"][target]


def _loader():
    from ..datasets import load_dataset

    cache: dict = {}

    def load(name, args):
        key = json.dumps([name, args], sort_keys=True)
        if key not in cache:
            cache[key] = load_dataset(name, **args)
        return cache[key]

    return load


def train_target(prof: dict, target: str, retrain: bool = False, progress: bool | None = None) -> dict:
    """Train (or load) one of the profile's trainings by its target name."""
    kind, ds, hp = _target_recipe(prof, target, _loader())
    where = dict(models_dir=prof["models_dir"], seed=target_seed(prof, target), progress=progress, store=prof.get("store"),
                 retrain=retrain, profile=prof["name"])
    if kind == "inbetween":
        return inbetween_checkpoint(ds, hp, name=target, **where)
    if kind == "vqvae":
        return vqvae_checkpoint(ds, hp, hp["vq"], name=target, **where)
    return pose_checkpoint(ds, pose_model(prof, target), hp, as_name=target, **where)


def pose_model(prof: dict, target: str) -> str:
    """The network a pose training target trains: its own name, or a claims setting's model."""
    if target.startswith("claims_"):
        from .claims import claim_targets

        return claim_targets(prof)[target]["model"]
    return target


def target_seed(prof: dict, target: str) -> int:
    """The seed a training target trains with: its own (<target>_seed<k>) or the profile's."""
    k = seed_of(target)[1]
    return int(prof["seed"]) if k is None else k


def store_status(prof: dict) -> list[dict]:
    """Per training target of the profile: {target, material, digest, stored (a verified record or None), why
    (when not stored)}; a stored file that does not verify raises modelstore.StoreError."""
    if not prof.get("store"):
        raise ValueError(f"profile {prof['name']} has no store")
    st, load, out = modelstore.Store(prof["store"]), _loader(), []
    for t in targets(prof):
        kind, ds, hp = _target_recipe(prof, t, load)
        k = target_seed(prof, t)
        material = inbetween_material(ds, hp, k) if kind == "inbetween" else \
            vqvae_material(ds, hp, hp["vq"], k) if kind == "vqvae" else pose_material(ds, pose_model(prof, t), hp, k)
        rec = st.record(t, material)
        out.append({"target": t, "material": material, "digest": modelstore.digest(material), "stored": rec,
                    "why": None if rec else st.why_missing(t, material)})
    return out


def stored_now(prof: dict, status: list[dict]) -> list[dict]:
    """store_status' entries with their records read again (after a run stored what it trained), the datasets
    not loaded again."""
    st = modelstore.Store(prof["store"])
    return [{**s, "stored": st.record(s["target"], s["material"])} for s in status]


def prune_store(prof: dict, status: list[dict]) -> list[str]:
    """After a complete run (status: stored_now's): remove the store's stale entries (a training target's other
    digests, gates of models no longer stored); returns the files removed."""
    st, gone = modelstore.Store(prof["store"]), []
    current = set()
    for s in status:
        if s["stored"] is not None:
            gone += st.remove_others(s["target"], s["digest"])
            r = s["stored"]
            current.add(weights_digest(checkpoints.load(st.dir / r["file"], r["kind"])))
    for r in st.records():
        if r.get("name") == "gate" and r.get("material", {}).get("of") not in current:
            for f in (st.dir / r["file"], r["_record"]):
                Path(f).unlink(missing_ok=True)
            gone.append(r["file"])
    return gone
