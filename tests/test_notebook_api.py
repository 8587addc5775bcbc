"""The notebook-friendly API: short reprs, a result that shows as its preview and saves what
the CLI writes, progress through tqdm.auto, and ``flaregen.render`` the package."""

from __future__ import annotations

import importlib
import io
import time

import numpy as np
import pytest

import flaregen as fg
from flaregen.progress import Progress, StageProgress
from flaregen.render.png import decode_png


@pytest.fixture(scope="module")
def result(doublet):
    return fg.render_scene(doublet, fg.PointLight(1.0, 1.0), width=96, wavelengths=1,
                           layers=2)


def test_reprs_are_short(doublet, double_gauss, result, tmp_path):
    rays = np.array([[1.0, 0.5, 0.01, 0.0]])
    system = fg.ghost_system(doublet, (2, 0), degree=2)
    objects = [doublet, double_gauss, result, fg.RenderSettings(), fg.PointLight(1, 2),
               fg.RenderSettings(fstop=8.0, ghosts=((10, 8),) * 30),
               fg.trace(double_gauss, rays, 550.0, ghost=(8, 2)), system,
               fg.measure_accuracy(system, samples=500), result.save(tmp_path / "r.exr"),
               fg.enumerate_ghosts(doublet)[0]]
    for obj in objects:
        assert len(repr(obj)) < 200, repr(obj)[:300]
    assert "doublet" in repr(doublet) and "96x54" in repr(result)


def test_a_result_shows_as_its_preview(result):
    png = decode_png(result._repr_png_(), "repr", 4096)
    assert png.shape == (54, 96, 3)
    np.testing.assert_array_equal(np.rint(png * 255).astype(np.uint8), result.preview())


def test_render_is_the_package_and_render_image_the_function(doublet):
    package = importlib.import_module("flaregen.render")
    assert fg.render is package and hasattr(package, "render_scene")
    assert callable(fg.render_image) and fg.render_image is package.render_image


def test_progress_is_tqdm_auto_and_short_work_shows_nothing():
    from tqdm.auto import tqdm

    stream = io.StringIO()
    with Progress(10, "render", stream=stream) as bar:  # done long before the delay
        bar.advance(10)
    assert bar._bar.shown is None and stream.getvalue() == ""
    with Progress(4, "render", stream=stream, delay=0) as bar:
        bar.advance(1)
        bar.advance(3, "last")
    assert isinstance(bar._bar.shown, tqdm)
    assert "render" in stream.getvalue() and "4/4" in stream.getvalue()
    late = io.StringIO()
    with Progress(5, "fit", stream=late, delay=0.05) as bar:
        bar.advance(2)  # before the delay: nothing shown
        assert bar._bar.shown is None
        time.sleep(0.06)
        bar.advance(1, "third")
    assert "3/5" in late.getvalue() and "third" in late.getvalue()
    stages = io.StringIO()
    with StageProgress("build", 2, stream=stages, delay=0) as bar:
        bar.stage("derive", "g2_0")
    assert "derive 1/2 g2_0" in stages.getvalue()


def test_a_notebook_shows_the_result_as_a_png_and_progress_as_tqdm(tmp_path, cache_root):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    cells = [nbformat.v4.new_code_cell(
        "import os\n"
        f"os.environ['FLAREGEN_CACHE'] = {str(cache_root)!r}\n"
        "import flaregen as fg\n"
        "result = fg.render_scene('doublet', fg.PointLight(1.0, 1.0), width=96, "
        "wavelengths=1, layers=2, progress=True)\n"
        "result")]
    book = nbformat.v4.new_notebook(cells=cells)
    nbclient.NotebookClient(book, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = book.cells[0].outputs
    shown = [o for o in outputs if o.get("output_type") == "execute_result"]
    assert shown and "image/png" in shown[0]["data"]
    assert "RenderResult(96x54" in shown[0]["data"]["text/plain"]
