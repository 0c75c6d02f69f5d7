"""Experiments for the 2020 report's claims that its own tables cannot decide (notebook 43): sweeps of the pose
model's training (learning rate, batch size, length, normalisation, data), a PCA of the same latent sizes, the
latent space's regularity tested by re-encoding, and per-joint-group errors of the fills.

The sweeps come from the profile's `claims` section: one `base` recipe and, per sweep, the values that replace one
of its entries; each setting is one training target `claims_<sweep>_<value>` (`claims_base` for the base), trained
once into the model store like every model. Shapes: features (N, D) normalised poses, D = joints x 9.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import torch

from .. import evaluation as E
from .. import summaries as S
from ..datasets import Dataset
from ..features import Normalizer
from ..fills import LatentFill, fill_slerp
from . import rowcache
from .tables import history_frame

SWEEPS = ("lr", "batch_size", "epochs", "norm", "data")
NORMS = ("shared", "all", "none")  # the dataset's own (training split); train + test (the leak); none


def _tag(v) -> str:
    return format(v, "g") if isinstance(v, float) else str(v)


def sweep_specs(prof: dict) -> dict:
    """target -> {sweep, setting, model, hp (epochs, batch_size, lr), norm, data, dataset, dataset_args} for every
    setting of the profile's `claims` section (empty without one); the base first."""
    c = prof.get("claims")
    if not c:
        return {}
    data = c.get("data") or {}
    base = {"sweep": "base", "setting": "base", "model": c["model"], "hp": dict(c["base"]), "norm": "shared",
            "data": "default", "dataset": prof["dataset"], "dataset_args": dict(prof["dataset_args"])}
    out = {"claims_base": base}
    for key, values in (c.get("sweeps") or {}).items():
        if key not in SWEEPS:
            raise ValueError(f"profile {prof['name']}: claims.sweeps.{key} is not a sweep; known: {list(SWEEPS)}")
        for v in values:
            s = {**base, "sweep": key, "setting": _tag(v), "hp": dict(base["hp"])}
            if key in ("lr", "batch_size", "epochs"):
                s["hp"][key] = v
            elif key == "norm":
                if v not in NORMS:
                    raise ValueError(f"profile {prof['name']}: claims norm {v!r}; known: {list(NORMS)}")
                s["norm"] = v
            else:
                if v not in data:
                    raise ValueError(f"profile {prof['name']}: claims data {v!r} is not in claims.data {sorted(data)}")
                s.update(data=v, dataset=data[v]["dataset"], dataset_args=dict(data[v].get("dataset_args") or {}))
                s["hp"].update({k: data[v][k] for k in ("epochs", "batch_size", "lr") if k in data[v]})
            out[f"claims_{key}_{_tag(v)}".replace("/", "-")] = s
    return out


VQVAE = "claims_vqvae"  # c24's training target: the VQ-VAE on the sweeps' base recipe
# Table 25's rows: the VQ-VAE, the VAE of the same recipe (claims_base), the paper profile's VAE
VQ_ROWS = {"vqvae": "VQ-VAE", "base": "VAE, base recipe", "paper": "VAE, paper recipe"}


def vqvae_spec(prof: dict) -> dict:
    """{"claims_vqvae": spec} for a profile with a `claims` section (its `vqvae` entry: codebook settings, the rest
    the code's humangen.training.vqvae.DEFAULTS), else {}: the VQ-VAE trained with the sweeps' base recipe (epochs,
    batch, lr) on the profile's dataset, so that it compares with the base VAE row of Table 20."""
    c = prof.get("claims")
    if not c:
        return {}
    from ..training.vqvae import DEFAULTS

    vq = dict(c.get("vqvae") or {})
    if set(vq) - set(DEFAULTS):
        raise ValueError(f"profile {prof['name']}: claims.vqvae sets {sorted(set(vq) - set(DEFAULTS))}; it may set "
                         f"{sorted(DEFAULTS)}")
    return {VQVAE: {"sweep": "vqvae", "setting": "vqvae", "model": "vqvae", "hp": dict(c["base"]), "norm": "shared",
                    "data": "default", "dataset": prof["dataset"], "dataset_args": dict(prof["dataset_args"]),
                    "vq": {**DEFAULTS, **vq}}}


def claim_targets(prof: dict) -> dict:
    """Every training of notebook 43: the sweeps' settings (sweep_specs) and the VQ-VAE (vqvae_spec)."""
    return {**sweep_specs(prof), **vqvae_spec(prof)}


def with_all_statistics(ds: Dataset) -> Dataset:
    """ds normalised by the statistics of train and test together: the leak the report worried about (c04),
    measured as an ablation only."""
    x = np.concatenate([ds.split_features(s, normalized=False) for s in ("train", "test")])
    norm = Normalizer.fit(x, mode=ds.normalizer.mode, rep=ds.rep)
    return dataclasses.replace(ds, normalizer=norm, _split={}, cache_path=None)


def claim_dataset(spec: dict, load) -> Dataset:
    """The dataset a sweep setting trains on; load(name, args) gives a loaded dataset (models._loader)."""
    args = dict(spec["dataset_args"])
    if spec["norm"] == "none":
        args["norm"] = "none"
    ds = load(spec["dataset"], args)
    return with_all_statistics(ds) if spec["norm"] == "all" else ds


# --- PCA: the linear model of the same latent size (c05) ------------------------------------------------------


class PCA(torch.nn.Module):
    """Principal components of normalised training poses, with an autoencoder's encode/decode, so LatentFill in-paints
    with it exactly as with a trained model (its latent interpolation is a projected pose interpolation)."""

    variational = False

    def __init__(self, x: np.ndarray, k: int):
        super().__init__()
        mean = x.mean(axis=0)
        _, _, vt = np.linalg.svd(x - mean, full_matrices=False)  # (D, D) right singular vectors
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("w", torch.as_tensor(vt[:k].T.copy(), dtype=torch.float32))  # (D, k)
        self.latent_dim = k

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) @ self.w

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return z @ self.w.T + self.mean


def pca_fill(ds: Dataset, k: int) -> LatentFill:
    return LatentFill(model=PCA(ds.split_features("train"), k).eval(), normalizer=ds.normalizer,
                      joints=list(ds.joints), rep=ds.rep, name=f"PCA {k}")


# --- what every pose model is scored on -----------------------------------------------------------------------


def recon_mse(fill: LatentFill, x: np.ndarray, batch: int = 4096) -> float:
    """Mean squared reconstruction error of normalised poses x (N, D) through the model (the VAE by its mean): the
    unit of the models' training losses."""
    out = 0.0
    with torch.no_grad():
        for i in range(0, len(x), batch):
            xb = fill._tensor(x[i:i + batch])
            out += float(((fill.model.decode(fill.model.encode(xb)) - xb) ** 2).sum())
    return out / x.size


def autoencode_cm(fill: LatentFill, ds: Dataset, ids) -> float:
    """Mean joint position error (cm) of the motions `ids` autoencoded pose by pose: a unit that does not depend on
    the normalisation, so models trained on different statistics compare."""
    err, n = 0.0, 0
    for t in ids:
        m = ds.motions[t]
        a, b = fill.autoencode(m).positions(), m.positions()
        err += float(np.linalg.norm(a - b, axis=-1).sum()) * m.skeleton.unit_cm
        n += a.shape[0] * a.shape[1]
    return err / max(n, 1)


def test_view(ds: Dataset, subjects=None) -> Dataset:
    """ds with only the test trials of `subjects` (None: every test trial) as its test split; its training split
    stays (the evaluation normalises positions by the training motions' statistics)."""
    keep = [t for t in ds.spec.trials if t.split != "test" or subjects is None or t.subject in subjects]
    spec = dataclasses.replace(ds.spec, trials=keep)
    return dataclasses.replace(ds, spec=spec, motions={t.id: ds.motions[t.id] for t in keep}, _split={})


def inpaint_ratios(ds: Dataset, fills: dict, gaps, stride_scale: float, n_boot: int, seed: int,
                   store=None) -> pd.DataFrame:
    """Each fill's latent in-painting / SLERP mean joint position error per gap (keyframes protocol), paired
    bootstrap interval, n placements and trials; ds's test split (rows kept in `store`: pipeline.rowcache)."""
    rows = rowcache.evaluate(ds, {"SLERP": fill_slerp, **fills}, gaps, "keyframes", stride_scale, store=store)
    r = S.ratio_to(rows, "SLERP", n_boot=n_boot, seed=seed)
    return r[r.method != "SLERP"].reset_index(drop=True)


def sweep_table(specs: dict, checkpoints: dict, datasets: dict, views: dict, gaps, stride_scale: float, n_boot: int,
                seed: int, store=None) -> pd.DataFrame:
    """One row per sweep setting: what it changes, its training (epochs, batch, lr, wall s), final losses (the
    normalised MSE of its own data: compare within one normalisation only), the train/test gap, autoencoding error
    in cm on train and test (comparable across normalisations and data), and latent in-painting / SLERP per gap
    with the interval's upper end on `views[target]` (the test motions it is scored on)."""
    rows = []
    for t, spec in specs.items():
        ck, ds = checkpoints[t], datasets[t]
        diverged = not all(bool(torch.isfinite(v).all()) for v in ck["model"].values())
        h = history_frame(ck)
        mse = ("train_mse", "test_mse") if "train_mse" in h else ("train_loss", "test_loss")
        row = {"target": t, "sweep": spec["sweep"], "setting": spec["setting"], "data": spec["data"],
               "norm": spec["norm"], "epochs": spec["hp"]["epochs"], "batch_size": spec["hp"]["batch_size"],
               "lr": spec["hp"]["lr"], "wall s": float(ck.get("train_s", math.nan)),
               "train mse": float(h[mse[0]].iloc[-1]) if len(h) else math.nan,
               "test mse": float(h[mse[1]].iloc[-1]) if len(h) else math.nan}
        row["test / train mse"] = row["test mse"] / row["train mse"]
        row["diverged"] = diverged  # weights gone non-finite: nothing to autoencode or in-paint with
        if diverged:
            rows.append(row)
            continue
        fill = LatentFill.from_checkpoint(ck, name=t)
        view = views[t]
        row["train cm"] = autoencode_cm(fill, ds, _sample(ds.train_ids, 12))
        row["test cm"] = autoencode_cm(fill, view, view.test_ids)
        r = inpaint_ratios(view, {t: fill}, gaps, stride_scale, n_boot, seed, store)
        for _, g in r.iterrows():
            row[f"ratio gap {int(g.gap)}"], row[f"hi gap {int(g.gap)}"] = float(g.ratio), float(g.hi)
            row[f"n gap {int(g.gap)}"], row[f"trials gap {int(g.gap)}"] = int(g.n), int(g.trials)
        rows.append(row)
    return pd.DataFrame(rows)


def _sample(ids, k: int) -> list:
    """At most k of ids, evenly spread (train splits hold many trials; autoencoding every one is slow)."""
    ids = list(ids)
    if len(ids) <= k:
        return ids
    return [ids[round(i * (len(ids) - 1) / (k - 1))] for i in range(k)]


def pca_table(ds: Dataset, fills: dict, gaps, stride_scale: float, n_boot: int, seed: int,
              store=None) -> pd.DataFrame:
    """c05: per model (the paper's) and PCA of each model's latent size: latent size, reconstruction MSE on train
    and test (normalised units, the models' own), autoencoding error in cm, latent in-painting / SLERP per gap."""
    xtr, xte = ds.split_features("train"), ds.split_features("test")
    every = dict(fills)
    for k in sorted({int(f.model.latent_dim) for f in fills.values()}):
        every[f"PCA {k}"] = pca_fill(ds, k)
    r = inpaint_ratios(ds, every, gaps, stride_scale, n_boot, seed, store)
    rows = []
    for name, f in every.items():
        row = {"method": name, "kind": "PCA" if name.startswith("PCA") else "trained",
               "latent": int(f.model.latent_dim), "train mse": recon_mse(f, xtr), "test mse": recon_mse(f, xte),
               "test cm": autoencode_cm(f, ds, ds.test_ids)}
        for _, g in r[r.method == name].iterrows():
            row[f"ratio gap {int(g.gap)}"], row[f"hi gap {int(g.gap)}"] = float(g.ratio), float(g.hi)
        rows.append(row)
    return pd.DataFrame(rows)


# --- c24: a VQ-VAE beside the VAE ---------------------------------------------------------------------------------


def vqvae_fill(ck: dict, name: str = "VQ-VAE") -> LatentFill:
    """The report's latent in-painting with the VQ-VAE of checkpoint ck (humangen.models.vqvae: its encode gives
    the quantised code; the path between two codes is decoded as it is)."""
    from ..training.vqvae import load_state

    cfg = ck["config"]
    return LatentFill(model=load_state(ck), normalizer=Normalizer.from_dict(ck["normalizer"]),
                      joints=list(cfg["joints"]), rep=str(cfg.get("rep", "matrix")), name=name)


def vqvae_models(vq_ck: dict, base_ck: dict, paper_ck: dict | None = None) -> tuple[dict, dict]:
    """(fills, checkpoints) of Table 25's rows by name (VQ_ROWS): the VQ-VAE, the VAE of the same recipe, and
    the paper profile's VAE when given."""
    cks = {VQ_ROWS["vqvae"]: vq_ck, VQ_ROWS["base"]: base_ck, **({VQ_ROWS["paper"]: paper_ck} if paper_ck else {})}
    fills = {k: vqvae_fill(ck, k) if k == VQ_ROWS["vqvae"] else LatentFill.from_checkpoint(ck, name=k)
             for k, ck in cks.items()}
    return fills, cks


def codes_used(model, x: np.ndarray, batch: int = 4096) -> int:
    """How many of a VQ-VAE's codes the poses x (N, D) choose."""
    seen = set()
    with torch.no_grad():
        for i in range(0, len(x), batch):
            xb = torch.as_tensor(x[i:i + batch], dtype=torch.float32)
            seen.update(model.nearest(model.encoder(xb)).tolist())
    return len(seen)


def vqvae_table(ds: Dataset, fills: dict, checkpoints: dict, gaps, stride_scale: float, n_boot: int,
                seed: int, store=None) -> pd.DataFrame:
    """c24, one row per model (the VQ-VAE and the VAEs beside it, all on ds): epochs and wall seconds of its
    training, reconstruction MSE of normalised poses on train and test measured the same way for every model
    (eval mode, the VAE by its mean; recon_mse's unit), test / train MSE (how much it overfits), autoencoding
    error in cm on training and test motions, the codes the training poses use (VQ-VAE only), and latent
    in-painting / SLERP per gap with the interval's upper end and n."""
    xtr, xte = ds.split_features("train"), ds.split_features("test")
    r = inpaint_ratios(ds, fills, gaps, stride_scale, n_boot, seed, store)
    rows = []
    for name, f in fills.items():
        ck = checkpoints[name]
        row = {"model": name, "kind": str(ck["config"]["model"]), "latent": int(f.model.latent_dim),
               "epochs": int(ck.get("epoch", 0)), "batch_size": int(ck["config"]["batch_size"]),
               "lr": float(ck["config"]["lr"]), "wall s": float(ck.get("train_s", math.nan)),
               "train mse": recon_mse(f, xtr), "test mse": recon_mse(f, xte)}
        row["test / train mse"] = row["test mse"] / row["train mse"]
        row["train cm"] = autoencode_cm(f, ds, _sample(ds.train_ids, 12))
        row["test cm"] = autoencode_cm(f, ds, ds.test_ids)
        row["codes used"] = codes_used(f.model, xtr) if hasattr(f.model, "codebook") else math.nan
        row["codes"] = int(f.model.codes) if hasattr(f.model, "codebook") else math.nan
        for _, g in r[r.method == name].iterrows():
            row[f"ratio gap {int(g.gap)}"], row[f"hi gap {int(g.gap)}"] = float(g.ratio), float(g.hi)
            row[f"n gap {int(g.gap)}"] = int(g.n)
        rows.append(row)
    return pd.DataFrame(rows)


# --- c01 / c02: do interpolated codes decode to poses the encoder would produce? ---------------------------------


def regularity_table(ds: Dataset, fills: dict, gap: int, n_pairs: int = 400, seed: int = 0) -> pd.DataFrame:
    """Per model: codes along straight latent paths between test keyframe pairs `gap` frames apart (the path's
    inner points) and the codes of real test poses, each decoded and encoded again. `re-encoding`: mean distance
    of the code from its re-encoding, over the training codes' spread; `nearest pose`: mean distance (normalised
    features) of the decoded pose from its nearest training pose. `path / real`: the path's value over the real
    poses' (1: interpolated codes behave like codes of real poses)."""
    rng = np.random.default_rng(seed)
    xtr = ds.split_features("train")
    starts = []
    for t in ds.test_ids:
        x = ds.features(t)
        starts += [(x, i) for i in range(0, len(x) - gap - 1)]
    pick = rng.choice(len(starts), size=min(n_pairs, len(starts)), replace=False)
    a = np.stack([starts[i][0][starts[i][1]] for i in pick])
    b = np.stack([starts[i][0][starts[i][1] + gap + 1] for i in pick])
    real = np.stack([starts[i][0][starts[i][1] + 1 + gap // 2] for i in pick])
    ref = xtr[rng.choice(len(xtr), size=min(4000, len(xtr)), replace=False)]
    rows = []
    for name, f in fills.items():
        m = f.model.eval()
        with torch.no_grad():
            enc = lambda v: m.encode(f._tensor(v))  # noqa: E731
            spread = float(enc(xtr[::7]).std(dim=0).norm())
            za, zb = enc(a), enc(b)
            ts = torch.linspace(0, 1, 9, dtype=za.dtype, device=za.device)[1:-1]  # the path's inner points
            zp = torch.cat([(1 - s) * za + s * zb for s in ts])
            zr = enc(real)
            out = {}
            for what, z in (("path", zp), ("real", zr)):
                dec = m.decode(z)
                out[f"re-encoding, {what}"] = float((enc(dec) - z).norm(dim=1).mean()) / spread
                d = torch.cdist(dec, f._tensor(ref)).min(dim=1).values
                out[f"nearest pose, {what}"] = float(d.mean())
        rows.append({"model": name, "latent": int(m.latent_dim), "gap": gap, "pairs": len(pick), **out,
                     "re-encoding, path / real": out["re-encoding, path"] / out["re-encoding, real"],
                     "nearest pose, path / real": out["nearest pose, path"] / out["nearest pose, real"]})
    return pd.DataFrame(rows)


# --- c17 / c20 / c21: per joint group, the fill against the reference and against SLERP -----------------------

GROUPS = {"legs": ("UpLeg", "Leg", "Foot", "ToeBase"), "arms": ("Arm", "ForeArm", "Hand")}


def _group_joints(names, parts) -> list[int]:
    return [i for i, n in enumerate(names)
            if any(n in (f"Left{p}", f"Right{p}", f"L{p}", f"R{p}") for p in parts)]


def joint_group_table(ds: Dataset, fills: dict, gaps, stride: int | None = None) -> pd.DataFrame:
    """Per fill, gap and joint group (legs, arms, all): mean joint position error (cm) in the gap against the
    reference (`to reference`) and against the SLERP fill of the same gap (`to SLERP`), SLERP's own error beside,
    and the group's mean frame-to-frame speed (cm per frame) in the gap against the reference's; gaps placed every
    `stride` frames (default: the gap's length + 1) over every test motion, keyframes protocol."""
    rows = []
    for gap in gaps:
        acc: dict = {}
        for t in ds.test_ids:
            ref = ds.motions[t]
            unit = ref.skeleton.unit_cm
            groups = {g: _group_joints(ref.skeleton.names, p) for g, p in GROUPS.items()}
            groups["all"] = list(range(ref.skeleton.n_joints))
            for a in range(0, ref.n_frames - gap - 1, stride or gap + 1):
                part = ref[a:a + gap + 2]  # the two keyframes and the gap: all the keyframes protocol may read
                window = [(0, gap + 1)]
                seen = E.visible(part, E.Window(t, 0, gap + 1, 1))
                ps = fill_slerp(seen, window, root="lerp").positions()[1:gap + 1]
                pr = part.positions()
                for name, f in {"SLERP": None, **fills}.items():
                    pf = ps if f is None else f(seen, window, root="lerp").positions()[1:gap + 1]
                    full = np.concatenate([pr[:1], pf, pr[-1:]])
                    for g, idx in groups.items():
                        if not idx:
                            continue
                        k = (name, g)
                        e = acc.setdefault(k, np.zeros(5))
                        e += [np.linalg.norm(pf[:, idx] - pr[1:-1, idx], axis=-1).mean() * unit,
                              np.linalg.norm(pf[:, idx] - ps[:, idx], axis=-1).mean() * unit,
                              np.linalg.norm(np.diff(full[:, idx], axis=0), axis=-1).mean() * unit,
                              np.linalg.norm(np.diff(pr[:, idx], axis=0), axis=-1).mean() * unit, 1]
        for (name, g), e in acc.items():
            rows.append({"method": name, "gap": gap, "group": g, "to reference cm": e[0] / e[4],
                         "to SLERP cm": e[1] / e[4], "speed cm/frame": e[2] / e[4],
                         "reference speed cm/frame": e[3] / e[4], "placements": int(e[4])})
    out = pd.DataFrame(rows)
    slerp = out[out.method == "SLERP"].set_index(["gap", "group"])["to reference cm"]
    out["SLERP to reference cm"] = [slerp.loc[(r.gap, r.group)] for r in out.itertuples()]
    return out
