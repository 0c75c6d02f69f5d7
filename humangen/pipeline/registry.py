"""The one list of every figure, table and data file the report is made of.

Each artefact has a key (its file name), a kind, its number ("Figure 6", "Table 1a": the 2020 report's numbers
where the report had the figure or table, new ones continuing from Figure 13 and Table 3), the section of the
report it belongs to, its caption and the notebook that writes it. Notebooks save an artefact by its role (what it
shows: "loss" with model="vae" is fig10_loss_vae) and caption values; an artefact that is not listed here cannot be
saved. The book (pipeline/book.py) takes its sections and order from this list, and `--check` checks that every
artefact of the profile was written. Per-model and per-protocol keys are expanded from templates below.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..evaluation import PROTOCOLS
from ..summaries import GOALS, MIN_PLACEMENTS, MIN_TRIALS, MIX_ABLATION_FROM_S, NOT_WORSE

MODELS = ("ae_large", "ae_small", "vae")  # the report's three pose models, in the report's order

SECTIONS = ["Data", "Models and training", "Autoencoding", "In-painting (the report's protocol)",
            "Evaluation on the whole test split", "Sequence in-betweening", "Every walking dataset",
            "The report's open questions"]

_KINDS = {"figure": "figures/{key}.png", "table": "tables/{key}.csv", "rows": "tables/{key}.csv.gz",
          "model": "models/{key}.pt", "database": "models/{key}.npz", "choice": "models/{key}.json"}


class RegistryError(KeyError):
    def __str__(self):  # KeyError quotes its message; this one is a sentence
        return str(self.args[0])


@dataclass(frozen=True)
class Artifact:
    key: str
    kind: str  # figure (png, maybe a gif beside it), table (csv + md), rows (gzipped csv), model (a checkpoint)
    role: str  # what it shows; with `fields` it names the artefact in the notebooks
    section: str
    notebook: str
    caption: str  # a format string; the notebook gives the values (the fields are given already)
    number: str = ""  # "Figure 4a", "Table 2": the 2020 report's number, new ones continuing after its last
    fields: dict = field(default_factory=dict)  # model / protocol / metric this key was expanded for
    optional: bool = False  # written only when the data allows it (foot skating needs feet)
    best: str = ""  # "min": the book bolds each numeric column's lowest value (the CSV stays plain numbers)

    @property
    def file(self) -> str:
        """The file under the output folder, relative to it."""
        return _KINDS[self.kind].format(key=self.key)

    def full_caption(self, **values) -> str:
        """The number, the caption with its values, and for a pose figure with an animation the sentence that
        says what the animation shows (the value `animation`, written by pipeline.figures.pose_figure)."""
        try:
            text = self.caption.format(**{**values, **self.fields})
        except KeyError as e:
            raise RegistryError(f"{self.key}: the caption needs the value {e.args[0]!r}") from None
        if values.get("animation"):
            text = f"{text} {values['animation']}"
        return f"{self.number}: {text}" if self.number else text


ARTIFACTS: list[Artifact] = []


def _add(key, kind, section, notebook, caption, number="", role=None, optional=False, best="", **fields):
    ARTIFACTS.append(Artifact(key, kind, role or key, section, notebook, caption, number, fields, optional, best))


def _per_model(role, kind, section, notebook, caption, keys, numbers=("", "", "")):
    """One artefact a model; keys and the report's numbers in MODELS order (keys may be one "{model}" template)."""
    keys = [keys.format(model=m) for m in MODELS] if isinstance(keys, str) else keys
    for model, key, number in zip(MODELS, keys, numbers):
        _add(key, kind, section, notebook, caption, number, role, model=model)


def _per_protocol(role, key, kind, section, notebook, caption, numbers, best=""):
    """One artefact a protocol; numbers: {protocol: "Figure 13"}; a key may hold the number's digits ("{n}")."""
    for p in PROTOCOLS:
        number = numbers[p]
        _add(key.format(protocol=p, n=number.split()[-1]), kind, section, notebook, caption, number, role,
             best=best, protocol=p)


_METRICS_CAPTION = ("{what}, {protocol} protocol, every test motion of {dataset}: one panel per metric ({metrics}), "
                    "each method's mean over the gap placements with a 95% bootstrap interval over the trials "
                    "(shaded); gap length "
                    "in seconds at the data's {fps:g} fps, in frames on the top axis.")


DATA, TRAIN, AUTO, INPAINT, EVAL, SEQ, MIX, CLAIMS = SECTIONS

# --- 00_data ---------------------------------------------------------------------------------------------------
_add("table_data_split", "table", DATA, "00_data", "Trials, frames and seconds per split; subjects in each.",
     "Table 3")
_add("table_data_trials", "table", DATA, "00_data", "Every trial with its subject, split and frame count.",
     "Table 4")
_add("table_data_normalisation", "table", DATA, "00_data", "The shared 3x3 mean and std of the local rotation "
     "matrices over all training frames and model joints, one row per matrix row (r0..r2), one column per matrix "
     "column (c0..c2); unitless.", "Table 5")
_add("fig02_walking_snippet", "figure", DATA, "00_data", "ten frames (every 8th, {step_s:.3f} s apart) of "
     "training trial {trial}.", "Figure 2")
_add("fig05_unlike_training", "figure", DATA, "00_data", "test trial {trial} ({description}), ten frames spread "
     "over its {seconds:.1f} s.", "Figure 5")

# --- 10_train (once per model) ---------------------------------------------------------------------------------
_per_model("diagram", "figure", TRAIN, "10_train", "layer sizes and activations of the {model} model as "
           "instantiated ({params:,} parameters).", "fig03_diagram_{model}", ("Figure 3a", "Figure 3b", "Figure 3c"))
_per_model("loss", "figure", TRAIN, "10_train", "{what} per pose (summed over the features, normalised space) "
           "over {epochs} epochs, train and test splits.",
           ("fig04a_loss_ae_large", "fig04b_loss_ae_small", "fig10_loss_vae"), ("Figure 4a", "Figure 4b", "Figure 10"))
_per_model("history", "table", TRAIN, "10_train", "Per-epoch losses of {model} (per pose, summed over the "
           "features, normalised space).", "train_history_{model}", ("Table 6a", "Table 6b", "Table 6c"))

# --- 20_autoencoding -------------------------------------------------------------------------------------------
_per_model("autoencode", "figure", AUTO, "20_autoencoding", "{model} autoencoding every pose of test trial "
           "{trial} (green) over the reference (white), as in the 2020 report: {count} consecutive frames, "
           "{first}..{last} ({t0:.3f}-{t1:.3f} s of {seconds:.1f} s), where the per-frame error (Figure 15) jumps "
           "most from one frame to the next for any model, so a jump shows as a pose that leaves its neighbours.",
           ("fig06_autoencode_ae_large", "fig07_autoencode_ae_small", "fig11_autoencode_vae"),
           ("Figure 6", "Figure 7", "Figure 11"))
_add("fig_autoencode_error", "figure", AUTO, "20_autoencoding", "Per-frame autoencoding error (the report's local "
     "4x4 MSE) of each model on test trial {trial}, over its {seconds:.1f} s: a jumpy curve means consecutive poses "
     "decode to different places; a smooth offset means a consistent bias. The frames of Figures 6, 7 and 11 "
     "({first}..{last}) are shaded.", "Figure 15")
_add("table_autoencode_jumpiness", "table", AUTO, "20_autoencoding", "Per model: mean per-frame error (local 4x4 "
     "MSE, raw units), and the mean and largest change of it between consecutive frames; jumps per error is their "
     "ratio (mean change over mean error), the jumpiness that does not grow with the error itself.", "Table 7")

# --- 30_inpainting ---------------------------------------------------------------------------------------------
_per_model("inpaint_table", "table", INPAINT, "30_inpainting", "in-painting test trial {trial} with {model} latent "
           "interpolation vs per-joint SLERP; local 4x4 MSE over all frames; difference = linear - latent.",
           ("table1a_inpaint_ae_large", "table1b_inpaint_ae_small", "table2_inpaint_vae"),
           ("Table 1a", "Table 1b", "Table 2"))
_per_model("inpaint_figure", "figure", INPAINT, "30_inpainting", "{model} latent in-painting of 32-frame gaps in "
           "test trial {trial}: ten frames from keyframe {a} to keyframe {b}, one gap; model green, reference "
           "white, SLERP blue.",
           ("fig08_inpaint32_ae_large", "fig09_inpaint32_ae_small", "fig12_inpaint32_vae"),
           ("Figure 8", "Figure 9", "Figure 12"))

# --- 40_evaluation ---------------------------------------------------------------------------------------------
_add("fig01_latent_regularity", "figure", EVAL, "40_evaluation", "measured instead of borrowed: training codes of "
     "the small autoencoder and the VAE (grey, 2D PCA), the codes of one real {gap}-frame stretch of a test motion "
     "(coloured by time) and the straight latent path between its end codes (dashed), which latent in-painting "
     "decodes.", "Figure 1")
_per_protocol("eval_table", "table_eval_pos_{protocol}", "table", EVAL, "40_evaluation", "Mean global joint "
              "position error (cm) in the gap per method (rows) and gap length in frames (columns), {protocol} "
              "protocol, every test motion of {dataset}; the lowest per gap in bold.",
              {"keyframes": "Table 8a", "context": "Table 8b"}, best="min")
_per_protocol("eval_figure", "fig_eval_metrics_{protocol}", "figure", EVAL, "40_evaluation", _METRICS_CAPTION,
              {"keyframes": "Figure 16", "context": "Figure 17"})
_add("table_eval_latent_regularity", "table", EVAL, "40_evaluation", "How far the codes of real {gap}-frame "
     "stretches of the test motions lie from the straight latent path between their end codes, relative to the "
     "spread of the training codes (0: perfectly straight, what latent interpolation assumes).", "Table 9")
_add("eval_windows_baselines", "rows", EVAL, "40_evaluation", "Every gap placement's metrics for the baselines "
     "(notebook 41 reuses them).", role="eval_rows")

# --- 41_inbetweening -------------------------------------------------------------------------------------------
_add("table_inbetween_goal", "table", SEQ, "41_inbetweening", "The goal: never worse than SLERP; at gaps >= 32 "
     f"frames at most {GOALS['keyframes']:g}x SLERP (keyframes) and {GOALS['context']:g}x (context). Ratios are "
     "in-betweener / SLERP mean joint position error; gaps in frames. Verdicts: met only when the upper end of each "
     f"gap's paired 95% interval meets the limit, on at least {MIN_PLACEMENTS} placements and {MIN_TRIALS} trials "
     f"(else too few); within {(NOT_WORSE - 1) * 100:g}% of 1 counts as a tie, not as worse. The recipe is trained "
     "with every seed of the profile: a verdict is met only when every seed's is (seed verdicts, in seed order); "
     "the ratios are the shipped seed's, with the seeds' mean, lowest and highest beside.", "Table 10")
_per_protocol("inbetween_table", "table_inbetween_pos_{protocol}", "table", SEQ, "41_inbetweening", "Mean global "
              "joint position error (cm) in the gap per method (rows) and gap length in frames (columns), "
              "{protocol} protocol, every test motion of {dataset}; the lowest per gap in bold.",
              {"keyframes": "Table 11a", "context": "Table 11b"}, best="min")
_add("table_inbetween_ratio", "table", SEQ, "41_inbetweening", "In-betweener / SLERP mean joint position error per "
     "gap length (frames, and seconds) and protocol, with a paired bootstrap 95% interval (lo, hi) over n gap "
     "placements in `trials` trials (the trials resampled, each with its placements).", "Table 12")
_add("table_inbetween_seeds", "table", SEQ, "41_inbetweening", "Training randomness: in-betweener / SLERP mean "
     "joint position error per protocol and gap (frames) for the recipe trained with each seed of the profile "
     "(columns seed <k>; the first is the shipped model), their mean and range (highest - lowest), and the shipped "
     "seed's paired 95% interval over n placements in `trials` trials (trials resampled). A difference smaller than "
     "the seed range is not an effect of what differs.", "Table 18")
_add("table_inbetween_subjects", "table", SEQ, "41_inbetweening", "In-betweener / SLERP position error per test "
     "subject, gap length (frames) and protocol, with a paired bootstrap 95% interval over the subject's trials; "
     "SLERP's own error in cm.",
     "Table 13")
_per_protocol("inbetween_gap", "fig{n}_inpaint32_inbetween_{protocol}", "figure", SEQ, "41_inbetweening",
              "the in-betweener ({protocol} protocol) filling a 32-frame gap (frames {first}..{last}) of test trial "
              "{trial}: ten frames from keyframe {a} to keyframe {b}; model green, reference white, SLERP blue.",
              {"keyframes": "Figure 13", "context": "Figure 14"})
_per_protocol("inbetween_figure", "fig_inbetween_metrics_{protocol}", "figure", SEQ, "41_inbetweening",
              _METRICS_CAPTION, {"keyframes": "Figure 18", "context": "Figure 19"})
_add("eval_windows_inbetween", "rows", SEQ, "41_inbetweening", "Every gap placement's metrics for the in-betweener.",
     role="inbetween_rows")
_add("inbetween", "model", SEQ, "41_inbetweening", "The in-betweener for `humangen inpaint` (weights and config, no "
     "optimiser state).", role="inbetween_model")

# --- 42_walk_mix -----------------------------------------------------------------------------------------------
_add("fig20_walk_mix_bodies", "figure", MIX, "42_walk_mix", "{walks} on the shared body (humangen.retarget: the "
     "CMU body joints, centimetres, Y up), each resampled to 30 fps, turned to face the same way and started at the "
     "origin: five poses evenly over its first {seconds:g} s.", "Figure 20")
_add("table_mix_ratio", "table", MIX, "42_walk_mix", "Each in-betweener / SLERP mean joint position error on "
     "walk-mix's test split at 30 fps, per protocol, test set (CMU: subjects 08 and 09; each alone; Bandai: its "
     "held-out styles) and gap (frames, and seconds), with a paired bootstrap 95% interval (lo, hi) over n gap "
     "placements in `trials` trials (the trials resampled, each with its placements); SLERP's own error in cm.",
     "Table 14")
_add("table_mix_goal", "table", MIX, "42_walk_mix", "The goals for the model trained on every walking dataset, "
     "and the CMU-only model measured against the same: per goal, protocol and model the verdict (met only when "
     "the upper end of the paired 95% interval meets the limit at every gap of the goal; a gap of fewer than "
     f"{MIN_PLACEMENTS} placements or {MIN_TRIALS} trials decides nothing: too few), the deciding gap (at gap s) "
     "with its mean ratio, interval, placements n and trials, the worst mean ratio over the goal's gaps, the "
     "limit, and by how much the upper end misses it (missed by, <= 0: met); within "
     f"{(NOT_WORSE - 1) * 100:g}% of 1 counts as a tie. Both models are trained with every seed of the profile: "
     "a goal is met only when every seed meets it (seed verdicts, in seed order); the deciding cell is the shipped "
     "seed's, with the seeds' mean, lowest and highest of each value beside.", "Table 15")
_add("table_mix_seeds", "table", MIX, "42_walk_mix", "Training randomness: each headline model / SLERP mean joint "
     "position error per protocol, test set and gap (frames at 30 fps) for every seed of the profile (columns seed "
     "<k>; the first is the shipped model), their mean and range (highest - lowest), and the shipped seed's paired "
     "95% interval over n placements in `trials` trials (trials resampled). Table 16's differences are effects "
     "only where they exceed "
     "this range.", "Table 19")
_add("fig21_mix_ratio", "figure", MIX, "42_walk_mix", "position error / SLERP's against gap length (seconds, log "
     "scale) for the in-betweener trained on CMU only (blue, dashed) and on every walking dataset (green), on "
     "{sets}; rows: protocols; paired 95% interval shaded; the goals' limits red (dotted over a range of gaps, a "
     "bar at one gap).", "Figure 21")
_add("table_mix_ablation", "table", MIX, "42_walk_mix", "What the data, the frame rate, the network's size and the "
     "calibration each change: per model and calibration, its mean of the per-gap ratios to SLERP over the gaps of "
     f"{MIX_ABLATION_FROM_S:g} s and longer, per protocol and test set. walk-mix: CMU and Bandai on the shared body "
     "at 30 fps; walk-mix, small network: the same with a smaller network; CMU only, 30 fps: walk-mix's CMU trials alone, the same "
     "recipe; CMU only: notebook 41's model (CMU skeleton, trained at 120 fps, resampled for scoring). Calibration "
     "per gap: the shrink of the correction per gap chosen on the validation trials, as trained; on/off per gap: "
     "per gap the correction as trained or none (SLERP), chosen on the same validation trials; none: the raw "
     "correction.", "Table 16")
_add("table_mix_calibration", "table", MIX, "42_walk_mix", "What each calibration chose on its model's validation "
     "trials before the test split was scored: the factor on the correction per gap length (frames at the model's "
     "rate; 0: SLERP there), with one frame known before the gap and with more.", "Table 17")
_add("table_mix_long_gaps", "table", MIX, "42_walk_mix", "Why long gaps fail, on the validation trials of the "
     "walk-mix model and its ablations (Table 16) only (a CMU subject and Bandai styles of the training side; no "
     "test motion is read; where an ablation may become the default is decided here): per gap (frames "
     "at 30 fps), protocol and method, the placements (end to end), the mean joint position error and the root's "
     "horizontal error in the gap (cm), the root's share of the error, and the footfalls in the gap (contacts "
     "begun: a foot joint below {threshold:g} cm over the reference's floor) against the reference's, their mean "
     "absolute difference and the share of placements with the same count; motion matching alone and its blend "
     "with the walk-mix model (Tables 26a-26e) are the last two methods.", "Table 24")
_add("table_mix_recipe_validation", "table", MIX, "42_walk_mix", "Which recipe is the default, decided on the "
     "validation placements of Table 24 (the long gaps, both protocols): every training seed of the walk-mix "
     "recipe and of each ablation trained on walk-mix, its mean joint position error (cm) per gap (frames at 30 "
     "fps) and protocol (n: the placements), their mean (each gap and protocol alike), the entries its recipe "
     "changes against the recipe it is judged against, that recipe, the ablation making the same one change on "
     "the default's recipe where the recipe judged against is another ablation, and the verdict: an ablation that "
     "changes one entry replaces the default only when all its seeds' means lie below all the default's (a lead "
     "inside the seeds' range is training randomness); one that changes more is judged the same way against an "
     "ablation with seeds one entry from it, and its verdict speaks of that recipe only; one training on either "
     "side decides nothing.", "Table 24b")
_add("table_mix_fit", "table", MIX, "42_walk_mix", "Does a recipe lack optimiser steps or data? From each "
     "recipe's training histories alone (the seeds of Table 24b): per block of a sixth of its steps, over its "
     "seeds, the mean training error (cm) on the batches whose longest gap reaches the frames given, and the ratio "
     "to SLERP on the validation trials at the longest gap the training validates (frames), per protocol, as "
     "measured last by the block's end: the seeds' mean and range. Where the training error keeps falling and "
     "the validation ratio stays flat, more steps do not help.", "Table 24c")
_add("table_mix_validation_sets", "table", MIX, "42_walk_mix", "Whose validation placements decide Table 24b: "
     "per test set of the validation trials (each CMU subject alone, the Bandai styles together) its trials and, "
     "per long gap (frames at 30 fps) and protocol, its placements and their share of that gap's and protocol's. "
     "No fill is run.", "Table 24d")
_add("table_mix_stretch_oracle", "table", MIX, "42_walk_mix", "Could a fill that picks one real stretch of "
     "walking reach the long-gap goal? On the validation placements of Table 24, per gap (frames at 30 fps): SLERP, "
     "the walk-mix model alone and its blend with matching (Tables 26a-26e, whose settings were chosen on these "
     "same placements), matching's mean of its k candidates as the blend uses it, the lowest-cost candidate bent to "
     "the keyframes alone (a real stretch, read from the other training trials), the expected error of one of the "
     "K candidates drawn at random (their mean), and an oracle: of the K lowest-cost candidates the one nearest the "
     "reference, which reads the truth, so a bound on picking one of those stretches (not on a mean or a blend of "
     "them) and never a fill; and two told oracles (never fills either), each a mean of as many stretches as "
     "matching's, chosen from the largest K's lowest-cost candidates by one thing read from the truth: its step "
     "count (the candidates whose footfalls are nearest the reference's, ties by cost) or its step phase (those "
     "whose feet are down and up on the same frames as the reference's most often, ties by cost). Per option: "
     "the stretches it reads of its own (a told oracle: the stretches it averages), n placements (both protocols), "
     "trials, the mean joint position error (cm; the mean of the two protocols' means), its ratio to SLERP's with "
     "that ratio's paired 95% interval over trials (lo, hi), the interval against the long-gap goal's 0.5x (above: "
     "its lower end above; below: its upper end below; undecided; too few: under the goals' placements per "
     "protocol or trials; plain: SLERP itself), the same paired against the largest oracle (its error over the "
     "oracle's, the interval, and lower, higher, undecided, too few, or plain for the oracle itself), the same "
     "against matching's mean of its k candidates, and the "
     "footfalls in the gap (a foot joint below {threshold:g} cm over the reference's floor) against the "
     "reference's.", "Table 24e")
_add("table_mix_error_parts", "table", MIX, "42_walk_mix", "Where the long-gap error lies. On the validation "
     "placements of Table 24, per gap (frames at 30 fps), for SLERP, the walk-mix model alone, motion matching and "
     "their blend (Tables 26a-26e): each fill as filled, then scored again with one part of it replaced by the "
     "reference's. The reference's pose (facing included) carried on the fill's root path: the error of the root's "
     "path alone, its 3-D offset at every joint (Table 24's root error is horizontal only). The fill's pose carried "
     "on the reference's root path: the error of the pose alone. The fill's pose re-timed to the reference's by "
     "dynamic time warping on poses about the root, within a quarter of the gap (humangen.timing), carried on the "
     "fill's own root path: chosen with the truth in hand, so an optimistic estimate, never a fill. Last, that "
     "re-timed pose on the reference's root path: the error of the pose's shape alone (as optimistic). The band was "
     "set by hand, so both re-timed parts are repeated with the warp allowed an eighth and a half of the gap "
     "(', band gap/8', ', band gap/2'), to show how much of what re-timing removes hangs on that choice. Per row: n "
     "placements (both protocols), trials, the mean joint position error (cm; the mean of the two protocols' "
     "means), its ratio to SLERP's as filled with that ratio's paired 95% interval over trials (lo, hi), and that "
     "interval against the long-gap goal's 0.5x: above (its lower end above), below (its upper end below), "
     "undecided, too few (fewer placements per protocol, or trials, than the goals need) or plain (SLERP itself). "
     "The rows of the reference's pose on a root path add that path's error along the keyframes' horizontal chord "
     "(forward), across it (lateral) and up (vertical): mean sizes, cm.", "Table 24f")
_add("table_mix_learned_root", "table", MIX, "42_walk_mix", "Predicting the root path first. On the placements "
     "of Table 24f, SLERP and the blend (walk-mix + matching) as filled and the reference's pose on their root path "
     "(Table 24f's rows), then each with its root path replaced by a ridge regression's (humangen.rootpath: from the "
     "keyframes' poses and the chord between their roots, and with the context protocol the root's positions over "
     "the frames before the first, to the root's offset from the straight line at every gap frame along the chord, "
     "across it and up; fitted on the training trials, its penalty chosen by folds of them, Table 24h): ', learned "
     "root' (the reference's pose on it is the same row for both fills). Columns as Table 24f's, and for a learned "
     "row its error over the same fill's with its own root path on the same placements (vs own root), that "
     "ratio's paired 95% interval over trials (own lo, own hi) and the verdict: lower (its upper end below 1), "
     "higher (its lower end above 1) or undecided.", "Table 24g")
_add("table_mix_root_fit", "table", MIX, "42_walk_mix", "The learned root path's fit (humangen.rootpath.RootRidge), "
     "per protocol and gap (missing frames): its training placements (every fourth frame of each training trial) "
     "and trials, the straight line's mean root error (cm, 3-D, over the gap frames) and each penalty's, each "
     "placement predicted by a fit on the folds without its trial (four folds of whole trials, seeded), and the "
     "penalty chosen (the lowest error), with which the ridge is then fitted on every training trial; then per test "
     "set the training trials belong to (Bandai's styles together, each CMU subject alone): its placements, the "
     "straight line's fold error over them and the chosen penalty's. No validation trial is read.", "Table 24h")
_add("table_mix_path_straightness", "table", MIX, "42_walk_mix", "How straight walk-mix's training side walks (a "
     "description of the data, no fill, nothing chosen from it, no test trial read): per split (train without the "
     "validation trials, validation) and test set, over every placement of two keyframes the longest gap of "
     "Table 24 apart (every fourth frame of every trial), the root's mean offset from the straight line between the "
     "keyframes' "
     "roots (cm, 3-D over the gap frames): its mean and median over the placements, and its mean size across the "
     "chord (lateral cm).", "Table 24i")
_add("fig23_mix_long_gaps", "figure", MIX, "42_walk_mix", "Where the error of a gap lies, on the {model} model's "
     "validation trials: mean joint position error (solid) and the root's horizontal error (dashed) against the "
     "position in the gap, SLERP grey, the model green and each ablation of Table 16, motion matching and its "
     "blend (Tables 26a-26e) in a colour of its own; one column per gap, one row per protocol.", "Figure 23")
_add("table_mix_matching_validation", "table", MIX, "42_walk_mix", "Motion matching (humangen.matching) chosen "
     "on the validation trials of Table 24 (its database: the other training trials and their mirror images): per "
     "gap and number of candidates k, each blend weight's mean joint position error (0: the "
     "walk-mix model alone, 1: matching alone; the mean of the two protocols' means), its ratio to SLERP's on the "
     "same n placements (both protocols; twice as dense as the test's, long gaps end to end), its error over the "
     "model's alone (/ model) with that ratio's paired 95% interval (lo, hi; trials resampled, and the same "
     "placements choose, so it is optimistic), trials and the interval's verdict (lower: its upper end below 1; "
     "higher; undecided; too few: under the goals' placements per protocol or trials; plain: the model alone "
     "itself), and the weight chosen per gap for the chosen k.",
     "Table 26a")
_add("table_mix_root_validation", "table", MIX, "42_walk_mix", "The blend's root path, chosen after Table 26a on "
     "the same validation placements: per gap, each weight by which the blend's horizontal root path is lerped "
     "toward the keyframes' straight line (0: the blend as Table 26a chose it, 1: the straight line; its height "
     "stays), its mean joint position error (the mean of the two protocols' means), its ratio to SLERP's and to "
     "the blend's own on the same n placements, that last ratio's interval, trials and verdict as in Table 26a, and "
     "the weight chosen per gap.", "Table 26b")
_add("table_mix_split_validation", "table", MIX, "42_walk_mix", "Coarse to fine, chosen after Tables 26a and 26b "
     "on the same validation placements, the long gaps of Table 24 only: per gap, each number of pieces the gap "
     "is cut into (the blend's frames at evenly spaced points inside it taken as keyframes, the blend filling the "
     "pieces between them; 1: the gap whole), its mean joint position error (the mean of the two protocols' "
     "means), its ratio to SLERP's and to the blend's own on the same n placements, that last ratio's interval, "
     "trials and verdict as in Table 26a, and the pieces chosen per gap.", "Table 26c")
_add("table_mix_agreement_validation", "table", MIX, "42_walk_mix", "The mirror check (humangen.agreement), "
     "chosen after Tables 26a-26c on the same validation placements: per gap, each option (the blend as Table 26c "
     "left it; the mean of it and the mirror image of its fill of the mirrored motion, mirror weight 0.5; that mean "
     "moved toward SLERP's fill by min(1, strength x u), u being how far the two fills lie apart over how far their "
     "mean lies from SLERP's), its mean joint position error (the mean of the two protocols' means), its ratio to "
     "SLERP's and to the blend's own on the same n placements, that last ratio's interval, trials and verdict as in "
     "Table 26a, and the option chosen per gap (the blend as it is where no option is lower: each other one costs a "
     "second fill).", "Table 26d")
_add("table_mix_reversal_validation", "table", MIX, "42_walk_mix", "The reversal (humangen.reversal), chosen "
     "after Tables 26a-26d on the same validation placements: per gap, each weight by which the walk-mix model "
     "inside the blend is moved toward its own answer for the motion played backwards (0: the blend as Table 26d "
     "left it; 0.5: the mean of the two answers), its mean joint position error (the mean of the two protocols' "
     "means), its ratio to SLERP's and to the blend's own on the same n placements, that last ratio's interval, "
     "trials and verdict as in Table 26a, and the weight chosen per gap (0 where no weight is lower: each other one "
     "costs a second fill of the model).", "Table 26e")
_add("table_mix_seed_choices", "table", MIX, "42_walk_mix", "What the five validation stages of Tables 26a-26e "
     "chose for each training seed of the walk-mix model (the shipped seed's: those tables' choice; the others' "
     "chosen the same way on the same validation placements, with the same database): per seed and gap, k, the "
     "blend weight (0: the model alone, 1: matching alone) with its error over the model's alone (/ model), the "
     "root weight and the pieces with their errors over the blend before them, the mirror check's option with its "
     "error over the blend unchecked, and the reversal weight with its error over the blend unreversed (NaN: a gap "
     "the stage does not score, the pieces' under a second). The ratios are optimistic: the placements that chose "
     "an option also score it.", "Table 26f")
_add("table_mix_matching", "table", MIX, "42_walk_mix", "The walk-mix model blended with motion matching by "
     "the choice of Tables 26a-26e (walk-mix + matching) against the model alone and matching alone, on "
     "walk-mix's test split: "
     "each one's ratio to SLERP per protocol, test set and gap, the blend's paired 95% interval (lo, hi) over n "
     "placements and trials (trials resampled), its range over the {seeds} training seeds of the walk-mix model "
     "(each blended by the tables the same five stages chose for it on the same validation trials, Table 26f), and "
     "blend / walk-mix.", "Table 27")
_add("table_mix_matching_goal", "table", MIX, "42_walk_mix", "The goals of Table 15 for walk-mix + "
     "matching: each goal's verdict by the verdict rules over every training seed of the walk-mix model (each "
     "blended by the tables chosen for it, Table 26f), the deciding gap's ratio and interval upper end, and the "
     "seeds' range.", "Table 28")
_add("table_mix_subjects", "table", MIX, "42_walk_mix", "Per test subject (CMU 08, CMU 09, each held-out Bandai "
     "style alone): the shipped seed of the walk-mix model and its blend with matching (walk-mix + matching), "
     "each one's mean joint position error over SLERP's per protocol and gap on the placements of Tables 14 and 27, "
     "with a paired bootstrap 95% interval (lo, hi) over that subject's trials (one trial: its placements), n "
     "placements and trials. It shows "
     "where a pooled test set's ratio comes from; a cell under the goals' placements or trials decides nothing.",
     "Table 29")
_add("eval_windows_mix", "rows", MIX, "42_walk_mix", "Every gap placement's metrics on walk-mix's test split for "
     "SLERP and every in-betweener, each with three calibrations.", role="mix_rows")
_add("inbetween_mix", "model", MIX, "42_walk_mix", "The in-betweener trained on every walking dataset: "
     "`humangen inpaint`'s default model (weights and config, no optimiser state).", role="mix_model")
_add("inbetween_mix_match", "database", MIX, "42_walk_mix", "Motion matching's database (the walk-mix model's "
     "training trials, float32 quaternions and roots), with Table 26a's k and blend weights, Table 26b's root "
     "weights and Table 26c's pieces: `humangen inpaint` blends its default model with it.", role="mix_matching")
_add("inbetween_mix_agreement", "choice", MIX, "42_walk_mix", "Table 26d's options per gap, with the model and "
     "the matching database they were chosen for: `humangen inpaint` checks its default blend against its mirror "
     "image by them.", role="mix_agreement")
_add("inbetween_mix_reversal", "choice", MIX, "42_walk_mix", "Table 26e's weights per gap, with the model and "
     "the matching database they were chosen for: `humangen inpaint` averages its default model with its answer "
     "for the motion played backwards by them.", role="mix_reversal")


# --- 43_claims --------------------------------------------------------------------------------------------------
_add("table_claims_sweep", "table", CLAIMS, "43_claims", "The claims' sweeps of the {model}'s training (the "
     "profile's `claims` section; each setting the base recipe with one entry replaced, trained once into the "
     "store; the paper profile's own {model} in the row `paper`): epochs, batch size, learning rate, wall seconds "
     "of its training, final train and test MSE of normalised poses (comparable within one normalisation only), "
     "test / train MSE, autoencoding error in cm on training and test motions (comparable across normalisations "
     "and data), and latent in-painting / SLERP mean joint position error per gap (missing frames, keyframes "
     "protocol) with the paired 95% interval's upper end (hi) over n placements (trials resampled). The data "
     "settings are scored on "
     "walk-mix's CMU test subjects, the others on {dataset}'s test split.", "Table 20")
_add("fig22_claims_vae_accuracy", "figure", CLAIMS, "43_claims", "c23, a more accurate VAE: latent in-painting / "
     "SLERP (mean joint position error, keyframes protocol; bars: paired 95% interval) against the VAE's "
     "autoencoding error on the test motions (cm), one point per VAE of the claims' sweeps trained on {dataset} "
     "(and the paper's; the data settings are scored at another frame rate and left out), one panel per gap, each "
     "on a log axis of its own; below the red line latent in-painting would beat SLERP.", "Figure 22")
_add("table_claims_pca", "table", CLAIMS, "43_claims", "c05, an autoencoder like PCA: the paper's pose models "
     "beside a PCA of each one's latent size fitted on the same normalised training poses: reconstruction MSE on "
     "train and test (the models' training unit), autoencoding error on the test motions (cm), and latent "
     "in-painting / SLERP per gap with the interval's upper end (a PCA's latent interpolation is the projection "
     "of the poses' own linear interpolation).", "Table 21")
_add("table_claims_regularity", "table", CLAIMS, "43_claims", "c01 and c02, latent regularity tested by "
     "re-encoding: codes on straight latent paths between test keyframes {gap} frames apart (7 inner points of "
     "{pairs} pairs) and the codes of real test poses, each decoded and encoded again. Re-encoding: the code's "
     "mean distance from its re-encoding over the training codes' spread; nearest pose: the decoded pose's mean "
     "distance (normalised features) from its nearest training pose; path / real: the path's value over the real "
     "poses' (about 1: interpolated codes decode to poses like real ones).", "Table 22")
_add("table_claims_joint_groups", "table", CLAIMS, "43_claims", "c17, c20 and c21, the fills per joint group: "
     "mean joint position error (cm) of each fill in the gap against the reference (to reference) and against the "
     "SLERP fill (to SLERP), SLERP's own error beside, and the group's mean speed in the gap (cm per frame) "
     "against the reference's; every test motion of {dataset}, gaps placed end to end, keyframes protocol.",
     "Table 23")

_add("table_claims_vqvae", "table", CLAIMS, "43_claims", "c24, a VQ-VAE beside the VAE: the VQ-VAE "
     "(humangen.models.vqvae: the VAE's layers and latent size, a codebook of {codes} codes, straight-through "
     "gradients, commitment loss) trained with the claims' base recipe, the VAE of that recipe (Table 20's base) "
     "and the paper profile's VAE, on {dataset}: reconstruction MSE of normalised poses on train and test, all "
     "measured the same way (eval mode, the VAE by its mean), test / train MSE (how much each overfits), "
     "autoencoding error in cm, the codes the training poses use, and latent in-painting / SLERP per gap "
     "(keyframes protocol) with the paired 95% interval's upper end (hi) over n placements (trials resampled).",
     "Table 25")

BY_KEY = {a.key: a for a in ARTIFACTS}


def _check_numbers() -> None:
    """Every figure is "Figure N", every table "Table N", each number used once (a book's references resolve)."""
    seen = {}
    for a in ARTIFACTS:
        if a.kind in ("figure", "table"):
            word = a.kind.capitalize()
            if not a.number.startswith(word + " ") or a.number in seen:
                raise RegistryError(f"{a.key}: number {a.number!r} must be a unique '{word} N' "
                                    f"({'also ' + seen[a.number] if a.number in seen else 'missing or wrong'})")
            seen[a.number] = a.key
        elif a.number:
            raise RegistryError(f"{a.key}: a {a.kind} has no report number")


_check_numbers()


def find(role: str, **fields) -> Artifact:
    """The artefact of `role` for these fields (e.g. find("loss", model="vae")); values the role has no field for
    are ignored (they are the caption's)."""
    for a in ARTIFACTS:
        if a.role == role and all(fields.get(k) == v for k, v in a.fields.items()):
            return a
    raise RegistryError(f"no artefact {role!r} for {fields or 'these values'} in humangen.pipeline.registry; "
                        "register it there first")


def expected(prof: dict) -> list[Artifact]:
    """Every artefact a run of the profile writes: its models' and, with an `inbetween` section, notebook 41's, and
    with a `mix` section too, notebook 42's."""
    return [a for a in ARTIFACTS if a.fields.get("model", MODELS[0]) in prof["models"]
            and (a.notebook != "43_claims" or bool(prof.get("claims")))
            and (a.notebook != "41_inbetweening" or "inbetween" in prof)
            and (a.notebook != "42_walk_mix" or ("inbetween" in prof and "mix" in prof))]
