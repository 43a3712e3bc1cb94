"""postprocess.plots helpers shared by every figure."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from postprocess.plots import LOG_LABEL_SUBS_SHORT, tidy_log_labels  # noqa: E402


def _labelled(axis) -> list[float]:
    """The tick values inside the axis' limits that carry a non-empty label after a draw."""
    lo, hi = sorted(axis.get_view_interval())
    ticks = [t for t in axis.get_major_ticks() + axis.get_minor_ticks() if lo <= t.get_loc() <= hi]
    return sorted(t.get_loc() for t in ticks if t.label1.get_text())


def test_a_short_log_axis_is_labelled_at_1_2_5_and_a_long_one_at_the_decades_never_on_minor_ticks():
    fig, (short, long_) = plt.subplots(1, 2)
    short.loglog([0.012, 0.098], [0.004, 0.062], "o")  # Creyssels' Theta span: under one decade
    long_.loglog([1e-4, 1e1], [1e-3, 1e2], "o")
    limits = [ax.get_xlim() for ax in (short, long_)] + [ax.get_ylim() for ax in (short, long_)]
    tidy_log_labels(fig)
    fig.canvas.draw()
    assert [ax.get_xlim() for ax in (short, long_)] + [ax.get_ylim() for ax in (short, long_)] == limits
    for axis in (short.xaxis, short.yaxis):
        got = _labelled(axis)
        assert len(got) >= 3 and all(min(abs(v / 10 ** math.floor(math.log10(v)) - m) for m in LOG_LABEL_SUBS_SHORT)
                                     < 1e-9 for v in got)
        assert not any(t.label1.get_text() for t in axis.get_minor_ticks())
    for axis in (long_.xaxis, long_.yaxis):
        got = _labelled(axis)
        assert got and all(abs(math.log10(v) - round(math.log10(v))) < 1e-9 for v in got)
    plt.close(fig)


def test_linear_axes_are_left_alone():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 2])
    before = (ax.xaxis.get_major_locator(), ax.yaxis.get_major_formatter())
    tidy_log_labels(fig)
    assert (ax.xaxis.get_major_locator(), ax.yaxis.get_major_formatter()) == before
    plt.close(fig)
