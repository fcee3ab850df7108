"""The SVG plot of an FRF output: its quantity and unit, a title naming the output, a legend that fits and a
log frequency axis where the band spans a decade."""
import xml.etree.ElementTree as ET

import numpy as np

from freefree.frf.results import plot_svg, response_label

SVG = "{http://www.w3.org/2000/svg}"


def _texts(svg):
    root = ET.fromstring(svg)
    return root, [(t.text, float(t.get("x")), float(t.get("y"))) for t in root.iter(f"{SVG}text")]


def test_an_interface_force_is_labelled_a_force_with_its_unit_per_unit_excitation():
    assert response_label("acceleration+displacement", "N/N") == "|force| [N/N]"
    assert response_label("acceleration+displacement") == "|force| [N/N]"
    assert response_label("acceleration") == "|acceleration| [(m/s^2)/N]"
    assert response_label("displacement", "mm/N") == "|displacement| [mm/N]"


def test_a_wide_band_gets_a_log_axis_a_narrow_one_a_linear_axis_and_the_legend_fits():
    f = np.linspace(1.0, 54.0, 400)
    names = ["K, no control", "all: K+Kg_dead+Kg_follower+Kcor (a long case name that would clip)", "K+Kg_dead"]
    series = [(n, f, 1.0 / np.abs(20.0 + k - f + 0.5j)) for k, n in enumerate(names)]
    svg = plot_svg("payload_iface_Fx", series, unit="N/N", quantity="acceleration+displacement")
    root, texts = _texts(svg)
    width, height = float(root.get("width")), float(root.get("height"))
    labels = [t for t, _, _ in texts]
    assert "payload_iface_Fx: |force| [N/N] per unit excitation" in labels and "|force| [N/N]" in labels
    assert "frequency [Hz] (log)" in labels and "10" in labels and "50" in labels
    for name in names:                                    # each legend row inside the picture, below the plot
        (x, y), = [(x, y) for t, x, y in texts if t == name]
        assert x + 6.5 * len(name) <= width
        assert y < height
    plot = [r for r in root.iter(f"{SVG}rect") if r.get("fill") == "none"][0]
    assert all(y > float(plot.get("y")) + float(plot.get("height")) for t, _, y in texts if t in names)
    narrow = plot_svg("tip", [("a", np.linspace(30.0, 54.0, 50), np.ones(50))], quantity="acceleration")
    assert "frequency [Hz]" in [t for t, _, _ in _texts(narrow)[1]]
