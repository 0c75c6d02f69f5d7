"""The report pipeline, above every other module (nothing below imports it):

registry     every figure, table and file of the report: key, number, section, caption, notebook
artifacts    writing a notebook's registered artefacts into an output folder and its manifest
profiles     notebooks/profiles/*.yaml, the one source of every number, and a notebook's overrides
models       the model cache: pose models and the in-betweener keyed by dataset content and hyperparameters
figures      the report's figures: viz drawing composed with data, models and captions
tables       the report's tables that are not a library result as they stand
methods      the fill methods the evaluation notebooks compare
notebook     `setup`, the one call a notebook starts with, and the Run it returns
schedule     the steps of a run, their costs and the longest-first schedule on a few cores
step         one step (a training or a notebook) in a process of its own
runner       the command line: plan, run the steps, timings.txt, the book, --check
numbers      the book's named numbers, each read from one CSV cell of the run (numbers.json)
book         the Jupyter Book of a run (book/ filled from the registry, manifest and numbers) into <out>/book/
store        notebooks stored clean (executed copies, and the source notebooks with smoke outputs)
"""


from .notebook import Run, setup

__all__ = ["Run", "setup"]
