"""Progress of a running report: status files written by a task, one status line in the main process."""

import io

import analysis.report.progress as rp


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_status_file_round_trip_and_throttle(tmp_path, monkeypatch):
    path = rp.status_file(tmp_path / "abc.npz")
    assert path.name == "abc.status"
    assert rp.read_status(path) == ""  # nothing written yet
    clock = iter([10.0, 10.1, 11.0])
    monkeypatch.setattr(rp.time, "perf_counter", lambda: next(clock))
    write = rp.status_writer(path, "ocp paper d=0.50 s")
    write("[lqr] soft 10 iter    3  objective +1.0e+00\n inf_pr 1e-3")
    assert rp.read_status(path) == "ocp paper d=0.50 s: [lqr] soft 10 iter 3 objective +1.0e+00 inf_pr 1e-3"
    write("iter 4")  # 0.1 s later: throttled, the file keeps the previous line
    assert rp.read_status(path).endswith("inf_pr 1e-3")
    write("iter 5")
    assert rp.read_status(path) == "ocp paper d=0.50 s: iter 5"
    assert not list(tmp_path.glob("*.tmp"))  # replaced atomically


def test_status_writer_never_raises(tmp_path):
    """An unwritable status path is ignored: the call returns and nothing is created."""
    path = tmp_path / "missing-dir" / "x.status"
    assert rp.status_writer(path, "ocp")("iter 1") is None
    assert not path.parent.exists() and rp.read_status(path) == ""


def test_terminal_line_is_rewritten_and_cleared_before_a_message():
    out = _Tty()
    prog = rp.ReportProgress(quiet=False, stream=out)
    prog.status(["ocp physical d=1.00 s: iter 7", "ocp paper d=1.00 s: iter 9"])
    prog.status(["ocp physical d=1.00 s: iter 8"])
    prog("ocp: 3/12 ocp_1.00_paper (12.0 s)")
    text = out.getvalue()
    assert text.count("\r") >= 3 and "iter 8" in text
    last = text.rsplit("\r", 1)[1]  # after the clearing carriage return: the plain message line
    assert last.lstrip().startswith("[") and last.endswith("ocp: 3/12 ocp_1.00_paper (12.0 s)\n")


def test_log_stream_gets_plain_lines_at_most_every_interval(monkeypatch):
    out = io.StringIO()
    now = [0.0]
    monkeypatch.setattr(rp.time, "perf_counter", lambda: now[0])
    prog = rp.ReportProgress(quiet=False, stream=out)
    now[0] = 30.0
    prog.status(["a: iter 1"])  # before the first interval: nothing
    now[0] = rp.LOG_INTERVAL_S + 1.0
    prog.status(["a: iter 2"])
    prog.status(["a: iter 3"])  # same interval: nothing
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and "running: a: iter 2" in lines[0] and "\r" not in out.getvalue()


def test_quiet_prints_nothing():
    out = _Tty()
    prog = rp.ReportProgress(quiet=True, stream=out)
    prog("x")
    prog.status(["y"])
    assert out.getvalue() == ""
