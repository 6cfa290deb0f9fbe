"""``results/demo/<run>/report.html``: one self-contained page (images inlined as base64, no
script, no network) of a demo run: the summary, the trajectory over the occupancy grid
with the planned path, altitude, attitude and motor plots, the detections with their crop
thumbnails and estimated positions, the FDI timeline, and the mission and link events."""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import numpy as np


def _png_data(fig) -> str:
    """The figure laid out, as a data URI, and closed."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def _file_data(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode()


def _time_plots(log, faults: list[dict]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s.t_s for s in log])
    pos = np.array([s.pos for s in log])
    euler = np.degrees(np.array([s.euler for s in log]))
    motors = np.array([s.motor_u for s in log])
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ax[0].plot(t, -pos[:, 2], label="altitude (truth)")
    ax[0].set_ylabel("altitude m")
    for k, name in enumerate(("roll", "pitch")):
        ax[1].plot(t, euler[:, k], label=name)
    ax[1].set_ylabel("attitude deg")
    for k in range(motors.shape[1]):
        ax[2].plot(t, motors[:, k], label=f"rotor {k}", lw=0.8)
    ax[2].set_ylabel("motor command")
    ax[2].set_xlabel("sim time s")
    for a in ax:
        for f in faults:
            if "at_s" in f:
                a.axvline(f["at_s"], color="r", ls="--", lw=0.8)
            if "t_s" in f:
                a.axvline(f["t_s"], color="k", ls=":", lw=0.8)
        a.legend(fontsize=7, loc="upper right")
        a.grid(alpha=0.3)
    fig.suptitle("flight (red dashed: fault injected, black dotted: fault reported)")
    return _png_data(fig)


def _detections(db: Path, limit: int = 60) -> str:
    from companion.vision.survlog import read_rows

    rows = read_rows(db)
    objects = [r for r in rows if r["kind"] == "object"]
    tracked = [r for r in objects if r["track_id"]]
    shown = (tracked or objects)[:limit]
    out = [f"<p>{len(objects)} object detections ({len(tracked)} on confirmed tracks), "
           f"{sum(r['kind'] == 'face' for r in rows)} faces; the first {len(shown)} "
           f"{'tracked ' if tracked else ''}shown.</p>",
           "<table><tr><th>t s</th><th>frame</th><th>class</th><th>conf</th><th>track</th>"
           "<th>est. north, east m</th><th>crop</th></tr>"]
    for r in shown:
        n, e = r["est_n"], r["est_e"]
        out.append(_log_row(r, f"{n:.2f}, {e:.2f}" if n is not None and math.isfinite(n)
                            else "-"))
    out.append("</table>")
    return "\n".join(out)


def _log_row(r: dict, *extra: str) -> str:
    """A surveillance-log row: time, frame, label, confidence, track, ``extra`` cells, crop."""
    crop = r["crop"]
    img = (f'<img src="{_file_data(Path(crop))}" height="48">'
           if crop and Path(crop).is_file() else "")
    cells = "".join(f"<td>{c}</td>" for c in extra)
    return (f"<tr><td>{r['time_us'] / 1e6:.1f}</td><td>{int(r['frame'])}</td>"
            f"<td>{html.escape(str(r['label']))}</td><td>{r['confidence']:.2f}</td>"
            f"<td>{int(r['track_id'])}</td>{cells}<td>{img}</td></tr>")


def _face_matches(db: Path, stage: str, limit: int = 40) -> str:
    """The faces the pipeline found on person detections and whom it named."""
    from companion.vision.survlog import read_rows

    rows = [r for r in read_rows(db) if r["kind"] == "face"]
    if not rows:
        return f"<p>No face found on a person ({html.escape(stage)}).</p>"
    named = sum(r["label"] != "unknown" for r in rows)
    out = [f"<p>{len(rows)} faces, {named} named ({html.escape(stage)}).</p>",
           "<table><tr><th>t s</th><th>frame</th><th>identity</th><th>confidence</th>"
           "<th>track</th><th>crop</th></tr>"]
    out += [_log_row(r) for r in rows[:limit]]
    out.append("</table>")
    return "\n".join(out)


def _vio_plot(t_s: np.ndarray, err_m: np.ndarray) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t_s, err_m, "r-", lw=1)
    ax.set_xlabel("sim time s")
    ax.set_ylabel("VIO position error m")
    ax.grid(alpha=0.3)
    ax.set_title("VIO (what the FC flies on) against the ground truth")
    return _png_data(fig)


def write_report(run_dir: Path, summary: dict, log, events: list[tuple[float, str]],
                 link_counts: dict[str, int],
                 vio_errors: tuple[np.ndarray, np.ndarray] | None = None) -> Path:
    """Write ``run_dir/report.html``; returns its path. ``vio_errors``: (times, errors) of
    VIO against the ground truth when VIO flew the mission."""
    run_dir = Path(run_dir)
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>Veg demo report</title><style>body{font-family:sans-serif;max-width:"
             "960px;margin:auto}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
             "padding:2px 6px;font-size:13px}img{max-width:100%}</style></head><body>",
             f"<h1>Veg demo: {html.escape(str(summary.get('world', '')))}</h1>",
             f"<p><b>{'OK' if summary.get('ok') else 'FAILED'}</b> &mdash; stage: "
             f"{html.escape(summary.get('stage', ''))}</p>", "<h2>Summary</h2><table>"]
    for key in ("navigation", "sim_time_s", "wall_time_s", "distance_m",
                "planned_deviation_mean_m", "planned_deviation_max_m", "landing_zone",
                "landing_offset_m", "hard_contacts", "collisions", "collision_points",
                "ate_m"):
        parts.append(f"<tr><th>{key}</th><td>{html.escape(str(summary.get(key)))}</td></tr>")
    vision = summary.get("vision") or {}
    for key in ("frames", "detections", "tracks", "objects_found", "objects_in_world",
                "position_error_mean_m"):
        if key in vision:
            parts.append(f"<tr><th>vision {key}</th><td>{vision[key]}</td></tr>")
    parts.append("</table>")
    if summary.get("plot") and Path(summary["plot"]).is_file():
        parts.append("<h2>Trajectory over the occupancy grid</h2>"
                     f"<img alt='trajectory' src='{_file_data(Path(summary['plot']))}'>")
    if vio_errors is not None and len(vio_errors[0]) > 1:
        vio = summary.get("vio") or {}
        parts.append(f"<h2>VIO error against the ground truth</h2><p>RMSE "
                     f"{summary.get('ate_m')} m, max {vio.get('error_max_m')} m, "
                     f"{vio.get('resets')} resets, {vio.get('relocalisations')} "
                     f"relocalisations, {vio.get('estimates_sent')} estimates sent "
                     f"to the FC</p><img alt='VIO error' src='{_vio_plot(*vio_errors)}'>")
    if len(log) > 2:
        parts.append("<h2>Altitude, attitude, motors</h2>"
                     f"<img alt='time plots' src='{_time_plots(log, summary.get('faults', []))}'>")
    parts.append("<h2>Faults (FDI)</h2>")
    faults = summary.get("faults") or []
    if faults:
        parts.append("<table><tr><th>injected</th><th>reported (at the alarm)</th>"
                     "<th>thrust loss, refined</th><th>detection s</th></tr>")
        for f in faults:
            parts.append(f"<tr><td>{html.escape(str(f.get('injected', '-')))}</td>"
                         f"<td>{html.escape(str(f.get('reported', 'not detected')))}</td>"
                         f"<td>{f.get('thrust_loss_est', '-')}</td>"
                         f"<td>{f.get('detection_s', '-')}</td></tr>")
        parts.append("</table>")
    else:
        parts.append("<p>No fault injected, none reported.</p>")
    if vision.get("surveillance_log") and Path(vision["surveillance_log"]).is_file():
        parts.append("<h2>Detections</h2>" + _detections(Path(vision["surveillance_log"])))
        parts.append("<h2>Face matches</h2>" + _face_matches(
            Path(vision["surveillance_log"]), vision.get("faces", "no face stage")))
    parts.append("<h2>Events</h2><table><tr><th>t s</th><th>event</th></tr>")
    parts += [f"<tr><td>{t:.1f}</td><td>{html.escape(text)}</td></tr>" for t, text in events]
    parts.append("</table><h2>Raw logs</h2><ul>")
    if summary.get("tlog"):
        frames = ", ".join(f"{k}: {v}" for k, v in (summary.get("tlog_frames") or {}).items())
        parts.append(f"<li>{html.escape(Path(summary['tlog']).name)}: the MAVLink frames "
                     f"({html.escape(frames)}); MAVProxy and pymavlink read it "
                     "(<code>mavlogdump.py flight.tlog</code>; the VEG_* messages need "
                     "Veg's dialect, <code>veg.xml</code>)</li>")
    if summary.get("groundtruth"):
        parts.append(f"<li>{html.escape(Path(summary['groundtruth']).name)}: the simulator's "
                     "true state at 10 Hz</li>")
    if vision.get("surveillance_log"):
        parts.append(f"<li>{html.escape(Path(vision['surveillance_log']).name)}: the "
                     "surveillance log (SQLite; <code>veg log export</code>)</li>")
    parts.append("</ul>")
    links = summary.get("links") or {}
    if links:
        cols = list(next(iter(links.values())))
        parts.append("<h2>Link statistics (the companion's router)</h2><table><tr><th>link"
                     "</th>" + "".join(f"<th>{html.escape(c)}</th>" for c in cols) + "</tr>")
        parts += [f"<tr><td>{html.escape(name)}</td>"
                  + "".join(f"<td>{st.get(c)}</td>" for c in cols) + "</tr>"
                  for name, st in links.items()]
        parts.append("</table>")
    parts.append("<h2>Link: FC messages by type</h2><table>")
    parts += [f"<tr><td>{html.escape(k)}</td><td>{v}</td></tr>"
              for k, v in sorted(link_counts.items())]
    parts.append("</table></body></html>")
    path = run_dir / "report.html"
    path.write_text("\n".join(parts))
    return path
