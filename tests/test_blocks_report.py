"""The block Bode matrix and the report's block section."""

import warnings

import matplotlib
import pytest

matplotlib.use("Agg")

import frfdecouple as fd  # noqa: E402
from frfdecouple.examples import planted_block_system  # noqa: E402


@pytest.fixture(scope="module")
def dec():
    p = planted_block_system(4, blocks=(2, 1, 1), n_freq=60, noise=1e-4, seed=4)
    return fd.decouple_blocks(p.frf, (2, 1, 1))


@pytest.mark.slow
def test_plot_frames_every_block_and_shades_its_panels(dec):
    import matplotlib.pyplot as plt

    plot = fd.plot_block_bode(dec, phase=True)
    assert plot.axes.shape == (8, 4)
    assert len(plot.figure.patches) == 3
    inside = plot.axes[0, 1].get_facecolor()  # (c1, c2) lies in the first block
    outside = plot.axes[0, 2].get_facecolor()  # (c1, c3) does not
    assert inside != outside
    assert "blocks (2, 1, 1)" in plot.figure.texts[0].get_text()
    plt.close(plot.figure)
    with pytest.raises(TypeError, match="must be a BlockDecoupling"):
        fd.plot_block_bode(dec.frf)


@pytest.mark.slow
def test_report_has_a_block_section(dec, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        comp = fd.compare(dec.frf, methods=("none",))
    page = fd.write_report(comp, tmp_path / "r.html", blocks=dec).read_text(encoding="utf-8")
    assert '<h2 id="blocks">Block decoupling</h2>' in page
    assert "off-block energy ratio" in page
    assert 'alt="Bode matrix of the block decoupling" src="data:image/png;base64,' in page
