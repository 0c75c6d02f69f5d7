# The report's hyperparameters (PAPER-NOTES: Adam, lr 1e-5, batch 128 / 8 / 8, epochs about 400 / 400 / 700).
# What `make report` runs and what reports/ holds. The one place these numbers are set: the pipeline passes the
# notebooks only this profile's name.
name: paper
dataset: cmu-walk
dataset_args: {}
seed: 0
# the evaluation notebooks' cores: 0, every core, alone (so their numbers do not depend on the schedule)
notebook_cores: 0
# the two headline in-betweeners (inbetween, inbetween_mix) trained again with these seeds: each verdict needs every
# seed, and the seeds' range stands beside each headline ratio (seed 0 above stays the shipped model). Three seeds in
# all for each (a plain list, [1, 2], gives both headline models the same). A walk-mix ablation may be named too: the
# 6,000-step recipe, the default before, keeps its three seeds, so Table 24b judges the two recipes seed range against
# seed range
seeds: {inbetween: [1, 2], inbetween_mix: [1, 2], inbetween_mix_steps6k: [1, 2], inbetween_mix_dropout3: [1, 2],
        inbetween_mix_tempo: [1, 2], inbetween_mix_uniform: [1, 2], inbetween_mix_subjects: [1, 2],
        inbetween_mix_subjects12k: [1, 2], inbetween_mix_skate: [1, 2]}
models:
  ae_large: {epochs: 400, batch_size: 128, lr: 1.0e-5}
  ae_small: {epochs: 400, batch_size: 8, lr: 1.0e-5}
  vae: {epochs: 700, batch_size: 8, lr: 1.0e-5}
steps: [1, 2, 4, 8, 16, 32, 64, 128]
out_dir: reports
models_dir: build/models/paper
# the model store (humangen/pipeline/modelstore.py): every model this profile trains, committed, loaded by digest
store: reports/store
gif_seconds: 3.0
evaluation: {stride_scale: 2.0, n_boot: 1000}
# threads: intra-op threads of the in-betweener's training (it holds that many cores of the schedule)
inbetween: {steps: 6000, batch_size: 32, lr: 1.0e-3, max_gap: 128, context: 10, threads: 1, val_subjects: ["06"]}
# mix: notebook 42, every walking dataset (walk-mix: CMU + Bandai Namco on one body at 30 fps). The in-betweener's
# recipe is the one above (batch, lr, model size) with twice its optimiser steps (below); max_gap 120 frames = 4 s at
# 30 fps, the longest gap reported. Gaps are chosen in seconds. val_subjects: a CMU subject and three Bandai styles,
# the style just before each test style in the style list's order (the 2nd, 7th and 12th: happy, masculinity,
# active), so validation holds as many Bandai trials as the test split. One style (happy) was too few: its five
# trials gave the 4 s gaps five placements a protocol, and the long-gap stages chosen on them (Tables 26a-26c) did
# not carry over to the test split, where that was seen (so the test split's verdict on this change is not clean).
# The CMU trials of the training side are 2 to 4 s long: none holds a 4 s gap.
mix:
  dataset: walk-mix
  dataset_args: {}
  gaps_s: [0.1, 0.25, 0.5, 1.0, 2.0, 4.0]
  inbetween: {steps: 12000, batch_size: 32, lr: 1.0e-3, max_gap: 120, context: 10, threads: 1,
              val_subjects: ["06", "bandai-happy", "bandai-masculinity", "bandai-active"]}
  # ablations (Table 16): each this recipe with the entries given replaced, trained and scored the same way, e.g.
  #   cmu: {dataset_args: {sources: ["cmu"]}, val_subjects: ["06"]}   (walk-mix's CMU trials alone)
  #   small: {arch: {d_model: 64, n_layers: 2, d_ff: 128}}             (a smaller network)
  # Two, both aimed at long gaps (issue 19's diagnosis, Table 24: at 4 s the fill takes too few steps), chosen
  # before any was scored, each one training (seed 0) judged on the validation trials before it may become the
  # default: the gap seen through 64 tokens instead of 32 (a 4 s gap: a token every 1.9 frames instead of 3.8), and
  # twice the optimiser steps. Twice the steps (12,000) became the default: its one training's mean validation
  # error over the long gaps lay below every seed of the 6,000-step recipe, and Table 24b now holds both recipes'
  # three seeds apart. The 6,000-step recipe is the ablation; the 64-token one stays as trained, on 6,000 steps.
  # Two more, chosen before any was scored, against what the default's training history shows (Table 24c): its
  # training error on the batches of the longest gaps keeps falling to the last step while its validation error at
  # 64 frames stays about flat over the second half (people it never saw: it looked like the variance of a small
  # dataset, not a lack of steps). Each regularises one way, on the 6,000-step recipe, so each is judged against that ablation's seeds
  # (one entry apart): dropout 0.3 instead of 0.1, and wider tempo augmentation (every trial also at 0.7x and 1.4x
  # speed: new people walk at cadences the training people did not, and a long gap's step count follows the cadence).
  ablations:
    steps6k: {steps: 6000}
    tokens64: {steps: 6000, hp: {max_tokens: 64}}
    dropout3: {steps: 6000, arch: {dropout: 0.3}}
    tempo: {steps: 6000, hp: {speeds: [0.7, 0.85, 1.0, 1.18, 1.4]}}
  # Two more on the same footing, chosen after those two had been scored (both lay above the 6,000-step seeds) and
  # before these were: gap lengths drawn uniformly in every batch (p_uniform 1 instead of 0.6: long gaps as often as
  # short ones, a candidate of issue 19), and every training person weighted alike (subject_power 1 instead of 0.5:
  # the validation people are new people, and a person with many frames weighs less).
    uniform: {steps: 6000, hp: {p_uniform: 1.0}}
    subjects: {steps: 6000, hp: {subject_power: 1.0}}
  # One more, chosen after those four had been scored (in the run of 2026-12-24 people alike lay below every
  # 6,000-step seed) and before it was: people alike on the default's 12,000 steps, one entry from the default, so
  # judged against the default's seeds; it becomes the default only if it lies below every one of them.
    subjects12k: {hp: {subject_power: 1.0}}
  # One more, chosen after that one had been scored (in the run of 2026-12-24 it overlapped the default's seeds)
  # and before this was, at the footfalls Table 24 finds wrong at 4 s: the planted-foot velocity loss four times
  # the default's weight (w_skate 1 instead of 0.25; it supervises when each foot is planted, which a fill that
  # averages over the step phase misses), on the 6,000-step recipe and judged against its seeds.
    skate: {steps: 6000, hp: {w_skate: 1.0}}
# claims (notebook 43): the 2020 report's claims that its tables cannot decide, each with an experiment. Sweeps of the
# VAE's training: the base recipe (a tenth of the paper VAE's optimiser steps, at a 10x learning rate) with one entry
# replaced per setting; every setting trained once into the store (about 40 minutes of one core in all here).
# data: walk-mix's pose data (CMU + Bandai on the shared body at 30 fps) against its CMU trials alone, both scored
# on the CMU test subjects; the CMU-only arm trains 115 epochs, the optimiser steps of 30 epochs of walk-mix.
claims:
  model: vae
  base: {epochs: 30, batch_size: 8, lr: 1.0e-4}
  sweeps:
    lr: [1.0e-5, 1.0e-3]
    batch_size: [128]
    epochs: [10, 90]
    norm: [all, none]
    data: [walk-mix-cmu, walk-mix]
  data:
    walk-mix: {dataset: walk-mix, dataset_args: {}}
    walk-mix-cmu: {dataset: walk-mix, dataset_args: {sources: [cmu]}, epochs: 115}
  # c24: a VQ-VAE (humangen.models.vqvae) on the base recipe, beside the base VAE: 512 codes of the VAE's latent
  # size (8), commitment weight 0.25 (van den Oord et al. 2017), codes moved by moving averages (decay 0.99)
  vqvae: {codes: 512, beta: 0.25, decay: 0.99}
  gaps: [8, 16, 32]
  stride_scale: 8.0
  regularity_gap: 16
