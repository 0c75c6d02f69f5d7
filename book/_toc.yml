# The chapters; the build adds each chapter's executed notebooks as its sections.
format: jb-book
root: index
chapters:
  - file: data
  - file: models
  - file: metrics
  - file: protocol2020
  - file: evaluation
  - file: inbetweener
  - file: walkmix
  - file: claims
  - file: reproduces
  - file: reproducing
