"""Dataset registry: which trials, which split, which joints, which features; processed data cached on disk.

Each dataset is a name the data notebook takes as a parameter:
- `cmu-walk` (default, embedded in data/cmu-walk): 32 CMU walking trials, split by subject.
- `amass-cmu-walk`: the report's exact protocol on a user's AMASS download (80 trials, list-order split).
- `bvh-folder`: any folder of BVH files with a split by file-name pattern or by subject.
"""
from __future__ import annotations

import fnmatch
import hashlib
import json
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from . import paths
from .atomic import atomic_path
from .features import Normalizer, pose_features
from .io.amass import SMPL_BODY_JOINTS
from .motion import Motion, resample
from .progress import bar
from .retarget import SHARED_FEET, SHARED_JOINTS
from .skeleton import Skeleton

CACHE_VERSION = 2

# The CMU body joints that carry motion in the shipped files (the report's models saw SMPL's 22 body joints).
# Left out: hand detail (FingerBase, HandIndex1, Thumb: noisy, the right thumb jumps by up to 177 degrees between
# frames) and joints that never move here (LHipJoint, RHipJoint, LeftShoulder, RightShoulder).
CMU_BODY_JOINTS = list(SHARED_JOINTS)  # the shared body of humangen.retarget is exactly these joints
CMU_FEET = ["LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"]
CMU_UNIT_CM = 5.644
CMU_SUBJECTS = ["02", "03", "05", "06", "07", "08", "09"]  # 1 CMU unit = 1/0.45 inch

SMPL_FEET = ["left_ankle", "left_foot", "right_ankle", "right_foot"]


class DatasetError(ValueError):
    pass


@dataclass
class Trial:
    id: str
    subject: str
    path: Path
    split: str  # "train" or "test"
    description: str = ""
    # per-trial reading, for datasets that mix sources (None: the spec's)
    unit_cm: float | None = None
    drop_first_frame: bool | None = None


@dataclass
class DatasetSpec:
    """What to load; everything a cache key needs. `reader` is "bvh" or "amass"."""

    name: str
    trials: list[Trial]
    joints: list[str] | None  # None: every joint of the skeleton
    unit_cm: float
    table_motion: str  # the report's single in-painting motion
    unlike_motion: str | None = None  # Figure 5: a test motion unlike the training data
    drop_first_frame: bool = False  # CMU BVH: frame 0 is an added T-pose
    reader: str = "bvh"
    reader_args: dict = field(default_factory=dict)
    feet: list[str] = field(default_factory=list)
    description: str = ""
    # Axes every consumer reads (metrics, evaluation, the in-betweener, rendering): the world's up axis, and the
    # root joint's local axis that points forward when the body faces forward (0 x, 1 y, 2 z).
    up_axis: int = 1  # BVH files here are Y-up; AMASS is Z-up
    forward_axis: int = 2  # CMU BVH Hips and SMPL's pelvis face their local +Z
    # mixing sources: every trial retargeted onto humangen.retarget's shared body, and resampled to one rate
    retarget: bool = False
    fps: float | None = None

    @property
    def up(self) -> str:
        return "xyz"[self.up_axis]


@dataclass
class Dataset:
    spec: DatasetSpec
    motions: dict[str, Motion]  # trial id -> full-skeleton motion
    normalizer: Normalizer
    rep: str
    cache_path: Path | None = None
    key: str = ""  # content key: the files' bytes and every loading parameter; models trained on it record it
    _split: dict = field(default_factory=dict, repr=False)

    @property
    def name(self):
        return self.spec.name

    def ids(self, split: str) -> list[str]:
        return [t.id for t in self.spec.trials if t.split == split]

    @property
    def train_ids(self):
        return self.ids("train")

    @property
    def test_ids(self):
        return self.ids("test")

    @property
    def joints(self) -> list[str]:
        sk = next(iter(self.motions.values())).skeleton
        return self.spec.joints or sk.names

    def joint_idx(self, motion: Motion | None = None) -> list[int]:
        motion = motion or next(iter(self.motions.values()))
        return motion.skeleton.index(self.joints)

    def features(self, trial: str, normalized: bool = True) -> np.ndarray:
        """(T, D) features of one trial."""
        m = self.motions[trial]
        x = pose_features(m.lrot, self.joint_idx(m), self.rep)
        return self.normalizer(x) if normalized else x

    def split_features(self, split: str, normalized: bool = True) -> np.ndarray:
        """All frames of a split, concatenated in trial order (the report concatenated its train trials): (N, D)."""
        if normalized and split in self._split:
            return self._split[split]
        x = np.concatenate([self.features(t, normalized) for t in self.ids(split)])
        if normalized:
            self._split[split] = x
        return x

    def summary(self) -> pd.DataFrame:
        """One row per split: trials, frames, seconds, subjects."""
        rows = []
        for split in ("train", "test"):
            tr = [t for t in self.spec.trials if t.split == split]
            frames = sum(self.motions[t.id].n_frames for t in tr)
            fps = self.motions[tr[0].id].fps if tr else float("nan")
            rows.append({"split": split, "trials": len(tr), "frames": frames, "seconds": round(frames / fps, 1),
                         "subjects": " ".join(sorted({t.subject for t in tr}))})
        return pd.DataFrame(rows).set_index("split")

    def trial_table(self) -> pd.DataFrame:
        return pd.DataFrame([{"trial": t.id, "subject": t.subject, "split": t.split, "frames":
                              self.motions[t.id].n_frames, "description": t.description} for t in self.spec.trials])


# --- registry ----------------------------------------------------------------------------------------------------


def cmu_walk(root: str | Path | None = None) -> DatasetSpec:
    """The embedded default: 32 CMU walking trials; train subjects 02 03 05 06 07, test 08 09."""
    root = Path(root) if root else paths.DATA / "cmu-walk"
    index = root / "WALK-INDEX.tsv"
    if not index.exists():
        raise DatasetError(f"{index}: dataset index not found (is {root} the cmu-walk folder?)")
    df = pd.read_csv(index, sep="\t", dtype=str)
    # The index lists every CMU walk; the project ships the staged trials of these seven subjects.
    df = df[(df["staged"] == "yes") & df["subject"].isin(CMU_SUBJECTS)]
    test_subjects = {"08", "09"}
    trials = [Trial(id=r.trial, subject=r.subject, path=root / r.subject / f"{r.trial}.bvh",
                    split="test" if r.subject in test_subjects else "train", description=r.description)
              for r in df.itertuples()]
    return DatasetSpec(name="cmu-walk", trials=trials, joints=CMU_BODY_JOINTS, unit_cm=CMU_UNIT_CM,
                       table_motion="08_01", unlike_motion="09_12", drop_first_frame=True, feet=CMU_FEET,
                       description="CMU mocap walking trials, BVH (Hahne 2010 conversion), 120 fps")


def amass_cmu_walk(root: str | Path, body_model: str | Path | None = None) -> DatasetSpec:
    """The report's protocol on an AMASS download: `root` holds the CMU part (e.g. root/39/39_12_poses.npz)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: AMASS CMU folder not found")
    df = pd.read_csv(paths.DATA / "paper-walk-trials.tsv", sep="\t", dtype=str)
    df = df[df["paper_selected"] == "yes"]
    trials = []
    for r in df.itertuples():
        p = root / r.subject / f"{r.trial}_poses.npz"
        trials.append(Trial(id=r.trial, subject=r.subject, path=p, split=r.paper_split, description=r.tags))
    missing = [str(t.path) for t in trials if not t.path.exists()]
    if missing:
        raise DatasetError(f"{root}: {len(missing)} of the report's {len(trials)} trials are missing, "
                           f"e.g. {missing[:3]}")
    return DatasetSpec(name="amass-cmu-walk", trials=trials, joints=SMPL_BODY_JOINTS, unit_cm=100.0,
                       table_motion="39_12", unlike_motion="46_01", reader="amass", feet=SMPL_FEET,
                       reader_args={"body_model": str(body_model) if body_model else None}, up_axis=2,
                       description="AMASS CMU, SMPL-H, the report's 80 walk trials and split")


def bvh_folder(root: str | Path, test: str | list[str] = "", subject: str | None = None,
               test_subjects: list[str] | None = None, joints: list[str] | None = None, unit_cm: float = 1.0,
               pattern: str = "**/*.bvh", feet: list[str] | None = None, name: str = "bvh-folder",
               table_motion: str | None = None, drop_first_frame: bool = False, up_axis: int = 1,
               forward_axis: int = 2) -> DatasetSpec:
    """Any folder of BVH files.

    Split by file name: `test` is one or more fnmatch patterns on the file stem (e.g. "*_old_*").
    Or by subject: `subject` is a regex whose first group is the subject id in the stem, `test_subjects` the ids.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: folder not found")
    # hidden files are never trials: an interrupted write's temporary file starts with a dot
    files = sorted(f for f in root.glob(pattern) if not any(p.startswith(".") for p in f.relative_to(root).parts))
    if not files:
        raise DatasetError(f"{root}: no files match {pattern!r}")
    pats = [test] if isinstance(test, str) else list(test)
    if subject:
        try:
            subject_re = re.compile(subject)
        except re.error as e:
            raise DatasetError(f"subject pattern {subject!r} is not a valid regular expression: {e}") from None
        if subject_re.groups < 1:
            raise DatasetError(f"subject pattern {subject!r} needs a group for the subject id, e.g. r'(\\d+)_'")
    trials = []
    for f in files:
        stem = f.stem
        if subject:
            m = subject_re.search(stem)
            if not m:
                raise DatasetError(f"{f}: subject pattern {subject!r} does not match the file name")
            subj = m.group(1)
            split = "test" if subj in set(test_subjects or []) else "train"
        else:
            subj = ""
            split = "test" if any(p and fnmatch.fnmatch(stem, p) for p in pats) else "train"
        trials.append(Trial(id=str(f.relative_to(root).with_suffix("")), subject=subj, path=f, split=split))
    for split in ("train", "test"):
        if not any(t.split == split for t in trials):
            raise DatasetError(f"{root}: the split rule leaves no {split} trials (test={test!r}, "
                               f"subject={subject!r}, test_subjects={test_subjects!r})")
    first_test = next(t.id for t in trials if t.split == "test")
    return DatasetSpec(name=name, trials=trials, joints=joints, unit_cm=unit_cm,
                       table_motion=table_motion or first_test, drop_first_frame=drop_first_frame,
                       feet=feet or [], description=f"BVH files under {root}", up_axis=up_axis,
                       forward_axis=forward_axis)


# walk-mix: the Bandai Namco styles held out, chosen by a rule on the style list's order (cfg_style_label.txt:
# the 3rd, 8th and 13th for test, the 2nd for validation) and written down before any model was trained on it; the
# paper profile's validation later grew by the 7th and 12th, after results on the 2nd alone (see paper.yaml).
BANDAI_TEST_STYLES = ["sad", "feminine", "musical"]
BANDAI_VAL_STYLE = "happy"  # a training-side style profiles select on (val_subjects "bandai-happy"); the paper
# profile also holds out the 7th and 12th (masculinity, active): the style just before each test style
WALK_MIX_FPS = 30.0  # the LaFAN1 convention, and Bandai's own rate: CMU's 120 fps is resampled down
_BANDAI_WALK = re.compile(r"dataset-1_(walk(?:-back|-left|-right)?)_([a-z-]+)_(\d+)$")


WALK_MIX_SOURCES = ("cmu", "bandai")


def walk_mix(bandai_root: str | Path | None = None, cmu_root: str | Path | None = None,
             sources=WALK_MIX_SOURCES) -> DatasetSpec:
    """CMU's walking trials (cmu-walk's split: test subjects 08, 09) and Bandai Namco Research Motion Dataset 1's
    walks (forward, backward, left, right), every trial retargeted onto the shared body (centimetres, Y-up) and
    resampled to 30 fps. Bandai test: the styles in BANDAI_TEST_STYLES, all four directions. Subjects: CMU's
    ids, and "bandai-<style>" for Bandai, so a profile's val_subjects can hold out a training-side style.
    bandai_root: the folder of dataset-1_walk*.bvh files; default data/bandai-walk-1 (shipped, CC BY-NC 4.0).
    sources ["cmu"]: CMU's trials alone on the same body at the same rate (the ablation that tells the data's
    effect from the frame rate's); CMU is always in (its 08_01 is the table motion)."""
    sources = [sources] if isinstance(sources, str) else list(sources)
    if "cmu" not in sources or set(sources) - set(WALK_MIX_SOURCES):
        raise DatasetError(f"walk-mix: sources must be 'cmu' and optionally 'bandai' (got {sources})")
    cmu = cmu_walk(cmu_root)
    trials = [replace(t, unit_cm=CMU_UNIT_CM, drop_first_frame=True) for t in cmu.trials]
    if "bandai" in sources:
        trials += _bandai_walks(Path(bandai_root) if bandai_root is not None else paths.DATA / "bandai-walk-1")
    what = "CMU walks and Bandai Namco dataset-1 walks on one body" if "bandai" in sources else \
        "CMU walks on the shared body"
    return DatasetSpec(name="walk-mix", trials=trials, joints=list(SHARED_JOINTS), unit_cm=1.0, table_motion="08_01",
                       unlike_motion="09_12", feet=list(SHARED_FEET), retarget=True, fps=WALK_MIX_FPS,
                       description=f"{what}, {WALK_MIX_FPS:g} fps")


def _bandai_walks(root: Path) -> list[Trial]:
    """Bandai Namco dataset-1's walk trials in root: test for the styles in BANDAI_TEST_STYLES; each style a
    subject "bandai-<style>"."""
    if not root.is_dir():
        raise DatasetError(f"{root}: Bandai Namco folder not found (walk-mix reads its dataset-1_walk*.bvh files; "
                           "dataset_args={'bandai_root': '<folder>'})")
    trials = []
    for f in sorted(root.glob("dataset-1_walk*.bvh")):
        m = _BANDAI_WALK.match(f.stem)
        if not m:
            continue
        direction, style, _ = m.groups()
        trials.append(Trial(id=f"bandai/{f.stem.removeprefix('dataset-1_')}", subject=f"bandai-{style}", path=f,
                            split="test" if style in BANDAI_TEST_STYLES else "train",
                            description=f"Bandai {direction}, {style}", unit_cm=1.0, drop_first_frame=False))
    found = {t.subject for t in trials}
    missing = sorted(f"bandai-{s}" for s in [*BANDAI_TEST_STYLES, BANDAI_VAL_STYLE] if f"bandai-{s}" not in found)
    if missing:
        raise DatasetError(f"{root}: no dataset-1_walk*_<style>_NNN.bvh files for {', '.join(missing)} (is this "
                           "Bandai Namco's dataset-1 folder?)")
    return trials


REGISTRY = {"cmu-walk": cmu_walk, "amass-cmu-walk": amass_cmu_walk, "bvh-folder": bvh_folder,
            "walk-mix": walk_mix}


def get_spec(name: str, **params) -> DatasetSpec:
    import inspect

    if name not in REGISTRY:
        raise DatasetError(f"unknown dataset {name!r}; known: {sorted(REGISTRY)}")
    accepted = inspect.signature(REGISTRY[name]).parameters
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise DatasetError(f"dataset {name!r} takes no parameter {', '.join(map(repr, unknown))}; it takes "
                           f"{', '.join(accepted)}")
    return REGISTRY[name](**params)


# --- loading and cache -------------------------------------------------------------------------------------------


def _read(spec: DatasetSpec, trial: Trial) -> Motion:
    src = {"trial": trial.id, "subject": trial.subject, "split": trial.split}
    if spec.reader == "amass":
        from .io.amass import read_amass

        m = read_amass(trial.path, source=src, **spec.reader_args)
    else:
        from .io.bvh import read_bvh

        m = read_bvh(trial.path, unit_cm=spec.unit_cm if trial.unit_cm is None else trial.unit_cm, source=src)
    if spec.drop_first_frame if trial.drop_first_frame is None else trial.drop_first_frame:
        m = m[1:]
    m.up_axis = spec.up_axis
    if m.n_frames < 2:
        raise DatasetError(f"{trial.path}: only {m.n_frames} frame(s) of motion")
    if spec.retarget:
        from .retarget import RetargetError, to_shared

        try:
            m = to_shared(m)
        except RetargetError as e:
            raise DatasetError(f"{trial.path}: {e}") from None
    if spec.fps and not np.isclose(m.fps, spec.fps):
        m = resample(m, spec.fps)
    return m


def _check_alike(spec: DatasetSpec, motions: dict[str, Motion]) -> None:
    """One skeleton and one frame rate per dataset: the models and the evaluation assume both."""
    first = spec.trials[0]
    m0 = motions[first.id]
    for t in spec.trials[1:]:
        m = motions[t.id]
        if not m.skeleton.matches(m0.skeleton):
            extra = sorted(set(m.skeleton.names) ^ set(m0.skeleton.names))[:6]
            raise DatasetError(f"{t.path}: another skeleton than {first.path} ({m.skeleton.n_joints} joints against "
                               f"{m0.skeleton.n_joints}; differing names {extra}); one dataset holds one skeleton")
        if not np.isclose(m.fps, m0.fps):
            raise DatasetError(f"{t.path}: {m.fps:g} fps, but {first.path} is at {m0.fps:g} fps; one dataset holds "
                               "one frame rate (resample the files, humangen.motion.resample)")


def _cache_key(spec: DatasetSpec, rep: str, norm: str) -> str:
    h = hashlib.blake2b(digest_size=12)
    params = {"v": CACHE_VERSION, "name": spec.name, "joints": spec.joints, "unit": spec.unit_cm, "rep": rep,
              "norm": norm, "drop": spec.drop_first_frame, "reader": spec.reader, "args": spec.reader_args,
              "axes": [spec.up_axis, spec.forward_axis], "feet": spec.feet,
              "trials": [(t.id, t.subject, t.split) for t in spec.trials]}
    if spec.retarget or spec.fps or any(t.unit_cm is not None or t.drop_first_frame is not None
                                        for t in spec.trials):  # keys of the datasets before mixing stay as they were
        from .retarget import VERSION

        params["mix"] = {"retarget": VERSION if spec.retarget else None, "fps": spec.fps,
                         "trials": [(t.unit_cm, t.drop_first_frame) for t in spec.trials]}
    h.update(json.dumps(params, sort_keys=True).encode())
    for t in spec.trials:
        h.update(t.path.read_bytes())
    for extra in spec.reader_args.values():
        if extra and Path(extra).is_file():
            h.update(Path(extra).read_bytes())
        elif extra and Path(extra).is_dir():  # an AMASS body-model folder: <gender>/model.npz
            for f in sorted(Path(extra).glob("*/model.npz")):
                h.update(f.read_bytes())
    return h.hexdigest()


def _skeleton_meta(sk: Skeleton) -> dict:
    return {"names": sk.names, "parents": sk.parents.tolist(), "offsets": sk.offsets.tolist(),
            "end_sites": {str(k): v.tolist() for k, v in sk.end_sites.items()}, "channels": sk.channels,
            "unit_cm": sk.unit_cm, "offsets_known": sk.offsets_known}


def _skeleton_from_meta(d: dict) -> Skeleton:
    return Skeleton(names=d["names"], parents=np.array(d["parents"]), offsets=np.array(d["offsets"]),
                    end_sites={int(k): np.array(v) for k, v in d["end_sites"].items()}, channels=d["channels"],
                    unit_cm=d["unit_cm"], offsets_known=d["offsets_known"])


def _save(path: Path, ds: "Dataset") -> None:
    motions, normalizer = ds.motions, ds.normalizer
    arrays, meta = {f"split_{s}": ds.split_features(s) for s in ("train", "test")}, {"trials": []}
    for i, (tid, m) in enumerate(motions.items()):
        arrays[f"lrot_{i}"] = m.lrot
        arrays[f"root_{i}"] = m.root_pos
        if m.joint_trans is not None:
            arrays[f"trans_{i}"] = m.joint_trans
        meta["trials"].append({"id": tid, "fps": m.fps, "source": m.source, "up_axis": m.up_axis,
                               "skeleton": _skeleton_meta(m.skeleton)})
    for k, v in normalizer.to_dict().items():
        arrays[f"norm_{k}"] = np.asarray(v)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)


def _load(path: Path) -> tuple[dict[str, Motion], Normalizer, dict]:
    with np.load(path) as z:
        meta = json.loads(z["meta"].tobytes())
        motions = {}
        for i, t in enumerate(meta["trials"]):
            motions[t["id"]] = Motion(lrot=z[f"lrot_{i}"], root_pos=z[f"root_{i}"], fps=t["fps"],
                                      skeleton=_skeleton_from_meta(t["skeleton"]),
                                      joint_trans=z[f"trans_{i}"] if f"trans_{i}" in z else None,
                                      source=t["source"], up_axis=int(t.get("up_axis", 1)))
        norm = Normalizer.from_dict({k: z[f"norm_{k}"] for k in ("mean", "std", "mode", "rep", "eps")})
        split = {s: z[f"split_{s}"] for s in ("train", "test")}
    return motions, norm, split


def load_dataset(name: str = "cmu-walk", rep: str = "matrix", norm: str = "shared", cache: bool = True,
                 progress: bool | None = None, **params) -> Dataset:
    """Load, split and normalise a dataset; processed data is cached in build/cache keyed by inputs and params.

    rep: "matrix" (the report's) or "6d"; norm: "shared" (the report's one 3x3 mean/std), "per-feature" or "none".
    params go to the dataset's registry entry (e.g. root= for amass-cmu-walk and bvh-folder).
    """
    spec = get_spec(name, **params)
    for t in spec.trials:
        if not t.path.exists():
            raise DatasetError(f"{t.path}: file of trial {t.id} not found")
    key = _cache_key(spec, rep, norm)
    cpath = paths.CACHE / f"{name}-{key}.npz" if cache else None
    if cache and cpath.exists():
        motions, normalizer, split = _load(cpath)
        if list(motions) == [t.id for t in spec.trials]:
            return Dataset(spec=spec, motions=motions, normalizer=normalizer, rep=rep, cache_path=cpath, key=key,
                           _split=split)
    motions = {t.id: _read(spec, t) for t in bar(spec.trials, desc=f"reading {name}", progress=progress)}
    _check_alike(spec, motions)
    ds = Dataset(spec=spec, motions=motions, normalizer=Normalizer(np.zeros(1), np.ones(1)), rep=rep, key=key)
    ds.joint_idx()  # fails early, naming missing joints
    ds.normalizer = Normalizer.fit(ds.split_features("train", normalized=False), mode=norm, rep=rep)
    if cache:
        _save(cpath, ds)
        ds.cache_path = cpath
    return ds


def find_trial(ds: Dataset, trial: str) -> Motion:
    if trial not in ds.motions:
        raise DatasetError(f"trial {trial!r} is not in dataset {ds.name}; it has {sorted(ds.motions)}")
    return ds.motions[trial]
