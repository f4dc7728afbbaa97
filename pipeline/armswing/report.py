"""HTML and PDF report of an arm-swing induction study (Tables II-III and Fig. 9 analogues).

The HTML is rendered by Jinja2 with autoescape; figures are matplotlib PNGs embedded base64;
the PDF is WeasyPrint's rendering of the same HTML.
"""

from __future__ import annotations

import base64
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from jinja2 import Environment, select_autoescape  # noqa: E402

from pipeline.armswing import paper  # noqa: E402

CONDITION_TITLES = {"inplane": "In-plane", "outofplane": "Out-of-plane"}

_TEMPLATE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{{ study }}: arm-swing induction</title>
<style>
body{font-family:sans-serif;max-width:62em;margin:auto;font-size:11pt}
table{border-collapse:collapse;font-size:90%;margin:0.5em 0}
td,th{border:1px solid #999;padding:2px 6px;text-align:right}
th{background:#eee} td.l{text-align:left} img{max-width:100%}
.error{color:#a00} .warning{color:#a60} .paper{color:#555}
</style></head><body>
<h1>{{ study }}: arm-swing induction</h1>
<p>Protocol <code>{{ protocol }}</code> {{ version }} (sha256 {{ sha[:12] }}),
{{ n_subjects }} subject(s) (bench sessions), {{ n_trials }} trial(s) analysed,
{{ cycles }} cycles per trial; IMUs at {{ rate }} Hz.</p>

<h2>Quality control</h2>
{% if qc %}<table><tr><th>subject</th><th>condition</th><th>task</th><th>severity</th>
<th>code</th><th class="l">message</th></tr>
{% for q in qc %}<tr class="{{ q.severity }}"><td class="l">{{ q.subject }}</td>
<td class="l">{{ q.condition }}</td><td class="l">{{ q.task }}</td><td class="l">{{ q.severity }}</td>
<td class="l">{{ q.code }}</td><td class="l">{{ q.message }}</td></tr>{% endfor %}</table>
{% else %}<p>No findings: every expected trial was read and analysed.</p>{% endif %}

<h2>Table II: cross-correlation between motor and arm angle</h2>
<p>Mean over subjects. r is the Pearson correlation at the lag of largest |r| (the arm IMU
measures the swing in the opposite sense, so r &lt; 0). lag &gt; 0: the arm follows the motor;
Bloom et al. print their lags negative, read here as the same delay with the opposite sign
convention. <span class="paper">Grey: Bloom et al. Table II.</span></p>
<table><tr><th>frequency</th>{% for c in conditions %}<th>{{ titles[c] }} r</th>
<th class="paper">paper</th><th>lag (s)</th><th class="paper">paper</th>{% endfor %}</tr>
{% for row in table2 %}<tr><td>{{ row.f }} Hz</td>{% for cell in row.cells %}
<td>{{ cell.r }}</td><td class="paper">{{ cell.pr }}</td><td>{{ cell.lag }}</td>
<td class="paper">{{ cell.plag }}</td>{% endfor %}</tr>{% endfor %}</table>

<h2>Table III: range of motion and maximum torque of the passive arm</h2>
<p>ROM: mean over the analysed cycles of each cycle's range of the low-passed arm angle.
Torque: one-DOF pendulum τ = I θ̈ + m g l sin θ (m = {{ arm.mass_kg }} kg, l = {{ arm.com_distance_m }} m,
I = {{ arm.inertia_kgm2 }} kg·m²), θ̈ by {{ derivative }}; mean of each cycle's max |τ|.
<span class="paper">Grey: Bloom et al. Table III.</span></p>
<table><tr><th>frequency</th>{% for c in conditions %}<th>{{ titles[c] }} ROM (°)</th>
<th class="paper">paper</th>{% endfor %}{% for c in conditions %}<th>{{ titles[c] }} torque (N·m)</th>
<th class="paper">paper</th>{% endfor %}</tr>
{% for row in table3 %}<tr><td>{{ row.f }} Hz</td>{% for cell in row.rom %}<td>{{ cell.v }}</td>
<td class="paper">{{ cell.p }}</td>{% endfor %}{% for cell in row.tau %}<td>{{ cell.v }}</td>
<td class="paper">{{ cell.p }}</td>{% endfor %}</tr>{% endfor %}</table>
<p>{{ arm.source }}</p>

{% if fig %}<h2>Fig. 9: motor and arm angles ({{ fig_subject }})</h2>
<p>The first {{ trace_cycles }} analysed cycles of each trial, angles as each IMU measures them.</p>
<img alt="motor and arm angles" src="data:image/png;base64,{{ fig }}">{% endif %}

<h2>Provenance</h2>
<p>exocompat {{ exocompat_version }}. Input recordings (sha256):</p>
<table>{% for p, h in inputs %}<tr><td class="l"><code>{{ p }}</code></td><td class="l"><code>{{ h[:16] }}</code></td></tr>{% endfor %}</table>
</body></html>
"""


def _fmt(v, spec: str) -> str:
    return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def traces_figure(traces: dict, conditions, frequencies) -> bytes:
    """PNG: one panel per (frequency row, condition column), motor and arm angle vs time."""
    fig, axes = plt.subplots(
        len(frequencies), len(conditions), figsize=(7.5, 2.0 * len(frequencies)), squeeze=False
    )
    for i, f in enumerate(frequencies):
        for j, c in enumerate(conditions):
            ax = axes[i][j]
            tr = traces.get((c, f))
            if tr is not None:
                ax.plot(tr.trace_t_s, tr.trace_motor_deg, lw=1.2, label="motor")
                ax.plot(tr.trace_t_s, tr.trace_arm_deg, lw=1.2, label="arm")
            ax.set_title(f"{CONDITION_TITLES.get(c, c)}, {f:.2f} Hz", fontsize=9)
            ax.set_ylabel("angle (°)", fontsize=8)
            ax.tick_params(labelsize=7)
            if i == len(frequencies) - 1:
                ax.set_xlabel("time (s)", fontsize=8)
    axes[0][0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def html_report(
    *,
    study_name: str,
    protocol,
    xcorr: pd.DataFrame,
    rom_torque: pd.DataFrame,
    qc: pd.DataFrame,
    traces: dict,
    fig_subject: str,
    n_subjects: int,
    inputs: dict[str, str],
    exocompat_version: str,
    trace_cycles: int,
) -> str:
    """The report as one self-contained HTML string."""
    conditions = list(protocol.induction.conditions)
    freqs = list(protocol.induction.frequencies_hz)
    x = xcorr.assign(f=xcorr["frequency_hz"].astype(float))
    rt = rom_torque.assign(f=rom_torque["frequency_hz"].astype(float))

    def mean(df, c, f, col):
        sel = df[(df["condition"] == c) & (np.isclose(df["f"], f))][col]
        return float(sel.mean()) if len(sel) else None

    table2, table3 = [], []
    for f in freqs:
        cells, rom, tau = [], [], []
        for c in conditions:
            p2 = paper.lookup(paper.TABLE_II, c, f)
            p3 = paper.lookup(paper.TABLE_III, c, f)
            cells.append(
                {
                    "r": _fmt(mean(x, c, f, "r"), ".4f"),
                    "lag": _fmt(mean(x, c, f, "lag_s"), ".4f"),
                    "pr": _fmt(p2[0] if p2 else None, ".2f"),
                    "plag": _fmt(p2[1] if p2 else None, ".2f"),
                }
            )
            rom.append(
                {
                    "v": _fmt(mean(rt, c, f, "rom_deg"), ".1f"),
                    "p": _fmt(p3[0] if p3 else None, ".1f"),
                }
            )
            tau.append(
                {
                    "v": _fmt(mean(rt, c, f, "peak_torque_nm"), ".2f"),
                    "p": _fmt(p3[1] if p3 else None, ".2f"),
                }
            )
        table2.append({"f": f"{f:.2f}", "cells": cells})
        table3.append({"f": f"{f:.2f}", "rom": rom, "tau": tau})
    fig = ""
    if traces:
        fig = base64.b64encode(traces_figure(traces, conditions, freqs)).decode("ascii")
    a = protocol.analysis
    derivative = (
        f"a zero-lag {a.lowpass_order}th-order Butterworth low-pass at {a.lowpass_hz} Hz and "
        "central differences"
        if a.derivative == "butterworth"
        else f"a Savitzky-Golay filter ({a.savgol_window} samples, order {a.savgol_polyorder})"
    )
    env = Environment(autoescape=select_autoescape(default=True, default_for_string=True))
    return env.from_string(_TEMPLATE).render(
        study=study_name,
        protocol=protocol.name,
        version=protocol.version,
        sha=protocol.sha256,
        n_subjects=n_subjects,
        n_trials=len(xcorr),
        cycles=protocol.induction.cycles,
        rate=protocol.devices.imu.rate_hz,
        qc=qc.sort_values(
            "severity", key=lambda s: s.map({"error": 0, "warning": 1, "info": 2}), kind="mergesort"
        ).to_dict("records"),
        conditions=conditions,
        titles={c: CONDITION_TITLES.get(c, c) for c in conditions},
        table2=table2,
        table3=table3,
        arm=protocol.arm,
        derivative=derivative,
        fig=fig,
        fig_subject=fig_subject,
        trace_cycles=trace_cycles,
        inputs=sorted(inputs.items()),
        exocompat_version=exocompat_version,
    )


def pdf_report(html_text: str) -> bytes:
    """The same report as PDF bytes (WeasyPrint)."""
    from weasyprint import HTML

    return HTML(string=html_text).write_pdf()
