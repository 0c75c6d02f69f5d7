"""Where an in-betweener training step spends its time, and what the faster paths save.

    .venv/bin/python benchmarks/bench_inbetween_step.py            # prints; rewrites the README's speed block
    .venv/bin/python benchmarks/bench_inbetween_step.py --no-readme

On the paper recipe (cmu-walk, batch 32, max gap 128, context 10, one thread), in one run:
1. building a batch of windows (humangen.windows.build_windows) as the code does it, one SLERP conversion for the
   whole batch (windows._gap_slerps), against the way it was done before, rot.slerp once per window (the
   reference below): the batches must be bit-equal, the ratio is printed;
2. whole optimiser steps (windows, network, losses, backward, AdamW) as the code runs them against the path they
   replaced (the reference below: nn.TransformerEncoder's own forward with torch's dropout, and AdamW's per-tensor
   loop instead of its fused kernel; the windows built as today in both), the ratio printed; the same for the
   network's forward and backward alone; a dropout mask and an AdamW update each way alone; and, with dropout off,
   the two paths' loss and gradients on one batch (asserted equal to float32 rounding: the same function, so a
   retrained model moves through dropout's masks, other random draws, and rounding);
3. torch.profiler's top operators of the steps, and the share of a step each part takes;
4. the ceiling on a faster step that computes the same numbers: the steps' matrix products (their floating-point
   operations as torch.profiler counts them, in a pass of their own) against this core's best single-precision rate
   on a square product, and what a step would take if they ran at that rate and everything else took no time;
5. torch.compile of the network's forward and backward against the eager path, with dropout as trained and off.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("HUMANGEN_PROGRESS", "0")

from humangen import rotations as rot  # noqa: E402
from humangen import windows  # noqa: E402
from humangen.atomic import write_text  # noqa: E402
from humangen.datasets import load_dataset  # noqa: E402
from humangen.training import inbetween as ib  # noqa: E402

BEGIN = "<!-- speed: written by benchmarks/bench_inbetween_step.py; do not edit by hand -->"
END = "<!-- end of speed -->"
MATMULS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm")  # the products whose FLOPs the profiler counts


def per_window_slerps(items, sel, c):
    """The reference: rot.slerp per window, as build_windows did before _gap_slerps."""
    out = []
    for it, fr in zip(items, sel):
        g = int(it.g)
        ig = (fr >= c) & (fr < c + g)
        out.append(rot.slerp(it.lrot[c - 1], it.lrot[c + g], (fr[ig] - (c - 1)) / (g + 1)) if ig.any() else None)
    return out


def reference_forward(net, x, pad):
    """The network as nn.TransformerEncoder computes it from the same parameters (the path before the written-out
    forward; its dropout is torch's)."""
    return net.head(net.norm(net.encoder(net.embed(x), src_key_padding_mask=pad)))


def set_dropout(net, p: float):
    net.dropout = p
    for layer in net.encoder.layers:
        layer.dropout.p = layer.dropout1.p = layer.dropout2.p = p
        layer.self_attn.dropout = p


def setup(seed: int = 0):
    ds = load_dataset("cmu-walk")
    val = [t.id for t in ds.spec.trials if t.split == "train" and t.subject == "06"]
    train_ids = [t for t in ds.train_ids if t not in val]
    cfg = ib.make_config(ds, batch_size=32, lr=1e-3, seed=seed, max_gap=128, context=10, arch=ib.ARCH,
                         hp=dict(ib.DEFAULTS), train_ids=train_ids, val_ids=val, steps=1000)
    sampler = ib._sampler(ds, cfg)
    model = ib._init_model(cfg, None, sampler, seed)
    return cfg, sampler, model


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, default=20)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-readme", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg, sampler, model = setup()
    gen = torch.Generator().manual_seed(1)
    draws = [sampler.draw(gen, 32, sampler.gap_band(gen)) for _ in range(max(args.batches, args.steps))]
    batched = windows._gap_slerps

    # 1. windows, both ways, bit-equal
    def build(items):
        return ib._batch(items, cfg)

    windows._gap_slerps = per_window_slerps
    ref = [build(d) for d in draws[:args.batches]]
    t_ref = best_of(lambda: [build(d) for d in draws[:args.batches]], args.repeats)
    windows._gap_slerps = batched
    new = [build(d) for d in draws[:args.batches]]
    t_new = best_of(lambda: [build(d) for d in draws[:args.batches]], args.repeats)
    for a, b in zip(ref, new):
        for f in ("x", "lrot", "root", "yaw", "origin", "offsets", "env", "tau"):
            assert np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))), f"{f} differs"
        for k in a.target:
            assert np.array_equal(a.target[k], b.target[k]), f"target {k} differs"

    # 2. whole steps, the code's path against the one it replaced (the same batches, the same starting weights)
    state = {k: v.clone() for k, v in model.state_dict().items()}
    net = model.net

    def reference(on: bool):  # the network's forward as nn.TransformerEncoder computes it, or the code's
        if on:
            net.forward = lambda x, pad: reference_forward(net, x, pad)
        else:
            net.__dict__.pop("forward", None)

    def steps(ref: bool):
        model.load_state_dict(state)
        model.train()
        torch.manual_seed(0)

        def run():
            opt = torch.optim.AdamW(model.net.parameters(), lr=1e-3, fused=not ref)
            for d in draws[:args.steps]:
                b = ib._batch(d, cfg)
                loss = ib.losses(model, b, cfg, raw=model(b))["total"]
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.net.parameters(), 1.0)
                opt.step()
        reference(ref)
        try:
            return best_of(run, args.repeats) / args.steps
        finally:
            reference(False)

    s_ref, s_new = steps(True), steps(False)
    model.load_state_dict(state)
    batches = [ib._batch(d, cfg) for d in draws[:args.steps]]

    def net_pass(ref: bool):  # forward and backward of the network alone (gradients accumulate: same for both)
        model.train()

        def run():
            for b in batches:
                model(b).square().sum().backward()
        reference(ref)
        try:
            return best_of(run, args.repeats) / len(batches)
        finally:
            reference(False)

    n_ref, n_new = net_pass(True), net_pass(False)
    # the two parts that changed most, alone: a dropout mask on the FF activation's shape, AdamW's update
    from humangen.models.inbetween import _Masks

    act = torch.randn(32, 43, 2 * ib.ARCH["d_model"])
    d_torch = best_of(lambda: [torch.nn.functional.dropout(act, 0.1, True) for _ in range(20)], args.repeats) / 20
    d_ours = best_of(lambda: [_Masks(0.1, act.device)(act) for _ in range(20)], args.repeats) / 20
    params = list(model.net.parameters())
    for q in params:
        q.grad = torch.randn_like(q)
    o_loop, o_fused = (best_of(lambda o=torch.optim.AdamW(params, lr=1e-3, fused=f): [o.step() for _ in range(20)],
                               args.repeats) / 20 for f in (False, True))
    # dropout off, one batch from the same weights: the two paths' outputs and gradients (the same function, so
    # they differ by float32 rounding only; a retrained model moves through dropout's masks and the rounding of the
    # forward and of the fused update)
    model.load_state_dict(state)
    torch.nn.init.normal_(net.head.weight, std=0.02)  # zero at init: the gradients below the head would be zero
    p_drop = net.dropout
    set_dropout(net, 0.0)
    b = batches[0]
    outs = {}
    for ref in (True, False):
        reference(ref)
        try:
            model.zero_grad(set_to_none=True)
            loss = ib.losses(model, b, cfg, raw=model(b))["total"]
            loss.backward()
            outs[ref] = (loss.item(), [q.grad.clone() for q in params])
        finally:
            reference(False)
    set_dropout(net, p_drop)
    model.load_state_dict(state)
    loss_rel = abs(outs[True][0] - outs[False][0]) / abs(outs[True][0])
    grad_rel = max((a - c).abs().max().item() for a, c in zip(outs[True][1], outs[False][1])) \
        / max(a.abs().max().item() for a in outs[True][1])
    assert loss_rel < 1e-5 and grad_rel < 1e-4, f"the two paths differ beyond float32 rounding: {loss_rel}, {grad_rel}"

    # 3. the profile of the steps as the code runs them
    from torch.profiler import ProfilerActivity, profile

    model.load_state_dict(state)
    opt = torch.optim.AdamW(model.net.parameters(), lr=1e-3, fused=True)
    parts = {"windows": 0.0, "forward": 0.0, "losses": 0.0, "backward": 0.0, "optimiser": 0.0}
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for d in draws[:args.steps]:
            t0 = time.perf_counter()
            b = ib._batch(d, cfg)
            t1 = time.perf_counter()
            raw = model(b)
            t2 = time.perf_counter()
            loss = ib.losses(model, b, cfg, raw=raw)["total"]
            t3 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            t4 = time.perf_counter()
            torch.nn.utils.clip_grad_norm_(model.net.parameters(), 1.0)
            opt.step()
            t5 = time.perf_counter()
            for k, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
                parts[k] += dt
    total = sum(parts.values())
    ops = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:8]
    op_total = sum(e.self_cpu_time_total for e in prof.key_averages())

    # 4. the matrix products: their FLOPs counted in a pass of their own (counting slows the operators), their time
    # from the timing profile above; the rate to compare with is the best of a few square products on this core
    model.load_state_dict(state)
    opt = torch.optim.AdamW(model.net.parameters(), lr=1e-3, fused=True)
    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as fprof:
        for d in draws[:args.steps]:
            b = ib._batch(d, cfg)
            loss = ib.losses(model, b, cfg, raw=model(b))["total"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    # attention's math path is made of bmm (counted); a fused kernel (flash, efficient) would hide its FLOPs
    fused = [e.key for e in fprof.key_averages() if "flash" in e.key or "efficient" in e.key]
    assert not fused, f"a fused attention kernel ran, whose FLOPs the profiler does not count: {fused}"
    g_flops = sum(e.flops for e in fprof.key_averages() if e.key in MATMULS) / args.steps
    gemm = [e for e in prof.key_averages() if e.key in MATMULS]
    g_s = sum(e.self_cpu_time_total for e in gemm) / 1e6 / args.steps
    rates = {}
    for n in (256, 512, 1024):
        x, y = torch.randn(n, n), torch.randn(n, n)
        rates[n] = 2 * n ** 3 / best_of(lambda: torch.mm(x, y), 10)
    n_peak = max(rates, key=rates.get)
    peak = rates[n_peak]
    floor_s = g_flops / peak  # every matrix product at that rate, the rest of the step free

    # 5. torch.compile (inductor, its C++ code for the CPU, dynamic shapes: windows vary in length) of the network's
    # forward and backward, against the code's eager path, on the same batches and weights; dropout on (as trained:
    # numpy's masks break the graph; torch._dynamo.explain counts the breaks) and off (one graph)
    model.load_state_dict(state)
    compiled = {}
    for p in (p_drop, 0.0):
        set_dropout(net, p)
        e = net_pass(False)
        torch._dynamo.reset()  # each setting compiles afresh (no recompile limit carried over)
        b0 = batches[0]
        x0 = (torch.as_tensor(b0.x) - model.feat_mean) / model.feat_std
        breaks = torch._dynamo.explain(net)(x0, torch.as_tensor(b0.pad)).graph_break_count
        torch._dynamo.reset()
        model.net = torch.compile(net, dynamic=True)  # model(b) calls model.net(...): now the compiled module
        t0 = time.perf_counter()
        try:
            for b in batches[:2]:  # the first calls compile
                model(b).square().sum().backward()
            warm = time.perf_counter() - t0
            compiled[p] = (e, best_of(lambda: [model(b).square().sum().backward() for b in batches], args.repeats)
                           / len(batches), warm, breaks)
        except Exception as err:  # no C++ compiler, or inductor fails here: say so, keep the other lines
            compiled[p] = (e, None, f"{type(err).__name__}: {str(err).splitlines()[0][:120]}", breaks)
        finally:
            model.net = net
    set_dropout(net, p_drop)
    model.load_state_dict(state)

    load = os.getloadavg()[0]
    lines = [f"In-betweener training step, paper recipe (batch 32, max gap 128, context 10), one thread, "
             f"{os.cpu_count()} cores, load average {load:.1f} while it ran (other processes share the cores "
             "when it is above 1):", "",
             f"- building the windows of a batch: {t_ref / args.batches * 1e3:.1f} ms with one SLERP per window, "
             f"{t_new / args.batches * 1e3:.1f} ms with one per batch: **{t_ref / t_new:.2f}x**, bit-equal "
             f"({args.batches} batches, best of {args.repeats});",
             f"- a whole optimiser step: {s_ref * 1e3:.0f} ms on the path it replaced (nn.TransformerEncoder's "
             f"forward with torch's dropout, per-tensor AdamW), {s_new * 1e3:.0f} ms as the code runs it: "
             f"**{s_ref / s_new:.2f}x** ({args.steps} steps, best of {args.repeats}); the network's forward and "
             f"backward alone {n_ref * 1e3:.0f} ms against {n_new * 1e3:.0f} ms: **{n_ref / n_new:.2f}x**;",
             f"- the two parts that changed, alone: a dropout mask on a 32 x 43 x 256 activation "
             f"{d_torch * 1e3:.2f} ms with torch's dropout, {d_ours * 1e3:.2f} ms drawn from numpy "
             f"(**{d_torch / d_ours:.1f}x**); an AdamW update {o_loop * 1e3:.2f} ms per tensor, "
             f"{o_fused * 1e3:.2f} ms fused (**{o_loop / o_fused:.1f}x**);",
             f"- with dropout off, on one batch from the same weights, the two paths' loss differs by "
             f"{loss_rel:.1e} of itself and their gradients by at most {grad_rel:.1e} of the largest: the same "
             "function to float32 rounding, so a retrained model moves through dropout's masks (other random "
             "draws) and rounding;",
             "- where a step's time goes: " + ", ".join(f"{k} {v / total:.0%}" for k, v in parts.items()) + ";",
             "- its top operators (torch.profiler, share of all operator time): "
             + ", ".join(f"`{e.key}` {e.self_cpu_time_total / op_total:.0%}" for e in ops) + ";",
             f"- the matrix products ({', '.join(sorted(e.key for e in gemm))}): {g_flops / 1e9:.2f} GFLOP a "
             f"step at {g_flops / g_s / 1e9:.1f} GFLOP/s under the profiler, {g_s / (total / args.steps):.0%} "
             f"of a profiled step; this core's best on one square product here is {peak / 1e9:.1f} GFLOP/s "
             f"({n_peak}x{n_peak}, of 256, 512, 1024); at that rate with everything else free a step would take "
             f"{floor_s * 1e3:.0f} ms, **{s_new / floor_s:.1f}x** less than the {s_new * 1e3:.0f} ms of a whole "
             "step above: about the most a path computing the same products in float32 on this core could gain;",
             "- torch.compile (inductor, dynamic shapes) of the network's forward and backward against the eager "
             "path above, the same batches and weights: "
             + "; ".join(f"dropout {p:g}{' (as trained)' if p else ''}, {k} graph break{'' if k == 1 else 's'}: "
                         + (f"{e * 1e3:.0f} ms eager, {c * 1e3:.0f} ms compiled, **{e / c:.2f}x** (compiling took "
                            f"{w:.0f} s)" if c is not None else f"compiling failed ({w})")
                         for p, (e, c, w, k) in compiled.items()) + "."]
    text = "\n".join(lines)
    print(text)
    if not args.no_readme:
        readme = Path(__file__).resolve().parents[1] / "README.md"
        s = readme.read_text()
        if BEGIN in s and END in s:
            head, rest = s.split(BEGIN, 1)
            write_text(readme, head + BEGIN + "\n" + text + "\n" + END + rest.split(END, 1)[1])
            print(f"wrote the speed block of {readme.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
