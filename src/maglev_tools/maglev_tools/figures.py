"""The paper's figures as PNGs (``maglev reproduce --figures DIR``), drawn from the data of
``maglev_experiments.design_study.design_study_json()`` and nothing else: every curve and mark
is a number of that dict (docs/design-study.md). matplotlib with the Agg backend, as
``maglev_tools.plot``.

``write_figures(dirpath, data)`` writes one PNG per figure whose data is present and returns
their paths: fig08, fig09a, fig09b, fig10a, fig10b, fig11, fig13, fig15 (the last two only when
``data`` has the experiments), force_per_mass and tables.
"""

from __future__ import annotations

import pathlib
from typing import Any, Callable, Dict, List

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
LAW_LABEL = {"ipd": "I-PD (the paper's)", "lqg": "model-based (lqg)"}
MODEL_STYLE = {"": ("-", "coaxial (accurate)"), "_layered": ("--", "layered dipole (paper)")}


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _fig8(plt, d: Dict[str, Any]):
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    D0, d0 = d["paper_outer_d_mm"], d["paper_inner_d_mm"]
    for key, style, label in (("dipole", "-", f"ideal dipole m_z = {d['moment_am2']} A m², Eq. 4"),
                              ("coaxial", "--", f"coaxial, Table 1 magnet Ø{d['magnet_d_mm']:g}"
                                                f" x {d['magnet_length_mm']:g} mm")):
        ax[0].plot(d["outer_d_mm"], d[f"force_vs_outer_{key}_n"], style, label=label)
        ax[1].plot(d["inner_d_mm"], d[f"force_vs_inner_{key}_n"], style, label=label)
        ax[0].plot([D0], [d[f"force_at_paper_point_{key}_n"]], "ko")
        ax[1].plot([d0], [d[f"force_at_paper_point_{key}_n"]], "ko")
    ax[0].set_xlabel(f"outer diameter D [mm] (d = {d0:g} mm)")
    ax[1].set_xlabel(f"inner diameter d [mm] (D = {D0:g} mm)")
    for a in ax[:2]:
        a.set_ylabel("axial force F_z [N] (toward the coil)")
        a.legend(fontsize=8)
    ax[0].set_title(f"N = {d['turns']}, i = {d['current_a']:g} A, l = {d['length_mm']:g} mm, "
                    f"z = {d['offset_mm']:g} mm", fontsize=9)
    ax[1].set_title(f"paper's point D = {D0:g}, d = {d0:g} mm (dots)", fontsize=9)
    sv = d["sensitivity_vs_offset"]
    ax[2].semilogy(sv["offset_mm"], sv["ratio"], "-", label="dipole, l held")
    ax[2].axhline(1.0, color="k", lw=0.8)
    ax[2].plot([d["offset_mm"]], [d["sensitivity_D_over_d"]], "ro",
               label=f"z = {d['offset_mm']:g} mm: {d['sensitivity_D_over_d']:.2f}")
    ax[2].set_xlabel("offset z [mm]")
    ax[2].set_ylabel("|dlnF/dlnD| / |dlnF/dlnd|")
    ax[2].set_title("D the more sensitive factor where > 1", fontsize=9)
    ax[2].legend(fontsize=8)
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle("Fig. 8: effect of the solenoid's outer and inner diameters on the axial force")
    return fig


def _axial_lengths(plt, d: Dict[str, Any], title: str):
    fig, ax = plt.subplots(figsize=(8, 5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, lm in enumerate(d["l_m_mm"]):
        c = colours[j % len(colours)]
        lw = 2.2 if lm == d["chosen_l_m_mm"] else 1.0
        for key, (style, model) in MODEL_STYLE.items():
            label = (f"l_m = {lm:g} mm, {model}" if key == "" else
                     (f"{model} (dashed)" if j == 0 else None))
            ax.plot(d["distance_mm"], d[f"force_n{key}"][j], style, color=c, lw=lw, label=label)
        ax.plot([d["peak_at_mm"][j]], [d["peak_force_n"][j]], "v", color=c)
    ax.axvline(abs(d["z0_mm"]), color="k", ls=":", label=f"z0 = {d['z0_mm']:g} mm (the paper's)")
    ax.set_xlabel("distance of the magnet centre from the coil centre |z| [mm]")
    ax.set_ylabel("axial force at 1 A [N] (toward the coil centre)")
    co = d["coil"]
    ax.set_title(f"coil D = {co['outer_d_mm']:g}, d = {co['inner_d_mm']:g}, "
                 f"l = {co['length_mm']:g} mm, N = {co['turns']}; magnet Ø{d['magnet_d_mm']:g} mm;"
                 f" bold: chosen l_m = {d['chosen_l_m_mm']:g} mm; v: peaks", fontsize=9)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    return fig


def _axial_currents(plt, d: Dict[str, Any], title: str):
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [3, 2]})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, i in enumerate(d["current_a"]):
        c = colours[j % len(colours)]
        for key, (style, model) in MODEL_STYLE.items():
            ax[0].plot(d["distance_mm"], d[f"force_n{key}"][j], style, color=c,
                       label=f"i = {i:g} A, {model}")
    ax[0].axvline(abs(d["z0_mm"]), color="k", ls=":", label=f"z0 = {d['z0_mm']:g} mm")
    ax[0].set_xlabel("distance of the magnet centre from the coil centre |z| [mm]")
    ax[0].set_ylabel("axial force [N] (toward the coil centre)")
    ax[0].set_title(f"magnet Ø{d['magnet_d_mm']:g} x {d['l_m_mm']:g} mm", fontsize=9)
    ax[0].legend(fontsize=7, ncol=2)
    for key, (style, model) in MODEL_STYLE.items():
        ax[1].plot([0.0] + list(d["current_a"]), [0.0] + list(d[f"force_at_z0_n{key}"]),
                   "o" + style, label=model)
    ax[1].set_xlabel("current [A]")
    ax[1].set_ylabel(f"axial force at z0 = {d['z0_mm']:g} mm [N]")
    ax[1].legend(fontsize=8)
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle(title)
    return fig


def _fig11(plt, d: Dict[str, Any]):
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.8))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, i in enumerate(d["current_a"]):
        c = colours[j % len(colours)]
        ax[0].plot(d["offset_mm"], d["radial_force_n"][j], "o-", color=c, ms=3,
                   label=f"i = {i:g} A, 3-D off-axis")
        ax[0].plot(d["offset_mm"], d["near_axis_radial_force_n"][j], "--", color=c, lw=0.8,
                   label=f"i = {i:g} A, near-axis -(f'/2) r")
    ax[0].set_xlabel("radial offset r [mm]")
    ax[0].set_ylabel("radial force [N] (positive outward)")
    co, mg = d["coil"], d["magnet"]
    ax[0].set_title(f"z0 = {d['z0_mm']:g} mm; coil {co['outer_d_mm']:g}/{co['inner_d_mm']:g}/"
                    f"{co['length_mm']:g} mm, N = {co['turns']}; magnet Ø{mg['d_mm']:g} x "
                    f"{mg['length_mm']:g} mm, Br {mg['remanence_t']:g} T", fontsize=9)
    ax[0].legend(fontsize=7, ncol=2)
    err = [100.0 * e for e in d["near_axis_relative_error"]]
    ax[1].plot(d["offset_mm"], err, "o-", ms=3, label="|near-axis - 3-D| / 3-D")
    ax[1].axhline(100.0 * d["near_axis_tolerance"], color="k", ls=":",
                  label=f"{100 * d['near_axis_tolerance']:g} %")
    ax[1].axvline(d["near_axis_valid_to_mm"], color="r", ls="--",
                  label=f"holds to {d['near_axis_valid_to_mm']:.2f} mm")
    ax[1].set_xlabel("radial offset r [mm] (the magnet touches the bore at "
                     f"{d['bore_contact_offset_mm']:g} mm)")
    ax[1].set_ylabel("relative error of the near-axis expansion [%]")
    ax[1].set_title(f"Earnshaw: k_r / k_z = {d['earnshaw_ratio']:.4f} (3-D)", fontsize=9)
    ax[1].legend(fontsize=8)
    for a in ax:
        a.grid(True, lw=0.3)
    fig.suptitle("Fig. 11: radial force on the levitating magnet at z0 = -15 mm")
    return fig


def _fig13(plt, d: Dict[str, Any]):
    import math
    axes = list(d["axes"])
    fig, ax = plt.subplots(len(axes), 1, figsize=(10, 3 * len(axes)), sharex=True)
    f_paper = d["paper_measured_hz"]
    for a, axis in zip(ax, axes):
        row = d["axes"][axis]
        for key, (style, model) in MODEL_STYLE.items():
            a.plot(row["t_s"], row[f"value{key}"], style,
                   label=f"{model}: {row[f'freq_hz{key}']:.2f} Hz, "
                         f"zeta {row[f'damping_ratio{key}']:.3f}")
        if axis == "z":
            a0 = row["value"][0]
            a.plot(row["t_s"], [a0 * math.cos(2 * math.pi * f_paper * t) for t in row["t_s"]],
                   ":", color="k", lw=0.8, label=f"paper, measured {f_paper:.2f} Hz")
        ref = d["paper"].get(axis, {})
        if "theory_hz" in ref:
            a.set_title(f"{axis}: paper theory {ref['theory_hz']} Hz / zeta {ref['theory_zeta']},"
                        f" measured zeta {ref['measured_zeta']}", fontsize=9)
        a.set_ylabel(f"{axis} [{row['unit']}]")
        a.grid(True, lw=0.3)
        a.legend(fontsize=8, loc="upper right")
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("Fig. 13: free oscillation of the nonlinear plant (voltage drive, trim held)")
    fig.tight_layout()
    return fig


def _fig15(plt, d: Dict[str, Any]):
    fig, ax = plt.subplots(6, 2, figsize=(13, 15), gridspec_kw={"width_ratios": [3, 2]})
    laws = d["laws"]
    for k, axis in enumerate(AXES):
        row = d["axes"][axis]
        left, right = ax[k]
        for law in laws:
            s = row[law]
            left.plot(s["t_ms"], s["value"], lw=1.0,
                      label=f"{LAW_LABEL.get(law, law)}: settles {s['settling_ms']:.0f} ms")
            err = [v - s["step"] for v in s["value"]]
            sel = [j for j, t in enumerate(s["t_ms"]) if t >= 100.0]
            right.plot([s["t_ms"][j] for j in sel], [err[j] for j in sel], lw=0.6,
                       label=f"{LAW_LABEL.get(law, law)}: 3 sigma {s['precision_true']:.2f}")
        step = row[laws[0]]["step"]
        left.axvline(d["paper_settling_ms"], color="k", ls=":", label="paper: ~100 ms")
        left.axhspan(0.98 * step, 1.02 * step, color="0.85", zorder=0)
        left.set_ylabel(f"{axis} [{row['unit']}]")
        left.legend(fontsize=7, loc="lower right")
        if row["unit"] == "um":
            p = d["paper_precision_um"]
            right.axhspan(-p, p, color="0.85", zorder=0, label=f"paper: +-{p:g} um")
        right.set_ylabel(f"error [{row['unit']}]")
        right.legend(fontsize=7, loc="upper right")
        for a in (left, right):
            a.grid(True, lw=0.3)
    ax[-1][0].set_xlabel("time from the set-point step [ms]")
    ax[-1][1].set_xlabel("time from the set-point step [ms] (the hold)")
    fig.suptitle("Fig. 15: step responses of the six axes (offline closed loop, 1 kHz, noise on)")
    fig.tight_layout()
    return fig


def _force_per_mass(plt, data: Dict[str, Any]):
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.6))
    for key, name in (("fig9a", "centering Ø4 mm"), ("fig10a", "levitating Ø10 mm")):
        e, d = data[key]["efficiency"], data[key]
        line, = ax[0].plot(e["l_m_mm"], e["force_per_mass_n_per_kg"], "-",
                           label=f"{name}, nominal placement")
        ax[0].plot(d["l_m_mm"], d["force_per_mass_n_per_kg"], "o--", color=line.get_color(),
                   ms=3, label=f"{name}, peak force")
        ax[0].axvline(d["chosen_l_m_mm"], color=line.get_color(), ls=":")
        ax[1].plot(e["l_m_mm"], e["elasticity"], "-", color=line.get_color(), label=name)
        ax[1].axvline(d["chosen_l_m_mm"], color=line.get_color(), ls=":",
                      label=f"paper's choice {d['chosen_l_m_mm']:g} mm")
        if e["knee_l_m_mm"] is not None:
            ax[1].plot([e["knee_l_m_mm"]], [e["knee_elasticity"]], "o", color=line.get_color())
    ax[0].set_ylabel("force per magnet mass at 1 A [N/kg]")
    ax[1].axhline(data["fig9a"]["efficiency"]["knee_elasticity"], color="k", lw=0.8)
    ax[1].set_ylabel("d ln F / d ln l_m (1: force in proportion to mass)")
    e = data["fig10a"]["efficiency"]
    ax[2].plot(e["l_m_mm"], e["hover_current_a"], "-", label="hover current per coil")
    ax[2].plot([e["least_hover_current_l_m_mm"]], [e["least_hover_current_a"]], "o",
               label=f"least: {e['least_hover_current_a']:.3f} A at "
                     f"{e['least_hover_current_l_m_mm']:g} mm")
    ax[2].axvline(data["fig10a"]["chosen_l_m_mm"], color="k", ls=":", label="paper's 10 mm")
    ax[2].set_ylabel("hover current [A] (the body's mass with the magnets')")
    for a in ax:
        a.set_xlabel("magnet length l_m [mm]")
        a.grid(True, lw=0.3)
        a.legend(fontsize=7)
    fig.suptitle("Force per magnet mass (coaxial model): the paper's criterion for l_m")
    return fig


def _tables(plt, data: Dict[str, Any]):
    fig, ax = plt.subplots(figsize=(8, 5))
    alpha = data["tables"]["constants"]["alpha_per_k"]
    temps = [20.0 + 2.0 * k for k in range(61)]
    for key, name in (("table1", "Table 1 (centering)"), ("table2", "Table 2 (levitating)")):
        t = data[key]
        line, = ax.plot(temps, [t["resistance_ohm"] * (1 + alpha * (x - 20.0)) for x in temps],
                        label=f"{name}: {t['turns']} turns, {t['wire_d_mm']:g} mm copper")
        ax.axhline(t["paper_ohm"], color=line.get_color(), ls=":",
                   label=f"printed {t['paper_ohm']:g} Ohm: matches at "
                         f"{t['matching_copper_temperature_c']:.0f} C or "
                         f"{t['matching_bare_wire_d_mm']:.3f} mm bare")
        ax.plot([t["matching_copper_temperature_c"]], [t["paper_ohm"]], "o",
                color=line.get_color())
    ax.set_xlabel("copper temperature [C]")
    ax.set_ylabel("coil resistance [Ohm]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Tables 1-2: coil resistance from the turns, the wire and the mean turn")
    return fig


def _figures() -> List[tuple]:
    """(file name, the data keys it needs, drawer(plt, data))."""
    return [
        ("fig08.png", ("fig8",), lambda plt, d: _fig8(plt, d["fig8"])),
        ("fig09a.png", ("fig9a",), lambda plt, d: _axial_lengths(
            plt, d["fig9a"], "Fig. 9(a): axial force on the centering magnet, lengths at 1 A")),
        ("fig09b.png", ("fig9b",), lambda plt, d: _axial_currents(
            plt, d["fig9b"], "Fig. 9(b): axial force on the centering magnet, currents")),
        ("fig10a.png", ("fig10a",), lambda plt, d: _axial_lengths(
            plt, d["fig10a"], "Fig. 10(a): axial force on the levitating magnet, lengths at 1 A")),
        ("fig10b.png", ("fig10b",), lambda plt, d: _axial_currents(
            plt, d["fig10b"], "Fig. 10(b): axial force on the levitating magnet, currents")),
        ("fig11.png", ("fig11",), lambda plt, d: _fig11(plt, d["fig11"])),
        ("fig13.png", ("fig13",), lambda plt, d: _fig13(plt, d["fig13"])),
        ("fig15.png", ("fig15",), lambda plt, d: _fig15(plt, d["fig15"])),
        ("force_per_mass.png", ("fig9a", "fig10a"), _force_per_mass),
        ("tables.png", ("table1", "table2", "tables"), _tables),
    ]


def write_figures(dirpath, data: Dict[str, Any], dpi: int = 90) -> List[pathlib.Path]:
    """Write every figure whose data ``data`` (``design_study_json()``) holds as a PNG into
    ``dirpath`` (created if missing); returns the paths written, in figure order."""
    plt = _pyplot()
    out_dir = pathlib.Path(dirpath)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: List[pathlib.Path] = []
    for name, keys, draw in _figures():
        if not all(k in data for k in keys):
            continue
        fig = draw(plt, data)
        try:
            path = out_dir / name
            fig.savefig(path, dpi=dpi)
            written.append(path)
        finally:
            plt.close(fig)
    return written


#: The drawers, for a caller that wants one figure's matplotlib Figure.
DRAWERS: Dict[str, Callable] = {name: draw for name, _, draw in _figures()}


def design_tradeoff(path, result: Dict[str, Any], dpi: int = 90) -> None:
    """The trade-off of ``maglev design`` as a PNG: F/A and F/m against the hover power (log
    axes), the non-dominated candidates numbered as in the table, the paper's design a star."""
    plt = _pyplot()

    pareto, paper = result["pareto"], result["paper"]
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8))
    for a, key, label in ((ax[0], "force_per_amp_n_per_a", "force per ampere F/A [N/A]"),
                          (ax[1], "force_per_magnet_mass_n_per_kg_a",
                           "force per magnet mass F/m [N/(kg A)]")):
        p = [c["hover_power_w"] for c in pareto]
        a.scatter(p, [c[key] for c in pareto], c=[c["magnet_length_mm"] for c in pareto],
                  cmap="viridis", zorder=3, label="non-dominated (colour: l_m)")
        for i, c in enumerate(pareto):
            a.annotate(str(i), (c["hover_power_w"], c[key]), fontsize=7,
                       xytext=(3, 3), textcoords="offset points")
        a.plot([paper["hover_power_w"]], [paper[key]], "r*", ms=14, zorder=4,
               label="the paper's design (Table 2)")
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("hover power P of the four coils [W]")
        a.set_ylabel(label)
        a.grid(True, which="both", lw=0.3)
        a.legend(fontsize=8)
    req = result["request"]
    fig.suptitle(f"maglev design: {req['mass_kg']:.4g} kg + magnets, z0 = {req['offset_mm']:g} "
                 f"mm, clearance {req['clearance_mm']:g} mm, {req['current_limit_a']:g} A"
                 + (f", {req['voltage_limit_v']:g} V" if req.get("voltage_limit_v") else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
