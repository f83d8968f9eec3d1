"""A job's live training curve as a small server-rendered SVG, from its metric rows.

(decision) Not the trainer's matplotlib curve (``trainer.artifacts.plot_curve``, shown as the
policy's image once a job is done): the jobs list is polled every 2 s while a job runs, and a
matplotlib figure per poll and job costs far more than these few polylines. The panels are the
same: the evaluation rates (success, collision, time-out) and the losses (BC, critic) by epoch.
"""

from __future__ import annotations

from markupsafe import Markup, escape

W, H, PAD_L, PAD_R, PAD_T, PAD_B = 300, 150, 38, 8, 18, 26
RATES = (("success_rate", "success", "#1b7a1b"), ("collision_rate", "collision", "#b00000"),
         ("timeout_rate", "time-out", "#b87400"))
LOSSES = (("bc_loss", "BC loss", "#0b4f8a"), ("critic_loss", "critic loss", "#7a3fa0"))


def _num(v: object) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _panel(x0: float, title: str, series, rows: list[dict], total: int,
           fixed: tuple[float, float] | None) -> list[str]:
    epochs = [r.get("epoch", i + 1) for i, r in enumerate(rows)]
    values = [v for key, _, _ in series for r in rows if (v := _num(r.get(key))) is not None]
    lo, hi = fixed or ((min(values), max(values)) if values else (0.0, 1.0))
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    iw, ih = W - PAD_L - PAD_R, H - PAD_T - PAD_B

    # the x axis spans the epochs so far (the progress bar shows how many remain), so the
    # first few epochs of a long run are readable
    span = max(max(epochs, default=1), 2)

    def px(epoch: float) -> float:
        return x0 + PAD_L + iw * (epoch / span)

    def py(v: float) -> float:
        return PAD_T + ih * (1 - (v - lo) / (hi - lo))

    out = [f'<text x="{x0 + PAD_L}" y="12" font-size="11" font-weight="600">{escape(title)}</text>',
           f'<rect x="{x0 + PAD_L}" y="{PAD_T}" width="{iw}" height="{ih}" fill="#fff" '
           f'stroke="#bbb"/>',
           f'<text x="{x0 + PAD_L - 3}" y="{PAD_T + 4}" font-size="9" text-anchor="end">'
           f'{hi:.3g}</text>',
           f'<text x="{x0 + PAD_L - 3}" y="{PAD_T + ih}" font-size="9" text-anchor="end">'
           f'{lo:.3g}</text>',
           f'<text x="{x0 + PAD_L}" y="{H - 12}" font-size="9">0</text>',
           f'<text x="{x0 + W - PAD_R}" y="{H - 12}" font-size="9" text-anchor="end">epoch '
           f'{span} of {total}</text>']
    for k, (key, label, color) in enumerate(series):
        pts = [(px(e), py(v)) for e, r in zip(epochs, rows, strict=True)
               if (v := _num(r.get(key))) is not None]
        if pts:
            path = " ".join(f"{x:.1f},{y:.1f}" for x, y in pts)
            out.append(f'<polyline class="series" data-series="{key}" data-points="{len(pts)}" '
                       f'points="{path}" fill="none" stroke="{color}" stroke-width="1.6"/>')
        out.append(f'<text x="{x0 + PAD_L + 4 + 70 * k}" y="{H - 2}" font-size="9" '
                   f'fill="{color}">{escape(label)}</text>')
    return out


def curve_svg(job_id: int, rows: list[dict], total_epochs: int) -> Markup:
    """The curve of job ``job_id`` so far: ``rows`` are its metric rows in epoch order."""
    last = rows[-1] if rows else {}
    success = _num(last.get("success_rate"))
    summary = (f"training curve of job {job_id}: {len(rows)} of {total_epochs} epochs"
               + (f", success rate {success:.2f} at the last" if success is not None else ""))
    parts = [f'<svg class="curve" role="img" aria-label="{escape(summary)}" '
             f'data-epochs="{len(rows)}" viewBox="0 0 {2 * W} {H}" width="{2 * W}" '
             f'height="{H}" xmlns="http://www.w3.org/2000/svg"><title>{escape(summary)}</title>']
    parts += _panel(0, "evaluation rates", RATES, rows, total_epochs, (0.0, 1.0))
    parts += _panel(W, "losses", LOSSES, rows, total_epochs, None)
    parts.append("</svg>")
    return Markup("".join(parts))
