"""What every command does with bad input: one line on stderr, a clear exit code, no traceback,
nothing moved, nothing lost — and with --json still exactly one JSON object on stdout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trunkbot", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def one_line_error(res: subprocess.CompletedProcess) -> str:
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if "error" in ln]
    assert len(lines) == 1, res.stderr
    return lines[0]


@pytest.mark.parametrize("args", [
    ("reach", "0.3", "0"),                                   # argparse: missing Z
    ("reach", "0.3", "0", "-0.5", "--config", "/nonexistent.yaml"),
    ("plan", "peanut", "--at", "0.3", "0", "-0.6"),
    ("replay", "/nonexistent.csv", "--dry-run"),
    ("feed", "nut", "--at", "x", "0", "-0.6", "--dry-run"),
])
def test_json_failures_are_one_json_object(args):
    res = cli(*args, "--json")
    assert res.returncode == 2
    out = json.loads(res.stdout)
    assert out["ok"] is False and out["exit_code"] == 2 and out["error"]
    one_line_error(res)


def test_a_pipe_as_config_is_refused_not_waited_on(tmp_path):
    fifo = tmp_path / "trunk.yaml"
    os.mkfifo(fifo)
    res = cli("reach", "0.3", "0", "-0.5", "--config", str(fifo), timeout=20)
    assert res.returncode == 2
    assert "not a regular file" in one_line_error(res)


def test_a_key_given_twice_in_a_config_is_refused(tmp_path):
    text = (REPO / "trunkbot" / "data" / "trunk.yaml").read_text()
    twice = tmp_path / "twice.yaml"
    twice.write_text(text.replace("name: thesis-trunk", "name: thesis-trunk\nname: other", 1))
    res = cli("reach", "0.3", "0", "-0.5", "--config", str(twice))
    assert res.returncode == 2
    assert "key 'name' is given twice" in one_line_error(res)


def test_render_paths_are_checked_before_anything_moves(tmp_path):
    res = cli("feed", "nut", "--scene", "table", "--dry-run", "--render",
              str(tmp_path / "missing" / "x.gif"))
    assert res.returncode == 2
    assert "does not exist" in one_line_error(res)
    assert "feed nut" not in res.stdout  # nothing ran
    res = cli("reach", "0.3", "0.1", "-0.5", "--render", str(tmp_path / "x.txt"))
    assert res.returncode == 2 and "must end in .png" in one_line_error(res)


def test_a_recording_never_replaces_a_file(tmp_path):
    existing = tmp_path / "taught.csv"
    existing.write_text("precious\n")
    # record: refused before the port is even opened (this port does not exist)
    res = cli("record", str(existing), "--port", "/dev/nonexistent-port")
    assert res.returncode == 2 and "already exists" in one_line_error(res)
    assert existing.read_text() == "precious\n"
    # replay --record onto the file being replayed
    plan = tmp_path / "nut.csv"
    assert cli("plan", "nut", "--scene", "table", "--load-check", "off", "--out",
               str(plan)).returncode == 0
    before = plan.read_bytes()
    res = cli("replay", str(plan), "--dry-run", "--record", str(plan))
    assert res.returncode == 2 and "overwrite the input file" in one_line_error(res)
    assert plan.read_bytes() == before


@pytest.mark.parametrize(("args", "words"), [
    (("reach", "1e308", "0", "0"), "farther than any trunk reaches"),
    (("reach", "nan", "0", "0"), "not a finite number"),
    (("replay", "x.csv", "--dry-run", "--speed", "1e-9"), "--speed: must be between"),
    (("feed", "nut", "--scene", "table", "--port", "/dev/null", "--fault", "drop:1"),
     "--fault works only with --dry-run"),
    (("reach", "0.3", "0", "-0.5", "--config", ""), "empty path"),
    (("replay", "x.csv", "--dry-run", "--fault", "unplug:99"), "servo 99 is not on the chain"),
    (("replay", "x.csv", "--dry-run", "--fault", "drop-rate:2"), "probability from 0 to 1"),
])
def test_bad_numbers_and_flags(args, words):
    res = cli(*args)
    assert res.returncode == 2
    assert words in one_line_error(res)
