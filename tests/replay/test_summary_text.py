"""The replay summary's figures read right at the small end: a slow reader's speed is not
"0.00 M samples/s" and a bias held at its bound on a few samples is not "0 %"."""

from replay.runner import _share, _speed


def test_speed_switches_to_thousands_below_a_tenth_of_a_million():
    assert _speed(3.2e6) == "3.20 M samples/s"
    assert _speed(10_700.0) == "10.7 k samples/s"
    assert _speed(2_000.0) == "2 k samples/s"


def test_a_share_that_is_not_zero_never_prints_as_zero():
    assert _share(0, 1000) == "0 %"
    assert _share(75, 13_514) == "0.55 %"
    assert _share(1, 1_000_000) == "0.0001 %"
    assert _share(500, 1000) == "50 %"
