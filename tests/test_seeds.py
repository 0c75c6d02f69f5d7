"""Training seeds of the headline in-betweeners: targets, profile checks, and verdicts that need every seed."""
import pandas as pd
import pytest

from humangen import summaries as S
from humangen.pipeline import models, schedule
from humangen.pipeline.profiles import ProfileError, check_numbers, resolve, seed_of, seed_targets, seeds_of


def test_seed_targets_name_the_model_and_seed():
    prof = resolve("smoke")
    prof["seeds"] = [1, 2]
    assert seed_targets(prof) == ["inbetween_seed1", "inbetween_seed2", "inbetween_mix_seed1", "inbetween_mix_seed2"]
    assert seed_of("inbetween_mix_seed2") == ("inbetween_mix", 2) and seed_of("inbetween_mix") == ("inbetween_mix", None)
    assert seed_of("inbetween_mix_cmu") == ("inbetween_mix_cmu", None)  # an ablation, not a seed
    assert models.target_seed(prof, "inbetween_seed2") == 2 and models.target_seed(prof, "vae") == 0
    prof["seeds"] = {"inbetween": [1, 2], "inbetween_mix": [1]}
    assert seed_targets(prof) == ["inbetween_seed1", "inbetween_seed2", "inbetween_mix_seed1"]
    assert seeds_of(prof, "inbetween") == [0, 1, 2] and seeds_of(prof, "inbetween_mix") == [0, 1]
    assert "inbetween_seed2" in models.targets(prof)
    names = [s.name for s in schedule.plan(prof, 1000)]
    assert "train inbetween_seed2" in names
    nb42 = next(s for s in schedule.plan(prof, 1000) if s.name == "42_walk_mix")
    assert "train inbetween_mix_seed1" in nb42.needs  # notebook 42 waits for every seed it scores


def test_a_walk_mix_ablation_may_be_trained_again_per_seed():
    prof = resolve("smoke")  # its ablation: cmu (walk-mix's CMU trials alone)
    prof["seeds"] = {"inbetween_mix": [1], "inbetween_mix_cmu": [1, 2]}
    assert seed_targets(prof) == ["inbetween_mix_seed1", "inbetween_mix_cmu_seed1", "inbetween_mix_cmu_seed2"]
    assert seed_of("inbetween_mix_cmu_seed2") == ("inbetween_mix_cmu", 2)
    assert seeds_of(prof, "inbetween_mix_cmu") == [0, 1, 2]
    kind, ds, hp = models._target_recipe(prof, "inbetween_mix_cmu_seed2", models._loader())
    assert kind == "inbetween" and hp["val_subjects"] == ["06"] and models.target_seed(prof, "inbetween_mix_cmu_seed2") == 2
    assert ds.spec.trials and all(not t.subject.startswith("bandai-") for t in ds.spec.trials)  # the ablation's data
    nb42 = next(s for s in schedule.plan(prof, 1000) if s.name == "42_walk_mix")
    assert "train inbetween_mix_cmu_seed2" in nb42.needs
    prof["seeds"] = [1]  # a plain list names the headline models only
    assert "inbetween_mix_cmu_seed1" not in seed_targets(prof)
    prof["seeds"] = {"inbetween_mix_small": [1]}  # no such ablation in this profile
    with pytest.raises(ProfileError, match="inbetween_mix_small"):
        check_numbers(prof, "profile.yaml")


@pytest.mark.parametrize("bad", [[0], [1, 1], [-1], ["1"], [True], {"vae": [1]}, {"inbetween": [0]}, 3])
def test_bad_seeds_are_refused_in_one_line(bad):
    prof = resolve("smoke")
    prof["seeds"] = bad
    with pytest.raises(ProfileError, match="seeds"):
        check_numbers(prof, "profile.yaml")


def test_seed_models_differ_from_the_shipped_one_in_their_material():
    prof = resolve("smoke")
    prof["seeds"] = [1]
    load = models._loader()
    kind, ds, hp = models._target_recipe(prof, "inbetween_seed1", load)
    assert kind == "inbetween" and hp == prof["inbetween"]
    a, b = models.inbetween_material(ds, hp, 0), models.inbetween_material(ds, hp, 1)
    assert models.modelstore.differences(a, b) == ["seed 0 -> 1"]


def _goal(verdicts, ratios):
    return pd.DataFrame({"goal": ["g1", "g2"], "model": "m", "verdict": verdicts, "met": [v == "met" for v in verdicts],
                         "ratio": ratios, "hi": [r + 0.1 for r in ratios]})


def test_a_goal_is_met_only_when_every_seed_meets_it():
    per = {0: _goal(["met", "met"], [0.3, 0.4]), 1: _goal(["met", "not met"], [0.35, 0.6]),
           2: _goal(["met", "too few (n=2, 1 trial)"], [0.32, 0.45])}
    t = S.over_seeds(per, ["goal", "model"], ["verdict"], ["ratio", "hi"], flags=["met"]).set_index("goal")
    assert t.loc["g1", "verdict"] == "met" and bool(t.loc["g1", "met"])
    assert t.loc["g2", "verdict"] == "not met" and not bool(t.loc["g2", "met"])  # one seed fails: not met
    assert t.loc["g2", "seed verdicts"] == "met / not met / too few (n=2, 1 trial)"
    assert t.loc["g1", "ratio"] == 0.3  # the shipped seed's value, the seeds' beside it
    assert t.loc["g1", "ratio, seed min"] == 0.3 and t.loc["g1", "ratio, seed max"] == 0.35
    assert t.loc["g2", "ratio, seed mean"] == pytest.approx((0.4 + 0.6 + 0.45) / 3)
    assert (t["seeds"] == 3).all()
    few = S.over_seeds({0: _goal(["met", "met"], [0.3, 0.4]), 1: _goal(["too few (n=2, 1 trial)", "met"], [0.3, 0.4])},
                       ["goal", "model"], ["verdict"], ["ratio"]).set_index("goal")
    assert few.loc["g1", "verdict"].startswith("too few")  # not enough evidence in one seed decides nothing


def test_a_model_with_fewer_seeds_counts_its_own():
    a = pd.DataFrame({"model": ["x", "y"], "gap": [8, 8], "ratio": [0.5, 0.7], "verdict": ["met", "met"]})
    b = pd.DataFrame({"model": ["x"], "gap": [8], "ratio": [0.6], "verdict": ["not met"]})
    t = S.over_seeds({0: a, 1: b}, ["model", "gap"], ["verdict"], ["ratio"]).set_index("model")
    assert t.loc["x", "seeds"] == 2 and t.loc["y", "seeds"] == 1 and t.loc["x", "verdict"] == "not met"
    sp = S.seed_spread({0: a, 1: b}, ["model", "gap"]).set_index("model")
    assert sp.loc["x", "seed range"] == pytest.approx(0.1) and sp.loc["y", "seeds"] == 1
