"""`analysis.certificate.certify` and `relaxhover certify`: known recoveries are never certified, bad input."""

import json

import pytest

from analysis.certificate import certify
from relaxhover.cli import main

pytest.importorskip("cvxpy")

#: States from which a recovery is known (an optimum converges from each): the certifier must not certify them.
KNOWN_RECOVERIES = {
    "paper sign from hover": {"gyro_sign": "paper", "damping": 0.0019},
    "physical, third failure 1 s after the double failure": {"damping": 0.0019, "delay": 1.0},
    "physical, from the (2,4) relaxed hover": {"damping": 0.0019, "from_failed": (2, 4)},
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(KNOWN_RECOVERIES))
def test_known_recoveries_are_not_certified_and_the_witness_says_why(case):
    """The witness search finds a duty signal into the target ball before any barrier is searched."""
    res = certify("minnie", use_stored=False, **KNOWN_RECOVERIES[case])
    assert not res.certified and res.verdict == "not certified"
    assert res.search["status"] == "recovery", res.reason
    assert res.search["witness"]["closest_scaled_distance"] <= 0.2
    assert res.reason.startswith("a recovery exists")
    assert res.document is None and res.verification is None


def test_report_mode_without_search_answers_at_once_with_the_key():
    """search=False (the report) checks stored certificates only and says how to search one."""
    res = certify("minnie", damping=0.0019, delay=0.5, use_stored=False, search=False)
    assert not res.certified and "relaxhover certify searches one" in res.reason
    assert "motor 3 fails 0.5 s after motors 2,4" in res.case["start_origin"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--degree", "3"], "--degree must be an even number"),
        (["--degree", "x"], "--degree"),
        (["--delay", "-1"], "--delay"),
        (["--out", "cert.txt"], "--out must end in .json"),
        (["--iterations", "0"], "--iterations must be >= 1"),
        (["--from-relaxed-hover", "2,9"], "--from-relaxed-hover"),
        (["--vehicle", "no-such-vehicle"], "no-such-vehicle"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    """One error line on stderr, exit code 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    assert main(["certify", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert list(tmp_path.iterdir()) == []


def test_result_summary_is_plain_json():
    """to_dict is JSON-serialisable and keeps the verdict, the case and the timing (the --json output)."""
    res = certify("minnie", damping=0.0019, use_stored=False, search=False)
    back = json.loads(json.dumps(res.to_dict()))
    assert back["verdict"] == "not certified" and back["case"]["failed"] == [2, 3, 4]
    assert back["case"]["damping"] == [0.0019] * 3 and "total_s" in back["timing"]
