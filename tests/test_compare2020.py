"""humangen.pipeline.compare2020 on small synthetic output folders (and on build/smoke when it exists)."""
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from humangen import paths
from humangen.pipeline import compare2020 as c

STEPS = [1, 2, 4, 8, 16, 32, 64, 128]
GAPS = [2, 8, 32, 128]
CLAIM_IDS = list(pd.read_csv(paths.DATA / "report2020" / "claims.csv")["id"])


def _linear(step):
    return 1e-6 * step ** 2 if step > 1 else 0.0


def write_run(out: Path, *, latent_factor=None, bold=True, unnamed_index=True, units="", skip=(),
              jump=None, reg=None, inbetween=0.5, sweep=None, pca=None, groups=None, vq=None):
    """A fake output folder: every table the rules read, with the quirks the real ones have had."""
    t = out / "tables"
    t.mkdir(parents=True, exist_ok=True)
    latent_factor = latent_factor or {"ae_large": 1.01, "ae_small": 3.0, "vae": 5.0}

    def save(name, df, index=False):
        if name not in skip:
            df.to_csv(t / f"{name}.csv", index=index)

    for model, (_, name, _) in c.INPAINT.items():
        lin = np.array([_linear(s) for s in STEPS])
        lat = lin * latent_factor[model]
        df = pd.DataFrame({"step": STEPS, "latent loss": lat, "linear loss": lin, "difference": lin - lat})
        if bold:  # the old writer's bold winner, inside the cell
            df["difference"] = [f"**{v}**" if i == 3 else str(v) for i, v in enumerate(df["difference"])]
        save(name, df)
    for model, (tr, te) in {"ae_large": (0.05, 0.6), "ae_small": (2.0, 25.0), "vae": (2.5, 22.0)}.items():
        ep = np.arange(1, 11)
        df = pd.DataFrame({"epoch": ep, "train_loss": tr * (1 + 1 / ep), "test_loss": te * (1 + 1 / ep)})
        if model == "vae":
            df["train_mse"], df["test_mse"] = df["train_loss"] * 0.8, df["test_loss"] * 0.8
            df["train_kld"], df["test_kld"] = 5.0, 6.0
        save(f"train_history_{model}", df)
    # (mean error, mean change per frame): jumps per error ae_large 0.04, ae_small 0.15, vae 0.05
    jump = jump or {"ae_large": (1e-4, 4e-6), "ae_small": (4e-3, 6e-4), "vae": (6e-3, 3e-4)}
    jt = pd.DataFrame({"mean error": [v[0] for v in jump.values()],
                       "mean |change| per frame": [v[1] for v in jump.values()],
                       "max |change|": [3 * v[1] for v in jump.values()]}, index=list(jump))
    if units:  # the numeric writer's names
        jt.columns = ["mean error (MSE)", "mean abs change per frame (MSE)", "max abs change (MSE)"]
        jt["jumps per error"] = jt.iloc[:, 1] / jt.iloc[:, 0]
    if unnamed_index:
        save("table_autoencode_jumpiness", jt, index=True)  # an "Unnamed: 0" first column when read back
    else:
        save("table_autoencode_jumpiness", jt.rename_axis("model").reset_index())
    # re-encoding path / real and nearest pose path / real per model (table_claims_regularity)
    reg = reg or {"ae_large": 2.0, "ae_small": 3.0, "vae": 1.1}
    save("table_claims_regularity", pd.DataFrame({
        "model": list(reg), "latent": [64, 4, 8], "gap": 16, "pairs": 400,
        "re-encoding, path": list(reg.values()), "re-encoding, real": 1.0, "nearest pose, path": list(reg.values()),
        "nearest pose, real": 1.0, "re-encoding, path / real": list(reg.values()),
        "nearest pose, path / real": list(reg.values())}))
    # the claims' sweeps (table_claims_sweep): wall s, losses, cm errors and in-painting ratios per setting
    sw = sweep or {}
    rows = [dict(target="claims_base", sweep="base", setting="base", lr=1e-4, batch_size=8, epochs=30),
            dict(target="claims_lr_1e-05", sweep="lr", setting="1e-05", lr=1e-5, batch_size=8, epochs=30),
            dict(target="claims_lr_0.001", sweep="lr", setting="0.001", lr=1e-3, batch_size=8, epochs=30),
            dict(target="claims_batch_size_128", sweep="batch_size", setting="128", lr=1e-4, batch_size=128,
                 epochs=30),
            dict(target="claims_norm_all", sweep="norm", setting="all", lr=1e-4, batch_size=8, epochs=30),
            dict(target="claims_norm_none", sweep="norm", setting="none", lr=1e-4, batch_size=8, epochs=30),
            dict(target="claims_data_walk-mix-cmu", sweep="data", setting="walk-mix-cmu", lr=1e-4, batch_size=8,
                 epochs=115),
            dict(target="claims_data_walk-mix", sweep="data", setting="walk-mix", lr=1e-4, batch_size=8, epochs=30),
            dict(target="paper", sweep="paper", setting="paper", lr=1e-5, batch_size=8, epochs=700)]
    defaults = {"test mse": {"claims_lr_1e-05": 3.0, "claims_lr_0.001": 1.5, "claims_batch_size_128": 2.5},
                "wall s": {"claims_batch_size_128": 20.0},
                "test cm": {"claims_norm_all": 4.0, "claims_data_walk-mix": 3.0, "claims_data_walk-mix-cmu": 4.5},
                "train cm": {"claims_data_walk-mix": 2.5, "claims_data_walk-mix-cmu": 2.0}}
    for r in rows:
        for col, base in (("test mse", 2.0), ("wall s", 140.0), ("test cm", 4.1), ("train cm", 2.0)):
            r[col] = sw.get(col, {}).get(r["target"], defaults[col].get(r["target"], base))
        r["train mse"] = r["test mse"] / 2
        for g in (8, 16, 32):
            ratio = sw.get("ratio", {}).get(r["target"], 1.0 + 0.1 * r["test cm"])
            r[f"ratio gap {g}"], r[f"hi gap {g}"] = ratio, ratio + 0.05
    save("table_claims_sweep", pd.DataFrame(rows))
    pca = pca or {"ae_large": (0.01, 0.012), "ae_small": (0.5, 0.4), "vae": (0.6, 0.45)}
    save("table_claims_pca", pd.DataFrame(
        [dict(method=m, kind="trained", latent=k, **{"test mse": v[0]}) for (m, v), k in zip(pca.items(), (64, 4, 8))]
        + [dict(method=f"PCA {k}", kind="PCA", latent=k, **{"test mse": v[1]}) for v, k in zip(pca.values(), (64, 4, 8))]))
    # c24: (test / train mse, test cm) of the VQ-VAE and the VAE of the same recipe
    vq = vq or {"VQ-VAE": (2.0, 8.5), "VAE, base recipe": (4.5, 8.4)}
    save("table_claims_vqvae", pd.DataFrame(
        [dict(model=m, kind="vqvae" if m == "VQ-VAE" else "vae", **{"test / train mse": v[0], "test cm": v[1],
              "codes used": 300 if m == "VQ-VAE" else np.nan, "codes": 512 if m == "VQ-VAE" else np.nan})
         for m, v in vq.items()]))
    # per joint group at gap 32: to reference, to SLERP, speed, reference speed; SLERP's own error 10 cm
    groups = groups or {("ae_small", "all"): (14.0, 12.0, 1.0, 1.0), ("vae", "legs"): (8.0, 9.0, 1.0, 1.0),
                        ("vae", "arms"): (12.0, 6.0, 1.5, 1.0)}
    save("table_claims_joint_groups", pd.DataFrame(
        [dict(method=m, gap=32, group=g, **{"to reference cm": v[0], "to SLERP cm": v[1], "speed cm/frame": v[2],
                                             "reference speed cm/frame": v[3], "placements": 40,
                                             "SLERP to reference cm": 10.0}) for (m, g), v in groups.items()]))
    for p in c.PROTOCOLS:
        rows = {"hold": [5.0 * g for g in GAPS], "SLERP": [0.1 * g for g in GAPS],
                "latent ae_large": [0.2 * g + 2 for g in GAPS], "latent ae_small": [0.2 * g + 6 for g in GAPS],
                "latent vae": [0.2 * g + 7 for g in GAPS], "in-betweener": [inbetween * 0.1 * g for g in GAPS]}
        name = {"": "gap {}", "cm": "gap {} (cm)", "prefix": "pos_cm gap {}"}[units or ""]
        df = pd.DataFrame(rows, index=[name.format(g) for g in GAPS]).T.rename_axis("method").reset_index()
        df = df.astype({col: str for col in df.columns[1:]})
        if bold:
            df.loc[df["method"] == "SLERP", name.format(2)] = "**0.2**"
        save(f"table_inbetween_pos_{p}", df)
    rows = []
    for trial in ("08_01", "09_01"):
        for gap in GAPS:
            for a in (0, 100):
                for m in ("SLERP", "latent ae_large", "latent ae_small", "latent vae"):
                    base = 1e-5 * gap
                    rows.append(dict(method=m, protocol="keyframes", trial=trial, subject=trial[:2], gap=gap, a=a,
                                     report_mse=base * (1 if m == "SLERP" else 2)))
    if "eval_windows_baselines" not in skip:
        pd.DataFrame(rows).to_csv(t / "eval_windows_baselines.csv.gz", index=False)
    return out


def verdicts(out):
    return c.claims_table(out).set_index("id")["verdict"]


def test_published_vs_ours_is_numeric_with_nan_at_the_reports_zeros(tmp_path):
    d = c.published_vs_ours(write_run(tmp_path))
    pub = pd.read_csv(paths.DATA / "report2020" / "published.csv", dtype={"value": str})
    assert (d["source"].str.startswith("Table")).sum() == pub["table_or_figure"].str.startswith("Table").sum() == 72
    for col in ("published", "ours", "ours/published"):
        assert pd.api.types.is_float_dtype(d[col]), col
    step1 = d[(d["step"] == 1)]
    assert step1["ours/published"].isna().all()  # the report prints 0 at step 1: no ratio, never inf
    assert not np.isinf(d["ours/published"]).any()
    row = d[(d["model"] == "ae_small") & (d["step"] == 32) & (d["quantity"] == "latent loss")].iloc[0]
    assert row["ours"] == pytest.approx(_linear(32) * 3.0)
    assert row["ours/published"] == pytest.approx(row["ours"] / float(row["published_text"]))
    diff = d[(d["model"] == "ae_large") & (d["step"] == 8) & (d["quantity"] == "difference")].iloc[0]
    assert diff["ours"] == pytest.approx(_linear(8) * -0.01)  # read through the '**' bold marker
    curves = d[d["step"].isna()]
    assert set(curves["source"]) == {"Figure 4a", "Figure 4b", "Figure 10"}
    vae_train = curves[(curves["model"] == "vae") & (curves["quantity"] == "train MSE, last epoch")].iloc[0]
    assert vae_train["ours"] == pytest.approx(2.5 * 1.1 * 0.8)  # the vae's MSE part, not its MSE + KLD loss
    epochs = curves[(curves["model"] == "ae_large") & (curves["quantity"] == "training epochs")].iloc[0]
    assert epochs["ours"] == 10


def test_side_by_side(tmp_path):
    w = c.inpaint_side_by_side(write_run(tmp_path))
    assert len(w) == 3 * len(STEPS) and list(w["model"].unique()) == list(c.MODELS)
    r = w[(w["model"] == "ae_small") & (w["step"] == 32)].iloc[0]
    assert r["latent / linear, ours"] == pytest.approx(3.0)
    assert np.isnan(w.iloc[0]["latent / linear, 2020"])


def test_missing_tables_are_not_tested(tmp_path):
    v = verdicts(write_run(tmp_path, skip=("train_history_vae", "table_claims_regularity")))
    assert v["c18_vae_similar_to_ae_small"] == "not tested here (table train_history_vae missing)"
    assert v["c01_ae_latent_not_regular"] == "not tested here (table table_claims_regularity missing)"
    assert v["c12_ae_small_less_accurate"] == "reproduces"  # its tables are there
    d = c.published_vs_ours(tmp_path)
    assert d[(d["model"] == "vae") & d["step"].isna()]["ours"].isna().all()


def test_claims_table_rows_and_verdicts(tmp_path):
    out = write_run(tmp_path)
    t = c.claims_table(out)
    assert list(t["id"]) == CLAIM_IDS
    assert list(t.columns) == ["id", "claim", "section", "evidence_2020", "check", "ours", "verdict", "rule"]
    ok = t["verdict"].isin(c.VERDICTS) | t["verdict"].str.startswith(c.NOT_TESTED + " (")
    assert ok.all(), t.loc[~ok, ["id", "verdict"]]
    assert (t["rule"].str.len() > 20).all() and (t["ours"].str.len() > 10).all()
    v = t.set_index("id")["verdict"]
    assert v["c11_ae_large_latent_equals_linear"] == "reproduces"  # latent = 1.01 x linear
    assert v["c22_vae_not_better_than_linear"] == "reproduces"
    assert v["c26_no_model_beats_linear"] == "reproduces"
    assert v["c16_ae_small_jittery"] == "reproduces"  # ae_small jumps most per unit of error
    assert v["c10_ae_large_smooth"] == "reproduces"  # lowest error and lowest jumps per error
    assert v["c19_vae_blends_without_jitter"] == "partly"  # below ae_small's jumps per error, not ae_large's
    assert v["c01_ae_latent_not_regular"] == "reproduces"  # ae_small's path codes move 3x, the vae's 1.1x
    assert v["c02_vae_latent_regular"] == "reproduces"
    assert v["c04_normalisation_small_trainset"] == "does not reproduce"  # 4.1 against 4.0 cm: under 5%
    assert v["c05_ae_like_pca"] == "reproduces"  # every model within 2x of its PCA
    assert v["c06_lower_lr_better"] == "does not reproduce"  # the lowest learning rate ends worst
    assert v["c07_smaller_batch_better"] == "reproduces"  # batch 8: lower loss, longer training
    assert v["c14_more_data_helps"] == "reproduces"  # lower test error and test/train gap (1.2 against 2.25)
    assert v["c17_ae_small_inpaint_diverges"] == "reproduces"
    assert v["c20_vae_legs_closer_to_real"] == "reproduces"
    assert v["c21_vae_arm_artefacts"] == "reproduces"
    assert v["c23_better_vae_would_work"] == "partly"  # the ratio falls with the error, never below 1
    assert v["c03_no_temporal_long_gaps"] == "reproduces"
    assert v["c27_one_test_motion_representative"] == "reproduces"
    assert v["c24_vqvae_less_overfitting"] == "reproduces"  # test / train 2.0 against 4.5, test cm within 5%
    for cid in c.NOT_RUN:
        assert v[cid] == c.NOT_TESTED


def test_verdicts_follow_the_numbers(tmp_path):
    v = verdicts(write_run(tmp_path / "a", latent_factor={"ae_large": 0.9, "ae_small": 3.0, "vae": 0.5},
                           jump={"ae_large": (1e-4, 1e-3), "ae_small": (4e-3, 6e-4), "vae": (6e-3, 3e-3)},
                           reg={"ae_large": 1.0, "ae_small": 1.0, "vae": 2.0}, inbetween=30.0,
                           sweep={"test mse": {"claims_lr_1e-05": 1.0, "claims_lr_0.001": 3.0,
                                               "claims_batch_size_128": 1.0},
                                  "test cm": {"claims_norm_all": 3.0},
                                  "train cm": {"claims_data_walk-mix": 1.0},
                                  "ratio": {"claims_lr_0.001": 0.8}},
                           pca={"ae_large": (0.01, 0.1), "ae_small": (0.5, 0.4), "vae": (0.6, 0.45)},
                           groups={("ae_small", "all"): (9.0, 3.0, 1.0, 1.0), ("vae", "legs"): (12.0, 9.0, 1.0, 1.0),
                                   ("vae", "arms"): (9.0, 6.0, 1.0, 1.0)},
                           vq={"VQ-VAE": (4.4, 12.0), "VAE, base recipe": (4.5, 8.4)}))
    assert v["c26_no_model_beats_linear"] == "does not reproduce"  # ae_large and vae beat SLERP everywhere
    assert v["c22_vae_not_better_than_linear"] == "does not reproduce"
    assert v["c11_ae_large_latent_equals_linear"] == "reproduces"  # 10% off is still "almost identical"
    assert v["c16_ae_small_jittery"] == "does not reproduce"
    assert v["c01_ae_latent_not_regular"] == "does not reproduce"
    assert v["c02_vae_latent_regular"] == "does not reproduce"
    assert v["c03_no_temporal_long_gaps"] == "partly"  # latent still grows with the gap; in-betweener worse
    assert v["c04_normalisation_small_trainset"] == "reproduces"  # 4.1 against 3.0 cm with the leak
    assert v["c05_ae_like_pca"] == "partly"  # ae_large is 10x better than its PCA
    assert v["c06_lower_lr_better"] == "reproduces"  # 1e-5 < 1e-4 < 1e-3 in final test MSE
    assert v["c07_smaller_batch_better"] == "partly"  # batch 128 ends as low, faster
    assert v["c14_more_data_helps"] == "partly"  # lower test error, but test / train 3.0 against 2.25
    assert v["c17_ae_small_inpaint_diverges"] == "does not reproduce"
    assert v["c20_vae_legs_closer_to_real"] == "does not reproduce"
    assert v["c21_vae_arm_artefacts"] == "does not reproduce"
    assert v["c23_better_vae_would_work"] == "reproduces"  # one VAE's upper end is below 1 at every gap
    assert v["c24_vqvae_less_overfitting"] == "does not reproduce"  # 4.4 vs 4.5 is within 5%; 12 cm vs 8.4


def test_ours_is_computed_not_typed(tmp_path):
    a = c.claims_table(write_run(tmp_path / "a")).set_index("id")["ours"]
    b = c.claims_table(write_run(tmp_path / "b", reg={"ae_large": 2.0, "ae_small": 0.37, "vae": 0.11})).set_index("id")["ours"]
    assert "0.37" in b["c01_ae_latent_not_regular"] and "0.37" not in a["c01_ae_latent_not_regular"]


@pytest.mark.parametrize("units", ["cm", "prefix"])
def test_reads_renamed_and_unit_columns(tmp_path, units):
    out = write_run(tmp_path, bold=False, unnamed_index=False, units=units)
    v = verdicts(out)
    assert v["c03_no_temporal_long_gaps"] == "reproduces"  # "gap 32 (cm)" / "pos_cm gap 32" read as gap 32
    assert v["c10_ae_large_smooth"] == "reproduces"  # a named "model" first column, "mean error (MSE)"
    assert v["c19_vae_blends_without_jitter"] == "partly"  # "mean abs change per frame (MSE)"
    tab = c.read_table(write_run(tmp_path / "b"), "table_autoencode_jumpiness", first_col="model")
    assert tab.df.columns[0] == "model" and pd.api.types.is_float_dtype(tab.col("mean error"))
    tab = c.read_table(tmp_path / "b", "table_inbetween_pos_keyframes")
    assert tab.value("method", "SLERP", "gap 2") == 0.2  # '**0.2**' as a number


def test_on_smoke_build():
    out = paths.ROOT / "build" / "smoke"
    if not (out / "tables" / "table1a_inpaint_ae_large.csv").exists():
        pytest.skip("no build/smoke (run python -m humangen.pipeline --profile smoke --out build/smoke)")
    t = c.claims_table(out)
    assert list(t["id"]) == CLAIM_IDS
    assert (t["verdict"].isin(c.VERDICTS) | t["verdict"].str.startswith(c.NOT_TESTED + " (")).all()
    d = c.published_vs_ours(out)
    assert d[d["source"] == "Table 1a"]["ours"].notna().all()
    assert not any(re.search(r"\bnan\b", s) for s in t["ours"])


def test_the_2020_ratio_is_a_range_of_its_printed_digits():
    """A published value printed to one significant digit is an interval: 0.000004 / 0.000002 is anything from
    3.5e-6 / 2.5e-6 to 4.5e-6 / 1.5e-6, not exactly 2."""
    lo, hi = c._printed_ratio_range("0.000004", "0.000002")
    assert lo == pytest.approx(3.5 / 2.5) and hi == pytest.approx(4.5 / 1.5)
    lo, hi = c._printed_ratio_range("0.000004", "0.000000")  # the report printed a zero: no upper bound
    assert hi == float("inf") and lo == pytest.approx(3.5e-6 / 5e-7)
    assert all(x != x for x in c._printed_ratio_range(None, "0.1"))


def test_a_diverged_sweep_setting_ends_worst_and_is_left_out_of_c23(tmp_path):
    nan = float("nan")
    out = write_run(tmp_path, sweep={"test mse": {"claims_lr_0.001": nan}, "test cm": {"claims_lr_0.001": nan},
                                     "ratio": {"claims_lr_0.001": nan}})
    t = c.claims_table(out).set_index("id")
    assert "lr 0.001 diverged" in t.loc["c06_lower_lr_better", "ours"]
    assert t.loc["c06_lower_lr_better", "verdict"] == "partly"  # 1e-5 worse than 1e-4, 1e-3 worst of all
    assert "Over 8 VAEs" in t.loc["c23_better_vae_would_work", "ours"]  # 9 rows, the diverged one no point
