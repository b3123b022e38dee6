"""The paper's misprints: where, what is printed, what is meant and used here, and the test
that shows the correction (tests/unit/). The derivations: docs/physics.md section 7, whose
table is this one (``markdown_table``; a test keeps the two equal)."""

from __future__ import annotations

from typing import NamedTuple, Tuple


class Misprint(NamedTuple):
    number: int
    where: str
    printed: str
    meant: str
    test: str


MISPRINTS: Tuple[Misprint, ...] = (
    Misprint(1, "Eq. 47, 53", "−532.727 Ẋ; no x damping",
             "−532.727 X; a1 = 4K_iac K_bc/m = 0.0992", "test_linear_model.py"),
    Misprint(2, "Eq. 48, 54", "y damping −2K_ias K_bs/m = −0.050",
             "+(4K_iac K_bc + 2K_ias K_bs)/m = +0.1488", "test_linear_model.py"),
    Misprint(3, "Eq. 56, 57", "roll/pitch damping 0.490", "0.5199", "test_linear_model.py"),
    Misprint(4, "Eq. 50/56/62 and 51/57/63", "φ in both", "ψ (roll) in Eq. 50, 56, 62",
             "test_errata.py::test_erratum4_*"),
    Misprint(5, "Eq. 58", "0.0399, −457.672, 11.625",
             "0.0360, −412.997, 10.490 (Izz = 4.61e-4)", "test_linear_model.py"),
    Misprint(6, "Eq. 51", "δi_B − δi_B′ + δi_C + δi_C′", "δi_B − δi_B′ + δi_D − δi_D′",
             "test_errata.py::test_erratum6_*"),
    Misprint(7, "Eq. 68–71", "i_θ", "the pitch effort", "test_allocation.py"),
    Misprint(8, "Eq. 49; Eq. 25–34", "δi_C; angles without rate", "δi_G; angle rates",
             "test_errata.py::test_erratum8_*"),
    Misprint(9, "Eq. 4", "(l + 2z) before the second logarithm", "(l − 2z)",
             "test_magnetics.py"),
    Misprint(10, "Eq. 14", "row 1 (cθcφ, cθsφsψ, −sθcφ)", "Craig's Z-Y-X row 1",
             "test_kinematics.py"),
    Misprint(11, "Table 3; Fig. 8", "K_i* in N/m; m_z in A/m", "N/A; A m²",
             "test_errata.py::test_erratum11_*"),
    Misprint(12, "Table 3, Table 2, text", "K_bc = K_bs = 0.044; i0 = 0.9 A; N = 1000",
             "0.027; 0.765–0.768 A; 960", "test_magnetics.py"),
)


def markdown_table() -> str:
    """The misprints as a Markdown table (docs/physics.md section 7, the report)."""
    rows = ["| # | where | printed | meant / used here | test |", "|---|---|---|---|---|"]
    rows += [f"| {m.number} | {m.where} | {m.printed} | {m.meant} | `{m.test}` |"
             for m in MISPRINTS]
    return "\n".join(rows)
