"""The one progress display (console/progress.py): tqdm's bar on a terminal, plain lines elsewhere,
every line within 100 columns, nothing when quiet."""

from __future__ import annotations

import io

from amc.console.progress import Progress, phase_progress, sim_progress, write


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_one_line_per_tenth_within_100_columns() -> None:
    out = io.StringIO()
    show = sim_progress("peg-in-hole-wind", 20.0, stream=out)
    for i in range(401):
        show(i * 0.05, 20.0)
    show(20.0, 20.0)            # the runner's last call after the end: nothing more
    lines = out.getvalue().splitlines()
    assert len(lines) == 11 and "\r" not in out.getvalue()
    assert lines[-1].startswith("peg-in-hole-wind: 100%|")
    assert "20.0/20.0 s sim" in lines[-1] and "x real time" in lines[-1]
    assert all(len(line) <= 100 for line in lines)
    out = io.StringIO()
    sim_progress("a mission name of 64 characters, as long as a mission name may be", 1.0, stream=out)(1.0, 1.0)
    assert len(out.getvalue().rstrip("\n")) == 100       # cut at 100 columns


def test_a_count_of_items_writes_one_line_per_item_with_its_note() -> None:
    out = io.StringIO()
    with Progress("trials", 3, "trials", items=True, stream=out) as bar:
        for i in range(1, 4):
            bar(i, note=f"seed {i}: success")
    lines = out.getvalue().splitlines()
    assert [line.split("|")[0] for line in lines] == ["trials:  33%", "trials:  67%", "trials: 100%"]
    assert "3/3 trials" in lines[-1] and lines[-1].endswith("seed 3: success")


def test_on_a_terminal_the_bar_is_redrawn_in_place_and_messages_go_above_it() -> None:
    out = _Terminal()
    bar = Progress("Table VI", 4, "flights", items=True, stream=out)
    bar(1)
    write("a message", stream=out)
    bar(4)
    bar.close()
    text = out.getvalue()
    assert "\r" in text and "a message\n" in text and "4/4 flights" in text
    draws = [part.split("]")[0] for part in text.split("\r") if part.startswith("Table VI")]
    assert len(draws) == 2 and all(len(d) <= 100 for d in draws)


def test_quiet_shows_nothing_and_phases_open_one_bar_each() -> None:
    out = io.StringIO()
    bar = Progress("x", 10, quiet=True, stream=out)
    bar(5)
    bar.close()
    assert out.getvalue() == ""
    show = phase_progress(stream=out)
    for label in ("pass 1/2", "pass 2/2"):
        for i in range(11):
            show(label, float(i), 10.0)
    lines = out.getvalue().splitlines()
    assert len(lines) == 22 and lines[10].startswith("pass 1/2: 100%") and lines[21].startswith("pass 2/2: 100%")
