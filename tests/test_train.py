"""Training: the fast engine against the autograd reference, checkpoints, resumption, history, bad arguments."""
import copy

import numpy as np
import pandas as pd
import pytest
import torch

import humangen.training.pose as T
from humangen.models import build_model

D = 27  # 3 joints x 9: small and quick; the engines do not care


@pytest.fixture(autouse=True)
def one_thread():
    # one thread as the pipeline runs it; also keeps the tests quick on a busy machine
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _data(n, d=D, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, d, generator=g, dtype=torch.float64)


def _norm(d=D):
    return {"mean": np.zeros(d), "std": np.ones(d), "mode": "shared", "rep": "matrix", "eps": 1e-8}


def _pair(name, d, dtype, lr):
    torch.manual_seed(3)
    m1 = build_model(name, d).to(dtype)
    m2 = copy.deepcopy(m1)
    # the reference: autograd and torch.optim.Adam in its plain (for-loop, non-fused) form
    return T.FastEngine(m1, lr), m1, T.AutogradEngine(m2, lr, fused=False), m2


@pytest.mark.parametrize("name,b,d", [("ae_small", 8, 189), ("vae", 8, 189), ("ae_large", 128, 189),
                                      ("ae_large", 8, 189), ("vae", 5, D)])
def test_fast_engine_is_the_reference_math_float64(name, b, d):
    """In float64 rounding cannot hide a wrong term: several steps of both engines agree to ~1e-12.
    ae_large at batch 128 takes the fast engine's other GELU path (torch's fused kernels); b=5 a short batch."""
    fast, m1, ref, m2 = _pair(name, d, torch.float64, lr=1e-3)
    x = _data(6 * b, d, seed=1)
    eps = _data(6 * b, 8, seed=2) if name == "vae" else None
    for s in range(6):
        sl = slice(s * b, (s + 1) * b)
        e = eps[sl] if eps is not None else None
        got, want = fast.step(x[sl], e), ref.step(x[sl], e)
        assert got == pytest.approx(want, rel=1e-10, abs=1e-10)
        if s == 0:
            for g1, p in zip(fast.grads(), m2.parameters()):
                torch.testing.assert_close(g1, p.grad, rtol=1e-10, atol=1e-10)
    fast.sync_model()
    for (k, a), bb in zip(m1.state_dict().items(), m2.state_dict().values()):
        torch.testing.assert_close(a, bb, rtol=0, atol=1e-11, msg=k)


@pytest.mark.parametrize("name,b", [("ae_small", 8), ("vae", 8), ("ae_large", 128)])
def test_fast_engine_float32_close_to_reference(name, b):
    """At the paper's lr and float32 both engines track each other: gradients to float rounding, weights after
    a few Adam steps within a small fraction of the steps' size."""
    lr = 1e-5
    fast, m1, ref, m2 = _pair(name, 189, torch.float32, lr=lr)
    x = _data(4 * b, 189, seed=4).float()
    eps = _data(4 * b, 8, seed=5).float() if name == "vae" else None
    start = copy.deepcopy(m2.state_dict())
    for s in range(4):
        sl = slice(s * b, (s + 1) * b)
        e = eps[sl] if eps is not None else None
        got, want = fast.step(x[sl], e), ref.step(x[sl], e)
        assert got == pytest.approx(want, rel=1e-4, abs=1e-3)
        if s == 0:
            for g1, p in zip(fast.grads(), m2.parameters()):
                scale = p.grad.abs().max()
                torch.testing.assert_close(g1, p.grad, rtol=1e-3, atol=1e-4 * float(scale))
    fast.sync_model()
    for k, a in m1.state_dict().items():
        bb, s0 = m2.state_dict()[k], start[k]
        moved = (bb - s0).abs()
        assert moved.max() > 0
        # where gradients are rounding noise Adam still moves by ~lr, so compare in units of lr
        assert ((a - bb).abs() <= 0.05 * 4 * lr).float().mean() > 0.99, k
        assert (a - bb).abs().max() <= 2 * 4 * lr, k


def test_optimizer_state_round_trip():
    """The fast engine's Adam state is a torch.optim.Adam state_dict: the reference can carry on from it."""
    fast, m1, _, _ = _pair("vae", D, torch.float64, lr=1e-3)
    x, eps = _data(24), _data(24, 8, seed=9)
    for s in range(2):
        fast.step(x[s * 8:(s + 1) * 8], eps[s * 8:(s + 1) * 8])
    sd = fast.optimizer_state_dict()
    m2 = copy.deepcopy(fast.sync_model())
    ref = T.AutogradEngine(m2, 1e-3, opt_state=sd, fused=False)
    again = T.FastEngine(copy.deepcopy(m2), 1e-3, opt_state=sd)
    fast.step(x[16:], eps[16:])
    ref.step(x[16:], eps[16:])
    again.step(x[16:], eps[16:])
    fast.sync_model(), again.sync_model()
    for a, b, c in zip(m1.parameters(), m2.parameters(), again.model.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-11)
        assert torch.equal(a, c)


def _train(tmp, name="ae_small", epochs=4, **kw):
    args = dict(epochs=epochs, batch_size=8, lr=1e-4, seed=7, out_dir=tmp, normalizer=_norm(), progress=False,
                checkpoint_every=1)
    args.update(kw)
    return T.train(name, _data(60), _data(20, seed=1), **args)


@pytest.mark.parametrize("name", ["ae_small", "vae"])
def test_history_and_checkpoint(tmp_path, name):
    model, hist = _train(tmp_path, name, epochs=3, config={"dataset": "synthetic", "note": [1, 2]})
    cols = ["epoch", "train_loss", "test_loss"]
    if name == "vae":
        cols += ["train_mse", "train_kld", "test_mse", "test_kld"]
    cols += ["epoch_s"]
    csv = pd.read_csv(tmp_path / "history.csv")
    assert list(csv.columns) == list(hist.columns) == cols
    assert csv["epoch"].tolist() == [1, 2, 3]
    np.testing.assert_allclose(csv.drop(columns="epoch_s"), hist.drop(columns="epoch_s"), rtol=1e-12)
    assert np.isfinite(hist.to_numpy()).all()
    if name == "vae":
        np.testing.assert_allclose(hist["train_loss"], hist["train_mse"] + hist["train_kld"], rtol=1e-9)
        np.testing.assert_allclose(hist["test_loss"], hist["test_mse"] + hist["test_kld"], rtol=1e-9)
    # the test loss is the model's eval-mode loss per pose
    xte = _data(20, seed=1).float()
    with torch.no_grad():
        want = model.loss(xte, model(xte))["total"].item() / 20
    assert hist["test_loss"].iloc[-1] == pytest.approx(want, rel=1e-5)
    ck = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert set(ck) >= {"model", "optimizer", "config", "normalizer", "epoch", "history", "rng"}
    assert ck["epoch"] == 3 and ck["config"]["model"] == name and ck["config"]["dataset"] == "synthetic"
    assert ck["history"]["epoch"] == [1, 2, 3]
    assert torch.equal(ck["normalizer"]["mean"], torch.zeros(D, dtype=torch.float64))
    loaded, ck2 = T.load_model(tmp_path / "checkpoint.pt")
    assert not loaded.training
    for a, b in zip(loaded.state_dict().values(), model.state_dict().values()):
        assert torch.equal(a, b)
    opt = T.make_adam(loaded, 1e-4)
    opt.load_state_dict(ck2["optimizer"])  # a genuine torch.optim.Adam state


@pytest.mark.parametrize("name,engine", [("ae_small", "fast"), ("vae", "fast"), ("vae", "autograd")])
def test_resume_equals_uninterrupted(tmp_path, name, engine, monkeypatch):
    straight, h0 = _train(tmp_path / "a", name, engine=engine)
    # a run cut short at 2 epochs, then continued to 4
    _train(tmp_path / "b", name, epochs=2, engine=engine)
    resumed, h1 = _train(tmp_path / "b", name, engine=engine)
    # a run that crashes during epoch 4 with checkpoints every 2 epochs, then is rerun unchanged
    calls = {"n": 0}
    real = T.evaluate

    def crashing(*a, **k):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt("simulated crash")
        return real(*a, **k)

    monkeypatch.setattr(T, "evaluate", crashing)
    with pytest.raises(KeyboardInterrupt):
        _train(tmp_path / "c", name, engine=engine, checkpoint_every=2)
    monkeypatch.setattr(T, "evaluate", real)
    assert torch.load(tmp_path / "c" / "checkpoint.pt", weights_only=True)["epoch"] == 2
    assert len(pd.read_csv(tmp_path / "c" / "history.csv")) == 3
    crashed, h2 = _train(tmp_path / "c", name, engine=engine, checkpoint_every=2)
    for other in (resumed, crashed):
        for (k, a), b in zip(straight.state_dict().items(), other.state_dict().values()):
            assert torch.equal(a, b), k
    for h in (h1, h2):
        pd.testing.assert_frame_equal(h.drop(columns="epoch_s"), h0.drop(columns="epoch_s"))
    assert len(pd.read_csv(tmp_path / "c" / "history.csv")) == 4
    a, b = (torch.load(p / "checkpoint.pt", weights_only=True) for p in (tmp_path / "a", tmp_path / "c"))
    for k in a["optimizer"]["state"]:
        for f in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(a["optimizer"]["state"][k][f], b["optimizer"]["state"][k][f])


@pytest.mark.parametrize("name", ["ae_small", "vae"])
def test_engines_agree_through_train(tmp_path, name):
    """The whole epoch path (shuffle, a short last batch, loss sums, evaluation) gives the same run either way."""
    kw = dict(epochs=2, batch_size=7, lr=1e-4)  # 60 poses: 8 batches of 7 and one of 4 per epoch
    mf, hf = _train(tmp_path / "f", name, engine="fast", **kw)
    ma, ha = _train(tmp_path / "a", name, engine="autograd", **kw)
    cols = [c for c in hf.columns if c not in ("epoch", "epoch_s")]
    np.testing.assert_allclose(hf[cols], ha[cols], rtol=1e-4, atol=1e-5)
    for a, b in zip(mf.state_dict().values(), ma.state_dict().values()):
        assert (a - b).abs().max() <= 2 * 18 * 1e-4  # 18 steps of at most ~lr each


def test_finished_run_is_loaded_not_retrained(tmp_path):
    m1, h1 = _train(tmp_path, epochs=2)
    mtime = (tmp_path / "checkpoint.pt").stat().st_mtime_ns
    m2, h2 = _train(tmp_path, epochs=2)
    assert (tmp_path / "checkpoint.pt").stat().st_mtime_ns == mtime
    pd.testing.assert_frame_equal(h1, h2)
    with pytest.raises(ValueError, match="already at epoch 2"):
        _train(tmp_path, epochs=1)


def test_another_run_in_the_same_folder_is_refused(tmp_path):
    _train(tmp_path, epochs=1)
    with pytest.raises(ValueError, match="belongs to another run.*lr"):
        _train(tmp_path, epochs=2, lr=1e-3)
    _, h = _train(tmp_path, epochs=1, lr=1e-3, resume=False)  # starts over
    assert len(h) == 1


def test_zero_epochs_saves_the_initial_model(tmp_path):
    m, h = _train(tmp_path, epochs=0)
    assert len(h) == 0
    loaded, ck = T.load_model(tmp_path / "checkpoint.pt")
    assert ck["epoch"] == 0
    torch.manual_seed(7)
    fresh = build_model("ae_small", D)
    for a, b in zip(loaded.state_dict().values(), fresh.state_dict().values()):
        assert torch.equal(a, b)


def test_train_leaves_global_state_alone(tmp_path):
    threads = torch.get_num_threads()
    torch.manual_seed(123)
    want = torch.rand(3)
    torch.manual_seed(123)
    _train(tmp_path, epochs=1, threads=1)
    assert torch.equal(torch.rand(3), want)
    assert torch.get_num_threads() == threads


@pytest.mark.parametrize("kw,match", [
    ({"batch_size": 0}, "batch_size must be an int >= 1"),
    ({"batch_size": -8}, "batch_size must be an int >= 1"),
    ({"batch_size": 2.0}, "batch_size must be an int"),
    ({"epochs": -1}, "epochs must be an int >= 0"),
    ({"lr": 0.0}, "lr must be a positive"),
    ({"lr": float("nan")}, "lr must be a positive"),
    ({"checkpoint_every": 0}, "checkpoint_every"),
    ({"threads": 0}, "threads"),
    ({"engine": "jax"}, "engine must be one of"),
    ({"config": {"lr": 3}}, "reserved"),
])
def test_bad_parameters(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        _train(tmp_path, **kw)


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="unknown model 'ae_tiny'"):
        _train(tmp_path, name="ae_tiny")
    with pytest.raises(ValueError, match="test_x has 26 features"):
        T.train("ae_small", _data(10), _data(5, d=26), epochs=1, batch_size=4, lr=1e-4, seed=0, out_dir=tmp_path,
                normalizer=_norm())
    with pytest.raises(ValueError, match="non-empty"):
        T.train("ae_small", _data(0), _data(5), epochs=1, batch_size=4, lr=1e-4, seed=0, out_dir=tmp_path,
                normalizer=_norm())
    with pytest.raises(ValueError, match="normalizer 'mean' has shape"):
        _train(tmp_path, normalizer=_norm(d=9))
    with pytest.raises(TypeError, match="plain values"):
        _train(tmp_path, config={"when": object()})
    assert not (tmp_path / "checkpoint.pt").exists()


# --- the scaffold: time limit, device, damaged checkpoints, resuming elsewhere ------------------------------------


def test_time_limit_checkpoints_and_stops(tmp_path):
    straight, h0 = _train(tmp_path / "a", checkpoint_every=3)
    _, h1 = _train(tmp_path / "b", checkpoint_every=3, time_limit_s=0.0)  # out of time after the first epoch
    assert len(h1) == 1 and torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=True)["epoch"] == 1
    resumed, h2 = _train(tmp_path / "b", checkpoint_every=3)
    for a, b in zip(straight.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)
    pd.testing.assert_frame_equal(h2.drop(columns="epoch_s"), h0.drop(columns="epoch_s"))


def test_device_resolution(tmp_path, monkeypatch):
    from humangen.training.scaffold import resolve_device

    cpu = torch.device("cpu")
    assert resolve_device("cpu") == cpu
    if not torch.cuda.is_available():  # this machine and CI: "auto" is the CPU, and CUDA a clear error
        assert resolve_device("auto") == cpu
        with pytest.raises(ValueError, match="cuda"):
            resolve_device("cuda")
        with pytest.raises(ValueError, match="cuda"):
            _train(tmp_path, engine="autograd", device="cuda")
    _train(tmp_path / "auto", epochs=1, device="auto")
    ck = torch.load(tmp_path / "auto" / "checkpoint.pt", weights_only=True)
    assert ck["env"] == {"threads": 1, "engine": "fast", "device": resolve_device("auto", cpu_only="fast").type,
                         "world_size": 1, "flush_denormal": True}
    with pytest.raises(ValueError, match="device must be"):
        resolve_device("tpu")
    # where CUDA is present: "auto" is this process's GPU (its local rank's under torchrun), the fast engine the CPU
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert resolve_device("auto", local_rank=1) == torch.device("cuda", 1)
    assert resolve_device("cuda", local_rank=1) == torch.device("cuda", 1)
    assert resolve_device("cuda:0", local_rank=1) == torch.device("cuda", 0)
    assert resolve_device("auto", cpu_only=T.FAST_CPU_ONLY) == cpu
    with pytest.raises(ValueError, match="fast engine runs on the CPU"):
        resolve_device("cuda", cpu_only=T.FAST_CPU_ONLY)


@pytest.mark.parametrize("damage", ["truncated", "empty", "missing"])
def test_damaged_latest_checkpoint_falls_back_to_the_previous_one(tmp_path, damage):
    import re

    straight, h0 = _train(tmp_path / "a", epochs=4)
    _train(tmp_path / "b", epochs=3)  # a checkpoint every epoch: the latest at 3, the previous one at 2
    latest, prev = tmp_path / "b" / "checkpoint.pt", tmp_path / "b" / "checkpoint.prev.pt"
    assert torch.load(prev, weights_only=True)["epoch"] == 2
    if damage == "truncated":
        latest.write_bytes(latest.read_bytes()[:latest.stat().st_size // 2])
    elif damage == "empty":
        latest.write_bytes(b"")
    else:  # a crash between keeping the previous one and writing the new one
        latest.unlink()
    with pytest.warns(UserWarning, match=f"{re.escape(str(latest))}.*resuming from .*{re.escape(str(prev))}"):
        resumed, h1 = _train(tmp_path / "b", epochs=4)
    for a, b in zip(straight.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)
    pd.testing.assert_frame_equal(h1.drop(columns="epoch_s"), h0.drop(columns="epoch_s"))
    assert [torch.load(p, weights_only=True)["epoch"] for p in (latest, prev)] == [4, 3]


def test_damaged_checkpoint_without_a_previous_one_is_an_error(tmp_path):
    from humangen.checkpoints import CheckpointError

    _train(tmp_path, epochs=1)  # one checkpoint: there is no previous one
    latest = tmp_path / "checkpoint.pt"
    assert not (tmp_path / "checkpoint.prev.pt").exists()
    latest.write_bytes(latest.read_bytes()[:100])
    with pytest.raises(CheckpointError, match=str(latest)):
        _train(tmp_path, epochs=2)


def test_a_fresh_start_drops_the_other_runs_previous_checkpoint(tmp_path):
    _train(tmp_path, epochs=2)
    assert (tmp_path / "checkpoint.prev.pt").exists()
    _train(tmp_path, epochs=1, lr=1e-3, resume=False)
    # never a fallback for this run: it belongs to the other one
    assert not (tmp_path / "checkpoint.prev.pt").exists()


def test_resume_with_another_thread_count_or_engine_warns(tmp_path):
    _train(tmp_path, epochs=1, threads=1)
    with pytest.warns(UserWarning, match=r"resuming with threads 2 \(it was written with threads 1\).*differ"):
        _train(tmp_path, epochs=2, threads=2)
    with pytest.warns(UserWarning, match=r"engine 'autograd' \(it was written with engine 'fast'\)"):
        _, h = _train(tmp_path, epochs=3, threads=2, engine="autograd")
    assert len(h) == 3


def test_command_line(tmp_path, capsys):
    from humangen.training.__main__ import main

    out = tmp_path / "ae_large"
    assert main(["--model", "ae_large", "--epochs", "1", "--batch-size", "2048", "--lr", "1e-4", "--out", str(out),
                 "--device", "cpu"]) == 0
    ck = torch.load(out / "checkpoint.pt", weights_only=True)
    assert ck["epoch"] == 1 and ck["config"]["dataset"] == "cmu-walk" and ck["config"]["batch_size"] == 2048
    assert "train_loss" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--model", "inbetween", "--batch-size", "8", "--lr", "1e-3", "--out", str(tmp_path)])  # no --steps


def test_training_flushes_denormals_and_restores():
    """Denormals are flushed while a run trains (they halve the fast engine's speed late in training) and computed
    again afterwards; the checkpoint's env records it."""
    import torch

    from humangen.training.scaffold import flush_denormals

    tiny = torch.tensor([1e-40], dtype=torch.float32)
    with flush_denormals() as ok:
        if not ok:
            pytest.skip("this CPU cannot flush denormals")
        assert float(tiny * 1.0) == 0.0
    assert float(tiny * 1.0) != 0.0
