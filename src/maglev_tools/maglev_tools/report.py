"""``maglev reproduce --report DIR``: one Markdown page (``README.md`` in DIR) holding every table
and figure of ``maglev reproduce`` beside the paper's numbers, and the paper's misprints, with
the figures' PNGs beside it (maglev_tools.figures)."""

from __future__ import annotations

import pathlib
from typing import Any, Dict

from maglev_experiments import beyond_paper, design_study, misprints, paper
from maglev_tools import figures

#: Each figure's caption, by file stem (the PNGs ``figures.write_figures`` draws).
CAPTIONS = {
    "fig08": "Fig. 8: axial force against the solenoid's outer and inner diameters",
    "fig09a": "Fig. 9(a): the centering magnet's force along the axis for l_m = 2 … 10 mm",
    "fig09b": "Fig. 9(b): the chosen centering magnet at several currents",
    "fig10a": "Fig. 10(a): the levitating magnet's force along the axis for l_m = 4 … 12 mm",
    "fig10b": "Fig. 10(b): the chosen levitating magnet at several currents",
    "fig11": "Fig. 11: radial force on the levitating magnet at z0 = −15 mm, in 3-D",
    "fig13": "Fig. 13: the free oscillation of z and of the tilts",
    "fig15": "Fig. 15: the step responses of the six axes, both control laws",
    "force_per_mass": "Force per magnet mass against the magnet's length (the paper's criterion)",
    "tables": "Tables 1 and 2: the coils' resistance from their winding against the print",
}


def write_report(directory, doc: Dict[str, Any]) -> pathlib.Path:
    """Write the page (``README.md``) and the figures' PNGs into ``directory`` from ``doc`` (the JSON of
    ``maglev reproduce``, with ``beyond_paper`` and ``design_study``); the page's path."""
    out = pathlib.Path(directory)
    pngs = figures.write_figures(out, doc["design_study"])
    text = ["# The paper reproduced", "",
            "Choi, Park, Kim & Kwak (KAIST, 1995): a magnetically levitated 6-DOF "
            "micro-positioner, recomputed by `maglev reproduce` from the project's models.", "",
            "## Table 3, Eq. 53–58, Fig. 13, Fig. 15", "", "```",
            paper.format_table(doc), "```", "",
            "## Beyond the paper: the model-based law", "", "```",
            beyond_paper.format_table(doc["beyond_paper"]), "```", "",
            "## The design study (Section 3)", "", "```",
            design_study.format_table(doc["design_study"]).strip("\n"), "```", "",
            "## Figures", ""]
    for png in pngs:
        text += [f"### {CAPTIONS.get(png.stem, png.stem)}", "", f"![{png.stem}]({png.name})", ""]
    text += ["## The paper's misprints", "",
             "Each with its derivation in the project's docs/physics.md, section 7, and a test "
             "that shows the correction.", "", misprints.markdown_table(), ""]
    page = out / "README.md"
    page.write_text("\n".join(text), encoding="utf-8")
    return page
