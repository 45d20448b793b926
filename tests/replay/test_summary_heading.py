"""The replay summary's 1σ: a 6D replay gives the tilt's and says the heading is unobservable,
with its 1σ (relative to the start) growing; a 9D replay gives the heading's 1σ too (issue 12
item 3)."""

import io

import numpy as np
from rich.console import Console

from replay import formats, synthetic
from replay.runner import print_summary, replay_log


def _row(text, label):
    """The summary's row whose label is `label` (the whole line)."""
    return next(line for line in text.splitlines() if label in line)


def _summary(path, use_mag):
    out = replay_log(str(path), use_mag=use_mag, progress=False, threads=False)
    buf = io.StringIO()
    print_summary(out, console=Console(file=buf, width=200))
    return out, buf.getvalue()


def test_summary_gives_tilt_and_heading_1sigma_about_the_world_axes(tmp_path):
    path = tmp_path / "rec.csv"
    formats.write(path, synthetic.generate("slow-rotation", seed=1, duration_s=30.0))
    six, text6 = _summary(path, use_mag=False)
    nine, text9 = _summary(path, use_mag=True)
    assert not six.has_mag and nine.has_mag
    for out, text in ((six, text6), (nine, text9)):
        c = out.final_cov_packed
        assert f"{np.degrees(np.sqrt(c[0] + c[1])):.3f}" in _row(text, "final tilt 1σ °")
        assert "final attitude 1σ" not in text
    assert "final heading 1σ" not in text6
    assert "unobservable without a magnetometer" in text6 and "and growing" in text6
    assert f"{np.degrees(np.sqrt(six.final_cov_packed[2])):.2f}°" in _row(text6, "heading")
    assert f"{np.degrees(np.sqrt(nine.final_cov_packed[2])):.3f}" in _row(
        text9, "final heading 1σ °"
    )
    assert "unobservable" not in text9
