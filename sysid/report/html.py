"""The self-contained HTML report and its CSV tables.

:func:`write_report` writes ``RUN_DIR/report.html`` — one file, figures embedded as base64 PNG data URIs, tables
as HTML, inline CSS and one tiny inline script, nothing fetched from a network or another file — and every
table as ``RUN_DIR/tables/<name>.csv``. Each file is written atomically (a temporary file in the same folder,
then :func:`os.replace`); no other file of the run directory is touched.

The inline script sets ``document.body.dataset.imagesLoaded = "<loaded>/<total>"`` (images ``complete`` with a
``naturalWidth > 0``) on the window's ``load`` event, so a headless browser can check that every figure
decoded.

:func:`build_report` draws the figures of fitted models and their diagnostics tables and writes both; the
run directory around the report (and rebuilding a report from it) is :mod:`sysid.experiments.run_dir`'s.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sysid._io import atomic_write_bytes

__all__ = ["write_report", "build_report", "sampling_notes", "figure_to_png", "REPORT_NAME", "TABLES_DIR"]

REPORT_NAME = "report.html"
TABLES_DIR = "tables"
_MAX_HTML_ROWS = 200  # longer tables show their first rows in the HTML; the CSV has them all

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;margin:2em auto;max-width:1200px;
color:#222;line-height:1.4;padding:0 1em}
h1{font-size:1.6em}h2{font-size:1.25em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table.df{border-collapse:collapse;font-size:.82em;margin:.5em 0}
table.df th,table.df td{border:1px solid #ddd;padding:.2em .5em;text-align:right}
table.df th{background:#f3f3f3}table.df tr:nth-child(even){background:#fafafa}
figure{margin:1em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.85em;color:#555}pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.8em}
.note{color:#666;font-size:.85em}details{margin:.4em 0}
"""

_SCRIPT = """
window.addEventListener("load", function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; } }
  document.body.dataset.imagesLoaded = ok + "/" + imgs.length;
});
"""

_CAPTIONS = {
    "torques": "Predicted vs recorded actuator inputs on a test trajectory.",
    "split": "Inertial H q̈, Coriolis/centrifugal c and gravity g terms of each model vs the exact ones.",
    "eigenvalues": "Smallest eigenvalue of Ĥ on the test data and across the joint limits "
                   "(≤ 0: not positive definite).",
    "energy": "Power-balance residual dÊ/dt − q̇ᵀτ and free-rollout energy drift.",
    "rollouts": "Position error of rollouts from the test trajectories' initial states, driven by the recorded inputs.",
    "residuals": "Residual u − û (measured minus predicted input) over time on the first test trajectory.",
    "spectra": "Power spectral density (Welch) of the residual u − û per joint: peaks are unmodelled periodic effects. "
               "Up to 3 × the low-pass cutoff the import recorded (dashed) when the data were filtered, else to "
               "Nyquist.",
}

_MEASURED_CAPTIONS = {
    "torques": "Predicted vs measured actuator inputs on the held-out test data "
               "(the URDF's nominal model is a baseline).",
    "eigenvalues": "Smallest eigenvalue of each identified Ĥ at random positions within the joint limits "
                   "(the model's own; ≤ 0: not positive definite).",
    "energy": "Power balance of each model itself: dÊ/dt − q̇ᵀ(τ − τ̂_drive), with the model's own friction and offsets "
              "taken out of the measured input power.",
}


def figure_to_png(fig: Any, dpi: int = 100) -> bytes:
    """PNG bytes of a matplotlib figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _table_html(frame: pd.DataFrame) -> str:
    shown = frame if len(frame) <= _MAX_HTML_ROWS else frame.head(20)
    out = shown.to_html(index=False, classes="df", border=0, na_rep="NaN", float_format=lambda x: f"{x:.4g}",
                        escape=True)
    if len(frame) > _MAX_HTML_ROWS:
        out += f'<p class="note">first 20 of {len(frame)} rows; all in the CSV file.</p>'
    return out


def _json(obj: Any) -> str:
    return json.dumps(obj, indent=2, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def _part_meta(ds: Any) -> dict[str, Any]:
    """A split part's own facts (its trajectories, kinds, samples) ahead of the metadata of the whole dataset.

    A generator's ``count`` and ``kinds`` in that metadata are the whole dataset's, not the part's: so labelled.
    """
    own = {"this part": f"{ds.n_trajectories} trajectories, {len(ds)} samples, kinds {list(ds.kinds)}"}
    return {**own, **{(f"{k} (whole dataset)" if k in ("count", "kinds") else k): v for k, v in ds.meta.items()}}


def _provenance_html(provenance: Mapping[str, Any]) -> str:
    parts = []
    for key, meta in provenance.items():
        if isinstance(meta, Mapping):
            rows = []
            for k, v in meta.items():
                if k == "info" and isinstance(v, Mapping):
                    v = f"{len(v)} trajectories (per-trajectory facts in the dataset file)"
                elif isinstance(v, (Mapping, list, tuple)):
                    v = json.dumps(v, default=str)
                rows.append(f"<tr><th>{html.escape(str(k))}</th>"
                            f"<td style='text-align:left'>{html.escape(str(v))}</td></tr>")
            parts.append(f"<h3>{html.escape(str(key))}</h3><table class='df'>{''.join(rows)}</table>")
        else:
            parts.append(f"<p><b>{html.escape(str(key))}</b>: {html.escape(str(meta))}</p>")
    return "".join(parts) or "<p class='note'>none recorded</p>"


def _render(tables: Mapping[str, pd.DataFrame], images: list[tuple[str, str, bytes]], config: Mapping[str, Any],
            provenance: Mapping[str, Any], title: str, sections: Sequence[tuple[str, str]] = (),
            summary_title: str = "Summary (ranked by test MSE of u)", summary_note: str | None = None) -> str:
    body = [f"<h1>{html.escape(title)}</h1>",
            f"<p class='note'>generated {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} by sysid; "
            f"tables as CSV in <code>{TABLES_DIR}/</code></p>"]
    if "summary" in tables:
        note = summary_note if summary_note is not None else (
            "n/a: the model does not have the quantity this diagnostic needs. rollout_time_to_threshold = inf: "
            "the error never exceeded the threshold within the rolled-out horizon; reference_rollout_time: the "
            "exact model's own median time to threshold on the same trajectories (an open-loop-unstable arm "
            "leaves the threshold early even under its exact dynamics).")
        body += [f"<h2>{html.escape(summary_title)}</h2>", _table_html(tables["summary"]),
                 f"<p class='note'>{html.escape(note)}</p>"]
    for heading, fragment in sections:
        body += [f"<h2>{html.escape(heading)}</h2>", fragment]
    body += ["<h2>Figures</h2>"]
    for name, caption, png in images:
        b64 = base64.b64encode(png).decode("ascii")
        body.append(f"<figure id='fig-{html.escape(name)}'><img alt='{html.escape(name)}' "
                    f"src='data:image/png;base64,{b64}'><figcaption>{html.escape(caption)}</figcaption></figure>")
    body += ["<h2>Configuration</h2>", f"<pre>{html.escape(_json(dict(config)))}</pre>",
             "<h2>Data provenance</h2>", _provenance_html(provenance), "<h2>Tables</h2>"]
    for name, frame in tables.items():
        if name == "summary":
            continue
        body.append(f"<details><summary><b>{html.escape(name)}</b> ({len(frame)} rows, "
                    f"<code>{TABLES_DIR}/{html.escape(name)}.csv</code>)</summary>{_table_html(frame)}</details>")
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
            + "\n".join(body) + f"\n<script>{_SCRIPT}</script>\n</body></html>\n")


def write_report(run_dir: str | Path, tables: Mapping[str, pd.DataFrame], figures: Mapping[str, Any] | Sequence[Any],
                 config: Mapping[str, Any], provenance: Mapping[str, Any], sections: Sequence[tuple[str, str]] = (),
                 captions: Mapping[str, str] | None = None, summary_title: str | None = None,
                 summary_note: str | None = None) -> Path:
    """Write ``run_dir/report.html`` and ``run_dir/tables/<name>.csv``.

    Args:
        run_dir: the run directory (created if missing).
        tables: ``{name: DataFrame}``, e.g. :func:`sysid.diagnostics.run_all`'s; a ``"summary"`` table is added
            with :func:`sysid.diagnostics.summary_table` if absent (and a ``"torque"`` table is present).
        figures: ``{name: matplotlib Figure}`` (or a sequence of figures), embedded as PNG in this order.
        config: the run's configuration (shown as JSON).
        provenance: the data's provenance, e.g. ``{"train": train.meta, "test": test.meta}``.
        sections: ``(heading, HTML fragment)`` pairs shown after the summary (already escaped HTML).
        captions: figure captions that replace the default ones.
        summary_title: the summary's heading (default: the simulated-data report's).
        summary_note: the note under the summary's heading (default: the simulated-data report's).

    Returns:
        The path of ``report.html``.
    """
    from sysid.diagnostics import summary_table

    run_dir = Path(run_dir)
    tables = dict(tables)
    if "summary" not in tables and "torque" in tables:
        tables = {"summary": summary_table(tables), **tables}
    items = figures.items() if isinstance(figures, Mapping) else ((f"figure{i + 1}", f) for i, f in enumerate(figures))
    caps = {**_CAPTIONS, **(captions or {})}
    images = [(str(name), caps.get(str(name), str(name)), figure_to_png(fig)) for name, fig in items]
    robot_name = config.get("robot") or next((m.get("robot") for m in provenance.values()
                                              if isinstance(m, Mapping) and m.get("robot")), "")
    title = f"sysid report — {robot_name}" if robot_name else "sysid report"
    text = _render(tables, images, config, provenance, title, sections,
                   summary_title or "Summary (ranked by test MSE of u)", summary_note)
    for name, frame in tables.items():
        atomic_write_bytes(run_dir / TABLES_DIR / f"{name}.csv", frame.to_csv(index=False).encode())
    path = run_dir / REPORT_NAME
    atomic_write_bytes(path, text.encode("utf-8"))
    return path


def sampling_notes(tables: Mapping[str, pd.DataFrame], n_test: int) -> list[str]:
    """One line per diagnostic that ran on a subset of the ``n_test`` test samples.

    Each line reads "computed on N of M samples", from the tables' own ``n`` / ``horizon`` columns.
    """
    lines = []

    def first_n(name: str, **where: Any) -> int | None:
        frame = tables.get(name)
        if frame is None or frame.empty or "n" not in frame:
            return None
        g = frame[frame["status"] == "ok"] if "status" in frame else frame
        for k, v in where.items():
            g = g[g[k] == v]
        n = pd.to_numeric(g["n"], errors="coerce").dropna()
        return int(n.max()) if len(n) else None

    checks = [("force split and inertia error", first_n("split")),
              ("eigenvalues of Ĥ on the data", first_n("definiteness", where="data")),
              ("structure (skew-symmetry, energy identity)", first_n("structure", check="energy-identity")),
              ("power balance", first_n("power"))]
    for what, n in checks:
        if n is not None and n < n_test:
            lines.append(f"{what}: computed on {n} of {n_test} samples")
    roll = tables.get("rollout_summary")
    if roll is not None and not roll.empty:
        ok = roll[roll["horizon"].notna()]
        if len(ok):
            lines.append(f"rollouts: {ok['traj'].nunique()} test trajectories, each over its first "
                         f"{float(ok['horizon'].max()):.3g} s at most")
    lines.append(f"prediction error (torque table): all {n_test} samples")
    return lines


def _list_html(lines: Sequence[str]) -> str:
    return "<ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in lines) + "</ul>"


def _measured_sections(tables: Mapping[str, pd.DataFrame], nominal: str, not_checkable: Sequence[str],
                       n_test: int) -> list[tuple[str, str]]:
    """The sections of a report on measured data (see :func:`build_report`)."""
    from sysid.diagnostics.measured import constant_notes, fit_notes, nominal_notes

    out = []
    nominal_table = tables.get("nominal")
    if nominal_table is not None and not nominal_table.empty:
        out.append(("The URDF as a prior",
                    "".join(f"<p class='note'><b>CAD prior:</b> {html.escape(n)}</p>"
                            for n in nominal_notes(nominal_table))
                    + "<p>The URDF's own inertias: each body's mass and principal moments about its centre of mass, "
                    "and the extreme eigenvalues of its H(q) within the joint limits (degenerate: a zero moment or "
                    "eigenvalue).</p>" + _table_html(nominal_table)))
    jr = tables.get("joint_rmse")
    if jr is not None and not jr.empty:
        test = jr[jr["split"] == "test"]
        wide = test.pivot_table(index="model", columns="joint", values="rel_rmse", sort=False).reset_index()
        rmse = test.pivot_table(index="model", columns="joint", values="rmse", sort=False).reset_index()
        out.append(("Held-out error per joint (against the measured torque)",
                    "<p>rel RMSE = RMSE / std of the measured input on the held-out part (a constant prediction "
                    "equal to the mean scores 1):</p>" + _table_html(wide) + "<p>RMSE [N m or N]:</p>"
                    + _table_html(rmse) + f"<p class='note'>all {n_test} held-out samples; the row "
                    f"<b>{html.escape(nominal)}</b> is the URDF's own dynamics, a baseline, not a truth.</p>"
                    + "".join(f"<p class='note'><b>Worse than a constant:</b> {html.escape(n)}</p>"
                              for n in constant_notes(jr))))
    par = tables.get("parameters")
    notes_html = "".join(f"<p class='note'><b>Not explained by the model:</b> {html.escape(n)}</p>"
                         for n in fit_notes(tables.get("fit")))       # with the parameters, else with the fit facts
    if par is not None and not par.empty:
        out.append(("Identified parameters beside the URDF's",
                    "<p>Base parameters of the linear fits. Each is a combination θ_b = θ_1 + β θ_2 of standard "
                    "parameters, named <b>base.</b>&lt;its leading parameter&gt; (as in the export's "
                    "parameters.csv) and written out in <i>definition</i>: base.motor_1.Ia is the standard "
                    "motor_1.Ia only where its definition has no other term. <i>unit</i> is the leading "
                    "parameter's; <i>side</i> says where it acts: body (the body the joint moves, about the joint "
                    "frame's origin), joint, or motor (before the transmission: motor torque, motor velocity, "
                    "rotor inertia). Beside each, its relative standard deviation %σ (from the residual variance "
                    "and (WᵀW)⁻¹; a large %σ means the data do not identify that combination) and the URDF's "
                    "value of the same combination: the URDF's inertias and friction, with the terms a URDF "
                    "cannot hold (rotor inertia, offsets, motor-side friction; listed in <i>urdf_lacks</i>) "
                    "counted 0, as in the nominal baseline; NaN where the combination has no term the URDF holds. "
                    "For the consistent fit also the unconstrained least-squares value and how far the constraint "
                    "and the prior moved it, in that fit's standard deviations (shift_sigma): where it is large "
                    "the value is the constraint's, and its %σ measures nothing.</p>"
                    + notes_html + _table_html(par)))
        notes_html = ""
    masses = tables.get("masses")
    if masses is not None and not masses.empty:
        out.append(("Link masses of the physically consistent fits beside the URDF's", _table_html(masses)))
    fit = tables.get("fit")
    if fit is not None and not fit.empty:
        out.append(("Fit facts", "<p>Per fit: the base regressor's condition number and rank, and for a consistent "
                    "fit its verification, the bodies at the physical-consistency bound and the largest shift from "
                    "the least-squares value. <i>part</i> says whose facts they are: a grey model's are those of "
                    "its structured (linear) part, the consistent fit its learned residual corrects.</p>"
                    + notes_html + _table_html(fit)))
    d = tables.get("definiteness")
    if d is not None and not d.empty:
        out.append(("Positive definiteness of each identified Ĥ (from the model itself)",
                    "<p>Eigenvalues of each identified model's own Ĥ(q) at random positions within the bounded "
                    "joint limits; violations = positions with λ_min ≤ 0. No reference model is involved.</p>"
                    + _table_html(d)))
    p = tables.get("power")
    if p is not None and not p.empty:
        out.append(("Power balance (from each model itself)",
                    "<p>RMS of dÊ/dt − q̇ᵀ(τ − τ̂_drive), normalized by RMS(q̇ᵀ(τ − τ̂_drive)), with each model's "
                    "own energy and drive forces; the measured τ is the only datum.</p>" + _table_html(p)))
    out.append(("Subsets", "<p class='note'>Statistics that do not need every sample:</p>"
                + _list_html(sampling_notes(tables, n_test))))
    out.append(("What cannot be checked without a true model",
                "<p>These data were measured on a robot: there is no true model to compare with. Not computed:</p>"
                + _list_html(list(not_checkable))))
    return out


def build_report(run_dir: str | Path, models: Sequence[Any], test: Any, robot: Any,
                 tables: Mapping[str, pd.DataFrame], config: Mapping[str, Any], train: Any = None,
                 threshold: float | None = None) -> Path:
    """Draw the figures of fitted ``models`` and their diagnostics ``tables`` and write the report into ``run_dir``.

    The report runs no diagnostic: the tables come from :func:`sysid.diagnostics.run_all` (run by the experiment
    pipeline, :mod:`sysid.experiments.identify`). Its figures evaluate the models (predictions along the test
    data); a model that cannot predict is left out of a figure, its failure is in the tables' ``status``.

    Args:
        run_dir: where ``report.html`` and ``tables/`` go.
        models: fitted models (the torque and split figures evaluate them on the first test trajectory).
        test: the evaluation dataset.
        robot: the exact robot.
        tables: the diagnostics' tables (a ``"summary"`` is added if absent, see :func:`write_report`).
        config: the run's configuration, shown in the report.
        train: optionally the training dataset, listed in the provenance.
        threshold: the rollout threshold drawn in the rollout figure (default: the diagnostics' default).

    Returns:
        The path of ``report.html``.
    """
    from sysid.diagnostics import DEFAULT_THRESHOLD
    from sysid.report.figures import make_figures

    provenance = {"test": _part_meta(test), **({"train": _part_meta(train)} if train is not None else {})}
    if test.meta.get("source") == "measured":
        return _build_measured(run_dir, models, test, robot, tables, config, provenance)
    figures = make_figures(models, test, robot, dict(tables), threshold=DEFAULT_THRESHOLD if threshold is None
                           else threshold)
    sections = [("Subsets", "<p class='note'>Statistics that do not need every sample:</p>"
                 + _list_html(sampling_notes(tables, len(test))))]
    return write_report(run_dir, tables, figures, config, provenance, sections=sections)


def _build_measured(run_dir: str | Path, models: Sequence[Any], test: Any, robot: Any,
                    tables: Mapping[str, pd.DataFrame], config: Mapping[str, Any],
                    provenance: Mapping[str, Any]) -> Path:
    """:func:`build_report` for measured data: the URDF's nominal model drawn as a baseline row."""
    from sysid.diagnostics.measured import NOMINAL_LABEL, NOT_CHECKABLE, measured_summary_table, nominal_model
    from sysid.report.figures import make_measured_figures

    tables = dict(tables)
    if "summary" not in tables:
        tables = {"summary": measured_summary_table(tables), **tables}
    drawn = [nominal_model(robot)] + list(models)
    figures = make_measured_figures(drawn, test, robot, tables)
    note = (f"Measured data: ranked by the mean held-out rel RMSE (RMSE / std of the measured input). "
            f"{NOMINAL_LABEL} is the URDF's own dynamics, a baseline row, not the truth. lambda_min and "
            "pd_violations are each identified model's own Ĥ within the joint limits (n/a for the baseline and "
            "for models without Ĥ); power_residual is each model's own power balance.")
    return write_report(run_dir, tables, figures, config, provenance,
                        sections=_measured_sections(tables, NOMINAL_LABEL, NOT_CHECKABLE, len(test)),
                        captions=_MEASURED_CAPTIONS,
                        summary_title="Summary (measured data, ranked by held-out rel RMSE)",
                        summary_note=note)
