"""The claims as a picture: `fig_claims.png`, each claim's a - b in points with the 95 % CI its verdict uses
(thick, coloured by the verdict) and, for a seed-paired claim, the independent interval below it (thin); the
margin of a saturation claim shaded. Claims without data are named at the bottom."""

from __future__ import annotations

import textwrap
from pathlib import Path

from flowr2a.reports.claims import Answer
from flowr2a.reports.figures import new_figure

COLOURS = {"reproduced": "tab:green", "contradicted": "tab:red", "inconclusive": "tab:gray"}
LABEL_WIDTH = 48  # characters per line of a claim's label


def claims_figure(answers: list[Answer], path: Path) -> Path:
    answered = [a for a in answers if a.difference is not None]
    figure, (ax,) = new_figure(1, 11.0, 0.55 * len(answered) + 1.5)
    for row, ans in enumerate(answered):
        y = -row
        used, other = ans.difference.interval, ans.difference.independent
        if ans.claim.kind == "equivalent":
            ax.fill_betweenx([y - 0.4, y + 0.4], -ans.claim.margin, ans.claim.margin, color="gold", alpha=0.3)
        ax.plot([used.low, used.high], [y, y], color=COLOURS[ans.verdict], linewidth=3)
        ax.plot(used.mean, y, "o", color=COLOURS[ans.verdict])
        if ans.difference.seeds_paired:
            ax.plot([other.low, other.high], [y - 0.25, y - 0.25], color="black", linewidth=1, linestyle="--")
    ax.axvline(0.0, color="black", linewidth=0.8)
    labels = [textwrap.fill(a.claim.text, LABEL_WIDTH) for a in answered]
    ax.set_yticks([-i for i in range(len(answered))], labels, fontsize=7)
    ax.set(xlabel="a - b (points): mean and 95 % CI, the seed as the unit",
           title="the paper's claims: thick, the verdict's interval (green reproduced, red contradicted, grey "
                 "inconclusive);\ndashed, the independent interval of a seed-paired claim; shaded, a saturation "
                 "claim's margin")  # fmt: skip
    ax.title.set_fontsize(9)
    ax.grid(alpha=0.3, axis="x")
    left_out = [f"{a.claim.text}: {a.verdict}" for a in answers if a.difference is None]
    if left_out:
        figure.supxlabel("no data: " + "; ".join(left_out), fontsize=7, color="firebrick")
    figure.savefig(path)
    return path
