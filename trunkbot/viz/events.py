"""The events of a run worth marking on a timeline: bus errors ridden out, reboots, the stop
request, the fault that ended it — from the controller's telemetry."""

from __future__ import annotations


def run_events(ex) -> list[dict[str, object]]:
    """``ex``: trunkbot.execute.Execution -> [{"t_s", "kind", "text"}] in time order."""
    tel = ex.report.telemetry
    events = [{"t_s": round(float(t), 3), "kind": kind, "text": text}
              for t, kind, text in getattr(tel, "events", [])]
    retries = int(ex.bus_stats.get("retries", 0))
    if retries:
        end = float(tel.t_s[-1]) if tel.t_s.size else 0.0
        events.append({"t_s": round(end, 3), "kind": "retries",
                       "text": f"{retries} packet retries in the run"})
    return sorted(events, key=lambda e: e["t_s"])
