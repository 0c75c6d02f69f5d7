# A few minutes in all: the same pipeline with short training.
name: quick
dataset: cmu-walk
dataset_args: {}
seed: 0
# the evaluation notebooks' cores: 0, every core, alone (so their numbers do not depend on the schedule)
notebook_cores: 0
# the headline in-betweeners trained again with these seeds (the paper profile says why it has one)
seeds: [1]
models:
  ae_large: {epochs: 40, batch_size: 128, lr: 1.0e-4}
  ae_small: {epochs: 8, batch_size: 8, lr: 1.0e-4}
  vae: {epochs: 8, batch_size: 8, lr: 1.0e-4}
steps: [1, 2, 4, 8, 16, 32, 64, 128]
out_dir: build/quick
models_dir: build/models/quick
# the model store (humangen/pipeline/modelstore.py); the paper profile's is committed, this one is not
store: build/store/quick
gif_seconds: 2.0
evaluation: {stride_scale: 2.0, n_boot: 500}
inbetween: {steps: 600, batch_size: 32, lr: 1.0e-3, max_gap: 128, context: 10, threads: 1, val_subjects: ["06"]}
mix:
  dataset: walk-mix
  dataset_args: {}
  gaps_s: [0.1, 0.25, 0.5, 1.0, 2.0, 4.0]
  inbetween: {steps: 600, batch_size: 32, lr: 1.0e-3, max_gap: 120, context: 10, threads: 1,
              val_subjects: ["06", "bandai-happy"]}
  # ablations (Table 16): each this recipe with the entries given replaced, trained and scored the same way.
  # cmu: walk-mix's CMU trials alone, on the same body at the same rate (validation: CMU's 06)
  # small: a smaller network than ARCH (humangen.training.inbetween; notebook 42 lists both parameter counts)
  ablations:
    cmu: {dataset_args: {sources: ["cmu"]}, val_subjects: ["06"]}
    small: {arch: {d_model: 64, n_layers: 2, d_ff: 128}}
# claims (notebook 43): the paper profile's sweeps, shortened
claims:
  model: vae
  base: {epochs: 3, batch_size: 8, lr: 1.0e-4}
  sweeps:
    lr: [1.0e-3]
    batch_size: [128]
    norm: [all, none]
    data: [walk-mix-cmu, walk-mix]
  data:
    walk-mix: {dataset: walk-mix, dataset_args: {}}
    walk-mix-cmu: {dataset: walk-mix, dataset_args: {sources: [cmu]}, epochs: 12}
  vqvae: {codes: 128}
  gaps: [8, 16, 32]
  stride_scale: 8.0
  regularity_gap: 16
