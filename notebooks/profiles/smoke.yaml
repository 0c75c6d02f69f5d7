# Seconds per notebook: what every notebook runs by default (nbval, a plain "run all", CI).
name: smoke
dataset: cmu-walk
dataset_args: {}
seed: 0
# the evaluation notebooks hold one core each, so two run side by side (the paper profile: every core, alone)
notebook_cores: 1
# the headline in-betweeners trained again with these seeds (the paper profile: [1, 2])
seeds: [1]
models:
  ae_large: {epochs: 2, batch_size: 128, lr: 1.0e-4}
  ae_small: {epochs: 1, batch_size: 8, lr: 1.0e-4}
  vae: {epochs: 1, batch_size: 8, lr: 1.0e-4}
steps: [1, 2, 4, 8, 16, 32, 64, 128]
out_dir: build/smoke
models_dir: build/models/smoke
# the model store (humangen/pipeline/modelstore.py); the paper profile's is committed, this one is not
store: build/store/smoke
gif_seconds: 0.5
evaluation: {gaps: [2, 8, 32, 128], stride_scale: 16.0, n_boot: 200}
# calibrate_stride_scale 8: the calibration scores every 8th window the evaluation engine places (seconds, not a minute)
inbetween: {steps: 30, batch_size: 8, lr: 2.0e-3, max_gap: 16, context: 4, threads: 1, val_subjects: ["06"], arch: {d_model: 32, n_layers: 1, n_heads: 2, d_ff: 64},
            calibrate_stride_scale: 8.0}
mix:
  dataset: walk-mix
  dataset_args: {}
  gaps_s: [0.1, 0.5, 1.0]
  inbetween: {steps: 30, batch_size: 8, lr: 2.0e-3, max_gap: 30, context: 4, threads: 1,
              val_subjects: ["06", "bandai-happy"], arch: {d_model: 32, n_layers: 1, n_heads: 2, d_ff: 64},
              calibrate_stride_scale: 8.0}
  # ablations (Table 16): each this recipe with the entries given replaced, trained and scored the same way.
  # cmu: walk-mix's CMU trials alone, on the same body at the same rate (validation: CMU's 06)
  ablations:
    cmu: {dataset_args: {sources: ["cmu"]}, val_subjects: ["06"]}
  # motion matching's validation grid (notebook 42; the paper profile's: humangen.pipeline.longgaps MATCH_KS and
  # BLEND_WEIGHTS, SPLIT_PIECES, humangen.agreement STRENGTHS): one k, three weights, one way to cut, one pull, so
  # CI's cold run of the notebook stays short
  matching: {ks: [8], weights: [0.0, 0.5, 1.0], pieces: [4], strengths: [1.0], oracle_ks: [4, 16]}
  # notebook 42's gaps placed more sparsely than the evaluation's (the paper profile: the evaluation's)
  stride_scale: 48.0
# claims (notebook 43): each sweep of the paper profile's, one or two settings, seconds each
claims:
  model: vae
  base: {epochs: 1, batch_size: 64, lr: 1.0e-3}
  sweeps:
    lr: [1.0e-4]
    norm: [all]
    data: [walk-mix-cmu]
  data:
    walk-mix-cmu: {dataset: walk-mix, dataset_args: {sources: [cmu]}, epochs: 2}
  vqvae: {codes: 16}  # c24: the VQ-VAE on the base recipe
  gaps: [8, 16]
  stride_scale: 64.0
  regularity_gap: 8
  group_stride: 160  # Table 23's gaps every 160 frames (the paper profile: end to end)
