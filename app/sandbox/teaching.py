"""The Teaching tab: the running law rendered as maths, every symbol defined once, the
DOF budget as a picture and the singular values named.

viser's markdown has no LaTeX (its client bundles remark-gfm only), so the equations
are drawn by matplotlib's mathtext into images once, at start; the tab swaps the image
when the solver changes and lists every law with the running one in bold.
"""

from __future__ import annotations

import io
from functools import cache
from typing import Any

import numpy as np

FOREGROUND = "#e6e6e6"  # the dark theme's text colour

#: Each solver's law in mathtext, one string per displayed line.
LAWS: dict[str, tuple[str, ...]] = {
    "hybrid": (
        r"$\dot\theta = J_b^{\#}\,\tilde\omega + P\,\dot\theta_2$",
        r"$\dot\theta_2 = \mathrm{argmin}\;\|J_g\dot\theta - (\dot x^* - J_g\dot\theta_1)\|^2"
        r" + \sum_i h_i\,w\,\|J_{c_i}\dot\theta - \dot x'_{c_i}\|^2 + \lambda^2\|\dot\theta\|^2$",
    ),
    "hybrid-uncompensated": (
        r"$\dot\theta = J_b^{\#}\,\tilde\omega + P\,\dot\theta_2$",
        r"$\dot\theta_2 = \mathrm{argmin}\;\|J_g\dot\theta - \dot x^*\|^2"
        r" + \sum_i h_i\,w\,\|J_{c_i}\dot\theta - \dot x_{c_i}\|^2 + \lambda^2\|\dot\theta\|^2$",
    ),
    "rns-strict": (
        r"$\dot\theta = J_b^{+}\,\tilde\omega + (J_g P)^{+}\,(\dot x^* - J_g J_b^{+}\tilde\omega)$",
    ),
    "chiaverini": (r"$\dot\theta = J_b^{+}\,\tilde\omega + P\,J_g^{\#}\,\dot x^*$",),
    "extended-ls": (
        r"$\dot\theta = J_E^{*}\,[\tilde\omega;\ \dot x^*;\ \dot x_c]$   (one least squares)",
    ),
    "ee-only": (r"$\dot\theta = J_g^{\#}\,\dot x^*$   (the base drifts freely)",),
}

LAW_NOTES = {
    "hybrid": "attitude strict; end effector and constraints as a least squares in its "
    "null space (no (J_g P) inverted: no algorithmic singularity)",
    "hybrid-uncompensated": "as hybrid, without the null-space task compensation",
    "rns-strict": "strict reaction null space: (J_g P)⁺ blows up at algorithmic singularities",
    "chiaverini": "singularity-robust: the secondary task solved alone, then projected",
    "extended-ls": "no priority: the attitude gives way whenever the tasks conflict",
    "ee-only": "end effector only",
}

SYMBOLS = "\n".join(
    [
        "**Symbols**",
        "",
        "- θ̇: joint velocities (n); θ̇₁ = J_b^# ω̃: the primary (attitude) part",
        "- ω̃: commanded base angular velocity (attitude gain K_b × attitude error)",
        "- ẋ\\*: commanded end-effector velocity (gain K_e × position error, capped)",
        "- J_b: base-attitude Jacobian (3 × n): ω_base = J_b θ̇ (momentum conserved)",
        "- J_g: generalized Jacobian of the end effector (3 or 6 × n), base reaction included",
        "- P = I − J_b⁺ J_b: projector onto J_b's null space, the *reaction null space*",
        "- J_b^#, J_g^#: damped pseudo-inverses (damping λ grows near singularities); ⁺: exact",
        "- J_cᵢ, ẋ_cᵢ: constraint i's Jacobian and push-back rate; ' = compensated for θ̇₁",
        "- hᵢ ∈ [0, 1]: constraint i's activation (0 outside its buffer, 1 at the limit)",
        "- w: constraint weight w_c; λ: damping; J_E\\*: the stacked (extended) Jacobian",
    ]
)

SIGMAS = (
    "**Singular values σ** (largest first): σ(J_b): how well the joints turn the base; "
    "σ(J_g): the end effector's reach in every direction; σ(J_g P): what is left of it "
    "in the reaction null space. The **algorithmic-singularity distance** is "
    "σ_k(J_g P) / σ_min(J_g), k = min(m, n − 3) (m: end-effector rows): ≪ 1 means the "
    "end-effector task and the attitude task compete for the same joints."
)


def _png_array(fig: Any) -> np.ndarray:
    from PIL import Image

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, transparent=True, bbox_inches="tight")
    buffer.seek(0)
    return np.asarray(Image.open(buffer).convert("RGBA"))


@cache
def law_image(solver: str) -> np.ndarray:
    """(h, w, 4) RGBA image of ``solver``'s law (white text, transparent)."""
    from matplotlib.figure import Figure

    lines = LAWS.get(solver, (solver,))
    fig = Figure(figsize=(6.4, 0.42 * len(lines) + 0.1))
    for k, line in enumerate(lines):
        y = 1.0 - (k + 0.5) / len(lines)
        fig.text(0.0, y, line, fontsize=12.5, color=FOREGROUND, va="center")
    return _png_array(fig)


@cache
def dof_image(n: int, primary: int, ee: int) -> np.ndarray:
    """(h, w, 4) the DOF budget as a bar: n joints = attitude + end effector + redundancy."""
    from matplotlib.figure import Figure

    redundancy = n - primary - ee
    fig = Figure(figsize=(6.4, 1.05))
    ax = fig.add_axes((0.0, 0.32, 1.0, 0.4))
    parts = [
        (primary, "#e8453c", f"base attitude {primary}"),
        (min(ee, n - primary), "#4c9be8", f"end effector {ee}"),
        (max(redundancy, 0), "#3cb44b", f"redundancy {redundancy}"),
    ]
    left = 0.0
    for width, color, label in parts:
        if width <= 0:
            continue
        ax.barh(0, width, left=left, color=color, edgecolor="#111111", height=1.0)
        ax.text(left + width / 2, 0, label, ha="center", va="center", color="white", fontsize=10)
        left += width
    ax.set_xlim(0, n)
    ax.set_xticks(range(n + 1))
    ax.tick_params(colors=FOREGROUND, labelsize=8, left=False, labelleft=False)
    for spine in ax.spines.values():
        spine.set_visible(False)
    title = f"DOF budget: n = {n} joints"
    if redundancy < 0:
        title += f" — {-redundancy} short: the end-effector task cannot be exact"
    fig.text(0.0, 0.92, title, color=FOREGROUND, fontsize=10.5, va="top")
    return _png_array(fig)


def laws_list(running: str) -> str:
    """Every law's name and note, the running one in bold with a marker."""
    rows = []
    for name, note in LAW_NOTES.items():
        if name == running:
            rows.append(f"- ▶ **{name}** (running): {note}")
        else:
            rows.append(f"- {name}: {note}")
    return "**All laws**\n\n" + "\n".join(rows)


def singular_values_text(info: Any) -> str:
    """The current singular values and the AS distance, named."""

    def fmt(a: np.ndarray) -> str:
        return ", ".join(f"{v:.3g}" for v in np.asarray(a))

    near = info.as_distance < 0.1
    return "\n\n".join(
        [
            f"σ(J_b) = [{fmt(info.sigma_J_b)}]",
            f"σ(J_g) = [{fmt(info.sigma_J_g)}]",
            f"σ(J_g P) = [{fmt(info.sigma_J_gP)}]",
            f"**AS distance** σ_k(J_g P)/σ_min(J_g) = **{info.as_distance:.3f}**"
            + (" — ⚠ close to an algorithmic singularity" if near else ""),
        ]
    )


class TeachingTab:
    """The tab's elements (built in the current GUI container) and their refresh."""

    def __init__(self, gui: Any, solver: str, n: int) -> None:
        self.title = gui.add_markdown(f"**Running law: {solver}**")
        self.law = gui.add_image(law_image(solver), format="png")
        self.laws = gui.add_markdown(laws_list(solver))
        gui.add_markdown(SYMBOLS)
        self.dof = gui.add_image(dof_image(n, 3, 3), format="png")
        gui.add_markdown(SIGMAS)
        self.values = gui.add_markdown("waiting for the first step…")
        self.posture = gui.add_markdown("")

    def refresh(self, snap: Any, shown: Any, posture: str) -> None:
        """The running law (image swapped on a solver change), DOF budget and σ's."""
        solver = snap.settings.solver
        if shown.get("teaching:solver") != solver:
            self.law.image = law_image(solver)
            shown.remember("teaching:solver", solver)
        shown.set("teaching:title", self.title, "content", f"**Running law: {solver}**")
        shown.set("teaching:laws", self.laws, "content", laws_list(solver))
        info = snap.teaching
        if info is None:
            shown.set("teaching:values", self.values, "content", "teaching information not ready")
            return
        budget = (int(info.n), int(info.primary_dim), int(info.ee_dim))
        if shown.get("teaching:dof") != budget:
            self.dof.image = dof_image(*budget)
            shown.remember("teaching:dof", budget)
        shown.set("teaching:values", self.values, "content", singular_values_text(info))
        shown.set("teaching:posture", self.posture, "content", posture)
