"""The motion file: format, round trip, interrupted writes, errors that name line and column."""

import json
import math
import os
import re

import numpy as np
import pytest
from _helpers import deadline
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trunkbot
from trunkbot.errors import ConfigError
from trunkbot.motion.motion_file import MAGIC, MotionMeta, MotionWriter, read_motion, write_motion
from trunkbot.motion.trajectory import Phase, Trajectory


def small_traj(n_joints=2, times=(0.0, 0.01, 0.02)):
    a = np.arange(len(times) * n_joints * 2, dtype=float).reshape(len(times), n_joints, 2) / 100
    return Trajectory(np.array(times), a, (Phase("rest->food", times[0], times[-1]),))


def test_the_file_looks_exactly_as_specified(tmp_path):
    path = tmp_path / "m.csv"
    meta = MotionMeta(joints=2, rate_hz=100.0, source="test", fingerprint="abc")
    write_motion(path, meta, small_traj())
    lines = path.read_text().splitlines()
    assert lines[0] == "# trunkbot motion v1" == MAGIC
    head = json.loads(lines[1][2:])
    assert lines[1].startswith("# ")
    for key in ("joints", "joint_names", "units", "rate_hz", "source", "fingerprint", "created"):
        assert key in head
    assert head["joints"] == 2 and head["joint_names"] == ["j0", "j1"]
    assert lines[2] == "t_s,j0_head_deg,j0_pitch_deg,j1_head_deg,j1_pitch_deg,phase"
    cells = lines[4].split(",")
    assert float(cells[0]) == 0.01
    assert float(cells[1]) == pytest.approx(math.degrees(0.04))  # sample 1, joint 0, head
    assert cells[-1] == "rest->food"
    assert len(lines) == 3 + 3


angles_st = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 4), steps=st.lists(st.floats(0.001, 2.0), min_size=1, max_size=12),
       data=st.data())
def test_round_trip(tmp_path, n, steps, data):
    times = np.concatenate([[0.0], np.cumsum(steps)])
    values = data.draw(st.lists(angles_st, min_size=times.size * n * 2,
                                max_size=times.size * n * 2))
    angles = np.array(values).reshape(times.size, n, 2)
    traj = Trajectory(times, angles, (Phase("a", 0.0, float(times[-1])),))
    path = tmp_path / "rt.csv"
    meta = MotionMeta(joints=n, rate_hz=None, source="hypothesis", extra={"food": "nut"})
    write_motion(path, meta, traj)
    meta2, back = read_motion(path)
    assert meta2.joints == n and meta2.extra == {"food": "nut"} and not meta2.truncated
    assert np.allclose(back.times, times, atol=1e-9)
    assert np.allclose(back.angles, angles, atol=math.radians(1e-6))
    assert [p.name for p in back.phases] == ["a"]


def test_an_interrupted_write_keeps_every_complete_row(tmp_path):
    path = tmp_path / "cut.csv"
    meta = MotionMeta(joints=1)
    w = MotionWriter(path, meta)
    w.open()
    w.write(0.0, np.zeros((1, 2)))
    w.write(0.1, np.ones((1, 2)))
    # Rows are flushed as written: another reader sees them before close.
    assert len(path.read_text().splitlines()) == 5
    w._fh.write("0.2,57.29")  # the power fails in the middle of a row
    w._fh.flush()
    meta2, traj = read_motion(path)
    assert meta2.truncated
    assert traj.times.tolist() == [0.0, 0.1]
    assert np.allclose(traj.angles[1], 1.0)
    w.close()


def write_lines(tmp_path, lines, name="bad.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


GOOD_HEAD = ["# trunkbot motion v1", '# {"joints": 2}',
             "t_s,j0_head_deg,j0_pitch_deg,j1_head_deg,j1_pitch_deg"]


@pytest.mark.parametrize("rows, message", [
    (["0,1,2,3,4", "0.1,1,2,3,abc"],
     "bad.csv: line 5, column 5 (j1_pitch_deg): 'abc' is not a number"),
    (["0,1,2,3,4", "0,1,2,3,4"], "bad.csv: line 5, column 1 (t_s): time 0 s does not increase"),
    (["0,1,2,3"], "bad.csv: line 4, column 5 (j1_pitch_deg): row has 4 values"),
    (["0,1,2,3,nan"], "bad.csv: line 4, column 5 (j1_pitch_deg): 'nan' is not a finite number"),
    ([], "no samples"),
])
def test_row_errors_name_line_and_column(tmp_path, rows, message):
    with pytest.raises(ConfigError) as e:
        read_motion(write_lines(tmp_path, GOOD_HEAD + rows))
    assert message in str(e.value)


@pytest.mark.parametrize("lines, message", [
    (["t_s,a", "0,1"], "line 1: expected '# trunkbot motion v1'"),
    (["# trunkbot motion v1", "# {joints: 2}"], "line 2: the metadata is not valid JSON"),
    (["# trunkbot motion v1", '# {"joints": 0}'], "line 2: joints: must be >= 1, got 0"),
    (["# trunkbot motion v1", '# {"joints": 2}', "t_s,j0_head_deg,j0_pitch_deg,j9_head_deg"],
     "line 3, column 4 (j1_head_deg): expected column 'j1_head_deg', got 'j9_head_deg'"),
])
def test_header_errors(tmp_path, lines, message):
    with pytest.raises(ConfigError, match=None) as e:
        read_motion(write_lines(tmp_path, [*lines, "0,0,0,0,0"]))
    assert message in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        read_motion(tmp_path / "nope.csv")


def test_writer_refuses_what_the_reader_would_refuse(tmp_path):
    with MotionWriter(tmp_path / "w.csv", MotionMeta(joints=1)) as w:
        w.write(0.0, np.zeros((1, 2)))
        with pytest.raises(ValueError, match="increase"):
            w.write(0.0, np.zeros((1, 2)))
        with pytest.raises(ValueError, match="shape"):
            w.write(1.0, np.zeros((2, 2)))
        with pytest.raises(ValueError, match="finite"):
            w.write(1.0, np.full((1, 2), np.inf))


GOOD_ROWS = ["0,1,2,3,4", "0.1,5,6,7,8"]


def test_a_pipe_is_refused_not_waited_for(tmp_path):
    fifo = tmp_path / "motion.csv"
    os.mkfifo(fifo)
    with deadline(), pytest.raises(ConfigError, match=r"motion\.csv: is not a regular file"):
        read_motion(fifo)
    with deadline(), pytest.raises(ConfigError, match=r"motion\.csv: is not a regular file"), \
            MotionWriter(fifo, MotionMeta(joints=2)):
        pass


def test_the_writer_keeps_its_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"cannot write the motion file"), \
            MotionWriter(tmp_path / "no-such-dir" / "m.csv", MotionMeta(joints=2)):
        pass
    with pytest.raises(ConfigError, match=r"(?i)is a directory"), \
            MotionWriter(tmp_path, MotionMeta(joints=2)):
        pass


@pytest.mark.parametrize("rate", ["-1", "0", "-0.5"])
def test_a_rate_that_is_not_positive_is_refused_on_line_2(tmp_path, rate):
    head = ["# trunkbot motion v1", '# {"joints": 2, "rate_hz": ' + rate + "}", GOOD_HEAD[2]]
    with pytest.raises(ConfigError, match=r"bad\.csv: line 2: rate_hz: must be > 0, got"):
        read_motion(write_lines(tmp_path, head + GOOD_ROWS))


def test_a_negative_first_time_is_refused_on_its_line(tmp_path):
    with pytest.raises(ConfigError, match=re.escape(
            "bad.csv: line 4, column 1 (t_s): the first time -0.5 s is negative")):
        read_motion(write_lines(tmp_path, [*GOOD_HEAD, "-0.5,1,2,3,4", "0.1,5,6,7,8"]))


def test_a_missing_fingerprint_is_read_but_flagged(tmp_path):
    meta, _ = read_motion(write_lines(tmp_path, GOOD_HEAD + GOOD_ROWS))
    assert meta.fingerprint_missing and meta.fingerprint == ""
    head = ["# trunkbot motion v1", '# {"joints": 2, "fingerprint": "1a2b"}', GOOD_HEAD[2]]
    meta, _ = read_motion(write_lines(tmp_path, head + GOOD_ROWS, "ok.csv"))
    assert not meta.fingerprint_missing and meta.fingerprint == "1a2b"
    assert "fingerprint_missing" not in meta.json_line()


@pytest.mark.parametrize("text", [
    "\n".join(GOOD_HEAD + GOOD_ROWS) + "\n\n",  # a trailing blank line (a hand edit)
    "\n".join(GOOD_HEAD + GOOD_ROWS) + "\n \n",
    "\ufeff" + "\n".join(GOOD_HEAD + GOOD_ROWS) + "\n",  # a BOM (a spreadsheet's export)
    "\ufeff" + "\r\n".join(GOOD_HEAD + GOOD_ROWS) + "\r\n\r\n",  # both, Windows line ends
])
def test_a_bom_and_a_trailing_blank_line_are_accepted(tmp_path, text):
    p = tmp_path / "edited.csv"
    p.write_bytes(text.encode("utf-8"))
    meta, traj = read_motion(p)
    assert meta.joints == 2 and not meta.truncated
    assert traj.times.tolist() == [0.0, 0.1]
    assert np.allclose(np.degrees(traj.angles[1]), [[5, 6], [7, 8]])


def test_a_blank_line_between_rows_is_still_an_error(tmp_path):
    with pytest.raises(ConfigError, match=r"bad\.csv: line 5: empty line"):
        read_motion(write_lines(tmp_path, [*GOOD_HEAD, "0,1,2,3,4", "", "0.2,1,2,3,4"]))


def test_for_trunk_records_the_trunk_and_its_segment_lengths(tmp_path):
    cfg = trunkbot.load("trunkbot/data/prototype8.yaml").config
    meta = MotionMeta.for_trunk(cfg, "trunkbot plan nut", rate_hz=100.0, food="nut")
    path = write_motion(tmp_path / "p.csv", meta, small_traj(n_joints=8))
    back, _ = read_motion(path)
    # prototype8.yaml: name prototype-8, segments 90, 85, 80, 75, 65, 60, 50, 45 mm
    assert back.extra.get("trunk") == "prototype-8"
    assert back.extra.get("segment_lengths_mm") == [90.0, 85.0, 80.0, 75.0, 65.0, 60.0,
                                                    50.0, 45.0]
    assert back.extra.get("food") == "nut" and back.fingerprint == cfg.fingerprint()
    assert not back.fingerprint_missing
