#!/usr/bin/env python
"""Regenerate the tables (and figures) of ``docs/reproductions.md`` from the reproductions.

Each case's table sits between the markers ``<!-- BEGIN reproduce:CASE -->`` and
``<!-- END reproduce:CASE -->``; this script runs the case (``zmpwalk.reproductions.run_case``,
no recording), renders its ``summary.json`` as Markdown there and copies its figure to
``docs/img/CASE.png``. With ``--from DIR`` it reads existing run directories ``DIR/CASE``
(written by ``zmpwalk reproduce CASE --out DIR/CASE``) instead of running the cases.

Every number in those tables comes from a summary; solve times are not shown there, because
they depend on the machine (``docs/performance.md`` has them, from the benchmarks).

Usage:
    python scripts/gen_reproduction_docs.py [CASE ...] [--from DIR] [--no-figures]
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from docgen import DOCS, REPO, table, write_section
from zmpwalk.reproductions import CASES, run_case

PATH = DOCS / "reproductions.md"
METHOD_NAMES = {
    "gradient": "gradient (Fletcher–Reeves)",
    "rhgm": "RHGM",
    "cgmres": "C/GMRES",
    "sweep": "backward sweep",
    "preview": "conventional (LIPM preview control)",
}


def num(value, digits: int = 3) -> str:
    """A number to ``digits`` significant digits; None, NaN and inf as a word."""
    if value is None:
        return "—"
    if isinstance(value, float) and math.isinf(value):
        return "diverged"
    if isinstance(value, float) and math.isnan(value):
        return "—"
    return f"{value:.{digits}g}"


def fixed(values, decimals: int = 3) -> str:
    return "(" + ", ".join(f"{v:.{decimals}f}" for v in values) + ")"


def _name(method: str) -> str:
    return METHOD_NAMES.get(method, method)


def _passed(v: dict) -> str:
    return "yes" if v.get("passed", v.get("reached_upright")) else "no"


def render_vdp(s: dict) -> str:
    sys.path.insert(0, str(REPO / "tests"))
    import reference_solutions as ref

    optimum = ref.vdp_full_horizon_optimum()["cost"]
    rows = [["full-horizon optimum (collocation, 1 ms)", f"{optimum:.4f}", "", ""]]
    for m in ("gradient", "rhgm", "cgmres", "sweep"):
        v = s["methods"][m]
        cost = v["closed_loop_cost"]
        residual = v["max_residual_after_0.5s"]
        rows.append([
            _name(m),
            f"{cost:.4f}",
            f"{100 * (cost / optimum - 1):+.3f} %",
            "" if m == "gradient" else f"{num(residual, 2)} ({v['residual_kind']})",
        ])  # fmt: skip
    body = table(["method", "closed-loop cost", "vs. optimum", "max residual after 0.5 s"], rows)
    body += (
        f"\nLargest state difference between RHGM and the gradient method, at the gradient "
        f"method's samples: {s['rhgm_vs_gradient_max_state_difference']:.3f}. "
        f"Case {'passed' if s['passed'] else 'failed'}.\n"
    )
    return body


def render_three_link(s: dict) -> str:
    rows = []
    for m, v in s["methods"].items():
        final = v["final_state"]
        rows.append([
            _name(m),
            fixed(final[:3]),
            num(max(abs(x) for x in final[3:]), 2),
            "yes" if v["reached_upright"] else "no",
            "diverged" if v["diverged_at"] is not None else num(v["closed_loop_cost"], 4),
            num(v["max_residual_after_0.5s"], 2),
            "—" if v["diverged_at"] is None else f"{v['diverged_at']:.3f} s",
        ])  # fmt: skip
    header = ["method", "final θ [rad]", "final max \\|θ̇\\| [rad/s]", "upright",
              "closed-loop cost", "max residual after 0.5 s", "diverged at"]  # fmt: skip
    body = table(header, rows)
    if any(v["diverged_at"] is not None for v in s["methods"].values()):
        body += "\nA diverged method's row shows its last finite state.\n"
    body += f"\nDeviation from Table 2: {s['deviation_from_table_2']}. "
    body += f"Case {'passed' if s['passed'] else 'failed'}.\n"
    return body


def render_point_mass(s: dict) -> str:
    rows = [
        [_name(m), fixed(v["zmp_final"]), f"{100 * v['zmp_margin_min']:.2f}",
         f"{1000 * v['zmp_final_error']:.1f}", f"{1000 * v['zmp_fd_error_max']:.2g}",
         num(v["residual_max"], 2), _passed(v)]
        for m, v in s["methods"].items()
    ]  # fmt: skip
    header = ["method", "final ZMP [m]", "min ZMP margin in the sole [cm]",
              "final ZMP error [mm]", "ZMP check [mm]", "max residual", "passed"]  # fmt: skip
    return table(header, rows)


def render_pseudo_zmp(s: dict) -> str:
    rows = []
    for m, v in s["methods"].items():
        peak, rms = v["ankle_torque_peak"], v["ankle_torque_rms"]
        rows.append([
            _name(m) if m == "preview" else f"RHC, {_name(m)}",
            f"{peak[1]:.1f} / {peak[0]:.1f}",
            f"{rms[1]:.1f} / {rms[0]:.1f}",
            f"{1000 * v['cog_height_range']:.1f}",
            f"{100 * v['zmp_margin_min']:.2f}",
        ])  # fmt: skip
    header = ["method", "peak ankle torque pitch / roll [N·m]", "RMS pitch / roll [N·m]",
              "CoG height range [mm]", "min ZMP margin [cm]"]  # fmt: skip
    return table(header, rows)


def _leg_rows(label: str, methods: dict) -> list[list[str]]:
    return [
        [f"{label} {_name(m)}", f"{1000 * v['zmp_fd_error_max']:.2g}", num(v["residual_max"], 2),
         num(v["slack_error_max"], 2), f"{v['foot_height_min']:.3f}",
         fixed(v["final_state"][:4]), f"{v['final_pose_error']:.3f}", _passed(v)]
        for m, v in methods.items()
    ]  # fmt: skip


_LEG_HEADER = ["case / method", "ZMP check [mm]", "max residual", "max \\|h − d²\\| [m]",
               "min foot height [m]", "final [x, z, θ1, θ2]", "final pose error",
               "passed"]  # fmt: skip


def render_swing_leg(s: dict) -> str:
    rows = []
    for case in ("nonlinear", "linear"):
        rows += _leg_rows(case, s["cases"][case]["methods"])
    faster = s["faster_convergence_by_pose_error_integral"]
    body = table(_LEG_HEADER, rows)
    body += (
        f"\nTable 3's x_f = {s['table_3_x_f'][:4]}. Faster convergence by the integral of the "
        "pose error: " + ", ".join(f"{_name(m)} {c}" for m, c in faster.items()) + ".\n"
    )
    return body


def render_swing_leg_tuned(s: dict) -> str:
    return table(_LEG_HEADER, _leg_rows("tuned", s["methods"]))


def render_biped_zmp(s: dict) -> str:
    rows = [
        [_name(m), f"{100 * v['zmp_margin_min']:.2f}", f"{1000 * v['zmp_fd_error_max']:.2g}",
         f"{num(v['residual_median'], 2)} / {num(v['residual_max'], 2)}",
         f"{v['smallest_sole'][0]:.3f} × {v['smallest_sole'][1]:.3f}", _passed(v)]
        for m, v in s["methods"].items()
    ]  # fmt: skip
    header = ["method", "min ZMP margin in the planned support [cm]", "ZMP check [mm]",
              "residual median / max", "smallest sole the ZMP sway needs [m]",
              "passed"]  # fmt: skip
    return table(header, rows)


def render_trot_zmp(s: dict) -> str:
    rows = [
        [_name(m), f"{100 * v['support_distance_max']:.2f}",
         f"{1000 * v['zmp_fd_error_max']:.2g}",
         f"{num(v['residual_median'], 2)} / {num(v['residual_max'], 2)}", _passed(v)]
        for m, v in s["methods"].items()
    ]  # fmt: skip
    header = ["method", "max ZMP distance to the support segment [cm]", "ZMP check [mm]",
              "residual median / max", "passed"]  # fmt: skip
    return table(header, rows)


RENDERERS: dict[str, Callable[[dict], str]] = {
    "vdp": render_vdp,
    "three-link": render_three_link,
    "three-link-tuned": render_three_link,
    "point-mass": render_point_mass,
    "swing-leg": render_swing_leg,
    "swing-leg-tuned": render_swing_leg_tuned,
    "pseudo-zmp": render_pseudo_zmp,
    "biped-zmp": render_biped_zmp,
    "trot-zmp": render_trot_zmp,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="*", metavar="CASE", help="default: every case")
    ap.add_argument("--from", dest="source", type=Path, help="read DIR/CASE instead of running")
    ap.add_argument("--no-figures", action="store_true", help="leave docs/img alone")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.cases) - set(CASES))
    if unknown:
        ap.error(f"unknown case(s) {unknown}; expected some of {sorted(CASES)}")
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases or list(CASES):
            if args.source is not None:
                out = args.source / case
                summary = json.loads((out / "summary.json").read_text())
            else:
                out = Path(tmp) / case
                print(f"running {case} ...", flush=True)
                summary = run_case(case, out, record=False)
            command = f"python scripts/gen_reproduction_docs.py {case}"
            body = f"Generated by `{command}` from the case's `summary.json`.\n\n"
            write_section(PATH, f"reproduce:{case}", body + RENDERERS[case](summary))
            figure = out / summary.get("figure", f"{case}.png")
            if not args.no_figures and figure.exists():
                shutil.copyfile(figure, DOCS / "img" / f"{case}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
