"""What a notebook gets from its one setup call: the resolved profile, the dataset, the output folder and the models.

    run = pipeline.setup("30_inpainting", profile, dataset=dataset, dataset_args=dataset_args, out_dir=out_dir,
                         overrides=overrides)
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from ..datasets import Dataset, load_dataset
from . import figures, models
from .artifacts import Outputs
from .profiles import mix_ablation_of, mix_ablations, mix_recipe, mix_target, resolve, seedable, seeds_of


@dataclass
class Run:
    notebook: str
    prof: dict  # the profile with the notebook's overrides applied
    ds: Dataset
    outputs: Outputs

    @property
    def seed(self) -> int:
        return int(self.prof["seed"])

    @property
    def store(self) -> str | None:
        """The profile's model store (models.py): trained models are loaded from it, never trained again."""
        return self.prof.get("store")

    @property
    def models(self) -> dict:
        """Pose model name -> hyperparameters (epochs, batch_size, lr)."""
        return self.prof["models"]

    @property
    def steps(self) -> list[int]:
        """The report's keyframe steps (Tables 1a, 1b, 2)."""
        return list(self.prof["steps"])

    @property
    def evaluation(self) -> dict:
        """gaps, stride_scale, n_boot of notebooks 40 and 41."""
        return self.prof["evaluation"]

    @property
    def mix_evaluation(self) -> dict:
        """Notebook 42's: the evaluation's, with `mix.stride_scale` when the profile sets one (the smoke profile
        places its walk-mix gaps more sparsely, so CI's run of the notebook stays short)."""
        stride = (self.prof.get("mix") or {}).get("stride_scale")
        return {**self.prof["evaluation"], **({"stride_scale": float(stride)} if stride is not None else {})}

    def pose_checkpoint(self, name: str) -> dict:
        """Trained on this dataset with the profile's hyperparameters, or loaded when it was."""
        return models.pose_checkpoint(self.ds, name, self.models[name], self.prof["models_dir"], self.seed,
                                      store=self.store, profile=self.prof["name"])

    def pose_fills(self, names=None) -> dict:
        """name -> LatentFill of the profile's pose models (or of `names`), each with its own normaliser."""
        return {m: models.pose_fill(self.ds, m, self.models[m], self.prof["models_dir"], self.seed, store=self.store,
                                    profile=self.prof["name"]) for m in (names or self.models)}

    def inbetween_checkpoint(self) -> dict:
        return models.inbetween_checkpoint(self.ds, self.prof["inbetween"], self.prof["models_dir"], self.seed,
                                           store=self.store, profile=self.prof["name"])

    def mix_dataset(self, ablation: str | None = None) -> Dataset:
        """The profile's `mix` dataset (walk-mix: every walking dataset on one body, at one rate), or that of one of
        its ablations (profiles.mix_recipe)."""
        name, args, _ = mix_recipe(self.prof, ablation)
        return load_dataset(name, **args)

    def mix_ablations(self) -> list[str]:
        """The names of the profile's walk-mix ablations (`mix.ablations`)."""
        return mix_ablations(self.prof)

    def mix_checkpoint(self, ds: Dataset | None = None, ablation: str | None = None) -> dict:
        """The in-betweener trained on that dataset with the `mix` section's recipe (or an ablation's), or loaded
        when it was."""
        _, _, hp = mix_recipe(self.prof, ablation)
        return models.inbetween_checkpoint(ds or self.mix_dataset(ablation), hp, self.prof["models_dir"], self.seed,
                                           store=self.store, name=mix_target(ablation),
                                           profile=self.prof["name"])

    def seed_checkpoints(self, which: str, ds: Dataset | None = None) -> dict:
        """{seed: checkpoint} of an in-betweener target ("inbetween": notebook 41's; "inbetween_mix": the walk-mix
        model; "inbetween_mix_<ablation>": one of its ablations; the walk-mix ones trained on ds or the profile's
        dataset for it) for every seed of the profile, the shipped one first (profiles.seeds_of); each trained once
        into the store as <which>_seed<k>."""
        if which == "inbetween":
            data, hp = ds or self.ds, self.prof["inbetween"]
        elif which in seedable(self.prof):
            ablation = mix_ablation_of(which)
            data, hp = ds or self.mix_dataset(ablation), mix_recipe(self.prof, ablation)[2]
        else:
            raise ValueError(f"no seeds of {which!r}: the profile's in-betweeners are {seedable(self.prof)}")
        return {k: models.inbetween_checkpoint(data, hp, self.prof["models_dir"], k, store=self.store,
                                               name=which if k == self.seed else f"{which}_seed{k}",
                                               profile=self.prof["name"])
                for k in seeds_of(self.prof, which)}

    def claim_models(self) -> dict:
        """target -> (setting, checkpoint, the dataset it trained on) for every setting of the profile's `claims`
        section (pipeline.claims.sweep_specs), each trained once into the store."""
        from .claims import claim_dataset, sweep_specs

        load, out = models._loader(), {}
        for t, spec in sweep_specs(self.prof).items():
            ds = claim_dataset(spec, load)
            out[t] = (spec, models.pose_checkpoint(ds, spec["model"], spec["hp"], self.prof["models_dir"], self.seed,
                                                   store=self.store, profile=self.prof["name"], as_name=t), ds)
        return out

    def vqvae_checkpoint(self) -> dict | None:
        """The VQ-VAE of the profile's `claims.vqvae` (claim c24), trained once into the store; None without one."""
        from .claims import VQVAE, claim_dataset, vqvae_spec

        spec = vqvae_spec(self.prof).get(VQVAE)
        if spec is None:
            return None
        return models.vqvae_checkpoint(claim_dataset(spec, models._loader()), spec["hp"], spec["vq"],
                                       self.prof["models_dir"], self.seed, store=self.store,
                                       profile=self.prof["name"])

    def evaluate(self, ds: Dataset, methods: dict, gaps, protocol: str, stride_scale: float):
        """The evaluation's rows (humangen.evaluation.evaluate on ds's test split), each method's read from the
        profile's store when a run already scored it on the same inputs (pipeline.rowcache), else scored and kept."""
        from . import rowcache

        return rowcache.evaluate(ds, methods, gaps, protocol, stride_scale, store=self.store)

    def gated_checkpoint(self, ck: dict, ds: Dataset) -> dict:
        """ck with its on/off gate fitted on its validation trials of ds (models.gated_checkpoint), kept in the
        profile's store."""
        return models.gated_checkpoint(ck, ds, store=self.store, profile=self.prof["name"])

    def gif_range(self, motion, start: int = 0) -> range:
        return figures.gif_range(motion, start, float(self.prof["gif_seconds"]))

    def pose_figure(self, role: str, layers, frames, gif: range | None = None, **values):
        """A pose strip of `frames` and, for `gif` frames (see gif_range), an animation; recorded."""
        return figures.pose_figure(self.outputs, self.ds, role, layers, frames, gif=gif, **values)

    def gap_figure(self, role: str, ref, slerp, filled, label: str, a: int, b: int, **values):
        return figures.gap_figure(self.outputs, self.ds, role, ref, slerp, filled, label, a, b,
                                  float(self.prof["gif_seconds"]), **values)


def setup(notebook: str, profile: str = "smoke", *, dataset: str | None = None, dataset_args: dict | None = None,
          out_dir: str | None = None, overrides: dict | None = None) -> Run:
    """Load the profile, apply the notebook's overrides (None: the profile's), load the dataset and open the output
    folder. Also sets what every notebook wants: no progress bars unless asked for, six decimals in tables."""
    import pandas as pd

    os.environ.setdefault("HUMANGEN_PROGRESS", "0")  # a bar in a stored notebook is noise
    pd.set_option("display.precision", 6)
    prof = resolve(profile, dataset=dataset, dataset_args=dataset_args, out_dir=out_dir, overrides=overrides)
    ds = load_dataset(prof["dataset"], **prof["dataset_args"])
    return Run(notebook=notebook, prof=prof, ds=ds, outputs=Outputs(prof["out_dir"], notebook))
