"""Malformed command lines for every command (issue 11: 11 of 176 got through): bad numbers,
NaN and infinity, missing files, directories and pipes given as files, wrong types. Each is one
error line on stderr, a non-zero exit and no traceback, before anything opens a port or moves.
Run in-process through `trunkbot.cli.main`."""

from __future__ import annotations

import os

import pytest
from _helpers import deadline

from trunkbot.cli import COMMANDS, main

NOPORT = "/dev/trunkbot-no-such-port"
MISSING = "/nonexistent/trunkbot/missing"


@pytest.fixture(scope="module")
def where(tmp_path_factory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("cli")
    (d / "notes.txt").write_text("just some text\n")
    (d / "empty.yaml").write_text("")
    (d / "list.yaml").write_text("- 1\n- 2\n")
    os.mkfifo(d / "pipe.yaml")
    motion = d / "good.csv"
    motion.write_text("# trunkbot motion v1\n# {\"joints\": 20}\n"
                      + ",".join(["t_s"] + [f"j{j}_{r}_deg" for j in range(20)
                                            for r in ("head", "pitch")]) + "\n"
                      + ",".join(["0"] * 41) + "\n")
    return {"DIR": str(d), "TXT": str(d / "notes.txt"), "EMPTY": str(d / "empty.yaml"),
            "LIST": str(d / "list.yaml"), "PIPE": str(d / "pipe.yaml"), "CSV": str(motion),
            "OUT": str(d / "new.csv")}


# {NAME} is replaced from the fixture. Every command appears at least once.
CASES = [
    # reach
    "reach nan 0 0", "reach 0.3 inf -0.5", "reach 1e400 0 0", "reach 0x1 0 0", "reach 0.3 0",
    "reach 0.3 0 -0.5 --tol 0", "reach 0.3 0 -0.5 --tol nan", "reach 0.3 0 -0.5 --tol -1",
    "reach 0.3 0 -0.5 --method bogus", "reach 0.3 0 -0.5 --config {DIR}",
    "reach 0.3 0 -0.5 --config {MISSING}", "reach 0.3 0 -0.5 --config {TXT}",
    "reach 0.3 0 -0.5 --config {EMPTY}", "reach 0.3 0 -0.5 --config {LIST}",
    "reach 0.3 0 -0.5 --config {PIPE}", "reach 0.3 0 -0.5 --config {CSV}",
    "reach 0.3 0 -0.5 --render {DIR}", "reach 0.3 0 -0.5 --render x.gif",
    # plan
    "plan nut --at nan 0 0", "plan nut --at 0.3 0", "plan nut --at 0.3 0 -inf",
    "plan nut --at 1e999 0 0", "plan kiwi --scene table", "plan nut --scene {DIR}",
    "plan nut --scene {MISSING}", "plan nut --scene {TXT}", "plan nut --scene {EMPTY}",
    "plan nut --scene {PIPE}", "plan nut --scene {CSV}", "plan nut --scene tabel",
    "plan nut --scene table --out {DIR}", "plan nut --scene table --out x.txt",
    "plan nut --scene table --render {DIR}", "plan nut --scene table --config {LIST}",
    "plan nut --scene table --grasp grab", "plan nut --scene table --method x",
    # feed
    "feed nut --scene table", "feed nut --scene table --dry-run --fault drop:x",
    "feed nut --scene table --dry-run --fault unplug:7@nan",
    "feed nut --scene table --dry-run --fault unplug:7@-1",
    "feed nut --scene table --dry-run --fault latency-ms:-5",
    "feed nut --scene table --dry-run --fault bogus:1", "feed nut --at 0.3 0 nan --dry-run",
    "feed nut --scene {DIR} --dry-run", "feed nut --scene table --dry-run --record {DIR}",
    "feed nut --scene table --dry-run --record {CSV}",
    "feed nut --scene table --dry-run --render {MISSING}/x.gif",
    "feed nut --scene table --port {NOPORT} --realtime",
    # replay
    "replay {MISSING} --dry-run", "replay {DIR} --dry-run", "replay {PIPE} --dry-run",
    "replay {TXT} --dry-run", "replay {EMPTY} --dry-run", "replay {CSV} --dry-run --speed nan",
    "replay {CSV} --dry-run --speed inf", "replay {CSV} --dry-run --speed 0",
    "replay {CSV} --dry-run --speed -1", "replay {CSV} --dry-run --speed x",
    "replay {CSV} --dry-run --speed 1e999", "replay {CSV}",
    "replay {CSV} --dry-run --record {CSV}", "replay {CSV} --dry-run --config {DIR}",
    "replay {CSV} --dry-run --fault unplug:99",
    # record
    "record {OUT} --port {NOPORT}", "record {OUT} --port {NOPORT} --rate nan",
    "record {OUT} --port {NOPORT} --rate 0", "record {OUT} --port {NOPORT} --rate -5",
    "record {OUT} --port {NOPORT} --rate 1e9", "record {OUT} --port {NOPORT} --rate x",
    "record {OUT} --port {NOPORT} --duration nan", "record {OUT} --port {NOPORT} --duration -1",
    "record {OUT} --port {NOPORT} --duration inf", "record {DIR} --port {NOPORT}",
    "record x.txt --port {NOPORT}", "record {CSV} --port {NOPORT}", "record {OUT}",
    "record {OUT} --port {DIR}", "record {OUT} --port {TXT}",
    # scan
    "scan --port {NOPORT}", "scan --port {DIR}", "scan --port {TXT}", "scan --baud x",
    "scan --baud 12345 --port {NOPORT}", "scan --baud -1 --port {NOPORT}",
    "scan --baud 1000000 --all-bauds", "scan --port {NOPORT} --config {MISSING}",
    # assign-id
    "assign-id --port {NOPORT} --id 3", "assign-id --port {NOPORT} --id x",
    "assign-id --port {NOPORT} --id -1", "assign-id --port {NOPORT} --id 300",
    "assign-id --port {NOPORT} --id nan", "assign-id --port {NOPORT} --id 3 --baud 12345",
    "assign-id --id 3", "assign-id --port {DIR} --id 3",
    # calibrate
    "calibrate --port {NOPORT}", "calibrate --port {NOPORT} --range --range-seconds nan",
    "calibrate --port {NOPORT} --range --range-seconds inf",
    "calibrate --port {NOPORT} --range --range-seconds -1",
    "calibrate --port {NOPORT} --out {DIR}", "calibrate --port {NOPORT} --out {MISSING}/c.yaml",
    "calibrate --port {NOPORT} --config {PIPE}", "calibrate",
    # check
    "check --port {NOPORT}", "check --port {DIR}", "check --port {TXT}",
    "check --port {NOPORT} --config {CSV}", "check",
    # size
    "size --models bogus", "size --food pizza", "size --write {DIR}", "size --config {DIR}",
    "size --scenes-only --grid-only",
    # virtual-bus (a malformed one must not start serving)
    "virtual-bus --baud x", "virtual-bus --baud 12345", "virtual-bus --ids a-b",
    "virtual-bus --ids 1-1000", "virtual-bus --ids 5-1", "virtual-bus --firmware -1",
    "virtual-bus --fault bogus", "virtual-bus --fault drop:nan", "virtual-bus --model bogus",
    "virtual-bus --config {DIR}",
    # export
    "export --format mjcf", "export --format stl --out m.xml", "export --format mjcf --out {DIR}",
    "export --format mjcf --out {MISSING}/m.xml", "export --format mjcf --out m.xml --scene {TXT}",
    "export --format urdf --out m.urdf --scene {PIPE}",
    "export --format mjcf --out m.xml --config {LIST}",
    # no command, unknown command
    "", "bogus", "--config",
]


def test_every_command_is_covered():
    covered = {c.split()[0] for c in CASES if c}
    assert set(COMMANDS) <= covered, set(COMMANDS) - covered


@pytest.mark.parametrize("case", CASES)
def test_malformed_command_line(case, where, capsys):
    names = {**where, "NOPORT": NOPORT, "MISSING": MISSING}
    argv = [a.format(**names) for a in case.split()]
    with deadline(60):  # a case that started serving or planning forever fails here
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
    err = capsys.readouterr().err
    assert code not in (0, None), err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if "error" in ln]
    assert len(errors) == 1 and errors[-1] == lines[-1], err
    assert len(errors[0]) < 400  # one line a person reads, not a dump


def test_a_line_break_in_a_file_name_or_key_stays_one_line(tmp_path, capsys):
    odd = tmp_path / "two\nlines.yaml"
    odd.write_text("geometry: {root_radius_m: 0.16}\njoints: {count: 20}\n\"bad\\rkey\": 1\n")
    assert main(["reach", "0.3", "0", "-0.5", "--config", str(odd)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "two\\nlines.yaml" in err
    assert "bad\\rkey: unknown key" in err
