"""``maglev design``: the paper's design study as a tool (``maglev_experiments.design_search``).

``add_arguments(parser)`` fills the verb's parser, ``run(args)`` runs it: exit 0 with the
trade-off (a table, or ``--json``), 1 if no design within the bounds meets the request (the
reason on stderr), 2 for a malformed request (the value and its allowed range on stderr).
The plot: ``maglev_tools.figures.design_tradeoff``."""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from typing import Any, Dict, List

from maglev_tools import units

HELP = ("search the levitating solenoid and magnet for a body's mass (the paper's design "
        "study as a tool): the trade-off of force per ampere, force per magnet mass and hover "
        "power, with the paper's design placed on it")

DESCRIPTION = """\
Search the levitating solenoid (D, d, l, the wire, N from the winding) and magnet (D_m, l_m)
of the four levitating actuators for a moving body of mass --mass without its four levitating
magnets (the search adds them as it sizes them; the other magnets are part of --mass), the
magnet at --offset from the coil centre in the bore with --clearance, the hover current within
--current-limit. Criteria (the paper's, section 3.2): maximal force per ampere F/A (coaxial
model at the offset), maximal force per magnet mass F/m (at 1 A), minimal hover power P of the
four coils (R at 20 C); the stiffness of one actuator at hover reported (k_z axial, k_r = -k_z/2
radial). Prints the non-dominated candidates and the paper's design (Table 2: D 30, d 16,
l 40 mm, N 960 of 0.5 mm wire, magnet 10 x 10 mm) on the same columns, and whether any
dominates it.

Default bounds: D 10-60 mm, d 6-40 mm, l 5-80 mm, D_m 2-40 mm and D_m <= d - 2 clearance,
l_m 2-30 mm, D - d >= 2 mm; wires 0.25 0.28 0.315 0.355 0.40 0.45 0.50 0.56 0.63 0.71 0.80 mm
(bare, metric R20); N = 0.857 (D - d)/2 l / wire^2 (Table 2's fill). The search:
scipy.optimize.differential_evolution, fixed seeds, 16 runs (least hover current, each
criterion alone, 12 Tchebycheff weights) on 2 processes, N continuous and a coarser quadrature
(6 x 6 x 6 panels x 8); the candidates re-evaluated with N rounded and the default quadrature.
Without --voltage-limit the thinnest wire always wins (P does not depend on the wire).

Lengths take a unit (m, mm, um; a bare number is metres): --offset -15mm, --clearance 3mm,
--outer-d 10mm:60mm (or 10:60mm). Exit 0: the trade-off; 1: no design within the bounds meets
the request (the reason); 2: a malformed request (the value and its allowed range)."""

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-zA-Z]*)\s*$")
_MASS = {"kg": 1.0, "g": 1e-3, "": 1.0}
_CURRENT = {"A": 1.0, "mA": 1e-3, "": 1.0}
_VOLTAGE = {"V": 1.0, "mV": 1e-3, "": 1.0}


def _quantity(text: str, scale: Dict[str, float], what: str, option: str) -> float:
    m = _QUANTITY.match(text)
    if not m or m.group(2) not in scale:
        raise ValueError(f"{option} = {text!r} is invalid: must be a {what} with a unit of "
                         f"{', '.join(u for u in scale if u)} (bare: {next(iter(scale))})")
    return float(m.group(1)) * scale[m.group(2)]


def _length(text: str, option: str) -> float:
    try:
        return units.parse(text, "length")
    except ValueError as err:
        raise ValueError(f"{option} = {text!r} is invalid: {err}") from None


def _lengths(text: str, sep: str, option: str) -> List[float]:
    """Lengths separated by ``sep``; a bare number takes the unit of the last item that has
    one ("10:60mm" is 10 mm to 60 mm)."""
    items = [t.strip() for t in text.split(sep)]
    unit = ""
    for t in reversed(items):
        m = _QUANTITY.match(t)
        if m and m.group(2):
            unit = m.group(2)
            break
    out = []
    for t in items:
        m = _QUANTITY.match(t)
        out.append(_length(t + unit if m and not m.group(2) else t, option))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The verb's options (``maglev design``) on ``parser``, its description and help layout."""
    parser.description = DESCRIPTION
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--mass", default=None, metavar="M",
                        help="the moving body's mass without its four levitating magnets, kg or "
                             "g (bare: kg); default the paper's: 0.22 kg less 4 x 5.89 g = "
                             "0.1964 kg")
    parser.add_argument("--offset", default="-15mm", metavar="Z0",
                        help="the magnet centre's axial offset from the coil centre (-15mm, the "
                             "paper's z0: below the centre, pulled up)")
    parser.add_argument("--clearance", default="3mm", metavar="C",
                        help="the magnet's radial clearance in the bore: D_m <= d - 2 C (3mm)")
    parser.add_argument("--current-limit", default="2", metavar="I",
                        help="the largest hover current of a coil, A or mA (bare: A; 2)")
    parser.add_argument("--voltage-limit", default=None, metavar="V",
                        help="optional: the coil must take the current limit from V volts "
                             "(I R <= V); makes the wire a real choice")
    parser.add_argument("--wires", default=None, metavar="LIST",
                        help="bare wire diameters, comma-separated, e.g. 0.25,0.5mm (default "
                             "0.25 ... 0.80 mm, metric R20)")
    for opt, default, what in (("--outer-d", "10mm:60mm", "the solenoid's outer diameter D"),
                               ("--inner-d", "6mm:40mm", "its inner (bore) diameter d"),
                               ("--length", "5mm:80mm", "its length l"),
                               ("--magnet-d", "2mm:40mm", "the magnet's diameter D_m"),
                               ("--magnet-length", "2mm:30mm", "the magnet's length l_m")):
        parser.add_argument(opt, default=default, metavar="LO:HI",
                            help=f"the bounds of {what} ({default})")
    parser.add_argument("--workers", type=int, default=2,
                        help="processes for the search's runs (2)")
    parser.add_argument("--json", action="store_true",
                        help="the trade-off as JSON (the same content as the table, all of it)")
    parser.add_argument("--plot", default=None, metavar="PNG",
                        help="also draw the trade-off (F/A and F/m against P) into PNG")


def request_from_args(args: argparse.Namespace):
    """The ``DesignRequest`` of the options; ValueError naming the value and the range."""
    from maglev_experiments import design_search as ds

    kw: Dict[str, Any] = {
        "offset_m": _length(args.offset, "--offset"),
        "clearance_m": _length(args.clearance, "--clearance"),
        "current_limit_a": _quantity(args.current_limit, _CURRENT, "current", "--current-limit"),
        "workers": args.workers,
    }
    if args.voltage_limit is not None:
        kw["voltage_limit_v"] = _quantity(args.voltage_limit, _VOLTAGE, "voltage",
                                          "--voltage-limit")
    if args.wires is not None:
        kw["wires_m"] = tuple(_lengths(args.wires, ",", "--wires"))
    bounds = {}
    for opt, name in (("outer_d", "outer_d_m"), ("inner_d", "inner_d_m"), ("length", "length_m"),
                      ("magnet_d", "magnet_d_m"), ("magnet_length", "magnet_length_m")):
        text = getattr(args, opt)
        lo_hi = _lengths(text, ":", f"--{opt.replace('_', '-')}")
        if len(lo_hi) != 2:
            raise ValueError(f"--{opt.replace('_', '-')} = {text!r} is invalid: must be LO:HI, "
                             f"e.g. 10mm:60mm")
        bounds[name] = tuple(lo_hi)
    kw["bounds"] = ds.Bounds(**bounds)
    if args.mass is None:
        return ds.paper_request(**kw)
    return ds.DesignRequest(mass_kg=_quantity(args.mass, _MASS, "mass", "--mass"), **kw)


def run(args: argparse.Namespace) -> int:
    """``maglev design``: 0 the trade-off printed, 1 no design meets the request, 2 malformed."""
    from maglev_experiments import design_search as ds
    from maglev_experiments.paper import plain

    try:
        request = request_from_args(args)
    except ValueError as err:
        print(f"maglev design: {err}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    try:
        result = plain(ds.search(request), significant=8)
    except ds.InfeasibleError as err:
        if args.json:
            json.dump({"error": str(err), "least_hover_current": plain(err.best, significant=8)},
                      sys.stdout, indent=2)
            sys.stdout.write("\n")
        print(f"maglev design: {err}", file=sys.stderr)
        return 1
    elapsed = time.monotonic() - t0
    if args.plot:
        from maglev_tools import figures
        figures.design_tradeoff(args.plot, result)
        print(f"plot: {args.plot}", file=sys.stderr)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(ds.format_table(result))
    print(f"(searched in {elapsed:.1f} s)", file=sys.stderr)
    return 0
