import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import nbformat
import pandas as pd
import pytest

from humangen import paths
from humangen.pipeline import profiles, runner
from humangen.pipeline.artifacts import Outputs
from humangen.pipeline.registry import RegistryError
from humangen.pipeline.store import clean


def _figure():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    return fig


def test_manifest_tables_figures_and_check(tmp_path):
    data = Outputs(tmp_path / "r", "00_data")
    data.save_figure(_figure(), "fig02_walking_snippet", step_s=0.0667, trial="02_01")
    Outputs(data.dir, "30_inpainting").save_table(pd.DataFrame({"step": [1, 2], "linear loss": [0.5, 0.25]}),
                                                  "inpaint_table", model="ae_large", trial="08_01")
    m = json.loads((data.dir / "manifest.json").read_text())
    assert m["fig02_walking_snippet"]["notebook"] == "00_data"
    assert m["fig02_walking_snippet"]["caption"] == "Figure 2: ten frames (every 8th, 0.067 s apart) of training " \
                                                    "trial 02_01."
    assert m["table1a_inpaint_ae_large"]["caption"].startswith("Table 1a: in-painting test trial 08_01 with ae_large")
    assert (data.dir / "tables" / "table1a_inpaint_ae_large.md").read_text().startswith("| step | linear loss |")
    problems = runner.check(data.dir, profiles.resolve("smoke"))
    assert any("fig03_diagram_vae" in p for p in problems)
    assert not any("fig02_walking_snippet" in p for p in problems)
    assert any("book/index.html" in p for p in problems)  # the book (tests/test_book.py) is built after the steps


def test_only_registered_artifacts_of_the_notebook_and_full_captions(tmp_path):
    out = Outputs(tmp_path, "00_data")
    with pytest.raises(RegistryError, match="register it"):
        out.path("fig99_unregistered")
    with pytest.raises(RegistryError, match="written by 10_train"):
        out.path("loss", model="vae")
    with pytest.raises(RegistryError, match="needs the value 'trial'"):
        out.artifact("fig02_walking_snippet").full_caption(step_s=1.0)


def test_clean_strips_images_stderr_timings_and_machine_paths():
    nb = nbformat.v4.new_notebook()
    c = nbformat.v4.new_code_cell(f'out_dir = "{paths.ROOT}/reports"')
    c.metadata["execution"] = {"t": 1}
    c.outputs = [nbformat.v4.new_output("stream", name="stderr", text="/root/x.py: warning"),
                 nbformat.v4.new_output("stream", name="stdout", text=f"wrote {paths.ROOT}/reports/x.png\n"),
                 nbformat.v4.new_output("display_data", data={"image/png": "AAAA",
                                                              "text/plain": "<IPython.core.display.Image object>"}),
                 nbformat.v4.new_output("execute_result", data={"text/plain": "42"}, execution_count=1),
                 nbformat.v4.new_output("execute_result", data={
                     "text/html": "<table></table>",
                     "text/plain": "<pandas.io.formats.style.Styler at 0x7fc6aa3fb350>"},
                     execution_count=2)]
    injected = nbformat.v4.new_code_cell('profile = "paper"')
    injected.metadata["tags"] = ["injected-parameters"]
    nb.cells = [c, injected]
    clean(nb)
    # a run's random parts are gone: the Styler's address (its HTML stays), papermill's random cell id
    assert nb.cells[0].outputs[-1].data == {"text/html": "<table></table>"}
    assert nb.cells[1].id == "injected-parameters"
    nb.cells[0].outputs.pop()
    assert [o.output_type for o in nb.cells[0].outputs] == ["stream", "execute_result"]
    assert nb.cells[0].outputs[0].text == "wrote reports/x.png\n"
    assert nb.cells[0].source == 'out_dir = "reports"'
    assert "execution" not in nb.cells[0].metadata


def test_stored_notebooks_are_clean():
    for f in sorted(paths.NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        nb = nbformat.read(f, as_version=4)
        for c in nb.cells:
            assert "execution" not in c.metadata and "papermill" not in c.metadata, f.name
            for o in c.get("outputs", []):
                assert not (o.output_type == "stream" and o.name == "stderr"), f.name
                assert "image/png" not in o.get("data", {}), f.name


def test_committed_reports_hold_every_artefact_of_the_paper_profile():
    """What `make report` checks after a run, on the committed reports/: every registered file (tables with their
    .md), no empty one, and the book."""
    assert runner.check(paths.REPORTS, profiles.resolve("paper")) == []


def test_executed_copies_keep_their_figures():
    nb = nbformat.v4.new_notebook()
    c = nbformat.v4.new_code_cell("display(Image(png))")
    c.outputs = [nbformat.v4.new_output("display_data", data={"image/png": "AAAA",
                                                              "text/plain": "<IPython.core.display.Image object>"})]
    nb.cells = [c]
    clean(nb, keep_images=True)
    assert nb.cells[0].outputs[0].data == {"image/png": "AAAA", "text/plain": "<IPython.core.display.Image object>"}


def test_the_committed_executed_notebooks_show_their_figures():
    """reports/notebooks/ opens in JupyterLab with every figure: each notebook that displays an image file has the
    image in its outputs."""
    for f in sorted((paths.REPORTS / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(f, as_version=4)
        shows = [c for c in nb.cells if c.cell_type == "code" and "Image(" in c.source]
        images = sum("image/png" in o.get("data", {}) or "image/gif" in o.get("data", {})
                     for c in shows for o in c.get("outputs", []))
        assert not shows or images >= len(shows), f"{f.name}: {len(shows)} cells show a figure, {images} images kept"
