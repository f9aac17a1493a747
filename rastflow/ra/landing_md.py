"""The landing study's text and figures: ``landing.md`` and Figure 4 (touchdown points per
condition, deck x forward up the page, y to starboard across, +-2 m, a 0.5 m circle)."""

from __future__ import annotations

import os
from typing import Any

from rastflow.files import lay_out_tight

LIMIT_M = 2.0
CIRCLE_M = 0.5


def write_landing_outputs(result: dict[str, Any], landings, out: str) -> dict[str, str]:
    files = {}
    keys = [str(row["condition"]) for row in result["conditions"]]
    main = [k for k in keys if k in ("1", "2", "3", "4", "5", "6")]
    extras = [k for k in keys if k in ("6b", "6c")]
    if main:
        files["figure4"] = _figure(result, landings, main, os.path.join(out, "figure4.png"),
                                   rows=2 if len(main) > 3 else 1)
    if extras:
        shown = (["6"] if "6" in keys else []) + extras
        files["figure4_extras"] = _figure(result, landings, shown,
                                          os.path.join(out, "figure4_extras.png"), rows=1)
    path = os.path.join(out, "landing.md")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(landing_markdown(result))
    files["markdown"] = path
    return files


def _figure(result, landings, keys, path, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {str(row["condition"]): row for row in result["conditions"]}
    cols = -(-len(keys) // rows)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 3.5 * rows), squeeze=False)
    for ax in axes.flat[len(keys):]:
        ax.axis("off")
    for ax, key in zip(axes.flat, keys, strict=False):
        sel = landings[(landings["condition"] == key) & (landings["landed"] > 0.5)]
        ax.add_patch(plt.Circle((0.0, 0.0), CIRCLE_M, fill=False, color="0.5", lw=0.8,
                                ls="--"))
        ax.plot(sel["y_td"], sel["x_td"], ".", ms=4, color="C0" if key < "6" else "C3")
        ax.plot([0], [0], "k+", ms=10)
        ax.set_xlim(-LIMIT_M, LIMIT_M)
        ax.set_ylim(-LIMIT_M, LIMIT_M)
        ax.set_aspect("equal")
        row = labels[key]
        rms = row["rms_radial_m"]
        ax.set_title(f"{key}: {row['label']}\nRMS {rms:.2f} m, {row['landed']}/"
                     f"{row['runs']} landed" if rms is not None else key, fontsize=8)
        ax.set_xlabel("deck y, starboard [m]", fontsize=8)
        ax.set_ylabel("deck x, forward [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle("Touchdown points about the trap (probe, deck axes; dashed: 0.5 m)",
                 fontsize=9)
    lay_out_tight(fig)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _f(value, fmt=".3f"):
    return "-" if value is None else format(value, fmt)


def landing_markdown(result: dict[str, Any]) -> str:
    lines = ["# Landing study (the paper's Figure 4)", "",
             f"{result['runs_per_condition']} landings per condition, on {result['executor']}; "
             f"total wall time {result['wall_s']:.1f} s (this run's machine and load).", "",
             "| condition | landed | RMS radial [m] | max radial [m] | sigma x [m] | sigma y [m] "
             "| step to touchdown [s] | sink mean / max [m/s] | cable moment [% of authority]: to "
             "touchdown / above 1 m / of the fluctuation alone | tension deviation [lbf]: to "
             "touchdown / above 1 m | solver "
             "| wall per landing [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in result["conditions"]:
        lines.append(
            f"| {row['condition']}: {row['label']} | {row['landed']}/{row['runs']} | "
            f"{_f(row['rms_radial_m'])} | {_f(row['max_radial_m'])} | {_f(row['sigma_x_m'])} "
            f"| {_f(row['sigma_y_m'])} | {_f(row['mean_touchdown_s'], '.2f')} | "
            f"{_f(row['sink_rate_mean_mps'], '.2f')} / {_f(row['sink_rate_max_mps'], '.2f')} "
            f"| {_f(row['cable_moment_pct_of_authority'], '.1f')} / "
            f"{_f(row['cable_moment_pct_above_1m'], '.1f')} / "
            f"{_f(row.get('tension_moment_pct_of_authority'), '.1f')} | "
            f"{_f(row['tension_deviation_lbf'], '.1f')} / "
            f"{_f(row['tension_deviation_above_1m_lbf'], '.1f')} | {row.get('solver', '?')} | "
            f"{_f(row['wall_per_landing_s'], '.3f')} |")
    lines += ["", "## The closed loop at the trimmed hover (before the Monte Carlo)", ""]
    for key, c in result.get("closed_loop", {}).items():
        least = c["least_damped"]
        text = ("no oscillatory mode" if least is None else
                f"least damped {least['damping']:.3f} at {least['frequency_hz']:.3f} Hz "
                f"({', '.join(least['states'])})")
        lines.append(f"- condition {key}: {c['modes']} modes, "
                     f"{'all damped' if c['all_damped'] else 'NOT ALL DAMPED'}; {text}")
    lines += ["", "## The paper's ranking, measured", ""]
    for c in result["ranking"]["checks"]:
        lines.append(f"- {'pass' if c['pass'] else 'NOT SHOWN'}: {c['check']}: {c['detail']}")
    for name, ratio in result["ranking"]["ratios_to_5"].items():
        lines.append(f"- RMS ratio {name}: {ratio:.2f}")
    lines += ["", "## Landings that did not touch down, and failed runs", ""]
    none = True
    for row in result["conditions"]:
        for what, items in (("not down within 30 s of the step", row["not_landed"]),
                            ("failed", row["failed"])):
            if items:
                none = False
                lines.append(f"- condition {row['condition']}, {what}: " + ", ".join(
                    f"run {e['run']} (seed {e['seed']})" for e in items))
    if none:
        lines.append("- none")
    lines += ["", "## Notes", "",
              "- Condition 2 (steady wind) is not above condition 1 in this model: the "
              "trimmed hover and the pilot's position integral absorb a steady wind, and the "
              "hangar wake's mean deficit (0.3 exp(-h / 3 m), chosen) adds only a shear of "
              "centimetres through the 3 m descent. The paper's rise needs a steady-wake "
              "structure behind the hangar (recirculation, downwash varying in x, y, z) or "
              "wind-dependent trim couplings that it does not describe and for which we have "
              "no source; the landing model notes (landing.md, section 5) found the same.",
              "- The quiescent-period selector is an oracle: it picks the start from the "
              "coming deck motion, which a shipboard predictor must forecast.",
              "- The cable's moment is the total moment of the pull about the CG, its steady "
              "part (the probe 0.3 m aft of the CG under a mostly vertical 3000 lbf pull, "
              "about 12 % of the pitch authority by itself) included; the peak is taken on "
              "the 50 Hz log. Over the last metre a short cable turns towards the horizontal "
              "(at 0.3 m off the trap and 0.3 m up, half the pull is sideways, below the CG), "
              "which dominates the peak to touchdown: for any landing off the trap the "
              "total moment tends to h_p F (1.5 m x 13.3 kN = 20 kN m, 56 % of the pitch "
              "authority) whatever drives the cable, a property of the geometry. The column "
              "'above 1 m' is the peak while the probe is at least 1 m above the deck. The "
              "column 'of the fluctuation alone' is the moment of the tension's departure "
              "from its set value, M_c |F - F_set| / F, which is what the paper bounds: "
              "'the fluctuation in the cable tension must be limited such that the pilot "
              "control authority is not reduced beyond the allowed 10 %'. The tension "
              "deviation is split "
              "the same way: as the probe passes close by the trap the cable's pay-out rate "
              "swings, which a winch with inertia (6b, 6c) cannot follow.",
              "- Dispersion magnitudes are illustrative (no ground effect, gear contact, "
              "cable mass or spatial gust variation; landing.md section 5); the ranking is "
              "the result.",
              "- Figures: figure4.png (conditions 1-6), figure4_extras.png (6, 6b, 6c) when "
              "the extras ran; every landing's row is in landings.parquet, every "
              "condition's sweep folder in c<condition>/."]
    return "\n".join(lines) + "\n"
