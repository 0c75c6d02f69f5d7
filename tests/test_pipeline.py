import json
import re
import shutil

import nbformat
import pandas as pd
import pytest

from humangen import checkpoints, paths
from humangen.datasets import load_dataset
from humangen.pipeline import claims, models, profiles, registry, runner, schedule

PROFILES = ("smoke", "quick", "paper")


# --- profiles ------------------------------------------------------------------------------------------------------


def test_profiles_change_numbers_not_keys():
    keys = [set(profiles.load_profile(n)) for n in PROFILES]
    assert keys[0] == keys[1] == keys[2]
    paper = profiles.load_profile("paper")
    assert paper["models"]["vae"] == {"epochs": 700, "batch_size": 8, "lr": 1e-5}
    with pytest.raises(profiles.ProfileError, match="not found"):
        profiles.load_profile("nope")


def test_resolve_applies_a_notebooks_overrides():
    p = profiles.resolve("smoke", dataset="bvh-folder", dataset_args={"root": "x"}, out_dir="build/t",
                         overrides={"models": {"vae": {"epochs": 5}}, "inbetween": {"hp": {"w_rot": 1.0}}})
    assert (p["dataset"], p["dataset_args"], p["out_dir"]) == ("bvh-folder", {"root": "x"}, "build/t")
    assert p["models"]["vae"] == {"epochs": 5, "batch_size": 8, "lr": 1e-4}
    assert p["models"]["ae_large"]["epochs"] == 2
    assert p["inbetween"]["hp"] == {"w_rot": 1.0} and p["inbetween"]["arch"]["d_model"] == 32  # merged by key
    assert p["evaluation"]["gaps"] == [2, 8, 32, 128]
    assert profiles.resolve("paper")["evaluation"]["gaps"] == profiles.load_profile("paper")["steps"]
    with pytest.raises(profiles.ProfileError, match="unknown profile entry 'epochs'"):
        profiles.resolve("smoke", overrides={"epochs": 3})


def test_notebooks_parameters_are_the_profile_and_neutral_overrides():
    for f in sorted(paths.NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        nb = nbformat.read(f, as_version=4)
        tagged = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
        assert len(tagged) == 1, f.name
        ns = {}
        exec(tagged[0].source, ns)  # only assignments of literals
        params = {k: v for k, v in ns.items() if not k.startswith("__")}
        expect = {"profile": "smoke", "dataset": None, "dataset_args": None, "out_dir": None, "overrides": {}}
        if f.stem == "10_train":
            expect["model"] = "ae_large"
        assert params == expect, f.name
        first_code = [c for c in nb.cells if c.cell_type == "code"][1].source
        assert f'setup("{f.stem}", profile' in first_code, f.name


# --- registry ------------------------------------------------------------------------------------------------------


def test_registry_keys_are_unique_and_name_existing_notebooks():
    keys = [a.key for a in registry.ARTIFACTS]
    assert len(keys) == len(set(keys))
    for a in registry.ARTIFACTS:
        assert (paths.NOTEBOOKS / f"{a.notebook}.ipynb").exists(), a.key
        assert a.section in registry.SECTIONS
    assert registry.find("loss", model="vae").key == "fig10_loss_vae"
    assert registry.find("inpaint_table", model="ae_small").number == "Table 1b"
    assert registry.find("eval_figure", protocol="context").key == "fig_eval_metrics_context"
    assert registry.find("inbetween_gap", protocol="keyframes").key == "fig13_inpaint32_inbetween_keyframes"
    with pytest.raises(registry.RegistryError, match="register it"):
        registry.find("fig99_nothing")


def test_every_figure_and_table_has_its_own_number_as_the_2020_report_numbers_them():
    numbers = {a.key: a.number for a in registry.ARTIFACTS if a.kind in ("figure", "table")}
    assert all(re.fullmatch(r"(Figure|Table) \d+[a-z]?", n) for n in numbers.values()), numbers
    assert len(set(numbers.values())) == len(numbers)
    assert all(numbers[k].startswith("Figure") == k.startswith("fig") for k in numbers)
    # the report's own numbers: Figures 1-12 and Tables 1a, 1b, 2
    report = {"fig01_latent_regularity": "Figure 1", "fig02_walking_snippet": "Figure 2",
              "fig03_diagram_ae_small": "Figure 3b", "fig04a_loss_ae_large": "Figure 4a", "fig05_unlike_training":
              "Figure 5", "fig06_autoencode_ae_large": "Figure 6", "fig07_autoencode_ae_small": "Figure 7",
              "fig08_inpaint32_ae_large": "Figure 8", "fig09_inpaint32_ae_small": "Figure 9",
              "fig10_loss_vae": "Figure 10", "fig11_autoencode_vae": "Figure 11", "fig12_inpaint32_vae": "Figure 12",
              "table1a_inpaint_ae_large": "Table 1a", "table1b_inpaint_ae_small": "Table 1b",
              "table2_inpaint_vae": "Table 2"}
    assert {k: numbers[k] for k in report} == report
    new = [int(re.match(r"Figure (\d+)", n).group(1)) for k, n in numbers.items() if k not in report
           and n.startswith("Figure") and not k.startswith(("fig03", "fig04"))]
    assert min(new) == 13
    assert not [a.key for a in registry.ARTIFACTS if a.kind in ("rows", "model") and a.number]


def test_animation_captions_say_what_they_show():
    a = registry.BY_KEY["fig05_unlike_training"]
    text = a.full_caption(trial="09_01", description="walk", seconds=16.0,
                          animation="Animation (GIF beside the figure): frames 0..359, 0.00-2.99 s of 16.0 s.")
    assert text.startswith("Figure 5: test trial 09_01") and text.endswith("0.00-2.99 s of 16.0 s.")
    assert a.full_caption(trial="09_01", description="walk", seconds=16.0).endswith("over its 16.0 s.")


def test_every_role_a_notebook_saves_is_registered():
    roles = {a.role for a in registry.ARTIFACTS}
    for f in sorted(paths.NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        src = "\n".join(c.source for c in nbformat.read(f, as_version=4).cells if c.cell_type == "code")
        used = re.findall(r"(?:save_\w+|pose_figure|gap_figure|eval_figures)\([^\"]*\"(\w+)\"", src)
        assert used, f.name
        assert set(used) <= roles, (f.name, set(used) - roles)


def test_expected_artifacts_follow_the_profile():
    prof = profiles.resolve("smoke")
    keys = {a.key for a in registry.expected(prof)}
    assert {"fig10_loss_vae", "table1a_inpaint_ae_large", "table_inbetween_goal", "inbetween"} <= keys
    del prof["inbetween"]
    prof["models"] = {"vae": prof["models"]["vae"]}
    keys = {a.key for a in registry.expected(prof)}
    assert "fig10_loss_vae" in keys and "fig04a_loss_ae_large" not in keys and "table_inbetween_goal" not in keys


# --- schedule ------------------------------------------------------------------------------------------------------


def test_plan_has_every_notebook_and_trains_the_inbetweener_beside_the_pose_models():
    for name in PROFILES:
        steps = schedule.plan(profiles.resolve(name), n_train=16184)
        by = {s.name: s for s in steps}
        assert {s.target for s in steps if s.kind == "notebook"} == {
            f.stem for f in paths.NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")}
        assert {"train vae", "train ae_small", "train ae_large", "train inbetween"} <= set(by)
        assert by["train inbetween"].needs == ()  # not after the pose models
        assert "train inbetween" in by["41_inbetweening"].needs
        assert by["10_train vae"].needs == ("train vae",) and by["10_train vae"].model == "vae"
        assert all(s.cores == 1 for s in steps if s.kind == "train" and not s.target.startswith("inbetween"))
        # notebook 42 compares the walk-mix in-betweener with the CMU-only one, trained beside everything else
        prof = profiles.resolve(name)
        ablations = {f"train inbetween_mix_{a}" for a in profiles.mix_ablations(prof)}
        seeds = {f"train {t}" for t in profiles.seed_targets(prof)}  # every seed of both headline models
        assert set(by["42_walk_mix"].needs) == {"train inbetween", "train inbetween_mix", *ablations, *seeds}
        assert {f"train {t}" for t in profiles.seed_targets(prof) if t.startswith("inbetween_seed")} <= \
            set(by["41_inbetweening"].needs)
        sweeps = {f"train {t}" for t in claims.claim_targets(prof)}  # notebook 43: the sweeps and the VQ-VAE
        assert sweeps and sweeps <= set(by["43_claims"].needs) and all(by[t].cores == 1 for t in sweeps)
        assert by["train inbetween_mix"].needs == ()


def test_paper_schedule_balances_two_cores_longest_first():
    steps = schedule.plan(profiles.resolve("paper"), n_train=16184)
    plan = schedule.simulate(steps, cores=2)
    first = {s.name: (lanes, start) for s, lanes, start, _ in plan}
    # the two trainings with the longest expected path to the end of the run (their cost plus their dependants':
    # the scheduler's priority, not the cost alone) start at once, on different cores
    rank = schedule.priorities(steps)
    two = sorted((s for s in steps if s.kind == "train"), key=lambda s: -rank[s.name])[:2]
    assert all(first[s.name][1] == 0 for s in two)
    assert first[two[0].name][0] != first[two[1].name][0]
    trainings = [(s, lanes, a, b) for s, lanes, a, b in plan if s.kind == "train"]
    busy = [sum(b - a for s, lanes, a, b in trainings if lanes == [c]) for c in (0, 1)]
    assert abs(busy[0] - busy[1]) < 0.25 * max(busy)
    total = max(end for *_, end in plan)
    assert total < sum(s.cost_s for s in steps)  # the cores work in parallel
    text = schedule.format_plan(plan, 2)
    assert "projected wall time" in text and "train inbetween" in text


def test_steps_that_hold_every_core_run_alone():
    steps = schedule.plan(profiles.resolve("paper"), n_train=16184)
    plan = schedule.simulate(steps, cores=2)
    for s, lanes, a, b in plan:
        if s.cores == 0 or s.cores >= 2:
            assert lanes == [0, 1]
            assert not [t for t, _, c, d in plan if t is not s and c < b and d > a], s.name


def test_notebook_cores_let_the_smoke_notebooks_run_side_by_side():
    evaluation = ("20_autoencoding", "30_inpainting", "40_evaluation", "41_inbetweening", "42_walk_mix", "43_claims")
    paper = {s.name: s for s in schedule.plan(profiles.resolve("paper"), 16184)}
    smoke = {s.name: s for s in schedule.plan(profiles.resolve("smoke"), 16184)}
    assert all(paper[n].cores == 0 for n in evaluation)  # alone, every core, the libraries' default threads
    assert all(smoke[n].cores == 1 for n in evaluation)
    assert runner.step_env(smoke["42_walk_mix"])["OMP_NUM_THREADS"] == "1"
    plan = schedule.simulate(list(smoke.values()), cores=2)
    at = {s.name: (a, b) for s, _, a, b in plan}
    a, b = at["42_walk_mix"]
    assert [n for n in evaluation if n != "42_walk_mix" and at[n][0] < b and at[n][1] > a]  # one runs beside it


def smoke_with(tmp_path, entry: str, value):
    """The smoke profile with one entry ("mix.inbetween.batch_size") set to value, written to tmp_path/p.yaml."""
    import yaml

    prof = profiles.load_profile("smoke")
    *parents, last = entry.split(".")
    node = prof
    for k in parents:
        node = node[k]
    node[last] = value
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(prof))
    return p


@pytest.mark.parametrize("entry, value, message", [
    ("notebook_cores", -1, "notebook_cores must be an integer >= 0"),
    ("notebook_cores", True, "notebook_cores must be an integer >= 0"),
    ("notebook_cores", "2", "notebook_cores must be an integer >= 0"),
    ("mix.stride_scale", 0, "mix.stride_scale must be a positive number"),
    ("mix.stride_scale", "8", "mix.stride_scale must be a positive number")])
def test_notebook_cores_and_the_mix_stride_are_checked(tmp_path, entry, value, message):
    p = smoke_with(tmp_path, entry, value)
    with pytest.raises(profiles.ProfileError, match=f"{p}: {message}"):
        profiles.load_profile(p)


@pytest.mark.parametrize("overrides, message", [
    ({"mix": {"stride_scale": 0}}, "mix.stride_scale must be a positive number"),
    ({"mix": {"stride_scale": float("inf")}}, "mix.stride_scale must be a positive number"),
    ({"notebook_cores": -2}, "notebook_cores must be an integer >= 0"),
    ({"inbetween": {"steps": 0}}, "inbetween.steps must be a positive integer")])
def test_a_notebooks_overrides_are_checked_as_the_file_is(overrides, message):
    with pytest.raises(profiles.ProfileError, match=f"profile smoke with its overrides: {message}"):
        profiles.resolve("smoke", overrides=overrides)


def test_a_step_never_gets_more_threads_than_the_machine_has():
    import os

    step = schedule.Step("40_evaluation", "notebook", "40_evaluation", 64, 1.0)
    assert runner.step_env(step)["OMP_NUM_THREADS"] == str(min(64, os.cpu_count()))


def test_notebook_42_places_its_gaps_at_the_mix_stride():
    from humangen.pipeline.notebook import Run

    def ev(name, **over):
        prof = profiles.resolve(name, overrides=over)
        return Run(notebook="42_walk_mix", prof=prof, ds=None, outputs=None).mix_evaluation

    smoke = profiles.resolve("smoke")
    assert smoke["mix"]["stride_scale"] != smoke["evaluation"]["stride_scale"]
    assert ev("smoke") == {**smoke["evaluation"], "stride_scale": float(smoke["mix"]["stride_scale"])}
    assert ev("paper") == profiles.resolve("paper")["evaluation"]  # no mix.stride_scale: the evaluation's
    assert ev("smoke", mix={"stride_scale": 4})["stride_scale"] == 4.0


def test_select_keeps_named_steps_and_drops_needs_on_the_rest():
    steps = schedule.select(schedule.plan(profiles.resolve("smoke"), 16184), ["30_inpainting", "train"])
    prof = profiles.resolve("smoke")
    assert {s.name for s in steps} == {"30_inpainting", "train vae", "train ae_small", "train ae_large",
                                       "train inbetween", "train inbetween_mix", "train inbetween_mix_cmu",
                                       *(f"train {t}" for t in profiles.seed_targets(prof)),
                                       *(f"train {t}" for t in claims.claim_targets(prof))}
    assert set(next(s for s in steps if s.name == "30_inpainting").needs) <= {s.name for s in steps}


def test_select_reads_train_followed_by_targets_as_those_trainings():
    plan = schedule.plan(profiles.resolve("smoke"), 16184)
    # the shell splits `--only train vae` into two words: that is the vae's training, not every training
    assert [s.name for s in schedule.select(plan, ["train", "vae"])] == ["train vae"]
    assert {s.name for s in schedule.select(plan, ["train", "vae", "30_inpainting"])} == {"train vae", "30_inpainting"}
    assert len(schedule.select(plan, ["train"])) == sum(s.kind == "train" for s in plan)
    # the vae stored: its training is dropped from the steps, yet "train vae" still names it, not every training
    stored = schedule.drop(plan, {"train vae"})
    assert schedule.select(stored, ["train", "vae"], known=plan) == []
    with pytest.raises(profiles.ProfileError, match="nothing in the plan is named vea"):
        schedule.select(stored, ["train", "vea"], known=plan)  # a typo is refused, not read as every training


def test_step_environment_pins_threads():
    steps = {s.name: s for s in schedule.plan(profiles.resolve("paper"), 16184)}
    env = runner.step_env(steps["train vae"])
    assert env["OMP_NUM_THREADS"] == env["MKL_NUM_THREADS"] == env["OPENBLAS_NUM_THREADS"] == "1"
    assert env["HUMANGEN_PROGRESS"] == "0"
    assert "OMP_NUM_THREADS" not in runner.step_env(steps["40_evaluation"])


def test_a_failing_step_names_its_log(tmp_path):
    step = schedule.Step("99_missing", "notebook", "99_missing", 1, 1.0)
    log = tmp_path / "logs" / "99_missing.log"
    with pytest.raises(RuntimeError, match="99_missing failed .*99_missing.log"):
        runner.run_step(step, "smoke", tmp_path / "out", None, log)
    assert "99_missing" in log.read_text()


# --- the model cache -----------------------------------------------------------------------------------------------


def _bvh_folder(tmp_path, name, trials):
    root = tmp_path / name
    root.mkdir()
    for t in trials:
        shutil.copy(paths.DATA / "cmu-walk" / t[:2] / f"{t}.bvh", root / f"{t}.bvh")
    return load_dataset("bvh-folder", cache=False, root=root, test="08_*", joints=["Hips", "LeftUpLeg", "RightUpLeg"],
                        drop_first_frame=True)


HP = {"epochs": 1, "batch_size": 128, "lr": 1e-4}


def test_a_model_trained_on_other_data_is_never_reused(tmp_path):
    """Two datasets of the same name ("bvh-folder") but other files: each gets its own model, trained on it."""
    a = _bvh_folder(tmp_path, "a", ["02_01", "08_01"])
    b = _bvh_folder(tmp_path, "b", ["03_01", "08_02"])
    assert a.name == b.name and a.key != b.key
    ck_a = models.pose_checkpoint(a, "ae_large", HP, tmp_path / "models", seed=0, progress=False)
    ck_b = models.pose_checkpoint(b, "ae_large", HP, tmp_path / "models", seed=0, progress=False)
    assert ck_a["config"]["dataset_key"] == a.key and ck_b["config"]["dataset_key"] == b.key
    fill = models.pose_fill(b, "ae_large", HP, tmp_path / "models", seed=0, progress=False)
    assert (fill.normalizer.mean == b.normalizer.mean).all() and not (fill.normalizer.mean == a.normalizer.mean).all()
    assert len(list((tmp_path / "models").iterdir())) == 2  # neither overwrote the other


def test_a_finished_model_is_loaded_and_a_new_recipe_retrains(tmp_path, monkeypatch):
    a = _bvh_folder(tmp_path, "a", ["02_01", "08_01"])
    models.pose_checkpoint(a, "ae_large", HP, tmp_path / "m", seed=0, progress=False)
    train, train_inbetween = models._trainers()
    calls = []
    monkeypatch.setattr(models, "_trainers", lambda: ((lambda *a, **k: calls.append(k) or train(*a, **k)),
                                                      train_inbetween))
    models.pose_checkpoint(a, "ae_large", HP, tmp_path / "m", seed=0, progress=False)
    assert calls == []
    models.pose_checkpoint(a, "ae_large", {**HP, "lr": 2e-4}, tmp_path / "m", seed=0, progress=False)
    models.pose_checkpoint(a, "ae_large", HP, tmp_path / "m", seed=1, progress=False)
    assert len(calls) == 2 and len(list((tmp_path / "m").iterdir())) == 3
    record = json.loads(next((tmp_path / "m").iterdir()).joinpath(models.RECORD).read_text())
    assert record["dataset_key"] == a.key and record["kind"] == "pose"


def test_the_inbetweener_is_keyed_by_the_data_too(tmp_path, monkeypatch):
    a = _bvh_folder(tmp_path, "a", ["02_01", "08_01"])
    b = _bvh_folder(tmp_path, "b", ["03_01", "08_02"])
    trained = []

    def fake_train_inbetween(ds, *, out_dir, steps, **kw):
        trained.append((ds.key, out_dir))
        checkpoints.save(out_dir / "checkpoint.pt", "inbetween", {"config": {"calibration": {}}, "model": {},
                                                                  "step": steps})

    monkeypatch.setattr(models, "_trainers", lambda: (None, fake_train_inbetween))
    hp = {"steps": 3, "batch_size": 2, "lr": 1e-3, "max_gap": 4, "context": 2, "threads": 1, "val_subjects": []}
    for ds in (a, a, b):
        assert models.inbetween_checkpoint(ds, hp, tmp_path / "m")["step"] == 3
    models.inbetween_checkpoint(a, {**hp, "threads": 2}, tmp_path / "m")  # threads: how fast, not what
    assert [k for k, _ in trained] == [a.key, b.key] and trained[0][1] != trained[1][1]


# --- what a run writes ---------------------------------------------------------------------------------------------

ABSOLUTE = re.compile(r"(?<![\w.~-])/(work|home|root|tmp)/")


def test_timings_name_the_machine_but_no_path(tmp_path):
    steps = schedule.plan(profiles.resolve("smoke"), 16184)
    times = [(s, 1.0 * i, 2.0) for i, s in enumerate(steps)]
    path = runner.write_timings(tmp_path, profiles.resolve("smoke"), times, 30.0, 2, None)
    text = path.read_text()
    assert "total (wall)" in text and "2 cores used" in text and "machine:" in text and "train vae" in text
    assert not ABSOLUTE.search(text)


def test_committed_outputs_carry_no_machine_paths():
    found = []
    for top in (paths.REPORTS, paths.NOTEBOOKS):
        for f in sorted(top.rglob("*")):
            if f.suffix in (".ipynb", ".txt", ".md", ".csv", ".html", ".json", ".yaml") and f.is_file():
                for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
                    if ABSOLUTE.search(line):
                        found.append(f"{f.relative_to(paths.ROOT)}:{i}: {line.strip()[:100]}")
    assert not found, "absolute machine paths in committed outputs:\n" + "\n".join(found[:20])


def test_readme_results_are_what_reports_say():
    """The README's numbers are written from reports/ by the pipeline; a stale or hand-edited block fails here."""
    from humangen.pipeline import readme

    text = (paths.ROOT / "README.md").read_text()
    assert readme.BEGIN in text and readme.END in text
    assert readme.block() in text


def test_readme_block_reads_the_published_values_and_our_tables(tmp_path):
    import shutil

    from humangen.pipeline import readme

    rep = tmp_path / "reports"
    (rep / "tables").mkdir(parents=True)
    for key in ("table1a_inpaint_ae_large", "table1b_inpaint_ae_small", "table2_inpaint_vae",
                "table_inbetween_goal"):
        shutil.copy(paths.REPORTS / "tables" / f"{key}.csv", rep / "tables")
    (rep / "timings.txt").write_text("# 2026-01-01T00:00:00 profile paper; 2 cores used; machine: x\n"
                                     "step cores planned start wall\ntrain vae 1 10 0 12\n"
                                     "total (wall)                          1500\n\n"
                                     "# 2026-01-02T00:00:00 profile paper only 30_inpainting; 2 cores\n"
                                     "total (wall)                          20\n\n")
    b = readme.block(rep)
    assert "25.0 min (1500 s)" in b  # the last complete run, not the later partial one
    # ae_large at step 2 in the 2020 report: 0.000004 / 0.000002
    assert "| ae_large | 2 | 2 |" in b
    t = pd.read_csv(rep / "tables" / "table1a_inpaint_ae_large.csv").set_index("step")
    assert f"| {t.loc[128, 'latent loss'] / t.loc[128, 'linear loss']:.3g} |" in b


# --- figures -------------------------------------------------------------------------------------------------------


def test_metric_figures_are_one_small_multiple_per_protocol(tmp_path):
    import numpy as np

    from humangen.pipeline import figures
    from humangen.pipeline.artifacts import Outputs
    from humangen.viz import plots

    rng = np.random.default_rng(0)
    rows = pd.DataFrame([{"method": m, "trial": "t", "gap": g, "gap_s": g / 120, "a": a,
                          "pos_cm": g * (1.0 + 0.01 * k) + rng.random(), "pop": 5.0 + rng.random()}
                         for k, m in enumerate(["lerp", "SLERP", "hold"]) for g in (2, 8, 32) for a in range(4)])
    out = Outputs(tmp_path, "40_evaluation")
    files = figures.eval_figures(out, "eval_figure", {"keyframes": rows, "context": rows}, n_boot=20, seed=0,
                                 fps=120.0, dataset="toy")
    assert [f.name for f in files] == ["fig_eval_metrics_keyframes.png", "fig_eval_metrics_context.png"]
    m = json.loads((tmp_path / "manifest.json").read_text())
    cap = m["fig_eval_metrics_keyframes"]["caption"]
    assert cap.startswith("Figure 16: ") and "(pos_cm, pop)" in cap and "120 fps" in cap
    # lerp and SLERP are told apart by line style and marker, not by colour alone
    lerp, slerp = plots.method_style("lerp"), plots.method_style("SLERP")
    assert lerp["ls"] != slerp["ls"] and lerp["marker"] != slerp["marker"] and lerp["zorder"] > slerp["zorder"]


def test_consecutive_frames_sit_on_the_largest_jump():
    import numpy as np

    from humangen.pipeline import figures

    err = pd.DataFrame({"a": np.full(100, 1.0), "b": np.full(100, 2.0)})
    err.loc[60:, "b"] = 5.0  # b jumps between frames 59 and 60
    assert figures.consecutive_frames(err, 10) == list(range(55, 65))
    assert figures.consecutive_frames(err.iloc[:8], 10) == list(range(8))
    note = figures.animation_note(range(12, 73), 4, 120.0, 240)
    assert "frames 12..72" in note and "0.10-0.60 s" in note and "2.0 s" in note and "every 4th frame" in note


def test_tables_have_labelled_rows_and_units(tmp_path, cmu):
    from humangen.pipeline import tables
    from humangen.pipeline.artifacts import Outputs

    err = pd.DataFrame({"ae_small": [1.0, 3.0, 1.0, 3.0], "vae": [2.0, 2.5, 3.0, 3.5]})
    j = tables.jumpiness(err)
    assert j.index.name == "model" and j.loc["ae_small", "jumps per error"] == pytest.approx(2.0 / 2.0)
    assert all("|" not in c for c in j.columns)  # a pipe would split a Markdown cell
    out = Outputs(tmp_path, "20_autoencoding")
    csv = out.save_table(j, "table_autoencode_jumpiness", index=True)
    back = pd.read_csv(csv)
    assert back.columns[0] == "model" and back.drop(columns="model").dtypes.map(pd.api.types.is_float_dtype).all()
    stats = tables.normalisation_table(cmu)
    assert stats.index.name == "row" and list(stats.index) == ["r0", "r1", "r2"]
    csv = Outputs(tmp_path, "00_data").save_table(stats, "table_data_normalisation", floatfmt=".4f", index=True)
    assert "Unnamed" not in csv.read_text() and csv.read_text().startswith("row,mean c0")
    assert "e-0" not in csv.with_suffix(".md").read_text()


def test_prune_forgets_unregistered_artefacts(tmp_path):
    """A complete run drops what an earlier layout wrote (here the old per-metric plots), not what it shares."""
    import json

    from humangen.pipeline.artifacts import prune

    (tmp_path / "figures").mkdir()
    (tmp_path / "tables").mkdir()
    for f in ("figures/fig_eval_pop_context.png", "figures/fig01_latent_regularity.png", "tables/old.csv",
              "tables/old.md"):
        (tmp_path / f).write_text("x")
    manifest = {
        "fig_eval_pop_context": {"kind": "figure", "file": "figures/fig_eval_pop_context.png", "extra": []},
        "figure:fig01_latent_regularity": {"kind": "figure", "file": "figures/fig01_latent_regularity.png"},
        "fig01_latent_regularity": {"kind": "figure", "file": "figures/fig01_latent_regularity.png", "extra": []},
        "old": {"kind": "table", "file": "tables/old.csv"},
    }
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    removed = prune(tmp_path)
    assert sorted(removed) == ["figures/fig_eval_pop_context.png", "tables/old.csv", "tables/old.md"]
    assert (tmp_path / "figures/fig01_latent_regularity.png").exists()
    assert list(json.loads((tmp_path / "manifest.json").read_text())) == ["fig01_latent_regularity"]
    assert prune(tmp_path) == []


def test_mix_ablation_replaces_only_its_own_entries():
    prof = profiles.resolve("smoke")
    prof["mix"]["ablations"]["tiny"] = {"arch": {"d_model": 16}, "steps": 7}
    _, args, base = profiles.mix_recipe(prof)
    name, cmu_args, cmu = profiles.mix_recipe(prof, "cmu")
    assert name == "walk-mix" and cmu_args == {**args, "sources": ["cmu"]} and cmu["val_subjects"] == ["06"]
    assert {k: v for k, v in cmu.items() if k != "val_subjects"} == {k: v for k, v in base.items()
                                                                      if k != "val_subjects"}
    _, tiny_args, tiny = profiles.mix_recipe(prof, "tiny")
    assert tiny_args == args and tiny["steps"] == 7
    assert tiny["arch"] == {**base["arch"], "d_model": 16}  # nested entries merged key by key
    assert profiles.mix_recipe(prof)[2] == base  # the profile itself is left as it was
    with pytest.raises(profiles.ProfileError, match="no 'nope'.*cmu"):
        profiles.mix_recipe(prof, "nope")
    assert [profiles.mix_ablation_of(t) for t in ("inbetween_mix", "inbetween_mix_cmu")] == [None, "cmu"]


def test_mix_ablation_with_an_unknown_entry_fails_when_the_profile_is_read():
    prof = profiles.resolve("smoke")
    prof["mix"]["ablations"]["typo"] = {"arhc": {"d_model": 16}}
    with pytest.raises(profiles.ProfileError, match=r"mix.ablations.typo changes \['arhc'\]"):
        profiles.mix_recipe(prof, "typo")
    assert [profiles.mix_target(a) for a in (None, "cmu")] == ["inbetween_mix", "inbetween_mix_cmu"]
    assert all(profiles.mix_ablation_of(profiles.mix_target(a)) == a for a in (None, "cmu", "small"))


@pytest.mark.parametrize("text, msg", [("name: [unclosed", "not valid YAML at line 1"), ("42", "holds int"),
                                       ("", "holds NoneType"), ("name dataset models", "holds str")])
def test_a_broken_profile_is_one_line_naming_the_file(tmp_path, text, msg):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    with pytest.raises(SystemExit, match=f"humangen pipeline: {p}: {msg}"):
        runner.main(["--profile", str(p), "--plan"])


@pytest.mark.parametrize("path, value", [("models.ae_large.batch_size", 0), ("models.vae.lr", -1.0),
                                         ("inbetween.steps", 0), ("mix.inbetween.batch_size", "8")])
def test_profile_sizes_must_be_positive(tmp_path, path, value):
    with pytest.raises(profiles.ProfileError, match=f"{path} must be a positive"):
        profiles.load_profile(smoke_with(tmp_path, path, value))


def test_a_models_copy_and_rows_written_twice_are_the_same_bytes(tmp_path):
    """make report rewrites them on every run: the same contents must be the same file, so git sees no change."""
    import time

    import torch

    from humangen import checkpoints
    from humangen.pipeline.artifacts import Outputs

    ck = {"config": {"fps": 30.0}, "model": {"w": torch.arange(6.0).reshape(2, 3)}, "optimizer": {"x": 1}}
    out = Outputs(tmp_path, "42_walk_mix")
    rows = pd.DataFrame({"method": ["SLERP"] * 3, "pos_cm": [1.0, 2.5, 3.25]})
    first = [out.save_model(ck, "mix_model", "inbetween").read_bytes(), out.save_rows(rows, "mix_rows").read_bytes()]
    time.sleep(1.1)  # a gzip header with a time in it would differ now
    again = [out.save_model(ck, "mix_model", "inbetween").read_bytes(), out.save_rows(rows, "mix_rows").read_bytes()]
    assert first == again
    back = checkpoints.load(out.path("mix_model"), "inbetween")  # still checkpoints.save's format, optimiser dropped
    assert back["format"] == checkpoints.FORMATS["inbetween"] and "optimizer" not in back
    assert torch.equal(back["model"]["w"], ck["model"]["w"])
    pd.testing.assert_frame_equal(pd.read_csv(out.path("mix_rows")), rows)
