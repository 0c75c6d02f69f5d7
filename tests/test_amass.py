"""AMASS reader on synthetic npz files with the real key layout (AMASS itself cannot be shipped)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from scipy.spatial.transform import Rotation

from humangen.io.amass import (SMPL_BODY_JOINTS, SMPL_BODY_PARENTS, AMASSError, convert_smpl_pickle, read_amass,
                               smpl_rest_joints)

N_FRAMES = 7
ROOT_PARENT = 4294967295  # how SMPL-H model files store the root's parent (uint32 max)


def _motion_npz(path, n=N_FRAMES, width=156, fps_key="mocap_framerate", fps=120.0, drop=(), seed=0, **over):
    rng = np.random.default_rng(seed)
    d = {"poses": rng.normal(0, 0.6, (n, width)), "trans": rng.normal(0, 1, (n, 3)), "betas": rng.normal(0, 1, 16),
         "gender": np.array("female"), fps_key: np.array(fps), "dmpls": np.zeros((n, 8))}
    d.update(over)
    for k in drop:
        d.pop(k)
    np.savez(path, **d)
    return d


@pytest.fixture
def motion_file(tmp_path):
    p = tmp_path / "01_01_poses.npz"
    return p, _motion_npz(p)


def test_rotations_match_scipy(motion_file):
    path, d = motion_file
    m = read_amass(path)
    assert m.lrot.shape == (N_FRAMES, 22, 3, 3)
    for j in range(22):
        want = Rotation.from_rotvec(d["poses"][:, 3 * j: 3 * j + 3]).as_matrix()
        np.testing.assert_allclose(m.lrot[:, j], want, atol=1e-12)


def test_skeleton_and_metadata_without_body_model(motion_file):
    path, d = motion_file
    m = read_amass(path, source={"trial": "01_01", "split": "train"})
    sk = m.skeleton
    assert sk.names == SMPL_BODY_JOINTS and sk.parents.tolist() == SMPL_BODY_PARENTS
    assert sk.unit_cm == 100.0 and not sk.offsets_known
    np.testing.assert_array_equal(sk.offsets, 0.0)
    np.testing.assert_allclose(m.root_pos, d["trans"])
    assert m.fps == 120.0 and m.name == "01_01"
    assert m.source["gender"] == "female" and m.source["model"] == "SMPL-H" and m.source["body_model"] is None
    assert m.source["path"] == str(path) and m.source["split"] == "train"
    with pytest.raises(ValueError, match="body_model="):
        m.positions()


def test_names_agree_with_datasets():
    from humangen import datasets

    assert SMPL_BODY_JOINTS == datasets.SMPL_BODY_JOINTS
    assert set(datasets.SMPL_FEET) <= set(SMPL_BODY_JOINTS)


@pytest.mark.parametrize("key,fps", [("mocap_framerate", 120.0), ("mocap_frame_rate", 59.94)])
def test_framerate_spellings(tmp_path, key, fps):
    p = tmp_path / "m_poses.npz"
    _motion_npz(p, fps_key=key, fps=fps)
    assert read_amass(p).fps == pytest.approx(fps)


def test_smplx_width_uses_body_part_only(tmp_path):
    p = tmp_path / "x_poses.npz"
    d = _motion_npz(p, width=165, fps_key="mocap_frame_rate")
    m = read_amass(p)
    assert m.source["model"] == "SMPL-X"
    np.testing.assert_allclose(m.lrot[:, 21], Rotation.from_rotvec(d["poses"][:, 63:66]).as_matrix(), atol=1e-12)


# --- errors ------------------------------------------------------------------------------------------------------


def test_missing_file_and_not_npz(tmp_path):
    with pytest.raises(AMASSError, match=r"nope_poses\.npz: no such AMASS motion file"):
        read_amass(tmp_path / "nope_poses.npz")
    txt = tmp_path / "text_poses.npz"
    txt.write_text("poses 1 2 3\n")
    with pytest.raises(AMASSError, match=r"text_poses\.npz: not an npz archive"):
        read_amass(txt)
    npy = tmp_path / "single.npy"
    np.save(npy, np.zeros((3, 156)))
    with pytest.raises(AMASSError, match=r"single\.npy: holds a single \.npy array"):
        read_amass(npy)
    with pytest.raises(AMASSError, match="is a folder"):
        read_amass(tmp_path)


def test_missing_poses_names_key_and_file(tmp_path):
    p = tmp_path / "shape.npz"
    np.savez(p, betas=np.zeros(16), gender=np.array("male"))
    with pytest.raises(AMASSError, match=r"shape\.npz: missing key 'poses'"):
        read_amass(p)


def test_wrong_poses_width(tmp_path):
    p = tmp_path / "w_poses.npz"
    _motion_npz(p, width=60)
    with pytest.raises(AMASSError, match=r"w_poses\.npz: key 'poses' has shape \(7, 60\).*156 \(SMPL-H\)"):
        read_amass(p)
    _motion_npz(p, poses=np.zeros(156))
    with pytest.raises(AMASSError, match=r"key 'poses' has shape \(156,\)"):
        read_amass(p)


def test_missing_framerate_names_both_spellings(tmp_path):
    p = tmp_path / "f_poses.npz"
    _motion_npz(p, drop=["mocap_framerate"])
    with pytest.raises(AMASSError, match=r"f_poses\.npz: missing frame rate: neither 'mocap_framerate' nor "
                                         r"'mocap_frame_rate'"):
        read_amass(p)
    _motion_npz(p, mocap_framerate=np.array(0.0))
    with pytest.raises(AMASSError, match="not a positive frame rate"):
        read_amass(p)


def test_trans_errors(tmp_path):
    p = tmp_path / "t_poses.npz"
    _motion_npz(p, trans=np.zeros((N_FRAMES - 2, 3)))
    with pytest.raises(AMASSError, match=r"t_poses\.npz: key 'trans' has shape \(5, 3\) but 'poses' has 7 frames"):
        read_amass(p)
    _motion_npz(p, drop=["trans"])
    with pytest.raises(AMASSError, match=r"missing key 'trans'"):
        read_amass(p)


def test_non_finite_pose(tmp_path):
    p = tmp_path / "n_poses.npz"
    poses = np.zeros((N_FRAMES, 156))
    poses[4, 10] = np.nan
    _motion_npz(p, poses=poses)
    with pytest.raises(AMASSError, match="key 'poses' holds a non-finite value at frame 4"):
        read_amass(p)


# --- body model --------------------------------------------------------------------------------------------------

N_VERTS, N_MODEL_JOINTS = 30, 52


def _rest_joints():
    """A made-up rest skeleton in metres, z-up like AMASS: (22, 3), and one shape direction's effect."""
    rng = np.random.default_rng(5)
    j = np.zeros((22, 3))
    j[0] = [0.0, 0.0, 0.9]
    for i in range(1, 22):
        j[i] = j[SMPL_BODY_PARENTS[i]] + rng.normal(0, 0.1, 3)
    return j


def _body_model(path, sparse=False, drop=(), kintree=None):
    """Vertex i (i < 22) sits at joint i, except the pelvis, regressed as the mean of vertices 0 and 25.

    Shape direction 0 lifts vertex 7 (left_ankle) by 0.1 per unit beta; direction 1 moves only vertex 29, which
    no body joint uses. Hand joints (22..51) average vertices 22..29.
    """
    j = _rest_joints()
    v = np.random.default_rng(6).normal(0, 1, (N_VERTS, 3))
    v[:22] = j
    v[0] = j[0] + [0.05, 0.0, 0.0]
    v[25] = j[0] - [0.05, 0.0, 0.0]
    shapedirs = np.zeros((N_VERTS, 3, 2))
    shapedirs[7, 2, 0] = 0.1
    shapedirs[29, :, 1] = 1.0
    reg = np.zeros((N_MODEL_JOINTS, N_VERTS))
    reg[np.arange(1, 22), np.arange(1, 22)] = 1.0
    reg[0, [0, 25]] = 0.5
    reg[22:, 22:] = 1.0 / 8
    parents = SMPL_BODY_PARENTS + [20] * 15 + [21] * 15
    kt = np.array([[ROOT_PARENT] + parents[1:], list(range(N_MODEL_JOINTS))], dtype=np.int64)
    d = {"v_template": v, "shapedirs": shapedirs, "J_regressor": scipy.sparse.csc_matrix(reg) if sparse else reg,
         "kintree_table": kt if kintree is None else kintree, "f": np.zeros((10, 3), dtype=np.uint32)}
    for k in drop:
        d.pop(k)
    np.savez(path, **d)
    return path


def _expected_joints(betas):
    j = _rest_joints()
    j[7, 2] += 0.1 * betas[0]
    return j


def _smpl_joint_positions(lrot, trans, j_rest):
    """SMPL's own chain of 4x4 transforms, G_i = G_parent [R_i | J_i - J_parent], G_0 = [R_0 | J_0], plus trans."""
    t = lrot.shape[0]
    g = np.zeros((t, 22, 4, 4))
    for i, p in enumerate(SMPL_BODY_PARENTS):
        local = np.zeros((t, 4, 4))
        local[:, :3, :3] = lrot[:, i]
        local[:, :3, 3] = j_rest[i] - (j_rest[p] if p >= 0 else 0.0)
        local[:, 3, 3] = 1.0
        g[:, i] = local if p < 0 else g[:, p] @ local
    return g[:, :, :3, 3] + trans[:, None]


def test_rest_joints_from_body_model(tmp_path):
    bm = _body_model(tmp_path / "model.npz")
    betas = np.array([2.0, -3.0] + [0.7] * 14)  # 16 betas, the model has 2 shape directions
    np.testing.assert_allclose(smpl_rest_joints(bm, betas), _expected_joints(betas), atol=1e-12)


def test_offsets_and_positions_with_body_model(tmp_path, motion_file):
    path, d = motion_file
    bm = _body_model(tmp_path / "model.npz")
    m = read_amass(path, body_model=bm)
    sk = m.skeleton
    j = _expected_joints(d["betas"])
    assert sk.offsets_known
    np.testing.assert_allclose(sk.offsets[0], j[0], atol=1e-12)
    for i in range(1, 22):
        np.testing.assert_allclose(sk.offsets[i], j[i] - j[SMPL_BODY_PARENTS[i]], atol=1e-12)
    np.testing.assert_allclose(m.root_pos, d["trans"] + j[0], atol=1e-12)  # SMPL's pelvis is trans + J[0]
    np.testing.assert_allclose(m.root_pos - sk.offsets[0], d["trans"], atol=1e-12)
    lrot = Rotation.from_rotvec(d["poses"][:, :66].reshape(-1, 3)).as_matrix().reshape(N_FRAMES, 22, 3, 3)
    np.testing.assert_allclose(m.positions(), _smpl_joint_positions(lrot, d["trans"], j), atol=1e-10)
    assert m.source["body_model"] == str(bm)


def test_zero_pose_positions_are_rest_joints_plus_trans(tmp_path):
    p = tmp_path / "z_poses.npz"
    d = _motion_npz(p, poses=np.zeros((3, 156)), trans=np.array([[0, 0, 0], [1, 2, 3], [-1, 0, 0.5]], float))
    m = read_amass(p, body_model=_body_model(tmp_path / "model.npz"))
    np.testing.assert_allclose(m.positions(), _expected_joints(d["betas"])[None] + d["trans"][:, None], atol=1e-12)


def test_sparse_regressor_is_refused_and_converts_on_purpose(tmp_path, motion_file):
    path, _ = motion_file
    dense = read_amass(path, body_model=_body_model(tmp_path / "dense.npz"))
    sparse = _body_model(tmp_path / "sparse.npz", sparse=True)  # np.savez pickles the scipy matrix
    with pytest.raises(AMASSError, match=r"sparse\.npz: key 'J_regressor' holds pickled Python objects.*"
                                         r"convert_smpl_pickle\(src, dst\)"):
        read_amass(path, body_model=sparse)
    converted = convert_smpl_pickle(sparse, tmp_path / "converted" / "model.npz")
    m = read_amass(path, body_model=converted)
    np.testing.assert_allclose(m.skeleton.offsets, dense.skeleton.offsets, atol=1e-15)


def test_body_model_folder_by_gender(tmp_path, motion_file):
    path, _ = motion_file
    (tmp_path / "smplh" / "female").mkdir(parents=True)
    bm = _body_model(tmp_path / "smplh" / "female" / "model.npz")
    m = read_amass(path, body_model=tmp_path / "smplh")
    assert m.source["body_model"] == str(bm) and m.skeleton.offsets_known
    (tmp_path / "other").mkdir()
    with pytest.raises(AMASSError, match=r"female.model\.npz: no body model for gender 'female'"):
        read_amass(path, body_model=tmp_path / "other")


def test_body_model_errors(tmp_path, motion_file):
    path, _ = motion_file
    bm = _body_model(tmp_path / "model.npz", drop=["J_regressor", "kintree_table"])
    with pytest.raises(AMASSError, match=r"model\.npz: body model lacks key\(s\) \['J_regressor', 'kintree_table'\]"):
        read_amass(path, body_model=bm)
    with pytest.raises(AMASSError, match=r"missing\.npz: no such SMPL-H body model file"):
        read_amass(path, body_model=tmp_path / "missing.npz")
    kt = np.array([[ROOT_PARENT] + list(range(51)), list(range(52))])  # a chain, not SMPL's tree
    with pytest.raises(AMASSError, match=r"key 'kintree_table' gives body-joint parents"):
        read_amass(path, body_model=_body_model(tmp_path / "chain.npz", kintree=kt))
    _motion_npz(path, drop=["betas"])
    with pytest.raises(AMASSError, match=r"missing key 'betas', needed with body model"):
        read_amass(path, body_model=_body_model(tmp_path / "model.npz"))


# --- hardening (issue 9): nothing a file names is unpickled; every bad key is named -------------------------------


class _Payload:
    """Unpickling this creates `marker`: proof that a file got code run."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _evil_model(path, marker):
    """A model file like _body_model's but whose J_regressor is a pickled object with a code payload."""
    _body_model(path)
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    d["J_regressor"] = np.array([_Payload(marker)], dtype=object)
    np.savez(path, **d)
    return path


def test_pickled_regressor_payload_never_runs(tmp_path, motion_file):
    path, _ = motion_file
    marker = tmp_path / "PWNED"
    evil = _evil_model(tmp_path / "evil.npz", marker)
    with pytest.raises(AMASSError, match=r"evil\.npz: key 'J_regressor' holds pickled Python objects.*never "
                                         r"unpickles.*convert_smpl_pickle"):
        read_amass(path, body_model=evil)
    with pytest.raises(AMASSError, match="J_regressor"):
        smpl_rest_joints(evil, np.zeros(16))
    assert not marker.exists()


@pytest.mark.parametrize("gender", ["../evil", "/ABS/evil", "male/../../evil", "Female2", ""])
def test_gender_cannot_pick_a_file_outside_the_folder(tmp_path, gender):
    marker = tmp_path / "PWNED"
    (tmp_path / "evil").mkdir()
    _evil_model(tmp_path / "evil" / "model.npz", marker)
    (tmp_path / "smplh" / "male").mkdir(parents=True)
    _body_model(tmp_path / "smplh" / "male" / "model.npz")
    p = tmp_path / "g_poses.npz"
    _motion_npz(p, gender=np.array(gender.replace("/ABS", str(tmp_path))))
    with pytest.raises(AMASSError, match=r"g_poses\.npz: key 'gender' is .*expected one of male, female, neutral"):
        read_amass(p, body_model=tmp_path / "smplh")
    assert not marker.exists()


@pytest.mark.parametrize("value", [np.array(b"male"), np.array("Male"), np.array(["male"])])
def test_gender_spellings_that_pick_the_male_model(tmp_path, value):
    (tmp_path / "smplh" / "male").mkdir(parents=True)
    bm = _body_model(tmp_path / "smplh" / "male" / "model.npz")
    p = tmp_path / "m_poses.npz"
    _motion_npz(p, gender=value)
    m = read_amass(p, body_model=tmp_path / "smplh")
    assert m.source["gender"] == "male" and m.source["body_model"] == str(bm)


def test_only_the_explicit_conversion_may_unpickle():
    import inspect

    import humangen.io.amass as amass

    src = inspect.getsource(amass)
    body = inspect.getsource(amass.convert_smpl_pickle)
    assert src.count("allow_pickle=True") == 1 and "allow_pickle=True" in body
    assert src.count("pickle.load(") == 1 and "pickle.load(" in body


def test_convert_smpl_pickle_from_pkl(tmp_path, motion_file):
    import pickle

    path, _ = motion_file
    _body_model(tmp_path / "dense.npz")
    with np.load(tmp_path / "dense.npz") as z:
        d = {k: z[k] for k in z.files}
    d["J_regressor"] = scipy.sparse.csc_matrix(d["J_regressor"])
    d["bs_style"] = "lbs"  # text entries of the .pkl are left out
    with open(tmp_path / "SMPLH_female.pkl", "wb") as f:
        pickle.dump(d, f)
    out = convert_smpl_pickle(tmp_path / "SMPLH_female.pkl", tmp_path / "model.npz")
    with np.load(out) as z:
        assert "bs_style" not in z.files and z["J_regressor"].dtype == np.float64
    want = read_amass(path, body_model=tmp_path / "dense.npz").skeleton.offsets
    np.testing.assert_allclose(read_amass(path, body_model=out).skeleton.offsets, want, atol=1e-15)


@pytest.mark.parametrize("value,what", [
    (np.full((N_FRAMES, 156), "0.1"), r"text \(<U3"),
    (np.zeros((N_FRAMES, 156), dtype=complex) + 1j, "complex numbers"),
    (np.zeros((N_FRAMES, 156), dtype=bool), "booleans"),
])
def test_non_real_poses_name_file_and_key(tmp_path, value, what):
    p = tmp_path / "s_poses.npz"
    _motion_npz(p, poses=value)
    with pytest.raises(AMASSError, match=rf"s_poses\.npz: key 'poses' holds {what}.*expected real numbers"):
        read_amass(p)


def _zip(path, members: dict[str, bytes]):
    import zipfile

    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _npy_bytes(a):
    import io

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _valid_members(**over):
    d = {"poses.npy": _npy_bytes(np.zeros((3, 156))), "trans.npy": _npy_bytes(np.zeros((3, 3))),
         "mocap_framerate.npy": _npy_bytes(np.array(60.0))}
    d.update(over)
    return d


def test_non_npy_member_names_file_and_key(tmp_path):
    p = _zip(tmp_path / "z_poses.npz", _valid_members(**{"poses.npy": b"not an array at all"}))
    with pytest.raises(AMASSError, match=r"z_poses\.npz: key 'poses' is not a \.npy array"):
        read_amass(p)
    members = _valid_members()
    members["trans"] = members.pop("trans.npy")[:20]  # no .npy suffix, and cut inside the header
    with pytest.raises(AMASSError, match=r"z_poses\.npz: key 'trans' (has a bad \.npy header|is not a \.npy)"):
        read_amass(_zip(p, members))


def test_header_claiming_huge_shape_is_refused_before_allocating(tmp_path):
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**10, 156)})
    p = _zip(tmp_path / "h_poses.npz", _valid_members(**{"poses.npy": buf.getvalue() + bytes(8 * 156 * 3)}))
    with pytest.raises(AMASSError, match=r"h_poses\.npz: key 'poses': its header says shape \(10000000000, 156\).*"
                                         r"holds 3744 bytes"):
        read_amass(p)


def test_reads_a_minimal_hand_made_archive(tmp_path):
    """The member reader agrees with np.savez's layout: positive control for the archive tests above."""
    m = read_amass(_zip(tmp_path / "ok_poses.npz", _valid_members()))
    assert m.n_frames == 3 and m.fps == 60.0 and m.source["gender"] is None


def test_non_finite_betas_and_compressed_archive(tmp_path, motion_file):
    path, d = motion_file
    np.savez_compressed(path, **{**d, "betas": np.full(16, np.inf)})
    with pytest.raises(AMASSError, match=r"01_01_poses\.npz: key 'betas' holds a non-finite value"):
        read_amass(path)
    np.savez_compressed(path, **d)
    np.testing.assert_allclose(read_amass(path).root_pos, d["trans"])


def test_huge_rotation_vector_is_refused(tmp_path):
    p = tmp_path / "r_poses.npz"
    poses = np.zeros((N_FRAMES, 156))
    poses[2, :3] = 1e300  # finite, but its norm is not
    _motion_npz(p, poses=poses)
    with pytest.raises(AMASSError, match=r"r_poses\.npz: key 'poses' holds a rotation too large to convert at "
                                         r"frame 2"):
        read_amass(p)


def test_header_that_breaks_numpys_parser_names_file_and_key(tmp_path):
    """Found by the fuzzer: numpy's fallback header parser raises tokenize.TokenError on this one."""
    npy = _npy_bytes(np.zeros((3, 156))).replace(b"{'descr'", b"<'descr'", 1)
    p = _zip(tmp_path / "t_poses.npz", _valid_members(**{"poses.npy": npy}))
    with pytest.raises(AMASSError, match=r"t_poses\.npz: key 'poses' has a bad \.npy header \(TokenError"):
        read_amass(p)
