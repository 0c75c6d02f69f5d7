"""AMASS reader: SMPL-H (and SMPL-X) `*_poses.npz` motion files into a Motion of SMPL's 22 body joints.

What a motion file holds: `poses` (N, 156) axis-angle in radians, root orientation then the joints in SMPL order
(SMPL-X files: (N, 165)); `trans` (N, 3) in metres; `betas` (body shape); `mocap_framerate` (SMPL-X releases:
`mocap_frame_rate`); `gender`. Only the first 66 pose values (root + 21 body joints) are read; hands, jaw and eyes
are dropped. AMASS's world is z-up and is kept as it is; lengths are metres (unit_cm = 100).

Joint positions need the subject's rest skeleton, which AMASS does not store: it comes from an SMPL-H body model
(`model.npz` with v_template, shapedirs, J_regressor, kintree_table) and the file's betas. Without one the Motion
carries rotations only (offsets_known=False), and `Motion.positions()` says what is missing.

Root convention: SMPL rotates the rest body about the rest pelvis J[0] and then adds `trans`, so the pelvis is at
trans + J[0]. With a body model, root_pos = trans + J[0] (positions() then equals SMPL's posed joints) and
offsets[0] = J[0]; without one, root_pos = trans and offsets[0] = 0. Either way trans = root_pos - offsets[0].

Nothing a motion or model file holds is ever unpickled: archives are read member by member with numpy's .npy
header reader, each header's shape checked against the member's size before anything is allocated, and object
arrays refused. A body model whose J_regressor is a pickled scipy.sparse matrix (SMPL's original .pkl layout)
must be converted once, on purpose, with `convert_smpl_pickle`.

Nothing here imports humangen.datasets (datasets imports this module), so the SMPL joint table lives here.
"""
from __future__ import annotations

import os
import pickle
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..atomic import atomic_path
from ..motion import Motion
from ..skeleton import Skeleton

SMPL_BODY_JOINTS = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle", "right_ankle",
    "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
]
SMPL_BODY_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
N_BODY = len(SMPL_BODY_JOINTS)

# poses width -> model; every SMPL-family layout starts with root + 21 body joints.
POSE_WIDTHS = {156: "SMPL-H", 165: "SMPL-X", 72: "SMPL"}
FPS_KEYS = ("mocap_framerate", "mocap_frame_rate")
MODEL_KEYS = ("v_template", "shapedirs", "J_regressor", "kintree_table")
GENDERS = ("male", "female", "neutral")  # the only folder names a motion file may pick a body model by


class AMASSError(ValueError):
    """An AMASS motion or body-model file that cannot be read; the message starts with the file and names the key."""


def _err(path, msg):
    return AMASSError(f"{path}: {msg}")


# What a corrupt zip archive or member raises, depending on where the damage is (directory, header, data).
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError, ValueError, struct.error,
               NotImplementedError, RuntimeError, OverflowError)
_MAX_METRES = 1e6  # |trans| and rest joints: a million metres is no body's scale (BVH's bound, io.bvh._MAX_VALUE)
_MAX_DEFLATE_RATIO = 1100  # deflate cannot do better than about 1032:1, so a bigger claim is a lie
_NUMERIC, _INTEGER, _TEXT = "fiu", "iu", "US"
_PICKLE_HINT = ("humangen never unpickles files it reads (unpickling runs code named by the file). If this is a "
                "licensed SMPL/SMPL-H model in its original pickled layout, convert it once, on purpose: "
                "humangen.io.amass.convert_smpl_pickle(src, dst), then pass dst as body_model=")


class _Npz:
    """An npz archive read one member at a time: nothing unpickled, nothing allocated before its size is checked.

    Keys are member names without `.npy`, as np.load gives them. Each member's .npy header (shape, dtype) must
    describe exactly the bytes the member holds, so a header claiming 10^10 rows is an error, not a MemoryError.
    """

    def __init__(self, path: Path, what: str):
        self.path = path
        if not path.exists():
            raise _err(path, f"no such {what} file")
        if path.is_dir():
            raise _err(path, f"is a folder, not an {what} .npz file")
        self.size = path.stat().st_size
        with open(path, "rb") as f:
            if f.read(6) == b"\x93NUMPY":
                raise _err(path, "holds a single .npy array, not an npz archive of named arrays")
        try:
            self.zip = zipfile.ZipFile(path)
            infos = self.zip.infolist()
        except _ZIP_ERRORS as e:
            raise _err(path, f"not an npz archive ({type(e).__name__}: {e})") from None
        self.members = {i.filename.removesuffix(".npy"): i for i in infos}
        self.files = list(self.members)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.zip.close()

    def get(self, key: str, kinds: str) -> np.ndarray | None:
        """The array under `key` (None when absent); its dtype kind must be one of `kinds` (numpy kind letters)."""
        info = self.members.get(key)
        if info is None:
            return None
        try:
            with self.zip.open(info) as f:
                shape, fortran, dtype = self._header(f, key, info)
                self._check(key, shape, dtype, kinds)
                f.seek(0)
                a = np.lib.format.read_array(f, allow_pickle=False)
        except AMASSError:
            raise
        except _ZIP_ERRORS as e:
            raise _err(self.path, f"key '{key}' cannot be read ({type(e).__name__}: {e})") from None
        if a.shape != shape or a.dtype != dtype:  # read_array re-reads the header: it must say the same
            raise _err(self.path, f"key '{key}' changed while it was read")
        return a

    def _header(self, f, key, info):
        """(shape, fortran_order, dtype) from the member's .npy header, checked against the member's size."""
        try:
            version = np.lib.format.read_magic(f)
        except _ZIP_ERRORS:
            raise _err(self.path, f"key '{key}' is not a .npy array (zip member '{info.filename}')") from None
        read = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
        if version not in read:
            raise _err(self.path, f"key '{key}': .npy format version {version} is not supported (1.0 or 2.0)")
        try:
            shape, fortran, dtype = read[version](f)
        except Exception as e:  # numpy parses the header with literal_eval, then tokenize: either raises anything
            raise _err(self.path, f"key '{key}' has a bad .npy header ({type(e).__name__}: {e})") from None
        if any(d < 0 for d in shape):
            raise _err(self.path, f"key '{key}' has a negative dimension in shape {shape}")
        if dtype.hasobject:
            return shape, fortran, dtype  # refused by _check, with the reason
        n_bytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
        held = info.file_size - f.tell()
        stored = info.compress_type == zipfile.ZIP_STORED
        if n_bytes != held or info.compress_size > self.size or (
                stored and info.file_size != info.compress_size) or (
                info.file_size > _MAX_DEFLATE_RATIO * info.compress_size + 4096):
            raise _err(self.path, f"key '{key}': its header says shape {shape} of {dtype} ({n_bytes} bytes), but "
                                  f"the archive member holds {held} bytes ({info.compress_size} compressed) "
                                  "(corrupt or truncated file?)")
        return shape, fortran, dtype

    def _check(self, key, shape, dtype, kinds):
        if dtype.hasobject:
            hint = _PICKLE_HINT if key == "J_regressor" else "humangen never unpickles files it reads"
            raise _err(self.path, f"key '{key}' holds pickled Python objects, not an array of numbers; {hint}")
        if dtype.kind not in kinds or dtype.itemsize == 0 or dtype.fields is not None:
            what = {"c": "complex numbers", "U": "text", "S": "bytes", "b": "booleans"}.get(dtype.kind, str(dtype))
            want = "text" if kinds == _TEXT else "integers" if kinds == _INTEGER else "real numbers"
            raise _err(self.path, f"key '{key}' holds {what} ({dtype.str}, shape {shape}); expected {want}")


def _numeric(z: _Npz, key: str, required: str | None = None) -> np.ndarray | None:
    """A real-valued key as float64, finite; `required` says why when it is missing (None: optional)."""
    a = z.get(key, _NUMERIC)
    if a is None:
        if required:
            raise _err(z.path, f"missing key '{key}' {required}")
        return None
    a = np.asarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        at = np.argwhere(~np.isfinite(a))[0]
        where = f" at frame {int(at[0])}" if key in ("poses", "trans") else f" at index {tuple(int(i) for i in at)}"
        raise _err(z.path, f"key '{key}' holds a non-finite value{where}")
    return a


def _gender(z: _Npz) -> str | None:
    """The file's gender, one of GENDERS (it names a folder, so nothing else may pass); None when absent."""
    a = z.get("gender", _TEXT)
    if a is None:
        return None
    v = a.reshape(-1)[0] if a.size == 1 else None
    v = v.decode("utf-8", "replace") if isinstance(v, bytes) else None if v is None else str(v)
    g = v.strip().lower() if v is not None else None
    if g not in GENDERS:
        shown = repr(v)[:80] if v is not None else f"an array of shape {a.shape}"
        raise _err(z.path, f"key 'gender' is {shown}; expected one of {', '.join(GENDERS)}")
    return g


def read_amass(path: str | os.PathLike, body_model: str | os.PathLike | None = None,
               source: dict | None = None) -> Motion:
    """Read an AMASS `*_poses.npz` file into a Motion of the 22 SMPL body joints (float64, metres).

    body_model: an SMPL-H `model.npz`, or a folder holding `<gender>/model.npz` (AMASS's body_models/smplh
    layout; the file's `gender`, one of male, female, neutral, picks one). None: rotations only, no positions.
    """
    path = Path(path)
    with _Npz(path, "AMASS motion") as z:
        if "poses" not in z.files:
            raise _err(path, f"missing key 'poses' (has {sorted(z.files)}; is this a *_poses.npz motion file? "
                             "AMASS folders also hold shape.npz, which has no motion)")
        poses = _numeric(z, "poses")
        if poses.ndim != 2 or poses.shape[1] not in POSE_WIDTHS:
            widths = ", ".join(f"{w} ({m})" for w, m in POSE_WIDTHS.items())
            raise _err(path, f"key 'poses' has shape {poses.shape}; expected (N, W) with W one of {widths}")
        n = poses.shape[0]
        if n == 0:
            raise _err(path, "key 'poses' has no frames")
        trans = _numeric(z, "trans", "(root translation)")
        if trans.shape != (n, 3):
            raise _err(path, f"key 'trans' has shape {trans.shape} but 'poses' has {n} frames: expected ({n}, 3)")
        if np.abs(trans).max() > _MAX_METRES:
            frame = int(np.argwhere(np.abs(trans) > _MAX_METRES)[0, 0])
            raise _err(path, f"key 'trans' is {np.abs(trans[frame]).max():g} m at frame {frame}, beyond "
                             f"{_MAX_METRES:g} m: no body's scale")
        fps = _frame_rate(z)
        betas = _numeric(z, "betas")
        gender = _gender(z)
    model_name = POSE_WIDTHS[poses.shape[1]]

    lrot = rot.axis_angle_to_matrix(poses[:, : 3 * N_BODY].reshape(n, N_BODY, 3))  # (T, 22, 3, 3)
    if not np.isfinite(lrot).all():  # a rotation vector too long for its norm to be a float
        frame = int(np.argwhere(~np.isfinite(lrot))[0, 0])
        raise _err(path, f"key 'poses' holds a rotation too large to convert at frame {frame}")
    offsets = np.zeros((N_BODY, 3))
    root_pos = trans.copy()
    bm_path = None
    if body_model is not None:
        bm_path = _model_file(Path(body_model), gender, path)
        if betas is None:
            raise _err(path, f"missing key 'betas', needed with body model {bm_path}")
        joints = smpl_rest_joints(bm_path, betas)  # (22, 3)
        offsets[0] = joints[0]
        offsets[1:] = joints[1:] - joints[SMPL_BODY_PARENTS[1:]]
        root_pos += joints[0]
        if not np.isfinite(root_pos).all():
            raise _err(path, f"key 'trans' plus the pelvis of body model {bm_path} overflows")
    skel = Skeleton(names=list(SMPL_BODY_JOINTS), parents=np.array(SMPL_BODY_PARENTS), offsets=offsets,
                    unit_cm=100.0, offsets_known=body_model is not None)
    # JSON-safe values only: datasets writes `source` into its cache metadata.
    src = {"path": str(path), "format": "amass", "model": model_name, "gender": gender,
           "body_model": str(bm_path) if bm_path else None}
    src.update(source or {})
    return Motion(lrot=lrot, root_pos=root_pos, fps=fps, skeleton=skel, source=src, up_axis=2)  # AMASS is Z-up


def _frame_rate(z: _Npz) -> float:
    key = next((k for k in FPS_KEYS if k in z.files), None)
    if key is None:
        raise _err(z.path, f"missing frame rate: neither '{FPS_KEYS[0]}' nor '{FPS_KEYS[1]}' is present")
    a = _numeric(z, key)
    if a.size != 1:
        raise _err(z.path, f"key '{key}' should be one number, got shape {a.shape}")
    fps = float(a.reshape(-1)[0])
    if fps <= 0:
        raise _err(z.path, f"key '{key}' is {fps}, not a positive frame rate")
    return fps


def _model_file(bm: Path, gender: str | None, motion_path: Path) -> Path:
    if not bm.is_dir():
        return bm
    if gender is None:
        raise _err(motion_path, f"no 'gender' key to choose a body model from folder {bm}; pass a model file")
    f = bm / gender / "model.npz"  # gender is one of GENDERS, never a path of the file's choosing
    if not f.exists():
        raise _err(f, f"no body model for gender '{gender}' (from {motion_path}) in folder {bm}")
    return f


def smpl_rest_joints(body_model: str | os.PathLike, betas: np.ndarray) -> np.ndarray:
    """Rest-pose joints (22, 3) of the SMPL body joints for shape `betas`, in the model's frame (metres).

    J = J_regressor @ (v_template + shapedirs . betas). Betas beyond the model's shape space are ignored (AMASS
    stores 16; some model files have 10 shape directions), as SMPL-family code does.
    """
    path = Path(body_model)
    with _Npz(path, "SMPL-H body model") as z:
        missing = [k for k in MODEL_KEYS if k not in z.files]
        if missing:
            raise _err(path, f"body model lacks key(s) {missing}; an SMPL-H model.npz has {list(MODEL_KEYS)}")
        v_template = _numeric(z, "v_template")
        shapedirs = _numeric(z, "shapedirs")
        j_reg = _numeric(z, "J_regressor")
        kintree = z.get("kintree_table", _INTEGER)

    if v_template.ndim != 2 or v_template.shape[1] != 3:
        raise _err(path, f"key 'v_template' has shape {v_template.shape}; expected (V, 3)")
    v = v_template.shape[0]
    if shapedirs.ndim != 3 or shapedirs.shape[:2] != (v, 3):
        raise _err(path, f"key 'shapedirs' has shape {shapedirs.shape}; expected ({v}, 3, B)")
    if j_reg.ndim != 2 or j_reg.shape[1] != v or j_reg.shape[0] < N_BODY:
        raise _err(path, f"key 'J_regressor' has shape {j_reg.shape}; expected (J, {v}) with J >= {N_BODY}")
    if kintree.ndim != 2 or kintree.shape[0] != 2 or kintree.shape[1] != j_reg.shape[0]:
        raise _err(path, f"key 'kintree_table' has shape {kintree.shape}; expected (2, {j_reg.shape[0]})")
    # The root's parent is stored as -1 or as uint32's max (4294967295) depending on the export.
    parent_of = {int(c): (-1 if int(p) < 0 or int(p) >= kintree.shape[1] else int(p)) for p, c in kintree.T}
    got = [parent_of.get(i) for i in range(N_BODY)]
    if got != SMPL_BODY_PARENTS:
        raise _err(path, f"key 'kintree_table' gives body-joint parents {got}, not SMPL's {SMPL_BODY_PARENTS}")

    b = np.asarray(betas, dtype=np.float64).reshape(-1)
    k = min(b.size, shapedirs.shape[2])
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is caught just below, by value
        joints = (j_reg @ (v_template + shapedirs[:, :, :k] @ b[:k]))[:N_BODY]  # (22, 3)
    if not np.isfinite(joints).all():
        raise _err(path, "body model and betas give non-finite rest joints (values out of float range)")
    if np.abs(joints).max() > _MAX_METRES:
        raise _err(path, f"body model and betas give rest joints {np.abs(joints).max():g} m from the origin, beyond "
                         f"{_MAX_METRES:g} m: no body's scale")
    return joints


# --- one-time conversion of pickled models ------------------------------------------------------------------------


def convert_smpl_pickle(src: str | os.PathLike, dst: str | os.PathLike) -> Path:
    """Convert a pickled SMPL / SMPL-H body model into a plain `model.npz` that read_amass accepts. Run it ONCE, on
    purpose, on a model file you downloaded yourself from the SMPL / MANO website.

    WARNING: this unpickles `src`, and unpickling runs whatever code the file names. It is the only place in
    humangen that unpickles anything, and nothing calls it for you: read_amass and smpl_rest_joints refuse
    pickled arrays and point here. Never run it on a file you did not get from the model's licensor.

    Why it exists: SMPL's original `.pkl` files store J_regressor as a scipy.sparse matrix (and some arrays as
    chumpy objects), and `.npz` files made from them with np.savez keep those as pickled object arrays.

        python -c "from humangen.io.amass import convert_smpl_pickle as c; c('SMPLH_MALE.pkl', 'smplh/male/model.npz')"

    src: a `.pkl` pickle (chumpy arrays need the `chumpy` package) or an `.npz` holding object arrays.
    dst: written atomically: every key that is (or converts to) an array of numbers, sparse matrices made dense;
    text and other objects are left out. Returns dst.
    """
    src, dst = Path(src), Path(dst)
    if src.suffix == ".npz":
        with np.load(src, allow_pickle=True) as z:  # deliberate: see the warning above
            items = {k: z[k] for k in z.files}
    else:
        with open(src, "rb") as f:
            items = pickle.load(f, encoding="latin1")  # deliberate; SMPL's .pkl files come from Python 2
    if not isinstance(items, dict):
        raise _err(src, f"holds a {type(items).__name__}, not a dict of model arrays")
    out = {k: a for k, a in ((k, _plain_array(v)) for k, v in items.items()) if a is not None}
    missing = [k for k in MODEL_KEYS if k not in out]
    if missing:
        raise _err(src, f"no numeric array for key(s) {missing} after conversion; has {sorted(items)}")
    with atomic_path(dst) as tmp, open(tmp, "wb") as f:  # a file object: np.savez must not add ".npz"
        np.savez(f, **out)
    return dst


def _plain_array(v) -> np.ndarray | None:
    """A numeric ndarray for a model value (ndarray, 0-d object array, scipy.sparse, chumpy), else None."""
    if isinstance(v, np.ndarray) and v.dtype == object and v.ndim == 0:
        v = v.item()
    if hasattr(v, "toarray"):  # scipy.sparse
        v = v.toarray()
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):
        return None
    return a if a.dtype.kind in "biuf" else None
