"""The report's HTML page (``index.html``): everything from the recording escaped."""

from __future__ import annotations

import html

from tugwar_ros.recording import reader as mcap_reader
from tugwar_ros.report.bands import format_bands
from tugwar_ros.report.selector import selector_line


def html_page(summary: mcap_reader.RecordingSummary, result: dict) -> str:
    """index.html: the recording's summary, the selector's last word, topics, motors, plots, run and parameters."""
    def cell(value):
        if isinstance(value, float):
            return f"{value:.6g}"
        if isinstance(value, list):
            return ", ".join(f"{v:.3g}" if isinstance(v, float) else html.escape(str(v)) for v in value)
        return html.escape("" if value is None else str(value))

    def rate(value) -> str:  # None: too few messages, or too short a recording, for a rate
        return "-" if value is None else f"{value:.1f}"

    topic_rows = "".join(f"<tr><td>{cell(t['topic'])}</td><td>{cell(t['type'])}</td><td>{t['count']}</td>"
                         f"<td>{rate(t['rate_hz'])}</td></tr>" for t in result["topics"])
    motor_rows = "".join(
        f"<tr><td>{cell(name)}</td><td>{cell(m['start_m'])}</td><td>{cell(m['goal_m'])}</td><td>{cell(m['final_m'])}</td>"
        f"<td>{cell(m['final_error_m'])}</td><td>{cell(format_bands(result['bands_hz'].get(name)))}</td></tr>"
        for name, m in result["motors"].items())
    run_rows = "".join(f"<tr><td>{cell(k)}</td><td>{cell(v)}</td></tr>" for k, v in result["run"].items())
    parameter_rows = "".join(f"<tr><td>{cell(node)}</td><td>{cell(name)}</td><td>{cell(value)}</td></tr>"
                             for node, values in sorted(result["parameters"].items())
                             for name, value in sorted(values.items()))
    images = "".join(f'<p><img src="{html.escape(name)}" alt="{html.escape(name)}"></p>' for name in result["images"])
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>tugwar report: {html.escape(summary.path.name)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}</style>
</head><body>
<h1>{html.escape(summary.path.name)}</h1>
<p>{summary.duration_seconds:.3f} s, {summary.message_count} messages, {summary.chunk_count} chunks
({html.escape(summary.compression)}),
{summary.size_bytes / 1024:.1f} KiB</p>
<p>{html.escape(selector_line(result["selector"]))}</p>
<p>{html.escape(result["verdict"])}</p>
<h2>Topics</h2><table><tr><th>topic</th><th>type</th><th>count</th><th>rate (Hz)</th></tr>{topic_rows}</table>
<h2>Motors</h2><table><tr><th>motor</th><th>start (m)</th><th>goal (m)</th><th>final (m)</th>
<th>final error (m)</th><th>band (Hz)</th></tr>{motor_rows}</table>
{images}
<h2>Run</h2><table>{run_rows}</table>
<h2>Node parameters</h2><table><tr><th>node</th><th>parameter</th><th>value</th></tr>{parameter_rows}</table>
<p>Attachments: {cell(result["attachments"])}</p>
</body></html>
"""
